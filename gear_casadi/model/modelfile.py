"""Declarative model files: reading, validating and overriding them.

A model file is TOML in one of two forms (docs/model.md describes every key):

* **dimensional** -- the paper's Table 1: gears, meshes, load and scales in SI
  units, reduced to Eq. (5) by :mod:`gear_casadi.model.reduction` exactly as Eq. (4)
  prescribes;
* **dimensionless** -- the coefficients of Eq. (5) directly, as the paper's
  parameter studies are posed.

The whole document is validated before anything numerical is built; every
problem is reported as :class:`~gear_casadi.errors.ModelFileError` naming the
file, the dotted field and what was expected.
"""

from __future__ import annotations

import copy
import math
import stat
import tomllib
from dataclasses import dataclass, field, replace
from fractions import Fraction
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import ModelFileError
from .parameters import DimensionalParameters, DimensionlessParameters
from .parameters import SystemParameters
from .reduction import Reduction, reduce_dimensional
from .system import MechanicalSystem, build_system, two_mesh_system
from .planetary import MEMBER_KEYS, MESH_SUBKEYS
from .kinematics import TopologyReduction, reduce_topology
from .topology import KEYS as TOPOLOGY_KEYS
from .topology import is_topology_document
from .validation import Key, Validator, check_reduced, did_you_mean, is_number, plain, show

#: Model files are a few kB; a larger one is a mistake (or hostile), refused before reading.
MAX_MODEL_FILE_BYTES = 1 << 20
#: The deepest model file key (harmonics per mesh) nests 4 levels; anything past this is refused.
MAX_NESTING = 8

__all__ = [
    "MAX_MODEL_FILE_BYTES",
    "MAX_NESTING",
    "DimensionalParameters",
    "DimensionlessParameters",
    "GearTrainModel",
    "OUTPUT_TORQUE_SIGNS",
    "load_model",
    "parse_model",
]


_PAIRS_PER_MESH = "per mesh, [cos, sin] pairs for h = 1, 2, ..."
_DIMENSIONAL_SCHEMA: dict[str, dict[str, Key]] = {
    "model": {
        "name": Key(True, "the model's name"),
        "description": Key(False, "a free-text description"),
    },
    "gears": {
        "base_radius": Key(True, "base-circle radii r1..r4 in m"),
        "inertia": Key(False, "polar inertias I1..I4 in kg m^2"),
        "mass": Key(False, "masses m1..m4 in kg"),
    },
    "meshes": {
        "mean_stiffness": Key(True, "mean mesh stiffnesses k1m, k2m in N/m"),
        "damping": Key(True, "mesh damping coefficients c1, c2 in N s/m"),
        "half_backlash": Key(True, "half backlashes b1, b2 in m"),
        "stiffness_harmonics": Key(True, f"kappa_i(t) - 1 {_PAIRS_PER_MESH}, Eq. (6a,b)"),
        "frequency_ratio": Key(True, "n = Z2/Z3"),
        "transmission_error_harmonics": Key(False, f"e_i(t) in m {_PAIRS_PER_MESH}"),
    },
    "load": {
        "input_torque": Key(True, "mean T1 in N m"),
        "output_torque": Key(False, "mean T4 in N m"),
        "output_torque_sign": Key(False, "sign of T4 from static equilibrium"),
        "input_torque_harmonics": Key(False, "alternating T1 in N m, [cos, sin] pairs for l = 1, 2, ..."),
        "output_torque_harmonics": Key(False, "alternating T4 in N m, [cos, sin] pairs for l = 1, 2, ..."),
    },
    "scales": {
        "length": Key(True, "characteristic length b_c in m"),
        "frequency": Key(False, "characteristic frequency omega_c in rad/s"),
    },
}
_DIMENSIONLESS_SCHEMA: dict[str, dict[str, Key]] = {
    "model": _DIMENSIONAL_SCHEMA["model"],
    "dimensionless": {
        "omega_squared": Key(True, "omega_ij^2 of Eq. (5a)"),
        "zeta": Key(True, "zeta_ij of Eq. (5a)"),
        "force": Key(True, "mean forces f_1^(1), f_1^(2) of Eq. (6c,d)"),
        "backlash": Key(True, "half backlashes b1, b2"),
        "stiffness_harmonics": Key(True, f"kappa_i(t) - 1 {_PAIRS_PER_MESH}, Eq. (6a,b)"),
        "frequency_ratio": Key(True, "n = Z2/Z3"),
        "force_harmonics": Key(False, "alternating f_i per mesh, [cos, sin] pairs for l = 1, 2, ..., Eq. (6c,d)"),
        "transmission_error_harmonics": Key(False, f"e_i(t) / b_c {_PAIRS_PER_MESH}"),
    },
}
_DIMENSIONAL_TABLES = ("gears", "meshes", "load", "scales")

