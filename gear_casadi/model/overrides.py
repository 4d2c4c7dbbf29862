"""Parameter overrides: one model parameter set to a value, the model reduced again.

``parameter`` (and every key of fixed ``overrides``) is one of

* a field of the model file, as a dotted TOML path or an unambiguous bare key
  (``"load.input_torque"``, ``"input_torque"``, ``"meshes.damping"``), applied
  by :meth:`GearTrainModel.with_overrides` (the model is reduced again);
* a dimensionless coefficient of Eq. (5) (:data:`DIMENSIONLESS_PARAMETERS`),
  set on the reduced model: a scalar ``zeta`` sets all four zeta_ij, a scalar
  ``backlash`` both b_i, a scalar ``frequency_ratio`` (or ``"p/q"``) is n; the
  others take their full shape;
* ``"damping_ratio"``: the paper's zeta of Sec. 4.1.  It scales the mesh
  damping c1, c2 of a dimensional model by zeta / 0.05 (Table 1's c1, c2 are
  the zeta = 0.05 values), and the zeta_ij of a dimensionless model likewise;
* ``"stiffness_amplitude"``: kappa_2^(1) = kappa_2^(2) = value, the cos
  coefficient of the first stiffness harmonic of both meshes.

Model-file fields are applied first, then the others in the order given.  Parameter
studies (:mod:`gear_casadi.studies`) and two-parameter charts (:mod:`gear_casadi.charts`)
vary parameters through :func:`apply_overrides`.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import ModelFileError, ParameterError
from ..storage import jsonable
from .modelfile import GearTrainModel, parse_model
from .system import MechanicalSystem, two_mesh_system
from .validation import is_number as validation_is_number

__all__ = ["CONVENIENCE_PARAMETERS", "DIMENSIONLESS_PARAMETERS", "REFERENCE_DAMPING_RATIO", "apply_overrides",
           "check_value", "is_number", "parameter_kind"]

#: Coefficients of Eq. (5) that a study can set directly (see the module docstring).
DIMENSIONLESS_PARAMETERS = ("omega_squared", "zeta", "force", "backlash", "frequency_ratio",
                            "stiffness_harmonics", "force_harmonics", "transmission_error_harmonics")
#: The paper's parameters of Figs. 23 and 24.
CONVENIENCE_PARAMETERS = ("damping_ratio", "stiffness_amplitude")
#: Table 1's c1, c2 give the single-pair damping ratio 0.05 of Sec. 4.1 (PAPER-NOTES item 2).
REFERENCE_DAMPING_RATIO = 0.05


def is_number(x) -> bool:
    """Whether x is a number, numpy integers and floats included (not a bool): :func:`.validation.is_number`."""
    return validation_is_number(x, numpy_scalars=True)


def parameter_kind(model: GearTrainModel, name: str) -> str:
    """"convenience", "dimensionless" or "field" (a model-file field); ParameterError otherwise."""
    if not isinstance(name, str) or not name:
        raise ParameterError(f"parameter must be a non-empty string, got {name!r}")
    if name in CONVENIENCE_PARAMETERS:
        return "convenience"
    if name in DIMENSIONLESS_PARAMETERS:
        if model.form == "topology":
            raise ParameterError(
                f"parameter {name!r} is a coefficient of the two-mesh Eq. (5); a topology model is varied through "
                f"its named fields, e.g. {', '.join(model.fields()[:3])}, or {', '.join(CONVENIENCE_PARAMETERS)}")
        return "dimensionless"
    try:
        model._resolve_field(name)
    except ModelFileError as exc:
        raise ParameterError(
            f"unknown parameter {name!r}: expected a model-file field ({exc.detail}), one of the dimensionless "
            f"parameters {', '.join(DIMENSIONLESS_PARAMETERS)}, or one of {', '.join(CONVENIENCE_PARAMETERS)}"
        ) from None
    if name.startswith("model."):
        raise ParameterError(f"parameter {name!r} does not change the dynamics; expected a physical field")
    return "field"


def _broadcast(name: str, value, params) -> Any:
    """The value of a dimensionless parameter in the model-file shape, scalars broadcast where obvious."""
    if name == "frequency_ratio":
        if isinstance(value, str) or isinstance(value, Fraction):
            return value if isinstance(value, str) else jsonable(value)
        if is_number(value):
            r = Fraction(float(value)).limit_denominator(64)
            if abs(float(r) - float(value)) > 1e-12:
                raise ParameterError(f"frequency_ratio must be a ratio of integers up to 64 (e.g. 1.5 or \"3/2\"), "
                                     f"got {value!r}")
            return int(r) if r.denominator == 1 else f"{r.numerator}/{r.denominator}"
        raise ParameterError(f"frequency_ratio must be a number or a string \"p/q\", got {value!r}")
    if is_number(value):
        x = float(value)
        if name == "zeta":
            return [[x, x], [x, x]]
        if name == "backlash":
            return [x, x]
        raise ParameterError(
            f"parameter {name!r} has shape {np.shape(getattr(params, name))}; a single number {value!r} has no "
            "obvious reading for it"
            + ("; use 'stiffness_amplitude' for kappa_2 of both meshes" if name == "stiffness_harmonics" else "")
            + "; give the full value")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"parameter {name!r}: expected numbers, got {value!r}") from None
    return arr.tolist()


def check_value(kind: str, name: str, value) -> None:
    if kind == "convenience":
        if not is_number(value) or not math.isfinite(float(value)):
            raise ParameterError(f"{name} must be a finite number, got {value!r}")
        if name == "damping_ratio" and not float(value) >= 0:
            raise ParameterError(f"damping_ratio must be non-negative, got {value!r}")


def apply_overrides(model: GearTrainModel, overrides: Mapping[str, Any] | Sequence[tuple[str, Any]]) -> MechanicalSystem:
    """The system of ``model`` with study parameters changed (see the module docstring).

    Takes the model and a mapping (or sequence of pairs) parameter -> value.
    Returns a :class:`MechanicalSystem`; its static guess is that of the
    changed coefficients.  Raises ParameterError naming the parameter for an
    unknown name, a value of the wrong shape or one that fails validation.
    """
    if not isinstance(model, GearTrainModel):
        raise ParameterError(f"model must be a GearTrainModel, got {type(model).__name__}")
    items = list(overrides.items()) if isinstance(overrides, Mapping) else list(overrides)
    kinds = [(parameter_kind(model, k), k, v) for k, v in items]
    names = [k for _, k, _ in kinds]
    if "damping_ratio" in names and "zeta" in names:
        raise ParameterError("damping_ratio and zeta both set the damping; give only one of them")
    if "stiffness_amplitude" in names and "stiffness_harmonics" in names:
        raise ParameterError("stiffness_amplitude and stiffness_harmonics both set the stiffness; give only one")
    for kind, k, v in kinds:
        check_value(kind, k, v)
    fields = {k: jsonable(v) for kind, k, v in kinds if kind == "field"}
    current = model
    if fields:
        try:
            current = model.with_overrides(fields)
        except ModelFileError as exc:
            raise ParameterError(f"parameter {exc.field or ', '.join(fields)}: {exc.detail}") from None
    later = [(kind, k, v) for kind, k, v in kinds if kind != "field"]
    if current.form == "topology" and later:
        current = _topology_convenience(current, later)
        later = []
    if "damping_ratio" in names and current.form == "dimensional":
        z = float(dict(items)["damping_ratio"])
        c = current.dimensional.damping * (z / REFERENCE_DAMPING_RATIO)
        try:
            current = current.with_overrides({"meshes.damping": c.tolist()})
        except ModelFileError as exc:
            raise ParameterError(f"damping_ratio = {z!r}: {exc.detail}") from None
        later = [t for t in later if t[1] != "damping_ratio"]
    if not later:
        return current.system()
    params = current.parameters
    body = params.as_dict()
    for kind, k, v in later:
        if k == "damping_ratio":
            body["zeta"] = (np.asarray(body["zeta"]) * (float(v) / REFERENCE_DAMPING_RATIO)).tolist()
        elif k == "stiffness_amplitude":
            kappa = np.asarray(body["stiffness_harmonics"], dtype=float).reshape(2, -1, 2)
            if kappa.shape[1] == 0:
                kappa = np.zeros((2, 1, 2))
            kappa[:, 0, 0] = float(v)
            body["stiffness_harmonics"] = kappa.tolist()
        else:
            body[k] = _broadcast(k, v, params)
    doc = {"model": {"name": current.name}, "dimensionless": body}
    try:
        reduced = parse_model(doc, source=current.source)
    except ModelFileError as exc:
        field_name = (exc.field or "").split(".", 1)[-1]
        which = field_name
        if field_name == "stiffness_harmonics" and "stiffness_amplitude" in names:
            which = "stiffness_amplitude"
        if field_name == "zeta" and "damping_ratio" in names:
            which = "damping_ratio"
        raise ParameterError(f"parameter {which}: {exc.detail}") from None
    return two_mesh_system(reduced.parameters)


def _topology_convenience(model: GearTrainModel, items) -> GearTrainModel:
    """The paper's study parameters on a topology model: every mesh gets the value.

    ``damping_ratio`` sets each mesh's damping ratio (replacing a damping in N s/m: the
    paper's zeta of Sec. 4.1 is that very ratio); ``stiffness_amplitude`` the cos
    coefficient of each mesh's first stiffness harmonic.
    """
    fields: dict[str, Any] = {}
    meshes = [row["name"] for row in model.document.get("mesh", [])]
    for _, k, v in items:
        for name, row in zip(meshes, model.document["mesh"]):
            if k == "damping_ratio":
                fields[f"mesh.{name}.damping_ratio"] = float(v)
                fields[f"mesh.{name}.damping"] = None
            else:
                kappa = [list(p) for p in row.get("stiffness_harmonics", [])] or [[0.0, 0.0]]
                kappa[0][0] = float(v)
                fields[f"mesh.{name}.stiffness_harmonics"] = kappa
    try:
        return model.with_overrides(fields)
    except ModelFileError as exc:
        raise ParameterError(f"parameter {', '.join(k for _, k, _ in items)}: {exc.detail}") from None
