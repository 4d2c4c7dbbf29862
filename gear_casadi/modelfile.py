"""Declarative model files: reading, validating and overriding them.

A model file is TOML in one of two forms (docs/model.md describes every key):

* **dimensional** -- the paper's Table 1: gears, meshes, load and scales in SI
  units, reduced to Eq. (5) by :mod:`gear_casadi.reduction` exactly as Eq. (4)
  prescribes;
* **dimensionless** -- the coefficients of Eq. (5) directly, as the paper's
  parameter studies are posed.

The whole document is validated before anything numerical is built; every
problem is reported as :class:`~gear_casadi.errors.ModelFileError` naming the
file, the dotted field and what was expected.
"""

from __future__ import annotations

import copy
import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any, Mapping, NamedTuple

import numpy as np

from .errors import ModelFileError

__all__ = [
    "DimensionalParameters",
    "DimensionlessParameters",
    "GearTrainModel",
    "OUTPUT_TORQUE_SIGNS",
    "load_model",
    "parse_model",
]


class _Key(NamedTuple):
    required: bool
    meaning: str  # quoted in messages, so a user sees what the key is for and its unit


_PAIRS_PER_MESH = "per mesh, [cos, sin] pairs for h = 1, 2, ..."
_DIMENSIONAL_SCHEMA: dict[str, dict[str, _Key]] = {
    "model": {
        "name": _Key(True, "the model's name"),
        "description": _Key(False, "a free-text description"),
    },
    "gears": {
        "base_radius": _Key(True, "base-circle radii r1..r4 in m"),
        "inertia": _Key(False, "polar inertias I1..I4 in kg m^2"),
        "mass": _Key(False, "masses m1..m4 in kg"),
    },
    "meshes": {
        "mean_stiffness": _Key(True, "mean mesh stiffnesses k1m, k2m in N/m"),
        "damping": _Key(True, "mesh damping coefficients c1, c2 in N s/m"),
        "half_backlash": _Key(True, "half backlashes b1, b2 in m"),
        "stiffness_harmonics": _Key(True, f"kappa_i(t) - 1 {_PAIRS_PER_MESH}, Eq. (6a,b)"),
        "frequency_ratio": _Key(True, "n = Z2/Z3"),
        "transmission_error_harmonics": _Key(False, f"e_i(t) in m {_PAIRS_PER_MESH}"),
    },
    "load": {
        "input_torque": _Key(True, "mean T1 in N m"),
        "output_torque": _Key(False, "mean T4 in N m"),
        "output_torque_sign": _Key(False, "sign of T4 from static equilibrium"),
        "input_torque_harmonics": _Key(False, "alternating T1 in N m, [cos, sin] pairs for l = 1, 2, ..."),
        "output_torque_harmonics": _Key(False, "alternating T4 in N m, [cos, sin] pairs for l = 1, 2, ..."),
    },
    "scales": {
        "length": _Key(True, "characteristic length b_c in m"),
        "frequency": _Key(False, "characteristic frequency omega_c in rad/s"),
    },
}
_DIMENSIONLESS_SCHEMA: dict[str, dict[str, _Key]] = {
    "model": _DIMENSIONAL_SCHEMA["model"],
    "dimensionless": {
        "omega_squared": _Key(True, "omega_ij^2 of Eq. (5a)"),
        "zeta": _Key(True, "zeta_ij of Eq. (5a)"),
        "force": _Key(True, "mean forces f_1^(1), f_1^(2) of Eq. (6c,d)"),
        "backlash": _Key(True, "half backlashes b1, b2"),
        "stiffness_harmonics": _Key(True, f"kappa_i(t) - 1 {_PAIRS_PER_MESH}, Eq. (6a,b)"),
        "frequency_ratio": _Key(True, "n = Z2/Z3"),
        "force_harmonics": _Key(False, "alternating f_i per mesh, [cos, sin] pairs for l = 1, 2, ..., Eq. (6c,d)"),
        "transmission_error_harmonics": _Key(False, f"e_i(t) / b_c {_PAIRS_PER_MESH}"),
    },
}
_DIMENSIONAL_TABLES = ("gears", "meshes", "load", "scales")