# The fields each reduced coefficient is made of, named when a reduction overflows.
_GEOMETRY = ("gears.inertia", "gears.base_radius", "scales.frequency")
_DIMENSIONAL_SOURCES = {
    "stiffness_matrix": ("meshes.mean_stiffness",) + _GEOMETRY,
    "damping_matrix": ("meshes.damping",) + _GEOMETRY,
    "element_damping": ("meshes.damping", "meshes.mean_stiffness", "scales.frequency"),
    "force": ("load.input_torque", "load.output_torque", "scales.length") + _GEOMETRY,
    "force_harmonics": ("load.input_torque_harmonics", "load.output_torque_harmonics", "scales.length") + _GEOMETRY,
    "backlash": ("meshes.half_backlash", "scales.length"),
    "stiffness_harmonics": ("meshes.stiffness_harmonics",),
    "transmission_error_harmonics": ("meshes.transmission_error_harmonics", "scales.length"),
}
_DIMENSIONLESS_SOURCES = {name: (f"dimensionless.{key}",) for name, key in (
    ("stiffness_matrix", "omega_squared"), ("damping_matrix", "zeta"), ("element_damping", "zeta"),
    ("force", "force"), ("force_harmonics", "force_harmonics"), ("backlash", "backlash"),
    ("stiffness_harmonics", "stiffness_harmonics"),
    ("transmission_error_harmonics", "transmission_error_harmonics"))}

#: Accepted values of ``load.output_torque_sign``: "paper" gives T4 the sign the
#: paper's results use (f2 > 0); "equation-2" the sign that the convention of
#: Eq. (2) implies for static equilibrium (f2 < 0).
OUTPUT_TORQUE_SIGNS = ("paper", "equation-2")

