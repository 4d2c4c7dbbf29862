"""Branches of quasi-periodic motions as results: :class:`TorusBranch` and :class:`TorusSpecialPoint`.

The counterpart of :class:`~gear_casadi.periodic.branch.Branch` for tori: per point the
continuation parameter, the mesh frequency, the two base frequencies (in the units of the mesh
frequency; a torus born at a Neimark-Sacker point has its own, unknown frequency last), the series on
the 2-D harmonic set, the residual, and the torus's Lyapunov exponents with their stability.  The
r.m.s. is Eq. (14a) generalised to the time average over the torus (the mean excluded).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..._equality import ValueEquality
from ...errors import ParameterError
from ...storage import jsonable
from ..branch import BranchEnd
from .balance import Torus
from .harmonics import HarmonicSet

__all__ = ["TORUS_SPECIAL_KINDS", "TorusBranch", "TorusSpecialPoint"]

TORUS_SPECIAL_KINDS = ("fold", "stability-change")


@dataclass(frozen=True, eq=False)
class TorusSpecialPoint(ValueEquality):
    """A located special point of a torus branch.

    kind : "fold" (the branch turns in its parameter) or "stability-change" (the largest
        non-trivial Lyapunov exponent changes sign: the torus loses or gains stability; which
        bifurcation it is -- a third frequency, a doubling of the torus -- integration tells).
    index : it lies between branch points ``index - 1`` and ``index``.
    value, mesh_frequency : where, interpolated linearly between the two points.
    """

    kind: str
    index: int
    value: float
    mesh_frequency: float

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "index": int(self.index), "value": float(self.value),
                "mesh_frequency": float(self.mesh_frequency)}


@dataclass(frozen=True, eq=False)
class TorusBranch(ValueEquality):
    """A traced branch of tori (see the module docstring).

    coefficients : (P, n_dof, size) on ``harmonic_set``.  base_frequencies : (P, 2).
    lyapunov_exponents : (P, k) the k largest exponents of each point (the tangent's ~0 first on
        a free torus), lyapunov_error : (P,) their estimated error; stable : (P,) True/False, or
        None where stability was not computed.  free_frequency : the second frequency is the
        torus's own (born at a Neimark-Sacker point of a ``period_multiple`` T orbit).
    """

    parameter: str
    parameter_values: np.ndarray
    mesh_frequency: np.ndarray
    base_frequencies: np.ndarray
    harmonic_set: HarmonicSet
    coefficients: np.ndarray
    residual_norm: np.ndarray
    arclength: np.ndarray
    special_points: tuple[TorusSpecialPoint, ...]
    success: bool
    message: str
    end: BranchEnd
    free_frequency: bool = False
    period_multiple: int = 1
    grid: tuple[int, int] = (0, 0)
    lyapunov_exponents: np.ndarray | None = None
    lyapunov_error: np.ndarray | None = None
    stable: np.ndarray | None = None
    coordinate_names: tuple[str, ...] = ()
    elapsed: float = 0.0
    origin: str = ""
    accuracy: dict | None = None

    kind = "quasi-periodic"

    def __post_init__(self):
        P = len(self.parameter_values)
        for name in ("mesh_frequency", "residual_norm", "arclength"):
            if len(getattr(self, name)) != P:
                raise ParameterError(f"TorusBranch.{name}: expected {P} entries, got {len(getattr(self, name))}")
        if self.coefficients.shape[0] != P or self.base_frequencies.shape != (P, 2):
            raise ParameterError("TorusBranch: coefficients (P, n, size) and base_frequencies (P, 2) expected")

    def __len__(self) -> int:
        return len(self.parameter_values)

    @property
    def n_dof(self) -> int:
        return int(self.coefficients.shape[1])

    @property
    def rms(self) -> np.ndarray:
        """(P, n_dof): Eq. (14a) over the torus, sqrt(sum of a^2 + b^2 over the pairs), mean excluded.

        Like Eq. (14a) it has no factor 1/2: sqrt(2) times the time-averaged standard deviation."""
        return np.sqrt(np.sum(self.coefficients[:, :, 1:] ** 2, axis=2))

    @property
    def mean(self) -> np.ndarray:
        return self.coefficients[:, :, 0].copy()

    def torus(self, i: int) -> Torus:
        """The torus of point i."""
        w = self.base_frequencies[i]
        return Torus((float(w[0]), float(w[1])), self.harmonic_set, self.coefficients[i].copy(),
                     float(self.residual_norm[i]), 0)

    def special(self, kind: str) -> tuple[TorusSpecialPoint, ...]:
        return tuple(p for p in self.special_points if p.kind == kind)

    def folds(self) -> tuple[TorusSpecialPoint, ...]:
        return self.special("fold")

    def stability_changes(self) -> tuple[TorusSpecialPoint, ...]:
        return self.special("stability-change")

    def dynamic_factors(self, model, system=None, *, grid: int | None = None) -> dict[str, np.ndarray] | None:
        """The dynamic factor of every loaded mesh at every branch point: largest mesh force over the torus / static.

        Takes the model the branch was traced on (its force scales and static mesh forces), its
        MechanicalSystem (default ``model.system()``) and the phases per base frequency the torus is
        sampled at (default ``max(64, 8 H)`` for the set's largest order H in that direction: the
        largest force over a torus is its largest over time, the motion filling the torus).  The
        element forces come from ``system.torus_element_force`` for a train of two base frequencies,
        from ``system.element_force`` at the time of the orbit's phase for a torus born at a
        Neimark-Sacker point of a periodic train.

        Returns ``{mesh name: (P,) array}`` (couplings and unloaded meshes left out), or None for a
        model without units or a system without element forces (``torus_element_force`` None).
        Raises ParameterError when ``grid`` is not an integer >= 4, when the system's coordinates are
        not the branch's, or for a branch continued in a model parameter (the forces' scales follow it).
        """
        import casadi as ca

        scale = getattr(model, "element_force_scale", None)
        static = getattr(model, "static_element_force", None)
        kinds = getattr(model, "element_kinds", None)
        if scale is None or static is None or kinds is None:
            return None
        system = model.system() if system is None else system
        if tuple(system.coordinate_names) != tuple(self.coordinate_names):
            raise ParameterError(f"system: expected the coordinates of the branch "
                                 f"({', '.join(self.coordinate_names)}), got {', '.join(system.coordinate_names)}")
        if self.parameter != "mesh_frequency":
            raise ParameterError(f"dynamic_factors: the branch is continued in {self.parameter!r}; expected one in "
                                 "the mesh frequency (the force scales follow a model parameter)")
        if grid is not None and (isinstance(grid, bool) or not isinstance(grid, (int, np.integer)) or grid < 4):
            raise ParameterError(f"grid: expected an integer >= 4, got {grid!r}")
        h1, h2 = self.harmonic_set.max_orders
        n1, n2 = (int(grid), int(grid)) if grid is not None else (max(64, 8 * h1), max(64, 8 * h2))
        t1, t2 = np.meshgrid(2 * np.pi * np.arange(n1) / n1, 2 * np.pi * np.arange(n2) / n2, indexing="ij")
        t1, t2 = t1.ravel(), t2.ravel()
        Q = t1.size
        if self.free_frequency:
            if system.element_force is None:
                return None
            force = system.element_force.map(Q)
            r = float(system.base_frequencies[0])  # the orbit's phase theta1 = r Lambda t / eta
        else:
            if getattr(system, "torus_element_force", None) is None:
                return None
            force = system.torus_element_force.map(Q)
        out: dict[str, np.ndarray] = {}
        for k in range(len(self)):
            p, v = self.torus(k).state_at(t1, t2)
            lam = float(self.mesh_frequency[k])
            if self.free_frequency:
                f = force(p, v, (self.period_multiple * t1 / (r * lam))[None, :], lam, system.theta)
            else:
                f = force(p, v, ca.DM(np.vstack([t1, t2])), lam, system.theta)
            f = np.asarray(f).T * np.asarray(scale, dtype=float)[None, :]
            for j, name in enumerate(system.element_names):
                if kinds[j] != "mesh" or static[j] == 0:
                    continue
                out.setdefault(name, np.full(len(self), np.nan))[k] = float(np.max(np.abs(f[:, j])) / abs(static[j]))
        return out

    def summary(self) -> dict[str, Any]:
        """JSON-ready columns (the `hbm --json` record of a quasi-periodic branch)."""
        names = self.coordinate_names
        d: dict[str, Any] = {
            "kind": self.kind,
            "parameter": self.parameter,
            "success": self.success,
            "end": str(self.end),
            "message": self.message,
            "origin": self.origin,
            "points": len(self),
            "harmonic_set": {"kind": self.harmonic_set.kind, "orders": list(self.harmonic_set.orders),
                             "size": self.harmonic_set.size},
            "grid": list(self.grid),
            "free_frequency": self.free_frequency,
            "period_multiple": self.period_multiple,
            "mesh_frequency": self.mesh_frequency.tolist(),
            "base_frequencies": self.base_frequencies.tolist(),
        }
        if self.parameter != "mesh_frequency":
            d["parameter_values"] = self.parameter_values.tolist()
        rms, mean = self.rms, self.mean
        d["coordinates"] = list(names)
        d["rms"] = rms.T.tolist()
        d["mean"] = mean.T.tolist()
        d["stable"] = None if self.stable is None else [None if s is None else bool(s) for s in self.stable]
        if self.lyapunov_exponents is not None:
            d["lyapunov_exponents"] = self.lyapunov_exponents.tolist()
            d["lyapunov_error"] = None if self.lyapunov_error is None else self.lyapunov_error.tolist()
        d["special_points"] = [p.to_dict() for p in self.special_points]
        if self.accuracy is not None:
            d["accuracy"] = jsonable(self.accuracy)
        return d
