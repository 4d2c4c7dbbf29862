"""The data behind the paper's Figs. 3-21: summaries (JSON-ready) and the files written next to each PNG.

Every figure writes ``<out_dir>/figure_NN/`` with CSV or NPZ files plus JSON (the model, the
settings, the versions and a summary; nothing is pickled).
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np

from ..results import Branch, jsonable as to_jsonable, save_branches, versions
from .base import FigureResult, resolution
from .computations import (
    ISLAND_MESH_FREQUENCY,
    FigureContext,
    HBStudy,
    NIPoints,
    OrbitStudy,
    SweepStudy,
    branches_holding,
    model_meta,
)

__all__ = [
    "amplitude_peaks",
    "figure_paths",
    "finish",
    "hb_summary",
    "orbit_summary",
    "transitions",
    "write_hb_data",
    "write_ni_points",
    "write_orbit",
    "write_sweep",
]


def figure_paths(out_dir, number: int) -> tuple[Path, Path]:
    """The PNG path of figure ``number`` and its data folder (created)."""
    out = Path(out_dir)
    data = out / f"figure_{number:02d}"
    data.mkdir(parents=True, exist_ok=True)
    return out / f"figure_{number:02d}.png", data


def _write_summary(data_dir: Path, ctx: FigureContext, number: int, fast: bool, summary: dict) -> Path:
    path = data_dir / "summary.json"
    doc = {"figure": number, "model": model_meta(ctx), "resolution": resolution(fast).as_dict(),
           "versions": versions(), "summary": summary}
    path.write_text(json.dumps(to_jsonable(doc), indent=1))
    return path


def finish(number, png, data_paths, ctx, fast, summary, t0) -> FigureResult:
    """Write ``summary.json`` next to the data and return the FigureResult (wall time from ``t0``)."""
    summary = to_jsonable(summary)
    js = _write_summary(png.parent / f"figure_{number:02d}", ctx, number, fast, summary)
    return FigureResult(number, png, tuple(data_paths) + (js,), summary, time.perf_counter() - t0)


def _branch_record(br: Branch) -> dict:
    lam = br.mesh_frequency
    known = br.multipliers.size and bool(np.all(np.isfinite(br.max_multiplier)))
    return {
        "period_multiple": br.period_multiple, "harmonics": br.harmonics, "points": len(br),
        "mesh_frequency_range": [float(lam.min()), float(lam.max())], "origin": br.origin, "message": br.message,
        "unstable_intervals": br.stability_intervals(stable=False) if known else None,
        "stable_intervals": br.stability_intervals(stable=True) if known else None,
        "special_points": [_special_record(p) for p in br.special_points],
    }


def _special_record(p) -> dict:
    """A special point in a figure summary: the HB location and, when certified, the exact one."""
    rec = {"type": p.kind, "mesh_frequency": float(p.mesh_frequency), "multiplier_modulus": float(abs(p.multiplier)),
           "certification": p.certification}
    if p.certified:
        rec.update(certified_type=p.certified_kind, certified_mesh_frequency=float(p.certified_mesh_frequency),
                   exact_multiplier=[p.exact_multiplier.real, p.exact_multiplier.imag], distance=float(p.distance))
    elif p.certification == "failed":
        rec["certification_message"] = p.certification_message
    return rec


def hb_summary(hb: HBStudy) -> dict:
    """The branches of the HB study (ranges, stability, special points), the harmonics and the messages."""
    return {"branches": [_branch_record(b) for b in hb.branches], "harmonics_1T": hb.harmonics,
            "hb_seconds": hb.seconds, "messages": list(hb.messages)}


def write_hb_data(hb: HBStudy, data_dir: Path, ctx: FigureContext, fast: bool) -> list[Path]:
    """Save the HB branches into ``data_dir`` (CSV per branch plus an index); returns the paths."""
    meta = {"model": model_meta(ctx), "resolution": resolution(fast).as_dict(),
            "how": "1T from Lambda = 4.5 down to 0.5 with switching at period-doublings (2T); 3T island from "
                   f"a coexistence-search orbit at Lambda = {ISLAND_MESH_FREQUENCY}"}
    return save_branches(hb.branches, data_dir, metadata=meta, stem="branch")


def amplitude_peaks(hb: HBStudy, coordinate: int) -> dict:
    """Largest A_{1/3}, A_{1/2}, A_1 of p_{coordinate + 1} per period: ``{"1/3 3T": {"mesh_frequency", "amplitude"}}``."""
    peaks = {}
    for num, den in ((1, 3), (1, 2), (1, 1)):
        order = num / den
        for b in branches_holding(hb.branches, order):
            r = int(round(order * b.period_multiple))
            a = b.amplitudes[:, coordinate, r - 1]
            j = int(np.argmax(a))
            key = f"{num}/{den} {b.period_multiple}T"
            if key not in peaks or a[j] > peaks[key][1]:
                peaks[key] = (float(b.mesh_frequency[j]), float(a[j]))
    return {k: {"mesh_frequency": v[0], "amplitude": v[1]} for k, v in peaks.items()}


def transitions(r) -> list[dict]:
    """Runs of equal motion type along the sweep (Lambda range, type)."""
    out = []
    labels = r.labels()
    start = 0
    for k in range(1, len(labels) + 1):
        if k == len(labels) or labels[k] != labels[start]:
            out.append({"type": labels[start], "from": float(r.mesh_frequency[start]),
                        "to": float(r.mesh_frequency[k - 1]), "steps": k - start})
            start = k
    return out


def write_sweep(study: SweepStudy, data_dir: Path) -> list[Path]:
    """Save a sweep as ``sweep.npz`` and ``sweep.json``; returns the paths."""
    r = study.result
    npz = data_dir / "sweep.npz"
    # the file keeps its integer column, 0 where no period was found (as the format says)
    np.savez_compressed(npz, mesh_frequency=r.mesh_frequency,
                        period_multiple=np.nan_to_num(r.period_multiple, nan=0.0).astype(int),
                        lyapunov=r.lyapunov, mismatch=r.mismatch, poincare=r.poincare, final_state=r.final_state)
    js = data_dir / "sweep.json"
    js.write_text(json.dumps(to_jsonable({
        "format": "gear_casadi.figure_sweep/1", "arrays": "sweep.npz (mesh_frequency, period_multiple (0 = none), "
        "lyapunov (per unit time), mismatch, poincare (n_lambda, record, n_state), final_state)",
        "state_names": list(r.state_names), "options": dict(r.options), "initial_state": study.initial_state,
        "start": study.start_note, "prerun": study.prerun, "seconds": r.seconds}), indent=1))
    return [npz, js]


def write_ni_points(ni: NIPoints, path: Path) -> Path:
    """Write the NI points as CSV (empty cells where there is no period); returns the path."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["mesh_frequency", "source", "branch", "hb_period_multiple", "ni_period_multiple",
                    "rms_p1", "rms_p2", "mean_p1", "mean_p2", "hb_rms_p1", "hb_rms_p2", "hb_mean_p1",
                    "hb_mean_p2", "matched"])
        def period(m):  # an empty cell where there is no period
            return "" if np.isnan(m) else int(m)

        for k in range(len(ni.mesh_frequency)):
            w.writerow([repr(float(ni.mesh_frequency[k])), ni.source[k], int(ni.branch[k]),
                        period(ni.hb_period[k]), period(ni.period_multiple[k]),
                        *[repr(float(v)) for v in ni.rms[k]], *[repr(float(v)) for v in ni.mean[k]],
                        *[repr(float(v)) for v in ni.hb_rms[k]], *[repr(float(v)) for v in ni.hb_mean[k]],
                        int(ni.matched[k])])
    return path


