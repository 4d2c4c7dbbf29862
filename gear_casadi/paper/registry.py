"""The paper's Figs. 3-24 by number: one function per figure, each computing, drawing and writing.

Every ``figure_N(*, fast=False, out_dir="out/figures", model=BASELINE)``
computes what the figure shows (:mod:`gear_casadi.paper.computations`), draws
it (:mod:`gear_casadi.paper.figures`), writes ``<out_dir>/figure_NN.png`` and
the data behind it into ``<out_dir>/figure_NN/`` (:mod:`gear_casadi.paper.records`)
and returns a :class:`~gear_casadi.paper.base.FigureResult`.  ``fast=True`` runs
at reduced resolution (fewer harmonics, coarser sweeps, shorter transients) for
continuous integration; the default is full resolution.

Figures 22-24 (parameter studies, Sec. 4.3) are drawn by
:mod:`gear_casadi.paper.study_figures` and registered in :data:`FIGURES` with
the others; they write ``figure_NN.png``, ``figure_NN.json`` and the study in
``figure_NN_data/`` instead of ``figure_NN/``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import ParameterError
from .base import BASELINE, DEFAULT_OUT, DISK_INERTIA, FigureResult
from .computations import (
    LAMBDA_RANGE,
    ORBIT_FIGURES,
    SWEEPS,
    bifurcation_sweep,
    context,
    harmonic_balance_study,
    is_baseline,
    model_meta,
    ni_points,
    orbit_study,
)
from .figures import draw_amplitudes, draw_bifurcation, draw_orbit, draw_response, new_figure, orbit_title, save_png
from .records import (
    amplitude_peaks,
    figure_paths,
    finish,
    hb_summary,
    orbit_summary,
    transitions,
    write_hb_data,
    write_ni_points,
    write_orbit,
    write_sweep,
)
from .study_figures import STUDY_FIGURES

__all__ = ["FIGURES", "available_figures", "figure"] + [f"figure_{n}" for n in range(3, 25)]


# ---------------------------------------------------------------------------
# Figs. 3-7: frequency responses

def _response_figure(number: int, quantity: str, *, fast, out_dir, model, xlim=None) -> FigureResult:
    t0 = time.perf_counter()
    ctx = context(model)
    hb = harmonic_balance_study(ctx.model, fast=fast)
    ni = ni_points(ctx.model, fast=fast)
    png, data_dir = figure_paths(out_dir, number)
    fig = new_figure((7.5, 8.0))
    off_scale = draw_response(fig, hb, ni, number=number, quantity=quantity, xlim=xlim)
    save_png(fig, png)
    paths = write_hb_data(hb, data_dir, ctx, fast)
    paths.append(write_ni_points(ni, data_dir / "ni_points.csv"))
    xl = xlim or LAMBDA_RANGE
    summary = {**hb_summary(hb), "quantity": quantity, "mesh_frequency_range": list(xl),
               "ni": {**ni.agreement(), "points": len(ni.mesh_frequency), "seconds": ni.seconds,
                      "off_scale": off_scale}}
    return finish(number, png, paths, ctx, fast, summary, t0)


def _amplitude_figure(number: int, coordinate: int, *, fast, out_dir, model) -> FigureResult:
    t0 = time.perf_counter()
    ctx = context(model)
    hb = harmonic_balance_study(ctx.model, fast=fast)
    png, data_dir = figure_paths(out_dir, number)
    fig = new_figure((7.5, 10.0))
    draw_amplitudes(fig, hb, number=number, coordinate=coordinate)
    save_png(fig, png)
    paths = write_hb_data(hb, data_dir, ctx, fast)
    summary = {**hb_summary(hb), "coordinate": f"p{coordinate + 1}",
               "peak_amplitudes": amplitude_peaks(hb, coordinate)}
    return finish(number, png, paths, ctx, fast, summary, t0)


# ---------------------------------------------------------------------------
# Figs. 8, 12, 17: bifurcation diagrams

def _bifurcation_figure(number: int, name: str, *, fast, out_dir, model) -> FigureResult:
    t0 = time.perf_counter()
    ctx = context(model)
    study = bifurcation_sweep(name, ctx.model, fast=fast)
    r = study.result
    png, data_dir = figure_paths(out_dir, number)
    marks = [(n, lam, kind) for n, (sw, lam, kind) in ORBIT_FIGURES.items() if sw == name]
    fig = new_figure((8.0, 7.0))
    draw_bifurcation(fig, study, marks=marks, caption=SWEEPS[name][3])
    save_png(fig, png)
    paths = write_sweep(study, data_dir)
    lo, hi = float(r.mesh_frequency.min()), float(r.mesh_frequency.max())
    summary = {"sweep": name, "start": study.start_note, "initial_state": study.initial_state,
               "mesh_frequency_range": [lo, hi], "steps": len(r.mesh_frequency), "sweep_seconds": r.seconds,
               "runs": transitions(r),
               "at": {str(lam): {"type": r.labels()[r.at(lam)],
                                 "grid_mesh_frequency": float(r.mesh_frequency[r.at(lam)]),
                                 "lyapunov": float(r.lyapunov[r.at(lam)])} for _, lam, _ in marks}}
    return finish(number, png, paths, ctx, fast, summary, t0)


# ---------------------------------------------------------------------------
# Figs. 9-11, 13-16, 18-21: orbits

def _orbit_png(o, title: str, system, png: Path) -> None:
    fig = new_figure((10.0, 7.5))
    draw_orbit(fig, o, title, system)
    save_png(fig, png, dpi=100)


def _orbit_figure(number: int, *, fast, out_dir, model) -> FigureResult:
    t0 = time.perf_counter()
    name, lam, paper = ORBIT_FIGURES[number]
    ctx = context(model)
    o = orbit_study(name, lam, ctx.model, fast=fast)
    png, data_dir = figure_paths(out_dir, number)
    _orbit_png(o, orbit_title(number, o, paper), ctx.system, png)
    paths = write_orbit(o, data_dir)
    summary = orbit_summary(o, paper)
    if number == 11 and is_baseline(ctx):
        summary["disk_inertia"], extra = _disk_inertia_companion(fast, png)
        paths += extra
    return finish(number, png, paths, ctx, fast, summary, t0)


def _disk_inertia_companion(fast: bool, png: Path) -> tuple[dict, list[Path]]:
    """Fig. 11 under the disk-inertia reading (docs/model.md): its slightly different inertias and omega_c
    move the periodic windows of the Fig. 8 sweep by a few 0.01 in Lambda."""
    if not DISK_INERTIA.is_file():
        return {"skipped": f"{DISK_INERTIA} not found"}, []
    ctx = context(DISK_INERTIA)
    o = orbit_study("fig8", 2.35, ctx.model, fast=fast)
    companion = png.with_name(png.stem + "_disk_inertia.png")
    _orbit_png(o, orbit_title(11, o, "chaotic", model_name="disk-inertia reading"), ctx.system, companion)
    data_dir = png.parent / png.stem
    paths = [companion] + write_orbit(o, data_dir, stem="orbit_disk_inertia")
    return {**orbit_summary(o, "chaotic"), "model": model_meta(ctx), "png": str(companion)}, paths


# ---------------------------------------------------------------------------
# the table

def _figure_function(n: int, doc: str, draw: Callable[..., FigureResult]) -> Callable[..., FigureResult]:
    """The public ``figure_N(*, fast=False, out_dir=DEFAULT_OUT, model=BASELINE)`` drawing with ``draw``."""

    def fn(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE) -> FigureResult:
        return draw(fast=fast, out_dir=out_dir, model=model)

    fn.__name__ = fn.__qualname__ = f"figure_{n}"
    fn.__module__ = __name__
    fn.__doc__ = doc
    return fn


def _response(n, quantity, xlim=None):
    return lambda **kw: _response_figure(n, quantity, xlim=xlim, **kw)


def _amplitudes(n, coordinate):
    return lambda **kw: _amplitude_figure(n, coordinate, **kw)


def _bifurcation(n, name):
    return lambda **kw: _bifurcation_figure(n, name, **kw)


def _orbit(n):
    sweep_name, lam, paper = ORBIT_FIGURES[n]
    src = {"fig8": "Fig. 8", "fig12": "Fig. 12", "fig17": "Fig. 17"}[sweep_name]
    doc = (f"Fig. {n}: the motion at Lambda = {lam} reached by the {src} sweep (paper: {paper}); "
           "(a) p1 against t/T, (b) spectrum, (c) phase plane, (d) Poincaré map.")
    return doc, lambda **kw: _orbit_figure(n, **kw)


_SPECS: dict[int, tuple[str, Callable[..., FigureResult]]] = {
    3: ("Fig. 3: r.m.s. (Eq. 14a) of p1 and p2 on the 1T, 2T and 3T HB branches, with NI points.",
        _response(3, "rms")),
    4: ("Fig. 4: mean components of p1 and p2 on the same branches, with NI points.", _response(4, "mean")),
    5: ("Fig. 5: Fig. 3 enlarged to 0.8 <= Lambda <= 2.4.", _response(5, "rms", (0.8, 2.4))),
    6: ("Fig. 6: A_{1/3}, A_{1/2} and A_1 of p1.", _amplitudes(6, 0)),
    7: ("Fig. 7: A_{1/3}, A_{1/2} and A_1 of p2.", _amplitudes(7, 1)),
    8: ("Fig. 8: bifurcation diagram sweeping Lambda down from 4.0 to 2.0.", _bifurcation(8, "fig8")),
    12: ("Fig. 12: bifurcation diagram on the upper 2T branch, 2.05 -> 1.1 (the paper: 2.1 -> 1.1).",
         _bifurcation(12, "fig12")),
    17: ("Fig. 17: bifurcation diagram of the 3T branch from 2.2605 down to 1.1.", _bifurcation(17, "fig17")),
    **{n: _orbit(n) for n in ORBIT_FIGURES},
}

figure_3 = _figure_function(3, *_SPECS[3])
figure_4 = _figure_function(4, *_SPECS[4])
figure_5 = _figure_function(5, *_SPECS[5])
figure_6 = _figure_function(6, *_SPECS[6])
figure_7 = _figure_function(7, *_SPECS[7])
figure_8 = _figure_function(8, *_SPECS[8])
figure_9 = _figure_function(9, *_SPECS[9])
figure_10 = _figure_function(10, *_SPECS[10])
figure_11 = _figure_function(11, *_SPECS[11])
figure_12 = _figure_function(12, *_SPECS[12])
figure_13 = _figure_function(13, *_SPECS[13])
figure_14 = _figure_function(14, *_SPECS[14])
figure_15 = _figure_function(15, *_SPECS[15])
figure_16 = _figure_function(16, *_SPECS[16])
figure_17 = _figure_function(17, *_SPECS[17])
figure_18 = _figure_function(18, *_SPECS[18])
figure_19 = _figure_function(19, *_SPECS[19])
figure_20 = _figure_function(20, *_SPECS[20])
figure_21 = _figure_function(21, *_SPECS[21])
figure_22 = STUDY_FIGURES[22]
figure_23 = STUDY_FIGURES[23]
figure_24 = STUDY_FIGURES[24]

#: Every figure, by the paper's number: 3-21 drawn here, 22-24 by study_figures.
FIGURES: dict[int, Callable[..., FigureResult]] = {
    3: figure_3, 4: figure_4, 5: figure_5, 6: figure_6, 7: figure_7, 8: figure_8, 9: figure_9, 10: figure_10,
    11: figure_11, 12: figure_12, 13: figure_13, 14: figure_14, 15: figure_15, 16: figure_16, 17: figure_17,
    18: figure_18, 19: figure_19, 20: figure_20, 21: figure_21, 22: figure_22, 23: figure_23, 24: figure_24,
}


def available_figures() -> list[int]:
    """The figure numbers :func:`figure` draws (3-24), sorted."""
    return sorted(FIGURES)


def figure(number: int, *, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE) -> FigureResult:
    """Draw the paper's figure ``number`` (3-24); see the module docstring.

    Takes the figure number, ``fast`` (reduced resolution), the output folder and the model (a model
    file path or a GearTrainModel); returns the figure's FigureResult.  Figs. 22-24 run their studies
    with the default executor of :mod:`gear_casadi.paper.study_figures` (2 worker processes).
    Raises ParameterError for a number that is not an integer in 3-24, or for a bad model.
    """
    if isinstance(number, bool) or not isinstance(number, (int, np.integer)):
        raise ParameterError(f"number must be an integer figure number, got {number!r}")
    n = int(number)
    if n not in FIGURES:
        raise ParameterError(f"the paper's figures drawn here are {min(FIGURES)}-{max(FIGURES)}, got {n}")
    return FIGURES[n](fast=fast, out_dir=out_dir, model=model)
