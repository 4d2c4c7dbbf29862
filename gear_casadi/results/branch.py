"""Branch results and their storage (CSV columns plus JSON metadata; never pickle).

A :class:`Branch` holds a traced branch column by column -- parameter,
mesh frequency, Fourier coefficients, residual, Floquet multipliers,
stability -- plus its :class:`SpecialPoint` s, with accessors in the manner of
BifurcationKit's ``ContResult``.  How its tracing ended is a :class:`BranchEnd` status
(``Branch.end``), not a message to parse; docs/results.md lists the whole vocabulary.
"""

from __future__ import annotations

import csv
import io
import platform
import re
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .._equality import ValueEquality
from ..errors import ParameterError
from ..periodic import fourier
from ..interrupt import deferred
from .._version import __version__
from ..periodic.harmonic_balance import PeriodicOrbit
from ..storage import DamagedFileError, atomic_write_bytes, atomic_write_json, digest_of, remove_leftovers

__all__ = ["BRANCHES_FORMAT", "Branch", "BranchEnd", "BranchWriter", "SpecialPoint", "jsonable", "load_branch",
           "save_branches", "versions"]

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

    @classmethod
    def parse(cls, value, name: str = "end") -> "BranchEnd":
        """A BranchEnd from its string value; ParameterError naming ``name`` for anything else."""
        try:
            return cls(value)
        except ValueError:
            raise ParameterError(f"{name}: expected one of {', '.join(repr(e.value) for e in cls)}, "
                                 f"got {value!r}") from None


# The messages the releases before BranchEnd wrote, first match wins ("closed loop: returned to
# the starting orbit" is a closed loop, not a return to a parent).
_OLD_MESSAGES = (
    ("closed loop", BranchEnd.CLOSED_LOOP),
    ("returned to the start bound", BranchEnd.RETURNED_TO_START),
    ("reached ", BranchEnd.REACHED),
    ("returned to the ", BranchEnd.RETURNED_TO_PARENT),
    ("passed a symmetric orbit", BranchEnd.SYMMETRIC_COPY),
    ("stopped by callback", BranchEnd.CALLBACK),
    ("stopped where the Eq. (14a) r.m.s. exceeded max_rms", BranchEnd.MAX_RMS),
    ("stopped at max_points", BranchEnd.MAX_POINTS),
    ("step fell below min_step", BranchEnd.MIN_STEP),
    ("interrupted", BranchEnd.INTERRUPTED),
)