#: Accepted values of ``load.output_torque_sign``: "paper" gives T4 the sign the
#: paper's results use (f2 > 0); "equation-2" the sign that the convention of
#: Eq. (2) implies for static equilibrium (f2 < 0).
OUTPUT_TORQUE_SIGNS = ("paper", "equation-2")

# n = Z2/Z3 sets the common excitation period (its denominator, in mesh
# periods); larger terms make every harmonic-balance system needlessly long.
_MAX_RATIO_TERM = 64


@dataclass(frozen=True)
class DimensionlessParameters:
    """Coefficients of Eq. (5a)-(6d) for the two-mesh train.

    Attributes
    ----------
    omega_squared : (2, 2) array
        ``omega_ij**2`` of Eq. (5a); row i is the equation of p_i, column j the mesh.
    zeta : (2, 2) array
        ``zeta_ij``; the damping matrix of Eq. (5a) is ``2 zeta_ij omega_ij``.
    force : (2,) array
        Mean forces f_1^(1), f_1^(2) (Eq. 6c,d).
    backlash : (2,) array
        Half backlashes b_1, b_2 (Eq. 5b).
    stiffness_harmonics : (2, K, 2) array
        ``[cos, sin]`` coefficients of kappa_i at harmonic h = 1..K of the
        mesh's own frequency (Lambda for mesh 1, n*Lambda for mesh 2, Eq. 6a,b).
    frequency_ratio : Fraction
        n = Z2/Z3.
    force_harmonics : (2, L, 2) array
        ``[cos, sin]`` coefficients of f_i at l*Lambda, l = 1..L (Eq. 6c,d: the
        paper writes both forces at multiples of Lambda).
    transmission_error_harmonics : (2, M, 2) array
        ``[cos, sin]`` coefficients of e_i at h times the mesh's own frequency;
        they enter Eq. (5c,d) as ``+ e_i''``.
    """

    omega_squared: np.ndarray
    zeta: np.ndarray
    force: np.ndarray
    backlash: np.ndarray
    stiffness_harmonics: np.ndarray
    frequency_ratio: Fraction
    force_harmonics: np.ndarray
    transmission_error_harmonics: np.ndarray

    @property
    def natural_frequencies(self) -> np.ndarray:
        """Undamped natural frequencies of the linear time-invariant system.

        With kappa = 1 and the gears in contact (g_i = p_i - b_i), Eq. (5a) has
        the stiffness matrix ``omega_squared``; its eigenvalues are the squared
        dimensionless natural frequencies.  Returns them ascending, shape (2,).
        """
        eig = np.linalg.eigvals(self.omega_squared)
        return np.sort(np.sqrt(np.real(eig)))

    def as_dict(self) -> dict[str, Any]:
        """Every coefficient as plain lists and numbers, keyed like the model file.

        The frequency ratio is an int when whole, else the string ``"p/q"``.
        """
        n = self.frequency_ratio
        return {
            "omega_squared": self.omega_squared.tolist(),
            "zeta": self.zeta.tolist(),
            "force": self.force.tolist(),
            "backlash": self.backlash.tolist(),
            "stiffness_harmonics": self.stiffness_harmonics.tolist(),
            "frequency_ratio": int(n) if n.denominator == 1 else f"{n.numerator}/{n.denominator}",
            "force_harmonics": self.force_harmonics.tolist(),
            "transmission_error_harmonics": self.transmission_error_harmonics.tolist(),
        }


@dataclass(frozen=True)
class DimensionalParameters:
    """The dimensional description (Table 1 form), in SI units."""

    base_radius: np.ndarray  # (4,) m
    inertia: np.ndarray  # (4,) kg m^2
    inertia_source: str  # "given" or "solid-disk" (I = m r^2 / 2)
    mean_stiffness: np.ndarray  # (2,) N/m
    damping: np.ndarray  # (2,) N s/m
    half_backlash: np.ndarray  # (2,) m
    stiffness_harmonics: np.ndarray  # (2, K, 2)
    frequency_ratio: Fraction
    transmission_error_harmonics: np.ndarray  # (2, M, 2) m
    input_torque: float  # N m
    output_torque: float | None  # N m; None = static equilibrium
    output_torque_sign: str  # "paper" or "equation-2"
    input_torque_harmonics: np.ndarray  # (L, 2) N m
    output_torque_harmonics: np.ndarray  # (L, 2) N m
    length_scale: float  # b_c, m
    frequency_scale: float | None  # omega_c, rad/s; None = omega_bar_11