@dataclass(frozen=True)
class GearTrainModel:
    """A validated gear-train model.

    Build one with :func:`load_model` (from a file), :func:`parse_model` (from a mapping)
    or :class:`gear_casadi.GearTrain` (in Python).  ``system_parameters`` always holds the
    general dimensionless coefficients the solvers use (SystemParameters); ``parameters``
    the Eq. (5) coefficients of the two-mesh forms (None for a topology); ``reduction``
    every derived SI quantity of a dimensional or topology model (None for the
    dimensionless form).
    """

    name: str
    form: str  # "dimensional", "dimensionless" or "topology"
    system_parameters: SystemParameters
    parameters: DimensionlessParameters | None = None
    dimensional: DimensionalParameters | None = None
    reduction: Reduction | TopologyReduction | None = None
    source: str | None = None
    document: Mapping[str, Any] = field(default_factory=dict, repr=False)
    description: str = ""

    @property
    def natural_frequencies(self) -> np.ndarray:
        """The dimensionless natural frequencies of the linear time-invariant system, ascending."""
        return self.system_parameters.natural_frequencies

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return tuple(self.system_parameters.coordinate_names)

    @property
    def n_dof(self) -> int:
        return self.system_parameters.n_dof

    @property
    def element_kinds(self) -> tuple[str, ...]:
        """"mesh" or "coupling" per element (the two-mesh forms have two meshes)."""
        if self.form == "topology":
            return self.reduction.element_kinds
        return ("mesh", "mesh")

    @property
    def element_force_scale(self) -> np.ndarray | None:
        """k_e s_e: N (or N m) per unit of dimensionless element force; None for the dimensionless form."""
        if self.form == "topology":
            return self.reduction.element_force_scale
        if self.form == "dimensional":
            return self.dimensional.mean_stiffness * self.dimensional.length_scale
        return None

    @property
    def static_element_force(self) -> np.ndarray | None:
        """Static mesh (coupling) forces in N (N m), kappa = 1, all in contact; None without units."""
        if self.form == "topology":
            return self.reduction.static_element_force
        if self.form == "dimensional":
            return self.reduction.static_mesh_force
        return None

    def system(self) -> MechanicalSystem:
        """The model's equations of motion as a :class:`~gear_casadi.model.system.MechanicalSystem`."""
        if self.parameters is not None:
            return two_mesh_system(self.parameters)
        system = build_system(self.system_parameters, name=self.name)
        multiple = _phase_multiple(self.reduction)
        return system if multiple == 1 else replace(system, sample_multiple=multiple)

    def with_overrides(self, overrides: Mapping[str, Any]) -> "GearTrainModel":
        """A new model with some fields of the document replaced, validated again.

        Takes a mapping whose keys are dotted paths into the model file
        (``"load.input_torque"``, ``"dimensionless.zeta"``; in a topology model the element
        is named: ``"mesh.m1.mean_stiffness"``, ``"shaft.input.torque"``,
        ``"coupling.s23.stiffness"``, ``"scales.length"``) or, in the two-mesh forms, bare
        keys that name one field unambiguously (``"input_torque"``).  Values are in the
        units of the file; numpy arrays and scalars and Fractions are accepted, and
        ``None`` removes an optional key (e.g. ``{"load.output_torque": 25.0,
        "load.output_torque_sign": None}``).

        Returns the re-validated model (same ``source``).  Raises ModelFileError for a key
        that is not a field of this model, or for a value that fails validation (the
        message then says it came from an override).
        """
        if not isinstance(overrides, Mapping):
            raise ModelFileError(
                self.source, None,
                f"overrides: expected a mapping of field -> value, got {type(overrides).__name__}",
            )
        doc = copy.deepcopy(dict(self.document))
        touched = set()
        for key, value in overrides.items():
            path = self._resolve_field(key)
            touched.add(".".join(path))
            if len(path) == 2:
                table, name = path
                body = dict(doc.get(table, {}))
                target = body
                doc[table] = body
            else:
                table, element, name = path[:3]
                rows = [dict(row) for row in doc[table]]
                target = next(row for row in rows if row.get("name") == element)
                doc[table] = rows
                if len(path) == 4:  # a stage's member or mesh table: planetary.stage1.sun_mesh.mean_stiffness
                    sub, name = path[2], path[3]
                    target[sub] = dict(target.get(sub, {}))
                    target = target[sub]
            if value is None:
                target.pop(name, None)
            else:
                target[name] = plain(value)
        try:
            return parse_model(doc, source=self.source)
        except ModelFileError as exc:
            if exc.field in touched:
                raise ModelFileError(exc.path, exc.field, f"{exc.detail} (set by an override)") from None
            raise

    def fields(self) -> tuple[str, ...]:
        """Every field an override or a study can set, as dotted paths."""
        if self.form == "topology":
            out = []
            for table in ("shaft", "gear", "mesh", "coupling"):
                for row in self.document.get(table, []):
                    out += [f"{table}.{row['name']}.{k}" for k in TOPOLOGY_KEYS[table] if k != "name"]
            for row in self.document.get("planetary", []):
                pre = f"planetary.{row['name']}"
                out += [f"{pre}.{k}" for k in ("sun_ring_phase", "pressure_angle")]
                out += [f"{pre}.{sub}.{k}" for sub, keys in MEMBER_KEYS.items() for k in keys]
                out += [f"{pre}.{sub}.{k}" for sub in ("sun_mesh", "ring_mesh") for k in MESH_SUBKEYS]
            return tuple(out) + ("load.balance", "scales.length", "scales.frequency")
        schema = _DIMENSIONAL_SCHEMA if self.form == "dimensional" else _DIMENSIONLESS_SCHEMA
        return tuple(f"{t}.{k}" for t, keys in schema.items() for k in keys)

    def _resolve_field(self, key: str) -> tuple[str, ...]:
        """The document path of ``key``: (table, key) or, in a topology, (table, element, key)."""
        known = self.fields()
        if isinstance(key, str):
            if key in known:
                if self.form == "topology" and key.startswith("planetary.") and key.count(".") >= 2:
                    return tuple(key.split(".", 3))
                return tuple(key.split(".", 2)) if self.form == "topology" and key.count(".") == 2 else tuple(key.split(".", 1))
            if "." not in key and self.form != "topology":
                hits = [k for k in known if k.split(".", 1)[1] == key and not k.startswith("model.")]
                if len(hits) == 1:
                    return tuple(hits[0].split(".", 1))
        bare = [k.split(".", 1)[1] for k in known if not k.startswith("model.")] if self.form != "topology" else []
        hint = did_you_mean(str(key), list(known) + bare)
        shown = ", ".join(known) if len(known) <= 40 else ", ".join(known[:40]) + ", ..."
        raise ModelFileError(
            self.source, str(key),
            f"not a field of this {self.form} model{hint}; expected one of {shown}",
        )


