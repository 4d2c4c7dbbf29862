"""Branches of tori on disk: the CSV columns and JSON record of a :class:`TorusBranch`, and reading them back.

A quasi-periodic branch is stored beside the periodic ones, by the same
:class:`~gear_casadi.results.store.BranchWriter` (``<stem>_<k>.csv`` listed in ``<stem>.json``);
its record says ``"kind": "quasi-periodic"``.  The CSV holds one row per branch point:

* ``parameter`` (only when the branch is continued in a model parameter, not in Lambda),
  ``mesh_frequency``, ``base_frequency_1``, ``base_frequency_2`` (in the units of
  ``mesh_frequency``; a torus born at a Neimark-Sacker point has its own frequency second);
* ``rms_<coordinate>`` (Eq. (14a) over the torus), ``mean_<coordinate>``;
* ``stable`` (1, 0, or empty: neutral or not computed), ``lyapunov`` (the deciding exponent: the
  largest, the tangent's excluded on a free torus) and ``lyapunov_error``, then every kept exponent
  ``lyapunov_<j>``; ``residual_norm``, ``arclength``;
* ``dynamic_factor_<mesh>`` where the writer was given them (:meth:`TorusBranch.dynamic_factors`);
* the series: ``c_<coordinate>_0`` (the mean), ``c_<coordinate>_a_<k1>_<k2>`` and
  ``c_<coordinate>_b_<k1>_<k2>`` (cos and sin of k1 theta1 + k2 theta2) in the harmonic set's order.

The record is :meth:`TorusBranch.summary` (kind, base frequencies per point, the harmonic set,
grid, special points, end, success, message, origin, ...) plus the harmonic set's ``pairs``, the
coordinate names and the elapsed time; :func:`load_torus_branch` gives back an equal branch.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..periodic.branch import BranchEnd
from ..periodic.quasi.branch import TorusBranch, TorusSpecialPoint
from ..periodic.quasi.harmonics import HarmonicSet
from ..storage import DamagedFileError, jsonable
from .branch_csv import columns_csv_bytes, read_checked_csv

__all__ = ["QUASI_PERIODIC", "deciding_exponents", "is_torus_record", "load_torus_branch", "torus_columns",
           "torus_csv_bytes", "torus_record"]

#: ``kind`` of the record of a quasi-periodic branch (a periodic one says "periodic").
QUASI_PERIODIC = TorusBranch.kind


def _pair_label(k1: int, k2: int) -> str:
    return f"{k1}_{k2}"


def deciding_exponents(branch: TorusBranch) -> np.ndarray | None:
    """(P,) the exponent that decides each point's stability: the largest, the tangent's excluded on a free torus.

    None when the branch has no exponents.  NaN where a point's exponents were not computed.
    """
    L = branch.lyapunov_exponents
    if L is None:
        return None
    L = np.asarray(L, dtype=float)
    first = 1 if branch.free_frequency and L.shape[1] > 1 else 0
    out = np.full(L.shape[0], np.nan)
    rows = np.isfinite(L[:, first:]).any(axis=1)
    out[rows] = np.nanmax(L[rows, first:], axis=1)
    return out


def torus_columns(branch: TorusBranch, dynamic_factor: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The CSV columns of a torus branch (see the module docstring): name -> one value per point.

    ``dynamic_factor``: ``{mesh name: values per point}`` (None: no such columns).  Raises
    ValueError for a list of factors without one value per point.
    """
    P = len(branch)
    names = branch.coordinate_names or tuple(f"x{i}" for i in range(branch.n_dof))
    cols: dict[str, Any] = {}
    if branch.parameter != "mesh_frequency":
        cols["parameter"] = branch.parameter_values
    cols["mesh_frequency"] = branch.mesh_frequency
    cols["base_frequency_1"] = branch.base_frequencies[:, 0]
    cols["base_frequency_2"] = branch.base_frequencies[:, 1]
    rms, mean = branch.rms, branch.mean
    for i, nm in enumerate(names):
        cols[f"rms_{nm}"] = rms[:, i]
    for i, nm in enumerate(names):
        cols[f"mean_{nm}"] = mean[:, i]
    cols["stable"] = ([None] * P if branch.stable is None
                      else [None if s is None else int(bool(s)) for s in branch.stable])
    deciding = deciding_exponents(branch)
    cols["lyapunov"] = [None] * P if deciding is None else [None if not np.isfinite(x) else x for x in deciding]
    err = branch.lyapunov_error
    cols["lyapunov_error"] = [None] * P if err is None else [None if not np.isfinite(x) else x for x in err]
    if branch.lyapunov_exponents is not None:
        for j in range(branch.lyapunov_exponents.shape[1]):
            cols[f"lyapunov_{j}"] = [None if not np.isfinite(x) else x for x in branch.lyapunov_exponents[:, j]]
    cols["residual_norm"] = branch.residual_norm
    cols["arclength"] = branch.arclength
    for mesh, values in (dynamic_factor or {}).items():
        v = list(values)
        if len(v) != P:
            raise ValueError(f"dynamic_factor[{mesh!r}]: expected {P} values, got {len(v)}")
        cols[f"dynamic_factor_{mesh}"] = [None if x is None or not np.isfinite(x) else x for x in v]
    for i, nm in enumerate(names):
        cols[f"c_{nm}_0"] = branch.coefficients[:, i, 0]
        for m, (k1, k2) in enumerate(branch.harmonic_set.pairs):
            cols[f"c_{nm}_a_{_pair_label(k1, k2)}"] = branch.coefficients[:, i, 1 + 2 * m]
            cols[f"c_{nm}_b_{_pair_label(k1, k2)}"] = branch.coefficients[:, i, 2 + 2 * m]
    return cols