@dataclass(frozen=True)
class GearTrainModel:
    """A validated gear-train model.

    Build one with :func:`load_model` (from a file) or :func:`parse_model`
    (from a mapping).  ``parameters`` always holds the dimensionless
    coefficients that the solvers use; ``dimensional`` and ``reduction`` are
    set for models given in dimensional form.
    """

    name: str
    form: str  # "dimensional" or "dimensionless"
    parameters: DimensionlessParameters
    dimensional: DimensionalParameters | None = None
    reduction: Any = None  # gear_casadi.reduction.Reduction for dimensional models
    source: str | None = None
    document: Mapping[str, Any] = field(default_factory=dict, repr=False)
    description: str = ""

    @property
    def natural_frequencies(self) -> np.ndarray:
        """The dimensionless natural frequencies omega_n1 < omega_n2 (see DimensionlessParameters)."""
        return self.parameters.natural_frequencies

    def system(self):
        """The model's equations of motion as a :class:`~gear_casadi.equations.MechanicalSystem`."""
        from .equations import two_mesh_system

        return two_mesh_system(self.parameters)

    def with_overrides(self, overrides: Mapping[str, Any]) -> "GearTrainModel":
        """A new model with some fields of the document replaced, validated again.

        Takes a mapping whose keys are dotted paths into the model file
        (``"load.input_torque"``, ``"dimensionless.zeta"``) or bare keys that
        name one field of the model's form unambiguously (``"input_torque"``).
        Values are in the units of the file; numpy arrays and scalars and
        Fractions are accepted, and ``None`` removes an optional key (e.g.
        ``{"load.output_torque": 25.0, "load.output_torque_sign": None}``).

        Returns the re-validated model (same ``source``).  Raises
        ModelFileError for a key that is not a field of this form, or for a
        value that fails validation (the message then says it came from an
        override).
        """
        if not isinstance(overrides, Mapping):
            raise ModelFileError(
                self.source, None,
                f"overrides: expected a mapping of field -> value, got {type(overrides).__name__}",
            )
        doc = copy.deepcopy(dict(self.document))
        touched = set()
        for key, value in overrides.items():
            table, name = self._resolve_field(key)
            touched.add(f"{table}.{name}")
            body = dict(doc.get(table, {}))
            if value is None:
                body.pop(name, None)
            else:
                body[name] = _plain(value)
            doc[table] = body
        try:
            return parse_model(doc, source=self.source)
        except ModelFileError as exc:
            if exc.field in touched:
                raise ModelFileError(exc.path, exc.field, f"{exc.detail} (set by an override)") from None
            raise

    def _resolve_field(self, key: str) -> tuple[str, str]:
        schema = _DIMENSIONAL_SCHEMA if self.form == "dimensional" else _DIMENSIONLESS_SCHEMA
        if isinstance(key, str):
            if "." in key:
                table, name = key.split(".", 1)
                if table in schema and name in schema[table]:
                    return table, name
            else:
                hits = [(t, key) for t, keys in schema.items() if key in keys and t != "model"]
                if len(hits) == 1:
                    return hits[0]
        known = [f"{t}.{k}" for t, keys in schema.items() for k in keys]
        hint = _did_you_mean(str(key), known + [k.split(".", 1)[1] for k in known if not k.startswith("model.")])
        raise ModelFileError(
            self.source, str(key),
            f"not a field of a {self.form} model{hint}; expected one of {', '.join(known)}",
        )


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
        data = p.read_bytes()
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
    return parse_model(doc, source=src)