def _phase_multiple(reduction) -> int:
    """The least common denominator of the meshes' delays in reference mesh periods (1 if none is rational).

    A mesh with frequency ratio r delayed by phase mesh periods is delayed by phase / r reference
    periods; capped at 16 (larger grids gain nothing a power of two does not).
    """
    phases = getattr(reduction, "element_phases", ()) or ()
    out = 1
    for phase, ratio in zip(phases, reduction.mesh_frequency_ratios):
        if not phase or not ratio:
            continue
        shift = Fraction(phase).limit_denominator(720) / ratio
        if abs(float(shift) - phase / float(ratio)) > 1e-12:
            continue
        out = math.lcm(out, shift.denominator)
    return out if out <= 16 else 1


# ---------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------

def load_model(path: str | Path) -> GearTrainModel:
    """Read and validate a model file.

    Takes the path of a TOML model file; returns the validated model.

    Raises
    ------
    ModelFileError
        If the file cannot be read, is not UTF-8 or not valid TOML, or fails
        validation; ``path``, ``field`` and ``detail`` say where and why.
    """
    p = Path(path)
    src = str(path)
    try:
        info = p.stat()
        if stat.S_ISDIR(info.st_mode):
            raise IsADirectoryError
        if not stat.S_ISREG(info.st_mode):
            raise ModelFileError(src, None, "is not a regular file (a device, pipe or socket); expected the path of "
                                            "a TOML model file")
        if info.st_size > MAX_MODEL_FILE_BYTES:
            raise ModelFileError(src, None, f"is {info.st_size} bytes; expected a model file of at most "
                                            f"{MAX_MODEL_FILE_BYTES} bytes (model files are a few kB)")
        with open(p, "rb") as fh:
            data = fh.read(MAX_MODEL_FILE_BYTES + 1)
        if len(data) > MAX_MODEL_FILE_BYTES:
            raise ModelFileError(src, None, f"grew past {MAX_MODEL_FILE_BYTES} bytes while being read; expected a "
                                            "model file of at most that size")
    except FileNotFoundError:
        raise ModelFileError(src, None, "no such file; expected the path of a TOML model file") from None
    except IsADirectoryError:
        raise ModelFileError(src, None, "is a directory; expected the path of a TOML model file") from None
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ModelFileError(src, None, f"cannot be read ({reason}); expected a readable TOML model file") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ModelFileError(
            src, None, f"expected UTF-8 text (TOML), got an undecodable byte at offset {exc.start}",
        ) from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        detail = " ".join(str(exc).split())  # the CLI prints one line per error
        raise ModelFileError(src, None, f"expected valid TOML, got a syntax error: {detail}") from None
    except RecursionError:
        raise ModelFileError(src, None, "nests arrays or tables too deeply to read; expected a model file (at most "
                                        f"{MAX_NESTING} levels)") from None
    depth = _depth(doc)
    if depth > MAX_NESTING:
        raise ModelFileError(src, None, f"nests arrays or tables {depth} levels deep; expected at most {MAX_NESTING} "
                                        "(the deepest key of a model file, a list of [cos, sin] pairs, has 4)")
    return parse_model(doc, source=src)


