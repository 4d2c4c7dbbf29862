"""Frequency response of a planetary stage with contact loss near its first resonance, HB against NI.

The stage is models/planetary_3p.toml (sun input 100 N m, ring fixed, carrier output, three
equally spaced planets, Z 25/35/95, sequential mesh phasing, stiffness harmonics
0.2/0.08/0.04 on every mesh) with one change made here: a transmission error of 2 µm at the
first mesh harmonic on the sun-planet meshes (``sun_mesh.transmission_error_harmonics =
[[2e-6, 0]]``; the ring-planet meshes keep only their stiffness variation).  The shipped
stage stays in contact at 100 N m: its stiffness variation alone gives r.m.s. deflections of
about 0.03 b_c, and a lower torque would not help: in contact that response scales with the
load.  A transmission error does not.  The error makes the planets vibrate and the teeth
separate near the planet mode (omega_n = 1.079, multiplicity 2): a softening resonance with
two folds.

With sequential phasing the sun meshes of the three planets are 1/3 of a mesh period apart:
the 1T motion is the same for every planet, shifted by 1/3 period, so the sun and the carrier
feel only the mesh orders l with l Z_s / N an integer (3, 6, ...), in contact and out of it.
The planet mode, which the first-order error drives, leaves the sun at rest; the sun's
rotation comes from order 3 (the stiffness variation's third harmonic and what the impacts
add) and peaks where 3 Lambda meets a rotational mode.  The HB time samples per period are a
multiple of 3 (192 for R = 8, 384 for R = 12) so that the sampled equations keep that symmetry; with a power
of two (the default) the suppressed orders of the sun come out small but not nil.

Harmonic balance (HB) traces the 1T branch from Lambda = 1.6 down to 0.3 with Floquet
stability; numerical integration (CVODES) sweeps Lambda up and down over a grid, each step
starting from the previous step's final state.  Every NI motion that is 1T is compared with
the HB orbit solved at its Lambda (r.m.s. of the sun-planet-1 deflection and of the sun's
rotation).  Draws three panels against Lambda (and the sun speed): (a) r.m.s. of
stage1.sun-planet1, (b) r.m.s. of the sun shaft's vibratory rotation, (c) the smallest
deflection of the sun-planet-1 and ring-planet-1 meshes over the motion (below b = 1 the
teeth separate).

    python examples/planetary_frequency_response.py [--fast] [--out DIR] [--json FILE]

Writes DIR/planetary_frequency_response.png (default DIR = docs/gallery) and, with --json, the
numbers printed.  Full resolution (R = 12, 24 NI mesh frequencies each way) takes about 40 s;
--fast (R = 8, 5 mesh frequencies, shorter transients) about 6 s.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import gear_casadi as gc  # noqa: E402
from gear_casadi.model.modelfile import parse_model  # noqa: E402
from gear_casadi.model.rotations import shaft_rotations  # noqa: E402
from gear_casadi import fourier  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SUN_ERROR = 2e-6  # m, first mesh harmonic of every sun-planet mesh
MESH = "stage1.sun-planet1"
SHOWN_ELEMENTS = ("stage1.sun-planet1", "stage1.ring-planet1")
SUN = "input"
START, STOP = 1.6, 0.3
MARKERS = {"fold": ("^", "fold"), "period-doubling": ("o", "period-doubling"),
           "neimark-sacker": ("D", "Neimark-Sacker"), "branch-point": ("s", "branch point")}


def stage_model():
    """planetary_3p with the sun-planet transmission error of this example."""
    path = ROOT / "models" / "planetary_3p.toml"
    with open(path, "rb") as fh:
        doc = tomllib.load(fh)
    doc["model"]["name"] = "planetary-3p, 2 µm sun-planet error"
    doc["planetary"][0]["sun_mesh"]["transmission_error_harmonics"] = [[SUN_ERROR, 0.0]]
    return parse_model(doc, source=f"{path.relative_to(ROOT)} + sun_mesh.transmission_error_harmonics")


class Measures:
    """What the figure shows, from a set of states over one period of a motion."""

    def __init__(self, model, system):
        self.model, self.system = model, system
        self.rot = shaft_rotations(model)
        self.sun = self.rot.names.index(SUN)
        sp = model.system_parameters
        self.gamma = np.asarray(sp.element_map, dtype=float)
        names = list(sp.element_names)
        self.shown = [names.index(n) for n in SHOWN_ELEMENTS]
        self.mesh = list(system.coordinate_names).index(MESH)

    def of_samples(self, t, states, mesh_frequency):
        """(sun-planet-1 r.m.s. in b_c, sun rotation r.m.s. in urad, smallest deflection per shown element)."""
        q = states[:, : self.system.n_dof]
        theta = self.rot.rotations(self.system, t, states, mesh_frequency)[:, self.sun]
        rms = np.sqrt(2.0) * np.std(q[:, self.mesh])  # Eq. 14a on a uniform sample of one period
        rms_sun = np.sqrt(2.0) * np.std(theta) * 1e6
        lowest = (q @ self.gamma.T)[:, self.shown].min(axis=0)
        return rms, rms_sun, lowest

    def of_orbit(self, orbit, samples=512):
        t = np.arange(samples) / samples * orbit.period
        return self.of_samples(t, orbit.state(t).T, orbit.mesh_frequency)

    def of_simulation(self, result):
        """Over the last detected period (the window of the coordinates' Fourier analysis)."""
        q = result.analysis_periods * result.samples_per_period
        sl = slice(len(result.x) - 1 - q, len(result.x) - 1)
        return self.of_samples(result.t[sl], result.x[sl], result.mesh_frequency)


def branch_measures(branch, measures):
    """Per point of the branch and per special point: the three measures."""
    points = [measures.of_orbit(branch.orbit(i)) for i in range(len(branch))]
    special = []
    for p in branch.special_points:
        orbit = gc.PeriodicOrbit(p.mesh_frequency, branch.period_multiple, branch.excitation_period,
                                 np.asarray(p.coefficients), 0.0, 0, True, "", branch.samples)
        special.append(measures.of_orbit(orbit))
    return points, special


def stability_runs(branch, values, special_values):
    """Polylines [(x, y, stable)] of a measure along the branch, split where stability changes.

    The located special points are inserted where they lie (between points index - 1 and
    index), so that the line style changes there and not at the next branch point.
    """
    stable = np.asarray(branch.stable, dtype=bool)
    at = {}
    for p, v in zip(branch.special_points, special_values):
        at.setdefault(p.index, []).append((p.mesh_frequency, v))
    xs, ys, flags = [], [], []
    for i in range(len(branch)):
        if i > 0:
            for x, v in at.get(i, []):
                xs.append(x), ys.append(v), flags.append(None)  # a boundary: belongs to both sides
        xs.append(branch.mesh_frequency[i]), ys.append(values[i]), flags.append(bool(stable[i]))
    runs = []
    for k in range(len(xs) - 1):
        a, b = flags[k], flags[k + 1]
        s = (a if a is not None else b) if (a is None or b is None) else (a and b)
        s = True if s is None else s
        if runs and runs[-1][2] == s:
            runs[-1][0].append(xs[k + 1]), runs[-1][1].append(ys[k + 1])
        else:
            runs.append(([xs[k], xs[k + 1]], [ys[k], ys[k + 1]], s))
    return runs


def draw_curve(ax, branch, values, special_values, *, colour="black", label=None, markers=True):
    """A measure along the branch, stable solid, unstable dashed, special points marked."""
    first = True
    for x, y, s in stability_runs(branch, values, special_values):
        ax.plot(x, y, color=colour, lw=1.8 if s else 1.0, ls="-" if s else (0, (4, 2.5)),
                label=label if first else None)
        first = False
    if not markers:
        return
    seen = set()
    for p, v in zip(branch.special_points, special_values):
        if p.kind not in MARKERS:
            continue
        m, text = MARKERS[p.kind]
        ax.plot([p.mesh_frequency], [v], m, ms=5, mfc="white", mec="tab:red", mew=1.2, zorder=5,
                label=text if label and text not in seen else None)
        seen.add(text)


def ni_sweep(system, grid, *, transient, settle, periods, measures):
    """NI at each Lambda of grid in order, each from the previous final state (rest at the first)."""
    out, state = [], None
    for k, lam in enumerate(grid):
        r = gc.simulate(system, float(lam), initial_state=state, transient=transient if k == 0 else settle,
                        periods=periods, samples_per_period=64)
        state = r.x[-1]
        rec = {"mesh_frequency": float(lam), "period_multiple": r.period_multiple, "success": bool(r.success)}
        if r.success:
            rms, rms_sun, lowest = measures.of_simulation(r)
            rec.update(rms=float(rms), rms_sun=float(rms_sun), lowest=[float(v) for v in lowest])
        out.append(rec)
    return out


def hb_at(system, branch, lam, target_rms, measures, harmonics):
    """The stable HB orbit at lam closest in r.m.s. to target_rms, solved from the nearby branch points."""
    stable = np.asarray(branch.stable, dtype=bool)
    x = branch.mesh_frequency
    best = None
    for i in range(len(x) - 1):
        lo, hi = sorted((x[i], x[i + 1]))
        if not (lo - 1e-12 <= lam <= hi + 1e-12) or not (stable[i] or stable[i + 1]):
            continue
        start = branch.coefficients[i] if abs(x[i] - lam) < abs(x[i + 1] - lam) else branch.coefficients[i + 1]
        orbit = gc.solve_orbit(system, lam, harmonics=harmonics, initial_coefficients=start, samples=branch.samples)
        if not orbit.success:
            continue
        m = measures.of_orbit(orbit)
        if best is None or abs(m[0] - target_rms) < abs(best[1][0] - target_rms):
            best = (orbit, m)
    return best


def samples_for(harmonics: int) -> int:
    """Time samples per period for R harmonics: 3 x a power of two, at least 16 (R + 1) (module docstring)."""
    return 3 * 2 ** int(np.ceil(np.log2(16 * (harmonics + 1) / 3)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fast", action="store_true", help="R = 8, a short NI grid with short transients (the tests)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "gallery"), help="directory of the PNG (default docs/gallery)")
    ap.add_argument("--json", metavar="FILE", help="also write the numbers printed to FILE")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    model = stage_model()
    system = model.system()
    red = model.reduction
    measures = Measures(model, system)
    harmonics = 8 if args.fast else 12
    if args.fast:
        grid = np.array([0.7, 0.85, 0.9, 0.95, 1.2])
        transient, settle, periods = 300, 150, 16
    else:
        grid = np.round(np.r_[np.arange(0.35, 0.80, 0.05), np.arange(0.80, 0.96, 0.02), np.arange(1.0, 1.61, 0.1)], 4)
        transient, settle, periods = 600, 300, 32
    omega_c = float(red.characteristic_frequency)
    sun_speed_per_lambda = omega_c / float(red.reference_mesh_rate)  # rad/s of the sun per unit Lambda
    print(f"model: {model.name} ({model.source})")
    print(f"natural frequencies (in contact): {np.round(red.natural_frequencies, 4).tolist()}; "
          f"Lambda = 1 is a mesh frequency of {omega_c / (2 * np.pi):.0f} Hz, a sun speed of "
          f"{sun_speed_per_lambda * 60 / (2 * np.pi):.0f} rpm")
    squeeze = model.system_parameters.static_deflection()  # beyond the half backlash, in b_c
    print(f"static mesh forces {np.round(red.static_element_force, 1).tolist()} N; static deflection beyond "
          f"the backlash {np.round(squeeze * red.characteristic_length * 1e6, 3).tolist()} um")

    options = gc.ContinuationOptions(max_step=0.04 if args.fast else 0.02)
    fr = gc.frequency_response(system, start=START, stop=STOP, continuation=options,
                               harmonic_balance=gc.HarmonicBalanceOptions(harmonics=harmonics,
                                                                          samples=samples_for(harmonics)))
    branch = fr.branches[0]
    points, special = branch_measures(branch, measures)
    rms = np.array([p[0] for p in points])
    rms_sun = np.array([p[1] for p in points])
    lowest = np.array([p[2] for p in points])
    print(f"HB: R = {harmonics}, {len(branch)} points, Lambda {START} -> {STOP}, {branch.elapsed:.1f} s")
    for p, m in zip(branch.special_points, special):
        print(f"  {p.kind:15s} Lambda = {p.mesh_frequency:.4f}  |mu| = {abs(p.multiplier):.4f}  "
              f"rms {MESH} = {m[0]:.4f}")
    unstable = [(round(a, 4), round(b, 4)) for a, b in branch.stability_intervals(stable=False)]
    print(f"  unstable on {unstable}")
    lost = lowest.min(axis=1) < 1.0
    loss_intervals = []  # Lambda spanned by each run of consecutive branch points without contact
    i = 0
    while i < len(lost):
        if lost[i]:
            j = i
            while j + 1 < len(lost) and lost[j + 1]:
                j += 1
            run = branch.mesh_frequency[i:j + 1]
            loss_intervals.append((round(float(run.min()), 4), round(float(run.max()), 4)))
            i = j + 1
        else:
            i += 1
    k = int(np.argmax(rms))
    print(f"  contact lost (sun-planet-1 or ring-planet-1 deflection < b) at branch points in "
          f"{loss_intervals}; largest rms {MESH} = {rms[k]:.4f} b_c at Lambda = {branch.mesh_frequency[k]:.4f}, "
          f"sun rotation rms there {rms_sun[k]:.3f} urad")

    peak = branch.orbit(k)
    t = np.arange(768) / 768 * peak.period
    theta = measures.rot.rotations(system, t, peak.state(t).T, peak.mesh_frequency)[:, measures.sun]
    sun_orders = fourier.harmonic_amplitudes(fourier.coefficients_from_samples(theta[:, None], 383))[0, :6] * 1e6
    print("  sun rotation there by mesh order 1..6 [urad]: " + "  ".join(f"{a:.2e}" for a in sun_orders)
          + " (only l Z_s / N integer: 3, 6)")

    sweeps = {}
    for direction, g in (("up", grid), ("down", grid[::-1])):
        t0 = time.perf_counter()
        sweeps[direction] = ni_sweep(system, g, transient=transient, settle=settle, periods=periods,
                                     measures=measures)
        print(f"NI sweep {direction}: {len(g)} mesh frequencies, {time.perf_counter() - t0:.1f} s")

    comparisons = []
    for direction, recs in sweeps.items():
        for rec in recs:
            if rec.get("period_multiple") != 1:
                print(f"  NI {direction} Lambda = {rec['mesh_frequency']:.3f}: period multiple "
                      f"{rec.get('period_multiple')}, not compared")
                continue
            hit = hb_at(system, branch, rec["mesh_frequency"], rec["rms"], measures, harmonics)
            if hit is None:
                print(f"  NI {direction} Lambda = {rec['mesh_frequency']:.3f}: no stable HB orbit there")
                continue
            orbit, m = hit
            comparisons.append({"direction": direction, "mesh_frequency": rec["mesh_frequency"],
                                "rms_ni": rec["rms"], "rms_hb": float(m[0]),
                                "rms_sun_ni": rec["rms_sun"], "rms_sun_hb": float(m[1]),
                                "lowest_ni": rec["lowest"], "lowest_hb": [float(v) for v in m[2]],
                                "contact_lost": bool(min(rec["lowest"]) < 1.0)})
    print(f"HB (R = {harmonics}) against NI (CVODES rtol 1e-8), 1T motions:")
    print("   dir   Lambda   rms HB     rms NI    rel.diff   sun HB [urad]  sun NI [urad]  rel.diff  contact")
    for c in comparisons:
        print(f"  {c['direction']:>4s}  {c['mesh_frequency']:.3f}  {c['rms_hb']:.5f}  {c['rms_ni']:.5f}  "
              f"{abs(c['rms_hb'] - c['rms_ni']) / c['rms_ni']:9.2e}  {c['rms_sun_hb']:12.5f}  "
              f"{c['rms_sun_ni']:12.5f}  {abs(c['rms_sun_hb'] - c['rms_sun_ni']) / c['rms_sun_ni']:9.2e}  "
              f"{'lost' if c['contact_lost'] else 'kept'}")
    summary = {}
    for key in ("rms", "rms_sun"):
        rel = [abs(c[f"{key}_hb"] - c[f"{key}_ni"]) / c[f"{key}_ni"] for c in comparisons]
        summary[key] = max(rel) if rel else float("nan")
    print(f"largest relative difference HB-NI: rms {MESH} {summary['rms']:.2e}, sun rotation rms "
          f"{summary['rms_sun']:.2e} ({len(comparisons)} motions)")
    # ---- figure
    fig, axes = plt.subplots(3, 1, figsize=(8.5, 10), sharex=True)
    draw_curve(axes[0], branch, rms, [m[0] for m in special], label="1T (HB)")
    draw_curve(axes[1], branch, rms_sun, [m[1] for m in special])
    for e, (name, colour) in enumerate(zip(SHOWN_ELEMENTS, ("black", "tab:blue"))):
        draw_curve(axes[2], branch, lowest[:, e], [m[2][e] for m in special], colour=colour,
                   label=f"{name} (HB)", markers=False)
    for direction, marker in (("up", "s"), ("down", "x")):
        recs = [r for r in sweeps[direction] if "rms" in r]
        lab = f"NI, sweep {direction}"
        kw = dict(ms=5, mfc="none", mec="tab:green" if direction == "up" else "tab:purple", mew=1.1, ls="none",
                  zorder=6)
        if marker == "x":
            kw = dict(ms=6, color="tab:purple", mew=1.2, ls="none", zorder=6)
        lam = [r["mesh_frequency"] for r in recs]
        axes[0].plot(lam, [r["rms"] for r in recs], marker, label=lab, **kw)
        axes[1].plot(lam, [r["rms_sun"] for r in recs], marker, label=lab, **kw)
        for e in range(len(SHOWN_ELEMENTS)):
            axes[2].plot(lam, [r["lowest"][e] for r in recs], marker, label=lab if e == 0 else None, **kw)
    w = np.asarray(red.natural_frequencies, dtype=float)
    window = (branch.mesh_frequency > 0.4) & (branch.mesh_frequency < 0.6)
    if window.any():
        j = int(np.flatnonzero(window)[np.argmax(rms_sun[window])])
        axes[1].annotate(f"3Λ = ω$_4$ = {w[-1]:.3f} (rotational mode,\nthird harmonic of the stiffness)",
                         (branch.mesh_frequency[j], rms_sun[j]), xytext=(0.56, 24), fontsize=8,
                         arrowprops=dict(arrowstyle="->", lw=0.7))
    axes[1].annotate(f"3Λ → ω$_1$ = {w[0]:.3f} at Λ = {w[0] / 3:.2f}", (STOP, float(rms_sun[-1])),
                     xytext=(0.33, 29), fontsize=8, va="center")
    axes[0].annotate(f"planet mode ω$_2$ = ω$_3$ = {w[1]:.3f},\nsoftened by the contact loss",
                     (branch.mesh_frequency[k], rms[k]), xytext=(0.5, 0.28), fontsize=8,
                     arrowprops=dict(arrowstyle="->", lw=0.7))
    axes[2].axhline(1.0, color="tab:red", lw=0.8, ls=":")
    axes[2].text(STOP + 0.02, 0.97, "b = 1: the teeth separate below", color="tab:red", fontsize=8, va="top")
    axes[0].set_ylabel(f"{MESH} r.m.s. [$b_c$]\n(Eq. 14a, $\\sqrt{{2}}\\times$ statistical)")
    axes[1].set_ylabel("sun shaft rotation r.m.s. [µrad]\n(vibration about the running motion)")
    axes[2].set_ylabel("smallest deflection over the motion [$b_c$]")
    axes[0].set_title("(a) sun-planet-1 mesh deflection", loc="left", fontsize=10, pad=32)
    axes[1].set_title("(b) sun shaft's vibratory rotation", loc="left", fontsize=10)
    axes[2].set_title("(c) contact: smallest mesh deflection (sun-planet 1, ring-planet 1)", loc="left",
                      fontsize=10)
    for ax in axes:
        ax.grid(alpha=0.3)
        for a, b in loss_intervals:
            ax.axvspan(a, b, color="tab:orange", alpha=0.12, lw=0)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[2].legend(fontsize=8, loc="lower right")
    axes[2].set_xlabel(r"mesh frequency $\Lambda$ (shaded: the HB orbit loses contact)")
    axes[2].set_xlim(STOP, START)
    top = axes[0].secondary_xaxis("top", functions=(lambda lam: lam * sun_speed_per_lambda * 60 / (2 * np.pi) / 1e3,
                                                    lambda n: n * 1e3 * 2 * np.pi / 60 / sun_speed_per_lambda))
    top.set_xlabel("sun speed [1000 rpm]")
    fig.suptitle(f"{model.name}: 1T branch by HB (R = {harmonics}; solid stable, dashed unstable) and NI (CVODES)",
                 fontsize=11)
    fig.tight_layout()
    path = out / "planetary_frequency_response.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)

    data = {"model": model.name, "source": str(model.source), "harmonics": harmonics, "fast": args.fast,
            "natural_frequencies": [float(w) for w in red.natural_frequencies],
            "special_points": [{"kind": p.kind, "mesh_frequency": float(p.mesh_frequency),
                                "multiplier_modulus": float(abs(p.multiplier))} for p in branch.special_points],
            "unstable": unstable, "contact_loss": loss_intervals,
            "largest_rms": {"mesh_frequency": float(branch.mesh_frequency[k]), "rms": float(rms[k]),
                            "sun_rotation_by_order_urad": sun_orders.tolist()},
            "comparisons": comparisons, "largest_relative_difference": summary,
            "seconds": time.perf_counter() - t_start}
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=1))
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