def torus_csv_bytes(branch: TorusBranch, dynamic_factor: Mapping[str, Any] | None = None) -> bytes:
    """The CSV file of a torus branch (:func:`torus_columns`; floats exactly as repr)."""
    return columns_csv_bytes(torus_columns(branch, dynamic_factor))


def torus_record(branch: TorusBranch, name: str) -> dict[str, Any]:
    """The JSON record of a torus branch in the manifest (without the file's size and checksum).

    :meth:`TorusBranch.summary` plus ``file``, the harmonic set's ``pairs``, ``coordinate_names``,
    ``elapsed_seconds`` and ``lyapunov_exponent_count`` (the exponents kept per point).
    """
    rec = {"file": name, **branch.summary()}
    rec["harmonic_set"] = {**rec["harmonic_set"], "pairs": [list(p) for p in branch.harmonic_set.pairs]}
    rec["coordinate_names"] = list(branch.coordinate_names)
    rec["elapsed_seconds"] = float(branch.elapsed)
    rec["lyapunov_exponent_count"] = (None if branch.lyapunov_exponents is None
                                      else int(branch.lyapunov_exponents.shape[1]))
    return jsonable(rec)


def is_torus_record(record: Mapping[str, Any]) -> bool:
    """Whether a branch record of a manifest is a quasi-periodic branch's (``kind``)."""
    return isinstance(record, Mapping) and record.get("kind") == QUASI_PERIODIC


def _harmonic_set(record: Mapping[str, Any], path) -> HarmonicSet:
    hs = record["harmonic_set"]
    hset = HarmonicSet.of(hs["kind"], tuple(int(k) for k in hs["orders"]))
    pairs = hs.get("pairs")
    if pairs is not None and [tuple(p) for p in pairs] != [tuple(p) for p in hset.pairs]:
        raise DamagedFileError(path, f"its {hs['kind']} harmonic set of orders {tuple(hs['orders'])} lists pairs "
                                     "in another order than this release builds")
    return hset


def load_torus_branch(csv_path: str | Path, record: Mapping[str, Any]) -> TorusBranch:
    """Read a quasi-periodic branch back from its CSV and its JSON record (see the module docstring).

    The CSV is checked against the record first (size, SHA-256, rows, columns, mesh frequencies:
    :func:`gear_casadi.results.branch_csv.read_checked_csv`).  Returns a TorusBranch equal to the
    one written.  Raises DamagedFileError naming the file and what is wrong; KeyError or TypeError
    for a record that lacks its fields.
    """
    names = tuple(record["coordinate_names"])
    hset = _harmonic_set(record, csv_path)
    needed = ["mesh_frequency", "base_frequency_1", "base_frequency_2", "stable", "residual_norm", "arclength"]
    labels = [_pair_label(*p) for p in hset.pairs]
    needed += [f"c_{nm}_{part}" for nm in names for part in
               ["0", *(f"{ab}_{lab}" for lab in labels for ab in "ab")]]
    if record["parameter"] != "mesh_frequency":
        needed.append("parameter")
    count = record.get("lyapunov_exponent_count")
    if count:
        needed += ["lyapunov_error", *(f"lyapunov_{j}" for j in range(int(count)))]
    header, data = read_checked_csv(csv_path, record, needed)
    col = {h: data[:, i] for i, h in enumerate(header)}
    P = data.shape[0]
    C = np.zeros((P, len(names), hset.size))
    for i, nm in enumerate(names):
        C[:, i, 0] = col[f"c_{nm}_0"]
        for m, lab in enumerate(labels):
            C[:, i, 1 + 2 * m] = col[f"c_{nm}_a_{lab}"]
            C[:, i, 2 + 2 * m] = col[f"c_{nm}_b_{lab}"]
    exps = err = None
    if count:
        exps = np.column_stack([col[f"lyapunov_{j}"] for j in range(int(count))])
        err = None if record.get("lyapunov_error", []) is None else col["lyapunov_error"].copy()
    stable = None
    if record.get("stable") is not None:
        stable = np.array([None if np.isnan(s) else bool(s) for s in col["stable"]], dtype=object)
    lam = col["mesh_frequency"]
    specials = tuple(TorusSpecialPoint(kind=p["kind"], index=int(p["index"]), value=float(p["value"]),
                                       mesh_frequency=float(p["mesh_frequency"])) for p in record["special_points"])
    return TorusBranch(
        parameter=record["parameter"],
        parameter_values=col["parameter"] if record["parameter"] != "mesh_frequency" else lam.copy(),
        mesh_frequency=lam, base_frequencies=np.column_stack([col["base_frequency_1"], col["base_frequency_2"]]),
        harmonic_set=hset, coefficients=C, residual_norm=col["residual_norm"], arclength=col["arclength"],
        special_points=specials, success=bool(record["success"]), message=record["message"],
        end=BranchEnd(record["end"]), free_frequency=bool(record["free_frequency"]),
        period_multiple=int(record["period_multiple"]), grid=tuple(int(n) for n in record["grid"]),
        lyapunov_exponents=exps, lyapunov_error=err, stable=stable, coordinate_names=names,
        elapsed=float(record.get("elapsed_seconds", 0.0)), origin=record.get("origin", ""),
        accuracy=record.get("accuracy"))
