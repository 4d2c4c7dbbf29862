"""Declarative model files: reading, validating and overriding them.

A model file is TOML in one of two forms (see README, "Model files"):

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
import math
import tomllib
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .errors import ModelFileError

__all__ = [
    "DimensionalParameters",
    "DimensionlessParameters",
    "GearTrainModel",
    "load_model",
    "parse_model",
]

# Allowed keys, per table, for each form.  ``True`` marks a required key.
_DIMENSIONAL_SCHEMA: dict[str, dict[str, bool]] = {
    "model": {"name": True, "description": False},
    "gears": {"base_radius": True, "inertia": False, "mass": False},
    "meshes": {
        "mean_stiffness": True,
        "damping": True,
        "half_backlash": True,
        "stiffness_harmonics": True,
        "frequency_ratio": True,
        "transmission_error_harmonics": False,
    },
    "load": {
        "input_torque": True,
        "output_torque": False,
        "output_torque_sign": False,
        "input_torque_harmonics": False,
        "output_torque_harmonics": False,
    },
    "scales": {"length": True, "frequency": False},
}
_DIMENSIONLESS_SCHEMA: dict[str, dict[str, bool]] = {
    "model": {"name": True, "description": False},
    "dimensionless": {
        "omega_squared": True,
        "zeta": True,
        "force": True,
        "backlash": True,
        "stiffness_harmonics": True,
        "frequency_ratio": True,
        "force_harmonics": False,
        "transmission_error_harmonics": False,
    },
}
OUTPUT_TORQUE_SIGNS = ("paper", "equation-2")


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
        dimensionless natural frequencies.
        """
        eig = np.linalg.eigvals(self.omega_squared)
        return np.sort(np.sqrt(np.real(eig)))

    def as_dict(self) -> dict[str, Any]:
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
        return self.parameters.natural_frequencies

    def system(self):
        """The model's equations of motion as a :class:`~gear_casadi.equations.MechanicalSystem`."""
        from .equations import two_mesh_system

        return two_mesh_system(self.parameters)

    def with_overrides(self, overrides: Mapping[str, Any]) -> "GearTrainModel":
        """A new model with some fields of the document replaced, validated again.

        Keys are dotted paths into the model file (``"load.input_torque"``,
        ``"dimensionless.zeta"``) or a bare key that names one field of the
        model's form unambiguously (``"input_torque"``).  Values are in the
        units of the file.
        """
        doc = copy.deepcopy(dict(self.document))
        for key, value in overrides.items():
            table, name = self._resolve_field(key)
            doc.setdefault(table, {})[name] = value
        return parse_model(doc, source=self.source)

    def _resolve_field(self, key: str) -> tuple[str, str]:
        schema = _DIMENSIONAL_SCHEMA if self.form == "dimensional" else _DIMENSIONLESS_SCHEMA
        if "." in key:
            table, name = key.split(".", 1)
            if table in schema and name in schema[table]:
                return table, name
        else:
            hits = [(t, key) for t, keys in schema.items() if key in keys and t != "model"]
            if len(hits) == 1:
                return hits[0]
        known = sorted(f"{t}.{k}" for t, keys in schema.items() for k in keys if t != "model")
        raise ModelFileError(
            self.source, key,
            f"not a field of a {self.form} model; expected one of {', '.join(known)}",
        )


# ---------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------