def parse_model(doc: Mapping[str, Any], *, source: str | None = None) -> GearTrainModel:
    """Validate a model document (the parsed TOML) and build the model.

    Takes the document as a mapping of tables and, keyword-only, the
    ``source`` to name in messages.  Returns the model; a dimensional one is
    reduced to Eq. (5) on the way.  Raises ModelFileError on the first
    problem found.
    """
    if not isinstance(doc, Mapping):
        raise ModelFileError(source, None, f"expected a table at the top level, got {type(doc).__name__}")
    v = _Validator(source)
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
            "expected the tables [gears], [meshes], [load], [scales] (dimensional form) "
            "or [dimensionless] (dimensionless form), found neither",
        )
    schema = _DIMENSIONAL_SCHEMA if has_dim else _DIMENSIONLESS_SCHEMA
    v.check_tables(doc, schema)
    name = v.string(doc["model"], "model.name")
    description = v.string(doc["model"], "model.description", required=False) or ""
    if has_dim:
        from .reduction import reduce_dimensional

        dim = _parse_dimensional(doc, v)
        reduction = reduce_dimensional(dim)
        return GearTrainModel(
            name=name, form="dimensional", parameters=reduction.parameters,
            dimensional=dim, reduction=reduction, source=source,
            document=copy.deepcopy(dict(doc)), description=description,
        )
    params = _parse_dimensionless(doc, v)
    return GearTrainModel(
        name=name, form="dimensionless", parameters=params, source=source,
        document=copy.deepcopy(dict(doc)), description=description,
    )


def _parse_dimensional(doc: Mapping[str, Any], v: "_Validator") -> DimensionalParameters:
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


def _parse_dimensionless(doc: Mapping[str, Any], v: "_Validator") -> DimensionlessParameters:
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
            f"as Eq. (4f-i) always gives), got {_show(d['omega_squared'])} with determinant {det:.6g}",
        )
    if _is_number(d["zeta"]):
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


# ---------------------------------------------------------------------------
# Validation helpers: every failure names file, field and expectation.
# ---------------------------------------------------------------------------

def _is_number(x: Any) -> bool:
    # bool is an int subclass, but `true` for a stiffness is a mistake, not 1.
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _is_finite_number(x: Any) -> bool:
    if not _is_number(x):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:  # TOML integers have no size limit in tomllib
        return False


def _show(x: Any) -> str:
    text = repr(x)
    return text if len(text) <= 80 else text[:77] + "..."