def _depth(x, level: int = 0) -> int:
    """Nesting depth of tables and arrays (iterative: a hostile document must not exhaust the stack)."""
    deepest, stack = level, [(x, level)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        if d > MAX_NESTING:
            return d
        if isinstance(node, Mapping):
            stack.extend((v, d + 1) for v in node.values())
        elif isinstance(node, list):
            stack.extend((v, d + 1) for v in node)
    return deepest


def parse_model(doc: Mapping[str, Any], *, source: str | None = None) -> GearTrainModel:
    """Validate a model document (the parsed TOML) and build the model.

    Takes the document as a mapping of tables and, keyword-only, the
    ``source`` to name in messages.  Returns the model; a dimensional one is
    reduced to Eq. (5) on the way.  Raises ModelFileError on the first
    problem found.
    """
    if not isinstance(doc, Mapping):
        raise ModelFileError(source, None, f"expected a table at the top level, got {type(doc).__name__}")
    v = Validator(source)
    if is_topology_document(doc):
        return _parse_topology(doc, v)
    dim_tables = [t for t in _DIMENSIONAL_TABLES if t in doc]
    has_dim = bool(dim_tables)
    has_nondim = "dimensionless" in doc
    if has_dim and has_nondim:
        found = ", ".join(f"[{t}]" for t in dim_tables)
        raise ModelFileError(
            source, "dimensionless",
            f"expected either the dimensional form ([gears], [meshes], [load], [scales]) or the "
            f"dimensionless form ([dimensionless]), got [dimensionless] together with {found}",
        )
    if not has_dim and not has_nondim:
        raise ModelFileError(
            source, None,
            "expected the tables [gears], [meshes], [load], [scales] (dimensional form), "
            "[dimensionless] (dimensionless form) or [[shaft]], [[gear]], [[mesh]] (topology form), found none",
        )
    schema = _DIMENSIONAL_SCHEMA if has_dim else _DIMENSIONLESS_SCHEMA
    v.check_tables(doc, schema)
    name = v.string(doc["model"], "model.name")
    description = v.string(doc["model"], "model.description", required=False) or ""
    if has_dim:
        dim = _parse_dimensional(doc, v)
        with np.errstate(all="ignore"):  # overflow is reported below, by field
            reduction = reduce_dimensional(dim)
            force_scale = np.asarray(dim.mean_stiffness, dtype=float) * dim.length_scale
        check_reduced(v, reduction.parameters.system_parameters(), _DIMENSIONAL_SOURCES, reduction.static_mesh_force,
                      force_scale)
        return GearTrainModel(
            name=name, form="dimensional", system_parameters=reduction.parameters.system_parameters(),
            parameters=reduction.parameters, dimensional=dim, reduction=reduction, source=source,
            document=copy.deepcopy(dict(doc)), description=description,
        )
    params = _parse_dimensionless(doc, v)
    with np.errstate(all="ignore"):
        general = params.system_parameters()
    check_reduced(v, general, _DIMENSIONLESS_SOURCES)
    return GearTrainModel(
        name=name, form="dimensionless", system_parameters=params.system_parameters(), parameters=params,
        source=source, document=copy.deepcopy(dict(doc)), description=description,
    )


def _parse_topology(doc: Mapping[str, Any], v: Validator) -> GearTrainModel:
    if "model" not in doc or not isinstance(doc["model"], Mapping):
        v.fail("model", "missing table; expected [model] with the key name")
    for key in doc["model"]:
        if key not in _DIMENSIONAL_SCHEMA["model"]:
            v.fail(f"model.{key}", f"unknown key{did_you_mean(str(key), _DIMENSIONAL_SCHEMA['model'])}; "
                                   f"expected one of {', '.join(_DIMENSIONAL_SCHEMA['model'])}")
    v._schema = {"model": _DIMENSIONAL_SCHEMA["model"]}
    name = v.string(doc["model"], "model.name")
    description = v.string(doc["model"], "model.description", required=False) or ""
    params, reduction = reduce_topology(doc, v)
    return GearTrainModel(
        name=name, form="topology", system_parameters=params, reduction=reduction, source=v.source,
        document=copy.deepcopy(dict(doc)), description=description,
    )


def _parse_dimensional(doc: Mapping[str, Any], v: "Validator") -> DimensionalParameters:
    gears, meshes, load, scales = doc["gears"], doc["meshes"], doc["load"], doc["scales"]
    radius = v.vector(gears, "gears.base_radius", 4, positive=True)
    if "inertia" in gears:
        inertia = v.vector(gears, "gears.inertia", 4, positive=True)
        source = "given"
        if "mass" in gears:
            v.vector(gears, "gears.mass", 4, positive=True)  # informational, still checked
    elif "mass" in gears:
        mass = v.vector(gears, "gears.mass", 4, positive=True)
        inertia = 0.5 * mass * radius**2  # solid disks
        source = "solid-disk"
    else:
        raise ModelFileError(
            v.source, "gears.inertia",
            "missing required key; expected 4 polar inertias I1..I4 in kg m^2 "
            "(or gears.mass, 4 masses in kg, for solid disks I = m r^2 / 2)",
        )
    stiffness = v.vector(meshes, "meshes.mean_stiffness", 2, positive=True)
    damping = v.vector(meshes, "meshes.damping", 2, nonnegative=True)
    half_backlash = v.vector(meshes, "meshes.half_backlash", 2, positive=True)
    kappa = v.stiffness_harmonics(meshes, "meshes.stiffness_harmonics")
    ratio = v.ratio(meshes, "meshes.frequency_ratio")
    te = v.harmonics_per_mesh(meshes, "meshes.transmission_error_harmonics", required=False)
    t_in = v.number(load, "load.input_torque")
    t_out = v.number(load, "load.output_torque", required=False)
    sign = v.choice(load, "load.output_torque_sign", OUTPUT_TORQUE_SIGNS, default="paper")
    if t_out is not None and "output_torque_sign" in load:
        raise ModelFileError(
            v.source, "load.output_torque_sign",
            "expected either load.output_torque (T4 given) or load.output_torque_sign "
            "(T4 from static equilibrium), got both; remove one",
        )
    tin_h = v.harmonics_list(load, "load.input_torque_harmonics")
    tout_h = v.harmonics_list(load, "load.output_torque_harmonics")
    length = v.number(scales, "scales.length", positive=True)
    freq = v.number(scales, "scales.frequency", positive=True, required=False)
    return DimensionalParameters(
        base_radius=radius, inertia=inertia, inertia_source=source,
        mean_stiffness=stiffness, damping=damping, half_backlash=half_backlash,
        stiffness_harmonics=kappa, frequency_ratio=ratio, transmission_error_harmonics=te,
        input_torque=t_in, output_torque=t_out, output_torque_sign=sign,
        input_torque_harmonics=tin_h, output_torque_harmonics=tout_h,
        length_scale=length, frequency_scale=freq,
    )


def _parse_dimensionless(doc: Mapping[str, Any], v: "Validator") -> DimensionlessParameters:
    d = doc["dimensionless"]
    om2 = v.matrix(d, "dimensionless.omega_squared", positive=True)
    det = float(np.linalg.det(om2))
    # Eq. (4f-i) makes omega^2 = B diag(k1m, k2m) / omega_c^2 with B symmetric
    # positive definite, so det > 0 always; otherwise a natural frequency is
    # imaginary and the "gear train" has no static equilibrium.
    if not det > 0:
        v.fail(
            "dimensionless.omega_squared",
            "expected omega_11^2 omega_22^2 > omega_12^2 omega_21^2 (a positive-definite stiffness, "
            f"as Eq. (4f-i) always gives), got {show(d['omega_squared'])} with determinant {det:.6g}",
        )
    if is_number(d["zeta"]):
        z = v.number(d, "dimensionless.zeta", nonnegative=True)
        zeta = np.full((2, 2), z)
    else:
        zeta = v.matrix(d, "dimensionless.zeta", nonnegative=True, scalar_ok=True)
    force = v.vector(d, "dimensionless.force", 2)
    backlash = v.vector(d, "dimensionless.backlash", 2, positive=True)
    kappa = v.stiffness_harmonics(d, "dimensionless.stiffness_harmonics")
    ratio = v.ratio(d, "dimensionless.frequency_ratio")
    fh = v.harmonics_per_mesh(d, "dimensionless.force_harmonics", required=False)
    te = v.harmonics_per_mesh(d, "dimensionless.transmission_error_harmonics", required=False)
    return DimensionlessParameters(
        omega_squared=om2, zeta=zeta, force=force, backlash=backlash,
        stiffness_harmonics=kappa, frequency_ratio=ratio,
        force_harmonics=fh, transmission_error_harmonics=te,
    )