def load_model(path: str | Path) -> GearTrainModel:
    """Read and validate a model file.

    Raises
    ------
    ModelFileError
        If the file cannot be read, is not valid TOML, or fails validation.
    """
    p = Path(path)
    src = str(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise ModelFileError(src, None, "no such file") from None
    except OSError as exc:
        raise ModelFileError(src, None, f"cannot be read ({exc.strerror or exc})") from None
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise ModelFileError(src, None, "expected a UTF-8 TOML text file, got undecodable bytes") from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelFileError(src, None, f"not valid TOML ({exc})") from None
    return parse_model(doc, source=src)


def parse_model(doc: Mapping[str, Any], *, source: str | None = None) -> GearTrainModel:
    """Validate a model document (the parsed TOML) and build the model."""
    if not isinstance(doc, Mapping):
        raise ModelFileError(source, None, f"expected a table at the top level, got {type(doc).__name__}")
    v = _Validator(source)
    has_dim = "gears" in doc or "meshes" in doc or "load" in doc or "scales" in doc
    has_nondim = "dimensionless" in doc
    if has_dim and has_nondim:
        raise ModelFileError(
            source, "dimensionless",
            "a model is either dimensional ([gears], [meshes], [load], [scales]) or "
            "dimensionless ([dimensionless]), not both",
        )
    if not has_dim and not has_nondim:
        raise ModelFileError(
            source, None,
            "expected the tables [gears], [meshes], [load], [scales] (dimensional form) "
            "or [dimensionless] (dimensionless form)",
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
            "missing; expected 4 polar inertias in kg m^2 (or gears.mass, 4 masses in kg, for solid disks)",
        )
    stiffness = v.vector(meshes, "meshes.mean_stiffness", 2, positive=True)
    damping = v.vector(meshes, "meshes.damping", 2, nonnegative=True)
    half_backlash = v.vector(meshes, "meshes.half_backlash", 2, positive=True)
    kappa = v.harmonics_per_mesh(meshes, "meshes.stiffness_harmonics")
    ratio = v.ratio(meshes, "meshes.frequency_ratio")
    te = v.harmonics_per_mesh(meshes, "meshes.transmission_error_harmonics", required=False)
    t_in = v.number(load, "load.input_torque")
    t_out = v.number(load, "load.output_torque", required=False)
    sign = v.choice(load, "load.output_torque_sign", OUTPUT_TORQUE_SIGNS, default="paper")
    if t_out is not None and "output_torque_sign" in load:
        raise ModelFileError(
            v.source, "load.output_torque_sign",
            "only applies when load.output_torque is omitted (static equilibrium); remove one of the two",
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
    if "zeta" in d and isinstance(d["zeta"], (int, float)) and not isinstance(d["zeta"], bool):
        z = v.number(d, "dimensionless.zeta", nonnegative=True)
        zeta = np.full((2, 2), z)
    else:
        zeta = v.matrix(d, "dimensionless.zeta", nonnegative=True, scalar_ok=True)
    force = v.vector(d, "dimensionless.force", 2)
    backlash = v.vector(d, "dimensionless.backlash", 2, positive=True)
    kappa = v.harmonics_per_mesh(d, "dimensionless.stiffness_harmonics")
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
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _show(x: Any) -> str:
    text = repr(x)
    return text if len(text) <= 80 else text[:77] + "..."


class _Validator:
    def __init__(self, source: str | None):
        self.source = source

    def fail(self, fieldname: str | None, message: str):
        raise ModelFileError(self.source, fieldname, message)

    def check_tables(self, doc: Mapping[str, Any], schema: dict[str, dict[str, bool]]):
        for table in doc:
            if table not in schema:
                self.fail(table, f"unknown table; expected one of [{'], ['.join(schema)}]")
        for table, keys in schema.items():
            if table not in doc:
                self.fail(table, f"missing table [{table}]")
            body = doc[table]
            if not isinstance(body, Mapping):
                self.fail(table, f"expected a table [{table}], got {_show(body)}")
            for key in body:
                if key not in keys:
                    self.fail(f"{table}.{key}", f"unknown key; expected one of {', '.join(keys)}")
            for key, required in keys.items():
                if required and key not in body:
                    self.fail(f"{table}.{key}", "missing required key")

    @staticmethod
    def _key(fieldname: str) -> str:
        return fieldname.split(".", 1)[1]

    def string(self, table, fieldname, required=True):
        key = self._key(fieldname)
        if key not in table:
            if required:
                self.fail(fieldname, "missing required key")
            return None
        val = table[key]
        if not isinstance(val, str) or not val.strip():
            self.fail(fieldname, f"expected a non-empty string, got {_show(val)}")
        return val

    def choice(self, table, fieldname, options, default):
        key = self._key(fieldname)
        if key not in table:
            return default
        val = table[key]
        if val not in options:
            self.fail(fieldname, f"expected one of {', '.join(repr(o) for o in options)}, got {_show(val)}")
        return val

    def _check_value(self, fieldname, x, positive, nonnegative, what):
        if not _is_number(x) or not math.isfinite(float(x)):
            self.fail(fieldname, f"expected {what}, got {_show(x)}")
        if positive and not x > 0:
            self.fail(fieldname, f"expected {what}, got {_show(x)}")
        if nonnegative and not x >= 0:
            self.fail(fieldname, f"expected {what}, got {_show(x)}")

    @staticmethod
    def _what(positive, nonnegative):
        if positive:
            return "positive finite number"
        if nonnegative:
            return "non-negative finite number"
        return "finite number"

    def number(self, table, fieldname, *, positive=False, nonnegative=False, required=True):
        key = self._key(fieldname)
        if key not in table:
            if required:
                self.fail(fieldname, "missing required key")
            return None
        val = table[key]
        self._check_value(fieldname, val, positive, nonnegative, "a " + self._what(positive, nonnegative))
        return float(val)

    def vector(self, table, fieldname, length, *, positive=False, nonnegative=False):
        val = table[self._key(fieldname)]
        what = f"a list of {length} {self._what(positive, nonnegative)}s"
        if not isinstance(val, list) or len(val) != length:
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        for x in val:
            self._check_value(fieldname, x, positive, nonnegative, what)
        return np.array(val, dtype=float)

    def matrix(self, table, fieldname, *, positive=False, nonnegative=False, scalar_ok=False):
        val = table[self._key(fieldname)]
        what = f"a 2x2 list of {self._what(positive, nonnegative)}s [[a11, a12], [a21, a22]]"
        if scalar_ok:
            what += " or one number for all four"
        if (not isinstance(val, list) or len(val) != 2
                or not all(isinstance(row, list) and len(row) == 2 for row in val)):
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        for row in val:
            for x in row:
                self._check_value(fieldname, x, positive, nonnegative, what)
        return np.array(val, dtype=float)

    def ratio(self, table, fieldname) -> Fraction:
        val = table[self._key(fieldname)]
        what = 'a positive integer or a ratio of positive integers such as "3/2"'
        try:
            if _is_number(val):
                if isinstance(val, float) and not val.is_integer():
                    self.fail(fieldname, f"expected {what} (write non-integer ratios as a string), got {_show(val)}")
                r = Fraction(int(val))
            elif isinstance(val, str):
                r = Fraction(val.strip())
                if "." in val or "e" in val.lower():
                    raise ValueError
            else:
                raise ValueError
        except (ValueError, ZeroDivisionError, OverflowError):
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        if r <= 0:
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        if r.denominator > 64 or r.numerator > 64:
            self.fail(fieldname, f"expected {what} with terms up to 64 (the common excitation period must stay short), got {_show(val)}")
        return r

    def harmonics_list(self, table, fieldname) -> np.ndarray:
        """``[[cos, sin], ...]`` for h = 1..L; missing means none."""
        key = self._key(fieldname)
        what = "a list of [cos, sin] pairs of finite numbers, one per harmonic"
        if key not in table:
            return np.zeros((0, 2))
        val = table[key]
        if not isinstance(val, list) or not all(isinstance(p, list) and len(p) == 2 for p in val):
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        for p in val:
            for x in p:
                self._check_value(fieldname, x, False, False, what)
        return np.array(val, dtype=float).reshape(len(val), 2)

    def harmonics_per_mesh(self, table, fieldname, required=True) -> np.ndarray:
        """``[[[cos, sin], ...], [[cos, sin], ...]]`` per mesh; shorter lists are zero-padded."""
        key = self._key(fieldname)
        what = "two lists (mesh 1, mesh 2) of [cos, sin] pairs of finite numbers, e.g. [[[0.3, 0.0]], [[0.3, 0.0]]]"
        if key not in table:
            if required:
                self.fail(fieldname, "missing required key")
            return np.zeros((2, 0, 2))
        val = table[key]
        if not isinstance(val, list) or len(val) != 2:
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        for mesh in val:
            if not isinstance(mesh, list) or not all(isinstance(p, list) and len(p) == 2 for p in mesh):
                self.fail(fieldname, f"expected {what}, got {_show(val)}")
            for p in mesh:
                for x in p:
                    self._check_value(fieldname, x, False, False, what)
        k = max(len(val[0]), len(val[1]))
        out = np.zeros((2, k, 2))
        for i, mesh in enumerate(val):
            if mesh:
                out[i, : len(mesh)] = np.array(mesh, dtype=float)
        return out
