"""The paper's Figs. 22-24 (Sec. 4.3): families of frequency responses, one parameter varied.

Every ``figure_NN(*, fast=False, out_dir="out/figures", model=BASELINE,
executor="process", workers=2)`` runs a parameter study
(:func:`gear_casadi.studies.study.run_study`) and writes

* ``<out_dir>/figure_NN.png``: panel (a) p1, (b) p2, r.m.s. per Eq. (14a);
* ``<out_dir>/figure_NN_data/``: the study (``study.json`` and one CSV per
  branch and value, readable with :func:`gear_casadi.studies.study.load_study`);
* ``<out_dir>/figure_NN.json``: the quantities compared in
  docs/parameter_studies.md and docs/validation.md,

and returns a :class:`~gear_casadi.paper.base.FigureResult` whose ``summary``
is the content of ``figure_NN.json``.  ``fast=True`` runs at reduced resolution
(fewer harmonics and initial states, coarser steps, no CVODES cross-checks).

======  ==========================================================================
Fig.    what is varied
======  ==========================================================================
22      the input torque T1 = 50, 100, 150 N m (b1 = b2 = 1, Table 1 damping)
23      the damping ratio zeta = 0.075, 0.05, 0.03, 0.02 with b1 = b2 = 1/3
24      the mesh-stiffness amplitude kappa_2^(1) = kappa_2^(2) = 0.42, 0.3, 0.2
======  ==========================================================================

A study in which some value did not complete is drawn from what was computed;
``summary["success"]`` is then False and ``summary["message"]`` names the
values that failed (the scripts and ``gear-casadi figure`` exit with status 1).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import ParameterError
from ..model.modelfile import GearTrainModel, load_model
from ..ni.integration import simulate
from ..periodic.continuation import ContinuationOptions
from ..fourier import evaluate, rms_eq14
from ..model.overrides import apply_overrides
from ..studies.islands import IslandSearch
from ..studies.study import StudyResult, run_study
from .base import BASELINE, DEFAULT_OUT, FigureResult

__all__ = [
    "BACKLASH_23",
    "DAMPING_RATIOS",
    "STIFFNESS_AMPLITUDES",
    "STUDY_FIGURES",
    "TORQUES",
    "figure_22",
    "figure_23",
    "figure_24",
]

#: Fig. 22: the input torques T1 (N m).
TORQUES = (50.0, 100.0, 150.0)
#: Fig. 23: the paper's zeta (c1, c2 of Table 1 scaled by zeta / 0.05), and the backlash b1 = b2 it uses.
DAMPING_RATIOS = (0.075, 0.05, 0.03, 0.02)
BACKLASH_23 = 1 / 3
#: Fig. 24: kappa_2^(1) = kappa_2^(2).
STIFFNESS_AMPLITUDES = (0.42, 0.3, 0.2)
# Lambda ranges drawn by Figs. 23 and 24 (Fig. 22: 1.0-4.2).
_WINDOW_23 = (1.5, 4.1)
_WINDOW_24 = (1.5, 4.2)


# ---------------------------------------------------------------------------
# shared


def _check(fast, model) -> tuple[GearTrainModel | Path, GearTrainModel]:
    """``(what run_study gets, the loaded model)`` for a model file path or a GearTrainModel.

    Raises ParameterError for a ``fast`` that is not a bool, a missing file or a model of another type.
    """
    if not isinstance(fast, (bool, np.bool_)):
        raise ParameterError(f"fast must be True or False, got {fast!r}")
    if isinstance(model, GearTrainModel):
        return model, model
    if isinstance(model, (str, Path)):
        p = Path(model).expanduser()
        if not p.is_file():
            raise ParameterError(f"model must be a model file or a GearTrainModel, got {str(model)!r} (no such file)")
        return p, load_model(p)
    raise ParameterError(f"model must be a model file path or a GearTrainModel, got {type(model).__name__}")


def _two_panels(figsize):
    # A bare Figure (no pyplot): drawing a figure must not switch the caller's backend or keep figures open.
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(2, 1, sharex=True)


def _prepare(fast, model, out_dir) -> tuple[GearTrainModel | Path, GearTrainModel, Path]:
    """:func:`_check` of ``fast`` and ``model``, and the output folder (created)."""
    model, loaded = _check(fast, model)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return model, loaded, out


def _panels(result: StudyResult, figsize, window, *, legend_panel: int = 0, **plot_options):
    """The panels (a) p1 and (b) p2 of a study figure: the study's curves in the Lambda ``window``."""
    from ..plotting.study import plot_study

    fig, axes = _two_panels(figsize)
    for i, ax in enumerate(axes):
        plot_study(result, ax=ax, coordinate=i, legend=(i == legend_panel), legend_loc="upper right", **plot_options)
        ax.set_xlim(*window)
        ax.set_title(f"({'ab'[i]}) $p_{i + 1}$", loc="left", fontsize=10)
    axes[0].set_xlabel("")
    return fig, axes