def _did_you_mean(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.75)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _plain(value: Any) -> Any:
    """numpy values and Fractions as the plain TOML-like types the validator reads."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Fraction):
        return int(value) if value.denominator == 1 else f"{value.numerator}/{value.denominator}"
    if isinstance(value, (list, tuple)):
        return [_plain(x) for x in value]
    if isinstance(value, Mapping):
        return {k: _plain(x) for k, x in value.items()}
    return value


_RATIO_RE = re.compile(r"\s*([0-9]+)\s*(?:/\s*([0-9]+)\s*)?")


class _Validator:
    def __init__(self, source: str | None):
        self.source = source
        self._schema: dict[str, dict[str, _Key]] = {}

    def fail(self, fieldname: str | None, message: str):
        raise ModelFileError(self.source, fieldname, message)

    def _meaning(self, fieldname: str) -> str:
        table, key = fieldname.split(".", 1)
        entry = self._schema.get(table, {}).get(key)
        return f" ({entry.meaning})" if entry else ""

    def check_tables(self, doc: Mapping[str, Any], schema: dict[str, dict[str, _Key]]):
        self._schema = schema
        tables = ", ".join(f"[{t}]" for t in schema)
        for table, body in doc.items():
            if table not in schema:
                what = "table" if isinstance(body, Mapping) else "top-level key"
                hint = _did_you_mean(str(table), schema)
                self.fail(str(table), f"unknown {what}{hint}; expected only the tables {tables}")
        for table, keys in schema.items():
            if table not in doc:
                self.fail(table, f"missing table; expected [{table}] with the keys {', '.join(keys)}")
            body = doc[table]
            if not isinstance(body, Mapping):
                self.fail(table, f"expected a table [{table}], got {_show(body)}")
            for key in body:
                if key not in keys:
                    hint = _did_you_mean(str(key), keys)
                    self.fail(f"{table}.{key}", f"unknown key{hint}; expected one of {', '.join(keys)}")
            for key, spec in keys.items():
                if spec.required and key not in body:
                    self.fail(f"{table}.{key}", f"missing required key; expected {spec.meaning}")

    @staticmethod
    def _key(fieldname: str) -> str:
        return fieldname.split(".", 1)[1]

    def _missing(self, fieldname: str):
        entry = self._schema.get(fieldname.split(".", 1)[0], {}).get(self._key(fieldname))
        self.fail(fieldname, "missing required key" + (f"; expected {entry.meaning}" if entry else ""))

    def string(self, table, fieldname, required=True):
        key = self._key(fieldname)
        if key not in table:
            if required:
                self._missing(fieldname)
            return None
        val = table[key]
        if not isinstance(val, str) or (required and not val.strip()):
            kind = "a non-empty string" if required else "a string"
            self.fail(fieldname, f"expected {kind}{self._meaning(fieldname)}, got {_show(val)}")
        return val

    def choice(self, table, fieldname, options, default):
        key = self._key(fieldname)
        if key not in table:
            return default
        val = table[key]
        if not isinstance(val, str) or val not in options:
            self.fail(fieldname, f"expected one of {', '.join(repr(o) for o in options)}, got {_show(val)}")
        return val

    @staticmethod
    def _what(positive, nonnegative):
        if positive:
            return "positive finite number"
        if nonnegative:
            return "non-negative finite number"
        return "finite number"

    @staticmethod
    def _problem(x, positive, nonnegative) -> str | None:
        """Why x is not acceptable, or None if it is."""
        if not _is_number(x):
            return f"is {_show(x)}, not a number"
        if not _is_finite_number(x):
            return f"is {_show(x)}, not finite"
        if positive and not x > 0:
            return f"is {_show(x)}, not positive"
        if nonnegative and not x >= 0:
            return f"is {_show(x)}, negative"
        return None

    def number(self, table, fieldname, *, positive=False, nonnegative=False, required=True):
        key = self._key(fieldname)
        if key not in table:
            if required:
                self._missing(fieldname)
            return None
        val = table[key]
        if self._problem(val, positive, nonnegative) is not None:
            what = self._what(positive, nonnegative)
            self.fail(fieldname, f"expected a {what}{self._meaning(fieldname)}, got {_show(val)}")
        return float(val)

    def vector(self, table, fieldname, length, *, positive=False, nonnegative=False):
        val = table[self._key(fieldname)]
        what = f"a list of {length} {self._what(positive, nonnegative)}s{self._meaning(fieldname)}"
        if not isinstance(val, list):
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        if len(val) != length:
            entries = "entry" if len(val) == 1 else "entries"
            self.fail(fieldname, f"expected {what}, got {len(val)} {entries}: {_show(val)}")
        for i, x in enumerate(val):
            problem = self._problem(x, positive, nonnegative)
            if problem:
                self.fail(fieldname, f"expected {what}, got {_show(val)}: entry [{i}] {problem}")
        return np.array(val, dtype=float)

    def matrix(self, table, fieldname, *, positive=False, nonnegative=False, scalar_ok=False):
        val = table[self._key(fieldname)]
        what = f"a 2x2 list of {self._what(positive, nonnegative)}s [[a11, a12], [a21, a22]]"
        if scalar_ok:
            what += " or one number for all four"
        what += self._meaning(fieldname)
        if (not isinstance(val, list) or len(val) != 2
                or not all(isinstance(row, list) and len(row) == 2 for row in val)):
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        for i, row in enumerate(val):
            for j, x in enumerate(row):
                problem = self._problem(x, positive, nonnegative)
                if problem:
                    self.fail(fieldname, f"expected {what}, got {_show(val)}: entry [{i}][{j}] {problem}")
        return np.array(val, dtype=float)

    def ratio(self, table, fieldname) -> Fraction:
        val = table[self._key(fieldname)]
        what = 'a positive integer or a string "p/q" of positive integers such as "3/2"' + self._meaning(fieldname)
        r = None
        if _is_number(val):
            if isinstance(val, float) and math.isfinite(val) and not val.is_integer():
                self.fail(fieldname, f"expected {what}, got {_show(val)}; write a non-integer ratio as a string")
            if _is_finite_number(val) and float(val).is_integer():
                r = Fraction(int(val))
        elif isinstance(val, str):
            m = _RATIO_RE.fullmatch(val)
            if m and not (m.group(2) is not None and int(m.group(2)) == 0):
                r = Fraction(int(m.group(1)), int(m.group(2) or 1))
        if r is None or r <= 0:
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        if r.numerator > _MAX_RATIO_TERM or r.denominator > _MAX_RATIO_TERM:
            self.fail(
                fieldname,
                f"expected {what} with terms up to {_MAX_RATIO_TERM} in lowest terms (the common "
                f"excitation period is the denominator, in mesh periods), got {_show(val)}",
            )
        return r

    def _pairs(self, fieldname, pairs, what, val, where: str) -> None:
        """Check a list of [cos, sin] pairs; ``where`` prefixes entry indices in messages."""
        if not isinstance(pairs, list):
            self.fail(fieldname, f"expected {what}, got {_show(val)}: entry {where or '[]'} is not a list")
        for h, p in enumerate(pairs):
            if not (isinstance(p, list) and len(p) == 2):
                self.fail(fieldname, f"expected {what}, got {_show(val)}: entry {where}[{h}] is "
                                     f"{_show(p)}, not a [cos, sin] pair")
            for c, x in enumerate(p):
                problem = self._problem(x, False, False)
                if problem:
                    self.fail(fieldname, f"expected {what}, got {_show(val)}: entry {where}[{h}][{c}] {problem}")

    def harmonics_list(self, table, fieldname) -> np.ndarray:
        """``[[cos, sin], ...]`` for l = 1..L; missing means none."""
        key = self._key(fieldname)
        if key not in table:
            return np.zeros((0, 2))
        val = table[key]
        what = f"a list of [cos, sin] pairs of finite numbers, one per harmonic{self._meaning(fieldname)}"
        self._pairs(fieldname, val, what, val, "")
        return np.array(val, dtype=float).reshape(len(val), 2)

    def harmonics_per_mesh(self, table, fieldname, required=True) -> np.ndarray:
        """``[[[cos, sin], ...], [[cos, sin], ...]]`` per mesh; the shorter list is zero-padded."""
        key = self._key(fieldname)
        if key not in table:
            if required:
                self._missing(fieldname)
            return np.zeros((2, 0, 2))
        val = table[key]
        what = ("two lists (mesh 1, mesh 2) of [cos, sin] pairs of finite numbers, "
                f"e.g. [[[0.3, 0.0]], [[0.3, 0.0]]]{self._meaning(fieldname)}")
        if not isinstance(val, list) or len(val) != 2:
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        for i, mesh in enumerate(val):
            self._pairs(fieldname, mesh, what, val, f"[{i}]")
        k = max(len(val[0]), len(val[1]))
        out = np.zeros((2, k, 2))
        for i, mesh in enumerate(val):
            if mesh:
                out[i, : len(mesh)] = np.array(mesh, dtype=float)
        return out

    def stiffness_harmonics(self, table, fieldname) -> np.ndarray:
        """Like harmonics_per_mesh, and kappa_i(t) of Eq. (6a,b) must stay positive."""
        kappa = self.harmonics_per_mesh(table, fieldname)
        k = kappa.shape[1]
        if k:
            # 64 samples per period of the highest harmonic: the sampled minimum
            # exceeds the true one by at most |kappa''| dtheta^2 / 8, i.e. 0.12 % of
            # the sum of the harmonic amplitudes -- ample to tell a stiffness that
            # changes sign from one that does not.
            theta = np.linspace(0.0, 2.0 * np.pi, 64 * k, endpoint=False)
            h = np.arange(1, k + 1)[:, None] * theta[None, :]
            for i in range(2):
                curve = 1.0 + kappa[i, :, 0] @ np.cos(h) + kappa[i, :, 1] @ np.sin(h)
                lowest = float(curve.min())
                if not lowest > 0:
                    self.fail(
                        fieldname,
                        f"expected harmonics that keep the mesh stiffness kappa_{i + 1}(t) = 1 + sum(...) "
                        f"positive, got {_show(table[self._key(fieldname)])}: kappa_{i + 1} falls to {lowest:.4g}",
                    )
        return kappa