def _end_from_message(message: str) -> BranchEnd:
    """The end of a branch stored before ``end`` was recorded, read from its message.

    The one place a message is parsed: :func:`load_branch`, for old ``branch.json`` files.
    The two halves of a branch traced both ways are joined by "; " (the worse end wins); a
    message none of the old texts starts is a caller's stop condition.
    """
    end = None
    for part in str(message).split("; "):
        found = next((e for prefix, e in _OLD_MESSAGES if part.startswith(prefix)), BranchEnd.STOPPED)
        end = found if end is None else end.worse(found)
    return end or BranchEnd.STOPPED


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

    ``parameter``, ``mesh_frequency``, ``multiplier``, ``state`` and ``coefficients`` are
    those of the harmonic-balance (HB) series where the bulk method located the point.
    Certification (:mod:`gear_casadi.periodic.certify`) relocates it on the exact
    periodic orbit and fills in (all None when it was not certified):

    certified_parameter, certified_mesh_frequency : where the exact test function
        vanishes (the continuation parameter and the mesh frequency; the same number
        on a branch in the mesh frequency).
    exact_multiplier : the critical multiplier of the exact orbit there (+1 at a fold
        or branch point, -1 at a period-doubling, on the unit circle at a
        Neimark-Sacker point, to the location's tolerance).
    certified_kind : the kind on the exact orbit, read off its critical multiplier
        (it can differ: a "branch-point" of the HB bulk multipliers may be a
        period-doubling of the exact orbit, or the fold itself seen off the HB fold).
    exact_state : the state [p; p'] at t = 0 of the exact orbit there.
    distance : ``|parameter - certified_parameter|``, how far the HB location is
        from the exact one.
    certification : how it was certified: ``"shooting"`` (Newton on the CVODES flow
        map with the exact test function), ``"harmonics R=<R>"`` (HB relocated at
        growing R until it moved less than the settling tolerance; where shooting
        failed) or ``"failed"`` (``certification_message`` says why).
    certification_message : what was done, or why it failed.
    """

    kind: str
    index: int
    parameter: float
    mesh_frequency: float
    coefficients: np.ndarray
    state: np.ndarray
    multiplier: complex
    eigenvector: np.ndarray | None
    cross_check: float | None
    period_multiple: int
    certified_parameter: float | None = None
    certified_mesh_frequency: float | None = None
    certified_kind: str | None = None
    exact_multiplier: complex | None = None
    exact_state: np.ndarray | None = None
    distance: float | None = None
    certification: str | None = None
    certification_message: str = ""

    @property
    def certified(self) -> bool:
        """Relocated on the exact orbit (by shooting or by growing R)."""
        return self.certification is not None and self.certification != "failed"

    def to_dict(self) -> dict[str, Any]:
        ex = self.exact_multiplier
        return {
            "type": self.kind,
            "index": self.index,
            "parameter": self.parameter,
            "mesh_frequency": self.mesh_frequency,
            "period_multiple": self.period_multiple,
            "multiplier": [self.multiplier.real, self.multiplier.imag],
            "multiplier_modulus": abs(self.multiplier),
            "cross_check": self.cross_check,
            "certification": self.certification,
            "certified_parameter": self.certified_parameter,
            "certified_mesh_frequency": self.certified_mesh_frequency,
            "certified_type": self.certified_kind,
            "exact_multiplier": None if ex is None else [ex.real, ex.imag],
            "exact_multiplier_modulus": None if ex is None else abs(ex),
            "distance": self.distance,
            "certification_message": self.certification_message,
            "exact_state": None if self.exact_state is None else np.asarray(self.exact_state).tolist(),
            "state": self.state.tolist(),
            "coefficients": self.coefficients.tolist(),
        }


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
        changes = {p.index: (p.certified_parameter if exact and p.certified else p.parameter)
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


def versions() -> dict[str, str]:
    import casadi
    import matplotlib

    return {"gear_casadi": __version__, "casadi": casadi.__version__, "numpy": np.__version__,
            "matplotlib": matplotlib.__version__, "python": platform.python_version()}


def _columns(branch: Branch):
    names = branch.coordinate_names
    cols: dict[str, np.ndarray] = {"parameter": branch.parameter_values, "mesh_frequency": branch.mesh_frequency}
    rms, mean, amp = branch.rms, branch.mean, branch.amplitudes
    for i, nm in enumerate(names):
        cols[f"rms_{nm}"] = rms[:, i]
    for i, nm in enumerate(names):
        cols[f"mean_{nm}"] = mean[:, i]
    # an empty cell where stability was not computed (load_branch reads it back as None)
    cols["stable"] = [None] * len(branch) if branch.stable is None else branch.stable.astype(int)
    cols["max_multiplier"] = branch.max_multiplier
    cols["residual_norm"] = branch.residual_norm
    cols["arclength"] = branch.arclength
    if branch.point_harmonics is not None:
        cols["harmonics"] = branch.point_harmonics
    for k in range(branch.multipliers.shape[1]):
        cols[f"multiplier_{k}_re"] = branch.multipliers[:, k].real
        cols[f"multiplier_{k}_im"] = branch.multipliers[:, k].imag
    for i, nm in enumerate(names):
        for r in range(amp.shape[2]):
            cols[f"A_{nm}_{r + 1}"] = amp[:, i, r]
    R = branch.harmonics
    for i, nm in enumerate(names):
        cols[f"c_{nm}_0"] = branch.coefficients[:, i, 0]
        for r in range(1, R + 1):
            cols[f"c_{nm}_a{r}"] = branch.coefficients[:, i, 2 * r - 1]
            cols[f"c_{nm}_b{r}"] = branch.coefficients[:, i, 2 * r]
    return cols


def _csv_bytes(branch: Branch) -> bytes:
    """The CSV file of one branch (header, then one row per point; floats exactly as repr)."""
    cols = _columns(branch)
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(list(cols))
    for row in zip(*cols.values()):
        w.writerow(["" if x is None else repr(float(x)) for x in row])
    return buf.getvalue().encode("utf-8")


def _branch_record(br: Branch, name: str) -> dict[str, Any]:
    """The JSON record of one branch in ``<stem>.json`` (without the file's size and checksum)."""
    return {
        "file": name, "period_multiple": br.period_multiple, "harmonics": br.harmonics,
        "samples": br.samples, "excitation_period": br.excitation_period, "parameter": br.parameter,
        "success": br.success, "end": str(br.end), "message": br.message, "origin": br.origin,
        "stability_method": br.stability_method, "coordinate_names": list(br.coordinate_names),
        "start_method": br.start_method,
        "elapsed_seconds": br.elapsed,
        "special_points": [p.to_dict() for p in br.special_points],
        **({} if br.accuracy is None else {"accuracy": jsonable(br.accuracy)}),
        "coordinates": list(br.coordinate_names),
        "mesh_frequency": br.mesh_frequency.tolist(),
        "rms": br.rms.T.tolist(),
        "mean": br.mean.T.tolist(),
    }


#: ``format`` of a ``<stem>.json`` written by :class:`BranchWriter` (files without it are older).
BRANCHES_FORMAT = "gear_casadi.branches/1"


class BranchWriter:
    """Writes branches to a directory one at a time, each as soon as it is finished.

    Every :meth:`add` writes ``<stem>_<k>.csv`` and then rewrites the manifest
    ``<stem>.json``, both atomically (:mod:`gear_casadi.storage`), so after a kill the
    manifest lists exactly the branches whose files are complete.  The manifest holds
    ``format`` (:data:`BRANCHES_FORMAT`), ``complete`` (False until :meth:`finish`),
    ``branches`` (one record per CSV with its ``file``, ``bytes``, ``sha256`` and
    ``points``, which :func:`load_branch` checks), ``versions`` and the caller's metadata.

    A directory that holds an earlier run keeps it until this run writes its first file:
    then every ``<stem>_<k>.csv`` (and leftover temporary file) of the earlier run is
    removed, so no stale branch lies around or is listed.  Other files are left alone.
    """

    def __init__(self, directory: str | Path, *, metadata: Mapping[str, Any] | None = None, stem: str = "branch"):
        """Takes the directory (created at the first write), metadata merged into the manifest
        and the file stem.  Writes nothing yet."""
        self.directory = Path(directory)
        self.stem = stem
        self.metadata = dict(metadata or {})
        self.records: list[dict[str, Any]] = []
        self.paths: list[Path] = []
        self._started = False

    @property
    def manifest(self) -> Path:
        return self.directory / f"{self.stem}.json"

    def _start(self) -> None:
        if self._started:
            return
        self.directory.mkdir(parents=True, exist_ok=True)
        stale = re.compile(rf"{re.escape(self.stem)}_\d+\.csv")
        for p in self.directory.iterdir():
            if stale.fullmatch(p.name) and p.is_file():
                p.unlink()
        remove_leftovers(self.directory, lambda name: bool(stale.fullmatch(name)) or name == self.manifest.name)
        self._started = True

    def _write_manifest(self, complete: bool) -> dict:
        meta = {"format": BRANCHES_FORMAT, "complete": complete, "branches": self.records, "versions": versions()}
        # the caller's metadata may replace "versions" (as before) but not what the writer vouches for
        meta.update({k: v for k, v in self.metadata.items() if k not in ("format", "complete", "branches")})
        return atomic_write_json(self.manifest, jsonable(meta))

    def add(self, branch: Branch, extra: Mapping[str, Any] | None = None) -> Path:
        """Write one branch (``extra`` entries go into its record, e.g. ``dynamic_factor``).

        Returns the CSV path.  Raises OSError when the directory cannot be written.
        """
        data = _csv_bytes(branch)
        # a Ctrl-C between the file and the manifest that lists it would orphan the file
        with deferred():
            self._start()
            path = self.directory / f"{self.stem}_{len(self.records)}.csv"
            digest = atomic_write_bytes(path, data)
            rec = {**_branch_record(branch, path.name), **digest, "points": len(branch)}
            if extra:
                rec.update(extra)
            self.records.append(rec)
            self.paths.append(path)
            self._write_manifest(False)
        return path

    def finish(self, **metadata) -> dict:
        """Write the manifest with ``complete`` True and ``metadata`` merged in (e.g. ``success``).

        Returns the manifest's ``{"bytes", "sha256"}`` (:func:`gear_casadi.storage.digest_of`).
        """
        self._start()
        self.metadata.update(metadata)
        return self._write_manifest(True)


def save_branches(branches: Iterable[Branch], directory: str | Path, *, metadata: dict | None = None,
                  stem: str = "branch", extra: Sequence[Mapping[str, Any]] | None = None) -> list[Path]:
    """Write ``<stem>_<k>.csv`` per branch and ``<stem>.json`` with metadata and special points.

    Takes the branches, the directory (created if missing), ``metadata`` merged into the
    JSON document, the file stem and ``extra``: one mapping per branch whose entries are
    added to that branch's JSON record (e.g. ``dynamic_factor``).  Every record also holds
    ``coordinates`` and, per coordinate, ``rms`` and ``mean`` over the branch points, and
    the file's ``bytes``, ``sha256`` and ``points`` (see :class:`BranchWriter`, which this
    uses: files are written atomically and earlier ``<stem>_<k>.csv`` files removed).
    Returns the written paths; :func:`load_branch` reads a branch back.  Raises
    ParameterError when ``extra`` does not have one entry per branch.
    """
    branches = list(branches)
    if extra is not None and len(extra) != len(branches):
        raise ParameterError(f"extra: expected one mapping per branch ({len(branches)}), got {len(extra)}")
    writer = BranchWriter(directory, metadata=metadata, stem=stem)
    for k, br in enumerate(branches):
        writer.add(br, None if extra is None else extra[k])
    writer.finish()
    return [*writer.paths, writer.manifest]


def jsonable(x):
    """numpy arrays and scalars, complex numbers and paths as plain JSON types; NaN/inf become null."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, (complex, np.complexfloating)):
        return [jsonable(x.real), jsonable(x.imag)]
    if isinstance(x, Path):
        return str(x)
    return x


def load_branch(csv_path: str | Path, record: dict) -> Branch:
    """Read one branch back from its CSV and its JSON record (see :func:`save_branches`).

    Files written before ``end`` was recorded get it from their message; before an unknown
    stability was written as empty ``stable`` cells, a branch traced with ``stability_method``
    "none" gets ``stable`` None.

    The CSV is checked against the record before it is used: its size and SHA-256 (records
    written since they were stored), its number of rows (``points``, or the length of the
    record's ``mesh_frequency`` in older files), that every row is complete and numeric, and
    that its mesh frequencies are the record's.  Raises DamagedFileError (naming the file and
    what differs) when any of that fails or the file is missing; KeyError or TypeError for a
    record that lacks its fields.
    """
    header, data = _read_checked_csv(csv_path, record)
    col = {h: data[:, i] for i, h in enumerate(header)}
    names = tuple(record["coordinate_names"])
    R = record["harmonics"]
    n = data.shape[0]
    coeffs = np.zeros((n, len(names), 2 * R + 1))
    for i, nm in enumerate(names):
        coeffs[:, i, 0] = col[f"c_{nm}_0"]
        for r in range(1, R + 1):
            coeffs[:, i, 2 * r - 1] = col[f"c_{nm}_a{r}"]
            coeffs[:, i, 2 * r] = col[f"c_{nm}_b{r}"]
    k = 0
    mult = []
    while f"multiplier_{k}_re" in col:
        mult.append(col[f"multiplier_{k}_re"] + 1j * col[f"multiplier_{k}_im"])
        k += 1
    sps = tuple(_special_point_from_record(p) for p in record["special_points"])
    unknown = np.isnan(col["stable"]).all() or record.get("stability_method") == "none"
    stable = None if unknown else col["stable"].astype(bool)
    return Branch(
        period_multiple=record["period_multiple"], harmonics=R, samples=record["samples"],
        excitation_period=record["excitation_period"], parameter=record["parameter"],
        parameter_values=col["parameter"], mesh_frequency=col["mesh_frequency"], coefficients=coeffs,
        residual_norm=col["residual_norm"], multipliers=np.array(mult).T if mult else np.zeros((n, 0)),
        stable=stable, arclength=col["arclength"], special_points=sps,
        success=record["success"], message=record["message"],
        end=record["end"] if "end" in record else _end_from_message(record["message"]),
        stability_method=record["stability_method"],
        coordinate_names=names, elapsed=record.get("elapsed_seconds", 0.0), origin=record.get("origin", ""),
        accuracy=record.get("accuracy"),
        point_harmonics=col["harmonics"].astype(int) if "harmonics" in col else None,
        start_method=record.get("start_method", ""),
    )


def _special_point_from_record(p: Mapping[str, Any]) -> SpecialPoint:
    """A SpecialPoint from its ``branch.json`` entry (records without certification: not certified)."""
    ex = p.get("exact_multiplier")
    state = p.get("exact_state")
    return SpecialPoint(
        kind=p["type"], index=p["index"], parameter=p["parameter"], mesh_frequency=p["mesh_frequency"],
        coefficients=np.array(p["coefficients"]), state=np.array(p["state"]),
        multiplier=complex(*p["multiplier"]), eigenvector=None, cross_check=p["cross_check"],
        period_multiple=p["period_multiple"],
        certified_parameter=p.get("certified_parameter"), certified_mesh_frequency=p.get("certified_mesh_frequency"),
        certified_kind=p.get("certified_type"),
        exact_multiplier=None if ex is None else complex(*ex),
        exact_state=None if state is None else np.array(state, dtype=float),
        distance=p.get("distance"), certification=p.get("certification"),
        certification_message=p.get("certification_message", ""),
    )


def _read_checked_csv(csv_path: str | Path, record: Mapping[str, Any]) -> tuple[list[str], np.ndarray]:
    """The header and the (rows, columns) numbers of a branch CSV, checked against its record.

    See :func:`load_branch` for the checks; raises DamagedFileError naming the file.
    """
    path = Path(csv_path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise DamagedFileError(path, "missing (listed in the manifest)") from None
    if "bytes" in record and len(raw) != record["bytes"]:
        raise DamagedFileError(path, f"has {len(raw)} bytes, the manifest says {record['bytes']}")
    if "sha256" in record and digest_of(raw)["sha256"] != record["sha256"]:
        raise DamagedFileError(path, "its SHA-256 differs from the manifest's (the file was altered)")
    try:
        rows = list(csv.reader(io.StringIO(raw.decode("utf-8"), newline="")))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise DamagedFileError(path, f"not a CSV text file ({type(exc).__name__})") from None
    if not rows:
        raise DamagedFileError(path, "empty; expected a header and one row per branch point")
    header = rows[0]
    names = list(record["coordinate_names"])
    needed = ["parameter", "mesh_frequency", "stable", "residual_norm", "arclength"]
    needed += [f"c_{nm}_{part}" for nm in names for part in
               ["0", *(f"{ab}{r}" for r in range(1, int(record["harmonics"]) + 1) for ab in "ab")]]
    missing = [h for h in needed if h not in header]
    if missing:
        raise DamagedFileError(path, f"lacks the column(s) {', '.join(missing[:4])}"
                                     f"{' ...' if len(missing) > 4 else ''}")
    points = record.get("points", len(record["mesh_frequency"]) if "mesh_frequency" in record else None)
    if points is not None and len(rows) - 1 != points:
        raise DamagedFileError(path, f"has {len(rows) - 1} rows, the manifest says {points} branch points")
    data = np.empty((len(rows) - 1, len(header)))
    for i, r in enumerate(rows[1:]):
        if len(r) != len(header):
            raise DamagedFileError(path, f"row {i + 2} has {len(r)} fields, expected {len(header)}")
        try:
            data[i] = [float(x) if x != "" else np.nan for x in r]
        except ValueError:
            raise DamagedFileError(path, f"row {i + 2} holds a field that is not a number") from None
    if "mesh_frequency" in record:
        stored = np.array([np.nan if x is None else x for x in record["mesh_frequency"]], dtype=float)
        lam = data[:, header.index("mesh_frequency")]
        if stored.shape != lam.shape or not np.allclose(lam, stored, rtol=1e-12, atol=0.0, equal_nan=True):
            raise DamagedFileError(path, "its mesh frequencies differ from the manifest's")
    return header, data
