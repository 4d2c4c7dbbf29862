"""Branches of periodic orbits as results: :class:`Branch`, :class:`SpecialPoint`, :class:`BranchEnd`.

A :class:`Branch` holds a traced branch column by column -- parameter,
mesh frequency, Fourier coefficients, residual, Floquet multipliers,
stability -- plus its :class:`SpecialPoint` s, with accessors in the manner of
BifurcationKit's ``ContResult``.  How its tracing ended is a :class:`BranchEnd` status
(``Branch.end``), not a message to parse; docs/results.md lists the whole vocabulary.
Their storage (CSV columns plus JSON metadata) is :mod:`gear_casadi.results`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from .._equality import ValueEquality
from ..errors import ParameterError
from .. import fourier
from ..deprecation import renamed_attribute, renamed_keywords
from ..storage import jsonable
from .orbit import PeriodicOrbit

__all__ = ["SPECIAL_KINDS", "Branch", "BranchEnd", "SpecialPoint"]

SPECIAL_KINDS = ("fold", "period-doubling", "neimark-sacker", "branch-point")


class BranchEnd(StrEnum):
    """How the tracing of a branch ended: the values of :attr:`Branch.end`.

    Plain strings (a ``StrEnum``: ``branch.end == "reached"`` holds), written as such to
    ``branch.json`` and the JSON summaries.  Declared from the most ordinary ending to the
    most serious one; a branch traced both ways from one orbit has two ends and its ``end``
    is the more serious of them (:meth:`worse`), so ``end == REACHED`` there means both ends
    reached a bound.

    REACHED : the continuation parameter reached a bound of the run (the last point is
        corrected onto it).
    CLOSED_LOOP : a branch traced through an orbit (``branch_from_orbit``) came back to its
        start, or its two halves met at a non-smooth turning point.
    RETURNED_TO_PARENT : a branch born at a period-doubling rejoined its parent branch.
    SYMMETRIC_COPY : a branch born at a period-doubling passed a symmetric orbit onto its own
        copy shifted by one parent period (the rest would trace the same motions again).
    LOCKED : a branch of tori born at a Neimark-Sacker point ended where its rotation number w2/w1
        reached a rational p/q of small q: the torus locks onto a periodic orbit of q times the parent's
        period (or collapses, q = 1), and the branch of tori ends there.
    STOPPED : a caller's ``stop_condition`` ended the run.
    CALLBACK : a per-point ``callback`` returned True.
    MAX_RMS : a study's ``max_rms``: the Eq. (14a) r.m.s. of a coordinate exceeded it.
    MAX_POINTS : ``ContinuationOptions.max_points`` points were accepted.
    RETURNED_TO_START : a run started on one bound of its range and heading into it turned back
        at a fold and left through that same bound, short of the other one (``success`` False).
    DIVERGED : the orbit grew without bound (a coefficient 100 times the start's largest:
        the meshes separated and the branch follows the free mean deflection; ``success`` False).
    MIN_STEP : the corrector failed even with the step at ``min_step`` (``success`` False).
    INTERRUPTED : KeyboardInterrupt (Ctrl-C); the points traced so far are kept
        (``success`` False).
    """

    REACHED = "reached"
    CLOSED_LOOP = "closed-loop"
    RETURNED_TO_PARENT = "returned-to-parent"
    SYMMETRIC_COPY = "symmetric-copy"
    LOCKED = "locked"
    STOPPED = "stopped"
    CALLBACK = "callback"
    MAX_RMS = "max-rms"
    MAX_POINTS = "max-points"
    RETURNED_TO_START = "returned-to-start"
    DIVERGED = "diverged"
    MIN_STEP = "min-step"
    INTERRUPTED = "interrupted"

    def worse(self, other: "BranchEnd | str") -> "BranchEnd":
        """The more serious of two ends (the later one in the declaration order)."""
        order = list(BranchEnd)
        other = BranchEnd(other)
        return other if order.index(other) > order.index(self) else self

    @property
    def complete(self) -> bool:
        """Whether a branch that ended so covered what was asked: a bound, its parent, a symmetric copy, a closed loop."""
        return self in (BranchEnd.REACHED, BranchEnd.RETURNED_TO_PARENT, BranchEnd.SYMMETRIC_COPY,
                        BranchEnd.CLOSED_LOOP, BranchEnd.LOCKED)

    @classmethod
    def parse(cls, value, name: str = "end") -> "BranchEnd":
        """A BranchEnd from its string value; ParameterError naming ``name`` for anything else."""
        try:
            return cls(value)
        except ValueError:
            raise ParameterError(f"{name}: expected one of {', '.join(repr(e.value) for e in cls)}, "
                                 f"got {value!r}") from None


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class SpecialPoint(ValueEquality):
    """A located bifurcation on a branch.

    kind : "fold" (a multiplier through +1, the branch turns), "period-doubling"
        (through -1), "neimark-sacker" (a complex pair through the unit circle),
        "branch-point" (through +1 without a turn).
    index : the special point lies between branch points ``index - 1`` and ``index``.
    multiplier, eigenvector : the critical Floquet multiplier and its eigenvector
        (state space, at t = 0) at the located point.
    cross_check : largest multiplier difference between the bulk method and the
        CVODES monodromy of the shot exact orbit at the located point (None when
        not checked, inf when shooting failed).

    value : the continuation parameter's value there (the branch's ``parameter`` names it; on a
        branch in the mesh frequency it equals ``mesh_frequency``).

    ``value``, ``mesh_frequency``, ``multiplier``, ``state`` and ``coefficients`` are
    those of the harmonic-balance (HB) series where the bulk method located the point.
    Certification (:mod:`gear_casadi.periodic.certify`) relocates it on the exact
    periodic orbit and fills in (all None when it was not certified):

    certified_value, certified_mesh_frequency : where the exact test function
        vanishes (the continuation parameter and the mesh frequency; the same number
        on a branch in the mesh frequency).
    exact_multiplier : the critical multiplier of the exact orbit there (+1 at a fold
        or branch point, -1 at a period-doubling, on the unit circle at a
        Neimark-Sacker point, to the location's tolerance).
    certified_kind : the kind on the exact orbit, read off its critical multiplier
        (it can differ: a "branch-point" of the HB bulk multipliers may be a
        period-doubling of the exact orbit, or the fold itself seen off the HB fold).
    exact_state : the state [p; p'] at t = 0 of the exact orbit there.
    distance : ``|value - certified_value|``, how far the HB location is
        from the exact one.
    certification : how it was certified: ``"shooting"`` (Newton on the CVODES flow
        map with the exact test function), ``"harmonics R=<R>"`` (HB relocated at
        growing R until it moved less than the settling tolerance; where shooting
        failed) or ``"failed"`` (``certification_message`` says why).
    certification_message : what was done, or why it failed.
    """

    kind: str
    index: int
    value: float
    mesh_frequency: float
    coefficients: np.ndarray
    state: np.ndarray
    multiplier: complex
    eigenvector: np.ndarray | None
    cross_check: float | None
    period_multiple: int
    certified_value: float | None = None
    certified_mesh_frequency: float | None = None
    certified_kind: str | None = None
    exact_multiplier: complex | None = None
    exact_state: np.ndarray | None = None
    distance: float | None = None
    certification: str | None = None
    certification_message: str = ""

    parameter = renamed_attribute("value", "parameter")
    certified_parameter = renamed_attribute("certified_value", "certified_parameter")

    @property
    def certified(self) -> bool:
        """Relocated on the exact orbit (by shooting or by growing R)."""
        return self.certification is not None and self.certification != "failed"

    def to_dict(self) -> dict[str, Any]:
        ex = self.exact_multiplier
        return {
            "kind": self.kind,
            "index": self.index,
            "value": self.value,
            "mesh_frequency": self.mesh_frequency,
            "period_multiple": self.period_multiple,
            "multiplier": [self.multiplier.real, self.multiplier.imag],
            "multiplier_modulus": abs(self.multiplier),
            "cross_check": self.cross_check,
            "certification": self.certification,
            "certified_value": self.certified_value,
            "certified_mesh_frequency": self.certified_mesh_frequency,
            "certified_kind": self.certified_kind,
            "exact_multiplier": None if ex is None else [ex.real, ex.imag],
            "exact_multiplier_modulus": None if ex is None else abs(ex),
            "distance": self.distance,
            "certification_message": self.certification_message,
            "exact_state": None if self.exact_state is None else np.asarray(self.exact_state).tolist(),
            "state": self.state.tolist(),
            "coefficients": self.coefficients.tolist(),
            # the names of the releases before the one vocabulary, written for one more release
            "type": self.kind, "parameter": self.value, "certified_parameter": self.certified_value,
            "certified_type": self.certified_kind,
        }


# the field names of the releases before the one vocabulary keep working for one release
SpecialPoint.__init__ = renamed_keywords(parameter="value", certified_parameter="certified_value")(SpecialPoint.__init__)


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class Branch(ValueEquality):
    """A continuation branch, column by column (n points).

    Arrays: ``parameter_values (n,)``, ``mesh_frequency (n,)``,
    ``coefficients (n, N, 2R+1)``, ``residual_norm (n,)``, ``multipliers (n, 2N)``
    (complex, sorted by modulus, NaN when stability was not computed),
    ``stable (n,)`` bool -- None when stability was not computed (``stability=None``) --,
    ``arclength (n,)``.  Derived: ``rms`` (Eq. 14a, mean excluded, sqrt(2) x statistical),
    ``mean``, ``amplitudes`` (Eq. 14b), ``max_multiplier`` (largest ``|mu|`` per point).
    ``end`` says how the tracing ended (a :class:`BranchEnd`), ``message`` the same for a
    reader.  ``coordinate_names`` has one name per coordinate (N of them); left empty it
    becomes p1, ..., pN.  ``accuracy`` is None, or -- for a branch whose R was chosen by
    error (``frequency_response(harmonics="auto")``) -- how far its HB orbits lie from the
    shot exact orbits: ``{"target", "distance", "reached", "harmonics", "tried": [[R,
    distance], ...], "samples": [[index, parameter, distance], ...], "measure"}`` (see
    :func:`gear_casadi.periodic.certify.branch_distance`); with one R per segment it also
    holds ``"segments"``, one record per stretch traced at one R.  ``point_harmonics`` is
    None (every point has ``harmonics`` terms) or the R each point was solved with, (n,)
    ints: a branch whose R was chosen per segment keeps every series in ``coefficients``
    padded with zero harmonics up to ``harmonics``, the largest R (:meth:`harmonics_at`).
    ``start_method`` is the start that found the branch's first orbit
    (:data:`gear_casadi.periodic.starts.START_METHODS`; "" when none is recorded, e.g. a
    branch born at a period-doubling, or a file written before it was recorded).
    """

    period_multiple: int
    harmonics: int
    samples: int
    excitation_period: int
    parameter: str
    parameter_values: np.ndarray
    mesh_frequency: np.ndarray
    coefficients: np.ndarray
    residual_norm: np.ndarray
    multipliers: np.ndarray
    stable: np.ndarray | None
    arclength: np.ndarray
    special_points: tuple[SpecialPoint, ...]
    success: bool
    message: str
    end: BranchEnd
    stability_method: str = "product"
    coordinate_names: tuple[str, ...] = ()
    elapsed: float = 0.0
    origin: str = ""
    accuracy: dict | None = None
    point_harmonics: np.ndarray | None = None
    start_method: str = ""

    def __post_init__(self):
        n_dof = int(np.shape(self.coefficients)[1]) if np.ndim(self.coefficients) == 3 else None
        names = tuple(self.coordinate_names)
        if not names and n_dof is not None:
            names = tuple(f"p{i + 1}" for i in range(n_dof))
        if n_dof is not None and len(names) != n_dof:
            raise ParameterError(f"coordinate_names: expected {n_dof} names (one per coordinate of the "
                                 f"coefficients), got {len(names)}: {list(names)}")
        object.__setattr__(self, "coordinate_names", names)
        object.__setattr__(self, "end", BranchEnd.parse(self.end, "end"))
        if self.stable is not None:
            stable = np.asarray(self.stable, dtype=bool)
            if stable.shape != (len(self.parameter_values),):
                raise ParameterError(f"stable: expected None or {len(self.parameter_values)} booleans (one per "
                                     f"branch point), got shape {np.shape(self.stable)}")
            object.__setattr__(self, "stable", stable)
        if self.point_harmonics is not None:
            ph = np.asarray(self.point_harmonics)
            n = len(self.parameter_values)
            if (ph.shape != (n,) or (n and not np.issubdtype(ph.dtype, np.number))
                    or np.any(ph != np.round(ph)) or np.any(ph < 1) or np.any(ph > self.harmonics)):
                raise ParameterError(f"point_harmonics: expected None or {n} integers from 1 to harmonics = "
                                     f"{self.harmonics} (one per branch point), got {self.point_harmonics!r}")
            object.__setattr__(self, "point_harmonics", ph.astype(int))

    def harmonics_at(self, i: int) -> int:
        """The number of harmonics R the series of branch point ``i`` was solved with."""
        return int(self.harmonics if self.point_harmonics is None else self.point_harmonics[i])

    @property
    def n_dof(self) -> int:
        return len(self.coordinate_names)

    def __len__(self) -> int:
        return len(self.parameter_values)

    @property
    def rms(self) -> np.ndarray:
        return fourier.rms_eq14(self.coefficients)

    @property
    def mean(self) -> np.ndarray:
        return self.coefficients[:, :, 0]

    @property
    def amplitudes(self) -> np.ndarray:
        return fourier.harmonic_amplitudes(self.coefficients)

    @property
    def max_multiplier(self) -> np.ndarray:
        return np.max(np.abs(self.multipliers), axis=1)

    def special(self, kind: str) -> tuple[SpecialPoint, ...]:
        return tuple(p for p in self.special_points if p.kind == kind)

    def folds(self) -> tuple[SpecialPoint, ...]:
        return self.special("fold")

    def period_doublings(self) -> tuple[SpecialPoint, ...]:
        return self.special("period-doubling")

    def neimark_sackers(self) -> tuple[SpecialPoint, ...]:
        return self.special("neimark-sacker")

    def orbit(self, i: int):
        return PeriodicOrbit(float(self.mesh_frequency[i]), self.period_multiple, self.excitation_period,
                             self.coefficients[i].copy(), float(self.residual_norm[i]), 0, True, "", self.samples)

    def dynamic_factors(self, model, system=None, *, samples: int | None = None) -> dict[str, np.ndarray] | None:
        """The dynamic factor of every loaded mesh at every branch point.

        Takes the model the branch was traced on (its force scales and static mesh forces),
        its MechanicalSystem (default ``model.system()``) and the number of time samples per
        motion period each orbit is evaluated at (default ``max(256, 16 R)``, which resolves
        the R harmonics of the series and the impacts they describe).  The dynamic factor is
        :func:`gear_casadi.model.forces.dynamic_factors`: the largest mesh force over the
        orbit over the static mesh force.

        Returns ``{mesh name: (n,) array}`` (couplings and unloaded meshes left out), or None
        for a model without units (the dimensionless form).  Raises ParameterError when
        ``samples`` is not an integer >= 4 or the system's coordinates are not the branch's.
        """
        from ..model.forces import dynamic_factors

        if getattr(model, "element_force_scale", None) is None or getattr(model, "static_element_force", None) is None:
            return None
        system = model.system() if system is None else system
        if tuple(system.coordinate_names) != tuple(self.coordinate_names):
            raise ParameterError(f"system: expected the coordinates of the branch "
                                 f"({', '.join(self.coordinate_names)}), got {', '.join(system.coordinate_names)}")
        Q = max(256, 16 * self.harmonics) if samples is None else samples
        if isinstance(Q, bool) or not isinstance(Q, (int, np.integer)) or Q < 4:
            raise ParameterError(f"samples: expected an integer >= 4, got {samples!r}")
        unit = np.arange(int(Q)) / Q
        out: dict[str, np.ndarray] = {}
        for k in range(len(self)):
            orbit = self.orbit(k)
            t = unit * orbit.period
            factors = dynamic_factors(model, system, t, orbit.state(t).T, orbit.mesh_frequency)
            for name, value in factors.items():
                out.setdefault(name, np.full(len(self), np.nan))[k] = value
        return out

    def reversed(self) -> "Branch":
        """The same branch traversed the other way (special-point indices remapped)."""
        n = len(self)
        sp = tuple(_replace_index(p, n - p.index) for p in self.special_points[::-1])
        arc = self.arclength[-1] - self.arclength[::-1]
        return _with(self, parameter_values=self.parameter_values[::-1], mesh_frequency=self.mesh_frequency[::-1],
                     coefficients=self.coefficients[::-1], residual_norm=self.residual_norm[::-1],
                     multipliers=self.multipliers[::-1], stable=None if self.stable is None else self.stable[::-1],
                     arclength=arc, special_points=sp,
                     point_harmonics=None if self.point_harmonics is None else self.point_harmonics[::-1])

    def stability_intervals(self, stable: bool = False, *, exact: bool = False) -> list[tuple[float, float]]:
        """Parameter intervals where the branch is (un)stable, as (start, end) along the branch.

        Ends are the located special points where stability changes (to 1e-4 on the HB
        series; with ``exact=True`` the certified locations on the exact orbit where the
        points were certified), or the first/last branch point of the run where none was
        located.  Raises ParameterError when stability was not computed (``stable`` is None).
        """
        if self.stable is None:
            raise ParameterError("stability_intervals: this branch has no stability (stable is None: it was "
                                 "traced with stability=None); trace it with stability='product' or 'cvodes'")
        changes = {p.index: (p.certified_value if exact and p.certified else p.value)
                   for p in self.special_points}
        out, start, first = [], None, 0
        n = len(self.stable)
        mu = self.max_multiplier
        for i, s in enumerate(self.stable):
            if bool(s) == stable and start is None:
                start = changes.get(i, self.parameter_values[i]) if i > 0 else self.parameter_values[0]
                first = i
            if start is not None and (i == n - 1 or bool(self.stable[i + 1]) != stable):
                end = changes.get(i + 1, self.parameter_values[i]) if i < n - 1 else self.parameter_values[i]
                # a run that sits on a bifurcation (|mu| ~ 1 throughout, no extent in the
                # parameter: a branch's end on its parent's period-doubling) is marginal
                marginal = (abs(end - start) < 1e-3 and np.all(np.abs(mu[first:i + 1] - 1.0) < 1e-2))
                if not marginal:
                    out.append((float(start), float(end)))
                start = None
        return out

    def summary(self) -> dict[str, Any]:
        """JSON-ready columns (the `hbm --json` branch record).

        Per coordinate: ``coordinates`` (the names), ``rms`` and ``mean`` as lists in
        coordinate order, each a list over the branch points; the same columns also as
        ``rms_<name>`` and ``mean_<name>`` (the keys of the first releases).  ``end`` is the
        :class:`BranchEnd` value; ``stable`` is null when stability was not computed.
        """
        names = self.coordinate_names
        d: dict[str, Any] = {
            "period_multiple": self.period_multiple,
            "harmonics": self.harmonics,
            "samples": self.samples,
            "parameter": self.parameter,
            "success": self.success,
            "end": str(self.end),
            "message": self.message,
            "origin": self.origin,
            "start_method": self.start_method,
            "points": len(self),
            "mesh_frequency": self.mesh_frequency.tolist(),
        }
        if self.parameter != "mesh_frequency":
            d["parameter_values"] = self.parameter_values.tolist()
        rms, mean = self.rms, self.mean
        d["coordinates"] = list(names)
        d["rms"] = rms.T.tolist()
        d["mean"] = mean.T.tolist()
        for i, nm in enumerate(names):
            d[f"rms_{nm}"] = rms[:, i].tolist()
        for i, nm in enumerate(names):
            d[f"mean_{nm}"] = mean[:, i].tolist()
        d["stable"] = None if self.stable is None else [bool(s) for s in self.stable]
        d["max_multiplier"] = [None if not np.isfinite(x) else float(x) for x in self.max_multiplier]
        d["special_points"] = [
            {k: v for k, v in p.to_dict().items() if k not in ("coefficients", "state")} for p in self.special_points
        ]
        if self.accuracy is not None:
            d["accuracy"] = jsonable(self.accuracy)
        if self.point_harmonics is not None:
            d["point_harmonics"] = self.point_harmonics.tolist()
        return d


def _with(branch: Branch, **changes) -> Branch:
    from dataclasses import replace

    return replace(branch, **changes)


def _replace_index(p: SpecialPoint, index: int) -> SpecialPoint:
    from dataclasses import replace

    return replace(p, index=index)
