"""Quasi-periodic frequency response of a two-stage reducer with hunting teeth, HB against integration.

models/two_stage_hunting.toml: stage 1 23/67, stage 2 19/71.  No two tooth counts share a factor,
so the stage-2 mesh runs at 19/67 of the stage-1 (reference) mesh frequency Lambda: the excitation
has two base frequencies, w1 = Lambda and w2 = 19/67 Lambda, and the steady motions are tori
x(t) = X(w1 t, w2 t).  A single-frequency balance at the countershaft frequency would need the
harmonics up to 67 R + 19 R; the torus needs a 2-D set (here a box |k1| <= H1, |k2| <= H2).

1. ``torus_branch`` traces the forced tori in Lambda from START to STOP with the torus's Lyapunov
   exponents at every point (stable solid, unstable dashed, no verdict dash-dotted; folds and
   stability changes marked).
2. Integration (CVODES, thousands of mesh periods after a transient) at NI_VALUES, each started on
   the HB torus of the branch at that Lambda (a stable one where the branch folds back over it):
   its r.m.s. (Eq. 14a over the record) and its classification and largest Lyapunov exponent
   against the HB torus's r.m.s. and stability.
3. The spectrum of the stage-1 mesh deflection at SPECTRUM_AT: the HB torus's lines at
   k1 w1 + k2 w2, the main ones labelled (k1, k2), with the lines fitted to the integration.

What traces (box 6 x 6, the gallery image): from Lambda = 0.3 the branch reaches the first fold
at 0.5621 and passes four more at 0.5433-0.5535 where the meshes separate; its 120 points end
there (1521 s with stability on a shared machine).  The second run, from 1.3 down (313 s), passes
the stage-1 resonance (folds at 0.9588 and 0.9453) and ends at a fold at 0.5743: between 0.5621
and 0.5743 the two runs do not meet (the cluster of folds at contact loss).  HB and NI agree to
7e-4 in r.m.s. at ten of eleven Lambda; at 0.6 by 11 % (NI not started on that torus).  The
integrations were run once and cached (``--cache``) before the second branch: those above 0.55
start from the previous integration's final state.

    python examples/hunting_reducer.py [--fast] [--out DIR] [--json FILE] [--cache FILE] [--one-way]
                                       [--max-points N] [--start A] [--stop B] [--ni L1 L2 ...]

Writes DIR/hunting_reducer.png (default docs/gallery) and prints the numbers.  --fast: a smaller
set, fewer and shorter integrations, no stability (the tests).
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import gear_casadi as gc  # noqa: E402
from gear_casadi.ni.motion import combination_spectrum  # noqa: E402
from gear_casadi.plotting import plot_torus_response, plot_torus_section, plot_torus_spectrum  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
START, STOP = 0.3, 1.3
HSET = (6, 6)
NI_VALUES = (0.3, 0.4, 0.5, 0.55, 0.6, 0.7, 0.8, 0.9, 1.0, 1.15, 1.3)
SPECTRUM_AT = 0.55
SECTION_AT = 0.5
MAX_POINTS = 120


def tori_at(system, branch, lam):
    """Every torus of the branch at exactly lam (one per crossing of lam), solved from the nearby points."""
    x = branch.mesh_frequency
    out = []
    for i in range(len(branch)):
        j = min(i + 1, len(branch) - 1)
        lo, hi = sorted((x[i], x[j]))
        if not (lo - 1e-12 <= lam <= hi + 1e-12) or (i == j and abs(x[i] - lam) > 1e-9):
            continue
        k = i if abs(x[i] - lam) <= abs(x[j] - lam) else j
        try:
            torus = gc.solve_torus(system, lam, harmonic_set=branch.harmonic_set, initial_coefficients=branch.coefficients[k])
        except gc.ConvergenceError:
            continue
        if all(np.max(np.abs(torus.coefficients - t.coefficients)) > 1e-6 for t, _ in out):
            stable = None if branch.stable is None else branch.stable[k]
            out.append((torus, stable))
        if i == j:
            break
    return out


class _Cache:
    """Results kept in a pickle between runs (none without a file)."""

    def __init__(self, path):
        self.path = Path(path) if path else None
        self.data = {}
        if self.path is not None and self.path.exists():
            with open(self.path, "rb") as fh:
                self.data = pickle.load(fh)

    def get(self, key, compute):
        if key not in self.data:
            self.data[key] = compute()
            if self.path is not None:
                with open(self.path, "wb") as fh:
                    pickle.dump(self.data, fh)
        return self.data[key]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fast", action="store_true", help="box 4 x 4, three short integrations, no stability (the tests)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "gallery"), help="directory of the PNG (default docs/gallery)")
    ap.add_argument("--json", metavar="FILE", help="also write the numbers printed to FILE")
    ap.add_argument("--cache", metavar="FILE", help="keep the computed branch and integrations in FILE (a pickle) "
                    "and reuse them on the next run (to redraw the figure)")
    ap.add_argument("--start", type=float, default=None, help=f"first mesh frequency (default {START})")
    ap.add_argument("--stop", type=float, default=None, help=f"last mesh frequency (default {STOP})")
    ap.add_argument("--max-points", type=int, default=MAX_POINTS,
                    help=f"points per continuation run (default {MAX_POINTS}); a run that stops short is followed "
                         "by one from the other end")
    ap.add_argument("--one-way", action="store_true", help="no second run from the other end")
    ap.add_argument("--ni", type=float, nargs="+", default=None, help=f"mesh frequencies integrated (default {NI_VALUES})")
    args = ap.parse_args(argv)
    cache = _Cache(args.cache)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    model = gc.load_model(ROOT / "models" / "two_stage_hunting.toml")
    system = model.system()
    hset = (4, 4) if args.fast else HSET
    start, stop = (0.3, 0.45) if args.fast else (START, STOP)
    start = args.start if args.start is not None else start
    stop = args.stop if args.stop is not None else stop
    ni_values = (0.3, 0.4) if args.fast else NI_VALUES
    ni_values = tuple(args.ni) if args.ni else ni_values
    spectrum_at = 0.4 if args.fast else SPECTRUM_AT
    transient, periods = (134, 268) if args.fast else (1005, 2010)
    print(f"model: {model.name}; base frequencies {[str(b) for b in system.base_frequencies]} x Lambda; "
          f"coordinates {list(system.coordinate_names)}")

    opts = gc.TorusContinuationOptions(max_points=args.max_points)
    branches = []
    for key, a, b in (("up", start, stop), ("down", stop, start)):
        try:
            br = cache.get(f"branch {key}", lambda: gc.torus_branch(
                system, start=a, stop=b, harmonic_set=gc.HarmonicSet.box(*hset), continuation=opts,
                stability=None if args.fast else "lyapunov"))
        except gc.ConvergenceError as exc:
            print(f"branch from {a}: {exc}")
            continue
        branches.append(br)
        lam = br.mesh_frequency
        print(f"torus branch from {a} (box {hset}, {br.harmonic_set.size} coefficients per coordinate, grid "
              f"{br.grid}): {len(br)} points, Lambda {lam.min():.4f} .. {lam.max():.4f}, end {br.end} ({br.message}); "
              f"{br.elapsed:.1f} s, {br.elapsed / max(len(br), 1):.2f} s per point with stability")
        folds = br.folds()
        print(f"  {len(folds)} folds" + (f" at Lambda {', '.join(f'{p.mesh_frequency:.4f}' for p in folds)}"
                                          if folds else ""))
        for p in br.stability_changes():
            print(f"  stability change at Lambda = {p.mesh_frequency:.4f}")
        if br.stable is not None:
            flags = list(br.stable)
            print(f"  stable at {sum(s is True for s in flags)}, unstable at {sum(s is False for s in flags)}, "
                  f"no verdict at {sum(s is None for s in flags)} of {len(flags)} points")
        if args.fast or args.one_way or br.end == "reached":
            break  # the whole range in one run
    t_hb = sum(br.elapsed for br in branches)

    rows, ni_t = [], 0.0
    last, state, on_torus = None, None, {}
    for value in ni_values:
        candidates = [c for br in branches for c in tori_at(system, br, value)]
        torus, stable = None, None
        if candidates:
            # start on a stable torus where there is one (the branch may cross this Lambda several times)
            torus, stable = next(((t, s) for t, s in candidates if s is True), candidates[0])
            p, v = torus.state_at(0.0, 0.0)
            state = np.r_[p, v]
        t0 = time.perf_counter()
        section = 256 if args.fast else 512
        r = cache.get(f"ni {value} {transient} {periods} {section}", lambda: gc.simulate(
            system, value, initial_state=state, transient=transient, periods=periods, section_periods=section))
        dt = time.perf_counter() - t0
        ni_t += dt
        state = r.x[-1]  # where no HB torus is known the next integration starts from here
        row = {"mesh_frequency": value, "tori_here": len(candidates), "stable_hb": stable,
               "rms_ni": r.rms.tolist(), "mean_ni": r.mean.tolist(), "motion_ni": r.motion,
               "lyapunov_ni": float(r.lyapunov), "lyapunov_error_ni": float(r.lyapunov_error), "seconds_ni": dt}
        print(f"Lambda = {value}: {len(candidates)} HB tori here; NI {r.motion} "
              f"(lambda_1 {r.lyapunov:.2e} +- {r.lyapunov_error:.1e}), {dt:.0f} s")
        if torus is not None:
            rel = np.abs(torus.rms - r.rms) / r.rms
            rel_mean = np.abs(torus.mean - r.mean) / np.abs(r.mean)
            row.update(rms_hb=torus.rms.tolist(), mean_hb=torus.mean.tolist(), rms_relative_difference=rel.tolist(),
                       mean_relative_difference=rel_mean.tolist())
            print(f"   started on an HB torus "
                  f"{'stable' if stable else 'unstable' if stable is False else 'of unknown stability'}; r.m.s. HB "
                  + ", ".join(f"{x:.5f}" for x in torus.rms) + "; NI " + ", ".join(f"{x:.5f}" for x in r.rms)
                  + "; relative " + ", ".join(f"{x:.1e}" for x in rel) + "; mean relative "
                  + ", ".join(f"{x:.1e}" for x in rel_mean))
            on_torus[value] = (torus, r)
            if last is None or abs(value - spectrum_at) < abs(last[1].mesh_frequency - spectrum_at):
                last = (torus, r)
        rows.append(row)
    compared = [row for row in rows if "rms_hb" in row]
    if compared:
        worst = max(max(row["rms_relative_difference"]) for row in compared)
        worst_mean = max(max(row["mean_relative_difference"]) for row in compared)
        print(f"largest relative difference HB-NI: r.m.s. {worst:.2e}, mean {worst_mean:.2e} ({len(compared)} mesh "
              f"frequencies); HB branches {t_hb:.0f} s, NI {ni_t:.0f} s")

    # ---- figure
    fig = plt.figure(figsize=(12, 9.5))
    gs = fig.add_gridspec(2, 2, height_ratios=[1.15, 1])
    axes = [fig.add_subplot(gs[0, :]), fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[1, 1])]
    for c, colour in enumerate(("tab:brown", "tab:blue")):
        pts = [(row["mesh_frequency"], row["rms_ni"][c]) for row in rows]
        plot_torus_response(branches, ax=axes[0], coordinate=c, colour=colour, legend=False,
                            label=f"{system.coordinate_names[c]}: torus (HB)", ni_points=pts,
                            special_points=True)
    axes[0].set_ylabel("r.m.s. of the mesh deflections (Eq. 14a over the torus) [$b_c$]")
    axes[0].legend(fontsize=8, loc="upper left", ncol=2)
    axes[0].set_title(f"(a) forced tori by HB (box {hset}; solid stable, dashed unstable, dash-dot no verdict) "
                      "and NI squares", loc="left", fontsize=9)
    if last is not None:
        torus, r = last
        spectrum_at = r.mesh_frequency
        spectrum = r.spectrum
        if spectrum is None:  # the integration did not classify the motion: fit its record at the excitation's lines
            spectrum = combination_spectrum(2 * np.pi * r.tau, r.x[:, :system.n_dof],
                                            [float(b) for b in system.base_frequencies], order=hset)
        plot_torus_spectrum(torus, ax=axes[1], coordinate=0, mesh_frequency=spectrum_at, ni_spectrum=spectrum,
                            labels=10, max_frequency=3.2, floor=1e-5)
        axes[1].set_title(f"(b) spectrum of {system.coordinate_names[0]} at Λ = {spectrum_at}: pairs (k₁, k₂) of "
                          "ω₁ = Λ, ω₂ = 19/67 Λ", loc="left", fontsize=9)
        at = min(on_torus, key=lambda v: abs(v - SECTION_AT))
        torus, r = on_torus[at]
        plot_torus_section(torus, mesh_frequency=at, excitation_period=r.excitation_period,
                           ni_section=r.section, state=(0, 1), state_names=list(system.state_names), ax=axes[2])
        axes[2].set_title(f"(c) section once a stage-1 mesh period at Λ = {at} (the motion repeats after 67)",
                          loc="left", fontsize=9)
    fig.suptitle(f"{model.name}: quasi-periodic frequency response, harmonic balance on the torus against "
                 "integration (CVODES)", fontsize=11)
    fig.tight_layout()
    path = out / "hunting_reducer.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    data = {"harmonic_set": list(hset), "seconds_hb": t_hb, "seconds_ni": ni_t,
            "branches": [{"start": float(br.parameter_values[0]), "grid": list(br.grid), "points": len(br),
                          "folds": [float(p.mesh_frequency) for p in br.folds()],
                          "stability_changes": [float(p.mesh_frequency) for p in br.stability_changes()],
                          "end": str(br.end), "message": br.message, "seconds": br.elapsed} for br in branches],
            "ni": rows, "seconds": time.perf_counter() - t_start}
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=1, default=lambda o: None))
    print(f"wrote {path} ({data['seconds']:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
