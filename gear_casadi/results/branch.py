"""Branch results and their storage (CSV columns plus JSON metadata; never pickle).

A :class:`Branch` holds a traced branch column by column -- parameter,
mesh frequency, Fourier coefficients, residual, Floquet multipliers,
stability -- plus its :class:`SpecialPoint` s, with accessors in the manner of
BifurcationKit's ``ContResult``.
"""

from __future__ import annotations

import csv
import json
import platform
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..errors import ParameterError
from ..periodic import fourier
from .._version import __version__
from ..periodic.harmonic_balance import PeriodicOrbit

__all__ = ["Branch", "SpecialPoint", "jsonable", "load_branch", "save_branches", "versions"]

SPECIAL_KINDS = ("fold", "period-doubling", "neimark-sacker", "branch-point")


@dataclass(frozen=True)
class SpecialPoint:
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

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": self.kind,
            "index": self.index,
            "parameter": self.parameter,
            "mesh_frequency": self.mesh_frequency,
            "period_multiple": self.period_multiple,
            "multiplier": [self.multiplier.real, self.multiplier.imag],
            "multiplier_modulus": abs(self.multiplier),
            "cross_check": self.cross_check,
            "state": self.state.tolist(),
            "coefficients": self.coefficients.tolist(),
        }


@dataclass(frozen=True)
class Branch:
    """A continuation branch, column by column (n points).

    Arrays: ``parameter_values (n,)``, ``mesh_frequency (n,)``,
    ``coefficients (n, N, 2R+1)``, ``residual_norm (n,)``, ``multipliers (n, 2N)``
    (complex, sorted by modulus, NaN when stability was not computed),
    ``stable (n,)``, ``arclength (n,)``.  Derived: ``rms`` (Eq. 14a, mean
    excluded, sqrt(2) x statistical), ``mean``, ``amplitudes`` (Eq. 14b).
    ``coordinate_names`` has one name per coordinate (N of them); left empty it
    becomes p1, ..., pN.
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
    stable: np.ndarray
    arclength: np.ndarray
    special_points: tuple[SpecialPoint, ...]
    success: bool
    message: str
    stability_method: str = "product"
    coordinate_names: tuple[str, ...] = ()
    elapsed: float = 0.0
    origin: str = ""

    def __post_init__(self):
        n_dof = int(np.shape(self.coefficients)[1]) if np.ndim(self.coefficients) == 3 else None
        names = tuple(self.coordinate_names)
        if not names and n_dof is not None:
            names = tuple(f"p{i + 1}" for i in range(n_dof))
        if n_dof is not None and len(names) != n_dof:
            raise ParameterError(f"coordinate_names: expected {n_dof} names (one per coordinate of the "
                                 f"coefficients), got {len(names)}: {list(names)}")
        object.__setattr__(self, "coordinate_names", names)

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
                     multipliers=self.multipliers[::-1], stable=self.stable[::-1], arclength=arc, special_points=sp)

    def stability_intervals(self, stable: bool = False) -> list[tuple[float, float]]:
        """Parameter intervals where the branch is (un)stable, as (start, end) along the branch.

        Ends are the located special points where stability changes (to 1e-4),
        or the first/last branch point of the run where none was located.
        """
        changes = {p.index: p.parameter for p in self.special_points}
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
        ``rms_<name>`` and ``mean_<name>`` (the keys of the first releases).
        """
        names = self.coordinate_names
        d: dict[str, Any] = {
            "period_multiple": self.period_multiple,
            "harmonics": self.harmonics,
            "samples": self.samples,
            "parameter": self.parameter,
            "success": self.success,
            "message": self.message,
            "origin": self.origin,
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
        d["stable"] = [bool(s) for s in self.stable]
        d["max_multiplier"] = [None if not np.isfinite(x) else float(x) for x in self.max_multiplier]
        d["special_points"] = [
            {k: v for k, v in p.to_dict().items() if k not in ("coefficients", "state")} for p in self.special_points
        ]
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
    cols["stable"] = branch.stable.astype(int)
    cols["max_multiplier"] = branch.max_multiplier
    cols["residual_norm"] = branch.residual_norm
    cols["arclength"] = branch.arclength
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


def save_branches(branches: Iterable[Branch], directory: str | Path, *, metadata: dict | None = None,
                  stem: str = "branch", extra: Sequence[Mapping[str, Any]] | None = None) -> list[Path]:
    """Write ``<stem>_<k>.csv`` per branch and ``<stem>.json`` with metadata and special points.

    Takes the branches, the directory (created if missing), ``metadata`` merged into the
    JSON document, the file stem and ``extra``: one mapping per branch whose entries are
    added to that branch's JSON record (e.g. ``dynamic_factor``).  Every record also holds
    ``coordinates`` and, per coordinate, ``rms`` and ``mean`` over the branch points.
    Returns the written paths; :func:`load_branch` reads a branch back.  Raises
    ParameterError when ``extra`` does not have one entry per branch.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    branches = list(branches)
    if extra is not None and len(extra) != len(branches):
        raise ParameterError(f"extra: expected one mapping per branch ({len(branches)}), got {len(extra)}")
    written, records = [], []
    for k, br in enumerate(branches):
        path = d / f"{stem}_{k}.csv"
        cols = _columns(br)
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(list(cols))
            for row in zip(*cols.values()):
                w.writerow([repr(float(x)) for x in row])
        written.append(path)
        rec = {
            "file": path.name, "period_multiple": br.period_multiple, "harmonics": br.harmonics,
            "samples": br.samples, "excitation_period": br.excitation_period, "parameter": br.parameter,
            "success": br.success, "message": br.message, "origin": br.origin,
            "stability_method": br.stability_method, "coordinate_names": list(br.coordinate_names),
            "elapsed_seconds": br.elapsed,
            "special_points": [p.to_dict() for p in br.special_points],
            "coordinates": list(br.coordinate_names),
            "mesh_frequency": br.mesh_frequency.tolist(),
            "rms": br.rms.T.tolist(),
            "mean": br.mean.T.tolist(),
        }
        if extra is not None:
            rec.update(extra[k])
        records.append(rec)
    meta = {"branches": records, "versions": versions()}
    if metadata:
        meta.update(metadata)
    jpath = d / f"{stem}.json"
    with open(jpath, "w") as fh:
        json.dump(jsonable(meta), fh, indent=1)
    written.append(jpath)
    return written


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
    """Read one branch back from its CSV and its JSON record (see :func:`save_branches`)."""
    with open(csv_path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, data = rows[0], np.array([[float(x) for x in r] for r in rows[1:]])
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
    sps = tuple(
        SpecialPoint(kind=p["type"], index=p["index"], parameter=p["parameter"], mesh_frequency=p["mesh_frequency"],
                     coefficients=np.array(p["coefficients"]), state=np.array(p["state"]),
                     multiplier=complex(*p["multiplier"]), eigenvector=None, cross_check=p["cross_check"],
                     period_multiple=p["period_multiple"])
        for p in record["special_points"]
    )
    return Branch(
        period_multiple=record["period_multiple"], harmonics=R, samples=record["samples"],
        excitation_period=record["excitation_period"], parameter=record["parameter"],
        parameter_values=col["parameter"], mesh_frequency=col["mesh_frequency"], coefficients=coeffs,
        residual_norm=col["residual_norm"], multipliers=np.array(mult).T if mult else np.zeros((n, 0)),
        stable=col["stable"].astype(bool), arclength=col["arclength"], special_points=sps,
        success=record["success"], message=record["message"], stability_method=record["stability_method"],
        coordinate_names=names, elapsed=record.get("elapsed_seconds", 0.0), origin=record.get("origin", ""),
    )