def _save(fig, out: Path, number: int) -> Path:
    """Lay out ``fig`` and write it as ``figure_NN.png`` in ``out``."""
    fig.tight_layout()
    png = out / f"figure_{number}.png"
    fig.savefig(png, dpi=130)
    return png


def _per_value(result: StudyResult, key: str, branches_key: str, select, describe) -> list[dict]:
    """Per value of the study: the 1T period-doublings and ``describe`` of every branch ``select`` keeps."""
    rows = []
    for value, response in zip(result.values, result.responses):
        rows.append({key: value,
                     "period_doublings_1T": [p.mesh_frequency for b in response.branches
                                             if b.period_multiple == 1 for p in b.period_doublings()],
                     branches_key: [describe(b) for b in response.branches if select(value, b)]})
    return rows


def _study_files(data_dir: Path) -> list[Path]:
    """study.json and the files of every value that study.json records as done (in the order recorded)."""
    study = data_dir / "study.json"
    files = [study]
    for record in json.loads(study.read_text())["done"]:
        d = data_dir / record["directory"]
        index = d / "branch.json"
        files += [d / b["file"] for b in json.loads(index.read_text())["branches"]] + [index]
    return files


def _finish(number: int, out: Path, png: Path, summary: dict, t0: float) -> FigureResult:
    """Write ``figure_NN.json`` and return the FigureResult (its summary is what the JSON file holds)."""
    js = out / f"figure_{number}.json"
    text = json.dumps(summary, indent=1)
    js.write_text(text)
    data = [js] + _study_files(out / f"figure_{number}_data")
    return FigureResult(number, png, tuple(data), json.loads(text), time.perf_counter() - t0)


def _hb_start(branch, i: int) -> np.ndarray:
    """The state (p, p') at t = 0 of the HB orbit at point ``i`` of ``branch``."""
    c = branch.coefficients[i]
    w = branch.mesh_frequency[i] / (branch.period_multiple * branch.excitation_period)
    return np.concatenate([evaluate(c, 0.0, w), evaluate(c, 0.0, w, derivative=1)])


def _ni_check(system, branch, i: int, lam: float, *, transient: int) -> dict:
    """Integrate (CVODES) at ``lam`` from the HB orbit at point ``i`` of ``branch``: what motion settles there?"""
    r = simulate(system, lam, periods=64, transient=transient, initial_state=_hb_start(branch, i), max_period_multiple=32,
                 section_periods=0)
    return {"mesh_frequency": lam, "started_from_hb_point_at": float(branch.mesh_frequency[i]),
            "period_multiple": r.period_multiple, "rms": r.rms.tolist(), "transient": transient}


# ---------------------------------------------------------------------------
# Fig. 22: input torque


