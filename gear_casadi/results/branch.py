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
from typing import Any, Iterable

import numpy as np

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
    coordinate_names: tuple[str, ...] = ("p1", "p2")
    elapsed: float = 0.0
    origin: str = ""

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
        """JSON-ready columns (the `hbm --json` branch record)."""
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
                  stem: str = "branch") -> list[Path]:
    """Write ``<stem>_<k>.csv`` per branch and ``<stem>.json`` with metadata and special points.

    Returns the written paths; :func:`load_branch` reads a branch back.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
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
        }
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