def write_orbit(o: OrbitStudy, data_dir: Path, stem: str = "orbit") -> list[Path]:
    """Save an orbit as ``<stem>.npz`` and ``<stem>.json``; returns the paths."""
    sim, ly = o.simulation, o.lyapunov
    npz = data_dir / f"{stem}.npz"
    np.savez_compressed(npz, t=sim.t, tau=sim.tau, x=sim.x, poincare=sim.poincare, orders=sim.orders,
                        amplitudes=sim.amplitudes, coefficients=sim.coefficients, lyapunov_history=ly.history)
    js = data_dir / f"{stem}.json"
    doc = {"format": "gear_casadi.figure_orbit/1",
           "arrays": f"{stem}.npz (t, tau, x (samples, n_state), poincare, orders, amplitudes, coefficients, "
                     "lyapunov_history)",
           "simulation": {k: v for k, v in sim.to_dict().items()
                          if k not in ("poincare", "coefficients", "amplitudes", "orders")},
           "lyapunov": {"exponent": ly.exponent, "per_mesh_period": ly.per_mesh_period, "periods": ly.periods,
                        "transient": ly.transient, "method": ly.method},
           "sweep": o.sweep_name, "sweep_mesh_frequency": o.sweep_mesh_frequency}
    if o.lyapunov_cvodes is not None:
        doc["lyapunov_cvodes"] = {"exponent": o.lyapunov_cvodes.exponent, "periods": o.lyapunov_cvodes.periods}
    js.write_text(json.dumps(to_jsonable(doc), indent=1))
    return [npz, js]


def orbit_summary(o: OrbitStudy, paper: str) -> dict:
    """The summary of an orbit figure: period, motion found against the paper's, exponent, r.m.s."""
    sim = o.simulation
    return {"mesh_frequency": o.mesh_frequency, "sweep": o.sweep_name,
            "started_from_sweep_step": o.sweep_mesh_frequency, "period_multiple": sim.period_multiple,
            "period_mismatch": sim.period_mismatch, "type": o.kind, "paper": paper, "agrees": o.kind == paper,
            "lyapunov": o.lyapunov.exponent, "lyapunov_per_mesh_period": o.lyapunov.per_mesh_period,
            "lyapunov_periods": o.lyapunov.periods, "rms": sim.rms, "mean": sim.mean,
            "poincare_points_distinct": int(sim.period_multiple) if sim.period_multiple else None,
            "simulation_success": sim.success}