def _torque_measures(result: StudyResult) -> dict:
    """Where the 2T motions are born, fold, lose stability; how their amplitude scales with T1."""
    rows = []
    for value, response in zip(result.values, result.responses):
        one = [b for b in response.branches if b.period_multiple == 1][0]
        two = []
        for b in response.branches:
            if b.period_multiple != 2:
                continue
            two.append({
                "origin": b.origin,
                "mesh_frequency_range": [float(b.mesh_frequency.min()), float(b.mesh_frequency.max())],
                "period_doublings": [p.mesh_frequency for p in b.period_doublings()],
                "folds": [p.mesh_frequency for p in b.folds()],
                "stable_intervals": b.stability_intervals(stable=True),
                "max_rms": b.rms.max(axis=0).tolist(),
            })
        rows.append({"input_torque": value, "period_doublings_1T": [p.mesh_frequency for p in one.period_doublings()],
                     "branches_2T": two})
    # Do the special points move with the load?  Compare each with the T1 = 100 N m study.
    ref = rows[len(rows) // 2]
    spread = {"period_doublings_1T": 0.0, "period_doublings_2T": 0.0, "folds_2T": 0.0}
    for row in rows:
        a, b = np.array(row["period_doublings_1T"]), np.array(ref["period_doublings_1T"])
        if a.shape == b.shape:
            spread["period_doublings_1T"] = max(spread["period_doublings_1T"], float(np.max(np.abs(a - b), initial=0)))
        for br, br0 in zip(row["branches_2T"], ref["branches_2T"]):
            for key, name in (("period_doublings", "period_doublings_2T"), ("folds", "folds_2T")):
                x, y = np.array(br[key]), np.array(br0[key])
                if x.shape == y.shape and x.size:
                    spread[name] = max(spread[name], float(np.max(np.abs(x - y))))
    ratio = [[float(r / q) for r, q in zip(row["branches_2T"][0]["max_rms"], ref["branches_2T"][0]["max_rms"])]
             for row in rows] if all(row["branches_2T"] for row in rows) else []
    return {"per_torque": rows, "largest_shift_from_T1_100": spread,
            "max_rms_of_first_2T_branch_relative_to_T1_100": ratio}


def figure_22(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE, executor: str = "process",
              workers: int = 2) -> FigureResult:
    """Fig. 22: 2T motions for input torques T1 = 50, 100 and 150 N m.

    Harmonic balance on ``model`` (the baseline: Table 1 damping, b1 = b2 = 1): the 1T branch from
    Lambda = 4.5 down to 1.0 and every 2T branch born at one of its period-doublings, for each T1.

    Takes ``fast`` (reduced resolution), ``out_dir``, ``model`` (a model file path or a GearTrainModel
    with a ``load.input_torque`` field) and the study's ``executor`` ("process", "serial", "dask") and
    ``workers``.  Writes ``figure_22.png``, ``figure_22_data/`` and ``figure_22.json`` (where the
    special points lie per T1, how far they move from T1 = 100 N m, and the largest 2T r.m.s.
    relative to T1 = 100 N m); returns the FigureResult.  Raises ParameterError for bad arguments.
    """
    t0 = time.perf_counter()
    model, _, out = _prepare(fast, model, out_dir)
    if fast:
        harmonics, opts = 8, ContinuationOptions(step=0.04, max_step=0.15, max_points=400, cross_check=False)
    else:
        harmonics, opts = 12, ContinuationOptions(max_points=3000)
    result = run_study(model, parameter="load.input_torque", values=TORQUES, start=4.5, stop=1.0,
                       harmonics=harmonics, switch=True, max_period_multiple=2, continuation=opts,
                       executor=executor, workers=workers, out_dir=out / "figure_22_data")

    fig, axes = _panels(result, (7.5, 8.5), (1.0, 4.2), period_multiples=(2,))
    fig.suptitle(f"Fig. 22: 2T motions for several mean loads (HB, R = {2 * harmonics} for 2T"
                 + (", fast" if fast else "") + ")", fontsize=11)
    png = _save(fig, out, 22)

    summary = {"figure": 22, "fast": bool(fast), "harmonics_1T": harmonics, "study": str(out / "figure_22_data"),
               "success": result.success, "message": result.message, **_torque_measures(result)}
    return _finish(22, out, png, summary, t0)


# ---------------------------------------------------------------------------
# Fig. 23: damping ratio, b = 1/3


def _near_second_mode_23(value, branch) -> bool:
    """The 2T resonance near 2 omega_n2 (branches reaching above Lambda = 2.5) and every 3T branch."""
    return branch.period_multiple == 3 or (branch.period_multiple == 2 and branch.mesh_frequency.max() > 2.5)


def _contact(branch, i: int, backlash: float = BACKLASH_23) -> str:
    """"no impact", "single-sided" (teeth separate) or "double-sided" (back collisions) at point i."""
    c = branch.coefficients[i]
    w = branch.mesh_frequency[i] / (branch.period_multiple * branch.excitation_period)
    p = evaluate(c, np.linspace(0.0, 2 * np.pi / w, 512, endpoint=False), w)
    low = p.min(axis=1)
    if np.any(low < -backlash):
        return "double-sided"
    if np.any(low < backlash):
        return "single-sided"
    return "no impact"


def _describe_23(branch) -> dict:
    """Range, special points, stability and contact type of one Fig. 23 branch."""
    lam = branch.mesh_frequency
    kinds = [_contact(branch, i) for i in range(len(branch))]
    stable_kinds = sorted({k for k, s in zip(kinds, branch.stable) if s})
    unstable_kinds = sorted({k for k, s in zip(kinds, branch.stable) if not s})
    top = int(np.argmax(branch.rms[:, 1]))
    return {
        "period_multiple": branch.period_multiple, "origin": branch.origin, "message": branch.message,
        "mesh_frequency_range": [float(lam.min()), float(lam.max())],
        "folds": [p.mesh_frequency for p in branch.folds()],
        "period_doublings": [p.mesh_frequency for p in branch.period_doublings()],
        "neimark_sackers": [p.mesh_frequency for p in branch.neimark_sackers()],
        "cvodes_cross_check": [p.cross_check for p in branch.special_points if p.cross_check is not None],
        "stable_intervals": branch.stability_intervals(stable=True),
        "stable_share": float(np.mean(branch.stable)),
        "contact_on_stable_part": stable_kinds, "contact_on_unstable_part": unstable_kinds,
        "max_rms": branch.rms.max(axis=0).tolist(), "mesh_frequency_at_max_p2_rms": float(lam[top]),
    }


def _ni_check_23(system, branch, lam: float, *, transient: int) -> dict:
    """Integrate (CVODES) from the upper orbit of ``branch`` near ``lam``: what motion settles there?"""
    near = np.flatnonzero(np.abs(branch.mesh_frequency - lam) < 0.08)
    upper = near[branch.rms[near, 1] >= np.median(branch.rms[near, 1])]
    # the upper-branch point closest to lam: its orbit is nearest to the motion sought there
    i = int(upper[np.argmin(np.abs(branch.mesh_frequency[upper] - lam))])
    return _ni_check(system, branch, i, lam, transient=transient)


def _annotate_islands(axes, result: StudyResult) -> None:
    """Point at the 3T islands (same colours as the 2T curves of their zeta)."""
    three = [b for b in result.branches(period_multiple=3)]
    if not three:
        return
    b = max(three, key=lambda b: b.mesh_frequency.max())
    tip = int(np.argmax(b.mesh_frequency))
    for i, ax in enumerate(axes):
        ax.annotate("3T islands (single-sided)", (b.mesh_frequency[tip], b.rms[tip, i]),
                    xytext=(b.mesh_frequency[tip] + (0.25 if i == 0 else 0.3), b.rms[tip, i] + (0.08 if i == 0 else -0.02)),
                    fontsize=8, color="0.2", arrowprops={"arrowstyle": "->", "color": "0.4", "lw": 0.8})
    top = int(np.argmax(b.rms[:, 0]))
    axes[0].annotate("3T islands (double-sided)", (b.mesh_frequency[top], b.rms[top, 0]),
                     xytext=(b.mesh_frequency[top] + 0.3, b.rms[top, 0] - 0.05), fontsize=8, color="0.2",
                     arrowprops={"arrowstyle": "->", "color": "0.4", "lw": 0.8})


def figure_23(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE, executor: str = "process",
              workers: int = 2) -> FigureResult:
    """Fig. 23: 2T and 3T motions for zeta = 0.075, 0.05, 0.03, 0.02 with b1 = b2 = 1/3.

    zeta is the paper's damping ratio: c1 and c2 of Table 1 scaled by zeta / 0.05
    (docs/parameter_studies.md).  For each zeta: the 1T branch from Lambda = 4.5 down to 1.5 and
    the 2T branches born at its period-doublings (harmonic balance), then the branches not
    connected to them -- the 2T island of zeta = 0.075 and the 3T "boomerang" islands -- from
    orbits found by numerical integration from many initial states.  Branches of double-sided
    impacts grow without bound towards the linear instability boundaries; they are followed up to
    an Eq. (14a) r.m.s. of 1.  Numerical integration (CVODES) checks where the stable 2T motion of
    zeta = 0.05 ends.

    Takes ``fast``, ``out_dir``, ``model`` (a model file path or a GearTrainModel), ``executor`` and
    ``workers`` as :func:`figure_22`.  Writes ``figure_23.png``, ``figure_23_data/`` and
    ``figure_23.json``; returns the FigureResult.  Raises ParameterError for bad arguments.
    """
    t0 = time.perf_counter()
    model, m, out = _prepare(fast, model, out_dir)
    spread = (1.0, 2.0, 1.0, 4.0)  # around the static configuration; b = 1/3
    if fast:
        harmonics, states, r3, transient, three_at, island_step = 8, 24, 18, 800, (2.3,), 0.06
        opts = ContinuationOptions(step=0.04, max_step=0.15, max_points=600, cross_check=False)
    else:
        harmonics, states, r3, transient, three_at, island_step = 12, 60, 18, 1500, (2.0, 2.3), 0.03
        opts = ContinuationOptions(max_points=3000)
    search = [IslandSearch(2, (3.4,), initial_states=states, spread=spread, transient=transient),
              IslandSearch(3, three_at, initial_states=states, spread=spread, transient=transient, harmonics=r3,
                           bounds=(1.0, 4.5), max_step=island_step)]
    result = run_study(model, parameter="damping_ratio", values=DAMPING_RATIOS, overrides={"backlash": BACKLASH_23},
                       start=4.5, stop=1.5, harmonics=harmonics, switch=True, max_period_multiple=2,
                       max_rms=1.0, search=search, continuation=opts, executor=executor, workers=workers,
                       out_dir=out / "figure_23_data")

    fig, axes = _panels(result, (7.5, 9), _WINDOW_23, select=_near_second_mode_23)
    axes[1].set_ylim(-0.02, 0.7)  # the double-sided 2T branches leave the panel towards their bound
    _annotate_islands(axes, result)
    fig.suptitle("Fig. 23: 2T and 3T motions, $b_1 = b_2 = 1/3$, several $\\zeta$ (HB"
                 + (", fast" if fast else "") + ")", fontsize=11)
    png = _save(fig, out, 23)

    per_value = _per_value(result, "damping_ratio", "branches", _near_second_mode_23, _describe_23)
    # Where does the stable 2T motion of zeta = 0.05 end?  Integrate on both sides of its first period-doubling.
    system = apply_overrides(m, {"damping_ratio": 0.05, "backlash": BACKLASH_23})
    zeta_05 = result.response(0.05)
    two = [b for b in (zeta_05.branches if zeta_05 is not None else ())
           if b.period_multiple == 2 and _near_second_mode_23(0.05, b)]
    checks = []
    if two and two[0].period_doublings():
        pd = two[0].period_doublings()[0].mesh_frequency
        for lam in (round(pd + 0.05, 3), round(pd - 0.05, 3)):
            checks.append(_ni_check_23(system, two[0], lam, transient=1500 if fast else 2000))
    summary = {"figure": 23, "fast": bool(fast), "harmonics_1T": harmonics, "harmonics_3T": r3,
               "study": str(out / "figure_23_data"), "success": result.success, "message": result.message,
               "per_damping_ratio": per_value, "ni_checks_zeta_0.05": checks}
    return _finish(23, out, png, summary, t0)


# ---------------------------------------------------------------------------
# Fig. 24: mesh-stiffness amplitude


def _near_second_mode_24(value, branch) -> bool:
    """The 2T resonance near 2 omega_n2: 2T branches reaching above Lambda = 2.5."""
    return branch.period_multiple == 2 and branch.mesh_frequency.max() > 2.5


def _describe_24(branch) -> dict:
    """Range, special points, stability and first period-doubling of one Fig. 24 branch."""
    lam = branch.mesh_frequency
    stable = np.asarray(branch.stable, dtype=bool)
    first_pd = next(iter(branch.period_doublings()), None)
    return {
        "origin": branch.origin, "message": branch.message,
        "linked_to_1T": "period-doubling of the 1T" in branch.origin,
        "mesh_frequency_range": [float(lam.min()), float(lam.max())],
        "folds": [p.mesh_frequency for p in branch.folds()],
        "period_doublings": [p.mesh_frequency for p in branch.period_doublings()],
        "cvodes_cross_check": [p.cross_check for p in branch.special_points if p.cross_check is not None],
        "stable_intervals": branch.stability_intervals(stable=True),
        "max_rms": branch.rms.max(axis=0).tolist(),
        "max_rms_stable": branch.rms[stable].max(axis=0).tolist() if stable.any() else None,
        "first_period_doubling": None if first_pd is None else {
            "mesh_frequency": first_pd.mesh_frequency, "rms": rms_eq14(first_pd.coefficients).tolist(),
            "multiplier_modulus": abs(first_pd.multiplier), "cvodes_cross_check": first_pd.cross_check},
    }


def _ni_check_24(system, branch, lam: float, *, transient: int) -> dict:
    """Integrate (CVODES) from the branch's orbit nearest ``lam`` (largest r.m.s. there)."""
    near = np.flatnonzero(np.abs(branch.mesh_frequency - lam) < 0.08)
    i = int(near[np.argmax(branch.rms[near, 1])])
    return _ni_check(system, branch, i, lam, transient=transient)


def figure_24(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE, executor: str = "process",
              workers: int = 2) -> FigureResult:
    """Fig. 24: 2T motions for mesh-stiffness amplitudes kappa_2 = 0.42, 0.3 and 0.2.

    ``model`` (the baseline: Table 1 damping, the paper's "zeta = 0.05"; b1 = b2 = 1) with
    kappa_2^(1) = kappa_2^(2) = kappa.  For each kappa: the 1T branch from Lambda = 4.5 down to 1.5
    and the 2T branches born at its period-doublings (harmonic balance); then 2T motions not
    connected to them, from orbits found by numerical integration at Lambda = 3.6 -- at
    kappa = 0.2 the 1T motions stay stable near 2 omega_n2 and the 2T curve there is a closed loop.
    Numerical integration (CVODES) on both sides of the kappa = 0.42 period-doubling checks where
    the stable 2T motion ends.

    Takes ``fast``, ``out_dir``, ``model`` (a model file path or a GearTrainModel), ``executor`` and
    ``workers`` as :func:`figure_22`.  Writes ``figure_24.png``, ``figure_24_data/`` and
    ``figure_24.json``; returns the FigureResult.  Raises ParameterError for bad arguments.
    """
    t0 = time.perf_counter()
    model, m, out = _prepare(fast, model, out_dir)
    if fast:
        harmonics, states, transient = 8, 24, 600
        opts = ContinuationOptions(step=0.04, max_step=0.15, max_points=600, cross_check=False)
    else:
        harmonics, states, transient = 12, 60, 1000
        opts = ContinuationOptions(max_points=3000)
    search = IslandSearch(2, (3.6,), initial_states=states, transient=transient)
    result = run_study(model, parameter="stiffness_amplitude", values=STIFFNESS_AMPLITUDES, start=4.5, stop=1.5,
                       harmonics=harmonics, switch=True, max_period_multiple=2, search=search, continuation=opts,
                       executor=executor, workers=workers, out_dir=out / "figure_24_data")

    fig, axes = _panels(result, (7.5, 8.5), _WINDOW_24, legend_panel=1, select=_near_second_mode_24)
    loops = [b for b in result.branches(0.2) if _near_second_mode_24(0.2, b) and "period-doubling" not in b.origin]
    if loops:
        b = loops[0]
        k = int(np.argmax(b.rms[:, 1]))
        for i, ax in enumerate(axes):
            ax.annotate("closed 2T loop ($\\kappa_2$ = 0.2)", (b.mesh_frequency[k], b.rms[k, i]),
                        xytext=(1.65, b.rms[k, i] * 0.3), fontsize=8, color="0.2",
                        arrowprops={"arrowstyle": "->", "color": "0.4", "lw": 0.8})
    fig.suptitle(f"Fig. 24: 2T motions for several mesh-stiffness amplitudes (HB, R = {2 * harmonics} for 2T"
                 + (", fast" if fast else "") + ")", fontsize=11)
    png = _save(fig, out, 24)

    per_value = _per_value(result, "stiffness_amplitude", "branches_2T", _near_second_mode_24, _describe_24)
    # Where does the stable 2T motion of kappa = 0.42 end?  Integrate on both sides of its period-doubling.
    system = apply_overrides(m, {"stiffness_amplitude": 0.42})
    kappa_42 = result.response(0.42)
    born = [b for b in (kappa_42.branches if kappa_42 is not None else ())
            if _near_second_mode_24(0.42, b) and b.period_doublings()]
    checks = []
    if born:
        pd = born[0].period_doublings()[0].mesh_frequency
        for lam in (round(pd + 0.08, 3), round(pd - 0.07, 3)):
            checks.append(_ni_check_24(system, born[0], lam, transient=600 if fast else 3000))
    summary = {"figure": 24, "fast": bool(fast), "harmonics_1T": harmonics, "study": str(out / "figure_24_data"),
               "success": result.success, "message": result.message, "per_stiffness_amplitude": per_value,
               "ni_checks_kappa_0.42": checks}
    return _finish(24, out, png, summary, t0)


#: The parameter-study figures, by the paper's number.
STUDY_FIGURES: dict[int, Callable[..., FigureResult]] = {22: figure_22, 23: figure_23, 24: figure_24}
