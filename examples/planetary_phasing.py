"""In-phase against sequentially phased planets: which mesh orders reach the sun and the carrier.

The stages are models/planetary_3p.toml and models/planetary_4p.toml (Z 25/35/95, ring fixed,
sun input, carrier output) changed here to isolate the mesh phasing, in the linear regime:

* the stiffness variation is off (``stiffness_harmonics = []`` on both meshes);
* every sun-planet and ring-planet mesh carries a transmission error of 0.25 um at each of the
  mesh orders 1..6 (``transmission_error_harmonics``, cosines), each mesh with its own phase;
* the input torque is 300 N m, so every mesh stays in contact (checked: the smallest
  deflection over the motion is printed) and the equations are linear and time-invariant;
* Lambda = 0.12: the six orders (0.12 ... 0.72) lie below the first natural frequency, so
  no order is singled out by a resonance.

"sequential" is the phasing that follows from the tooth counts and the planet angles
(Parker & Lin 2004; the default); "in phase" sets ``planets.sun_mesh_phases`` and
``planets.ring_mesh_phases`` to 0 for every planet.  The steady state is solved by harmonic
balance (R = 12: exact for this linear system to round-off) and checked against CVODES.
Parker (2000): with identical, equally spaced, sequentially phased planets, order l of the
rotational response (sun, carrier, ring) vanishes unless l Z_s / N is an integer -- for
Z_s = 25 only the orders 3 and 6 with three planets and 4 with four.  The planets themselves
respond at every order.

    python examples/planetary_phasing.py [--fast] [--out DIR] [--json FILE]

Prints the amplitudes per order and the suppression ratios; writes DIR/planetary_phasing.png
(default DIR = docs/gallery) and, with --json, the numbers printed.  A few seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from fractions import Fraction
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
ORDERS = np.arange(1, 7)
ERROR = 0.25e-6  # m per order, on every sun-planet and ring-planet mesh
TORQUE = 300.0  # N m on the sun
MESH_FREQUENCY = 0.12
HARMONICS = 12
SAMPLES = 256  # per mesh period, for the rotations' Fourier analysis
BODIES = (("input", "sun (input shaft)"), ("output", "carrier (output shaft)"), ("stage1.planet1", "planet 1"))
SHORT = {"input": "sun", "output": "carrier", "stage1.planet1": "planet 1"}
PHASINGS = ("in phase", "sequential")


def stage_model(name: str, phasing: str):
    path = ROOT / "models" / f"{name}.toml"
    with open(path, "rb") as fh:
        doc = tomllib.load(fh)
    stage = doc["planetary"][0]
    errors = [[ERROR, 0.0] for _ in ORDERS]
    for mesh in ("sun_mesh", "ring_mesh"):
        stage[mesh]["stiffness_harmonics"] = []
        stage[mesh]["transmission_error_harmonics"] = errors
    if phasing == "in phase":
        count = stage["planets"]["count"]
        stage["planets"]["sun_mesh_phases"] = [0.0] * count
        stage["planets"]["ring_mesh_phases"] = [0.0] * count
    for shaft in doc["shaft"]:
        if shaft["name"] == stage["sun"]["shaft"]:
            shaft["torque"] = TORQUE
    doc["model"]["name"] = f"{doc['model']['name']}, {phasing}"
    return parse_model(doc, source=f"{path.relative_to(ROOT)} ({phasing}, errors at orders 1-6)")


def rotation_spectrum(model, system, t, states, mesh_frequency):
    """Amplitudes (rad) of every turning body's rotation at the mesh orders 1..6, from one mesh period."""
    rot = shaft_rotations(model)
    theta = rot.rotations(system, t, states, mesh_frequency)
    coeffs = fourier.coefficients_from_samples(theta, (len(t) - 1) // 2)
    amps = fourier.harmonic_amplitudes(coeffs)[:, : len(ORDERS)]
    return {n: amps[i] for i, n in enumerate(rot.names)}


def smallest_deflection(model, states):
    gamma = np.asarray(model.system_parameters.element_map, dtype=float)
    return float((states[:, : gamma.shape[1]] @ gamma.T).min())


def analyse(name: str, phasing: str, *, fast: bool):
    model = stage_model(name, phasing)
    system = model.system()
    orbit = gc.solve_orbit(system, MESH_FREQUENCY, harmonics=HARMONICS)
    if not orbit.success:
        raise gc.ConvergenceError(f"{model.name}: the HB orbit did not converge ({orbit.message})")
    t = np.arange(SAMPLES) / SAMPLES * orbit.period
    states = orbit.state(t).T
    spectrum = rotation_spectrum(model, system, t, states, MESH_FREQUENCY)
    # the same from CVODES: the last mesh period of a record after the transient has decayed
    sim = gc.simulate(system, MESH_FREQUENCY, transient=40 if fast else 120, periods=2, samples_per_period=SAMPLES,
                      rtol=1e-10, atol=1e-12)
    window = slice(len(sim.x) - 1 - SAMPLES, len(sim.x) - 1)
    ni = rotation_spectrum(model, system, sim.t[window], sim.x[window], MESH_FREQUENCY)
    scale = max(float(np.max(v)) for v in spectrum.values())
    ni_difference = max(float(np.max(np.abs(spectrum[n] - ni[n]))) for n in spectrum) / scale
    return {"model": model, "spectrum": spectrum, "ni_difference": ni_difference,
            "smallest_deflection": smallest_deflection(model, states),
            "backlash": float(np.min(model.system_parameters.backlash)),
            "phases": [round(float(p), 6) for p in model.reduction.element_phases]}


def surviving(order: int, sun_teeth: int, count: int) -> bool:
    return Fraction(order * sun_teeth, count).denominator == 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fast", action="store_true", help="shorter CVODES transient for the check (the tests)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "gallery"), help="directory of the PNG (default docs/gallery)")
    ap.add_argument("--json", metavar="FILE", help="also write the numbers printed to FILE")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    stages = {"planetary_3p": 3, "planetary_4p": 4}
    results, data = {}, {"mesh_frequency": MESH_FREQUENCY, "error_per_order_m": ERROR, "torque": TORQUE,
                         "orders": ORDERS.tolist(), "stages": {}}
    for name, count in stages.items():
        for phasing in PHASINGS:
            results[name, phasing] = analyse(name, phasing, fast=args.fast)
    print(f"Lambda = {MESH_FREQUENCY}, transmission error {ERROR * 1e6:.2f} um at orders 1-6 on every mesh, "
          f"no stiffness variation, sun torque {TORQUE:g} N m; amplitudes of the vibratory rotation in urad")
    for name, count in stages.items():
        zs = results[name, "sequential"]["model"].reduction.stages[0].sun.teeth
        keep = [int(l) for l in ORDERS if surviving(int(l), zs, count)]
        print(f"\n{name}: N = {count}, Z_s = {zs}; orders with l Z_s / N an integer: {keep}")
        entry = {"planets": count, "sun_teeth": zs, "surviving_orders": keep, "phasings": {}}
        for phasing in PHASINGS:
            r = results[name, phasing]
            print(f"  {phasing}: mesh phases {r['phases']}; smallest deflection {r['smallest_deflection']:.3f} "
                  f"(contact kept above b = {r['backlash']:.0f}); HB - NI {r['ni_difference']:.1e} of the largest")
            entry["phasings"][phasing] = {"mesh_phases": r["phases"], "smallest_deflection": r["smallest_deflection"],
                                          "hb_minus_ni_relative": r["ni_difference"],
                                          "amplitudes_rad": {b: r["spectrum"][b].tolist() for b, _ in BODIES}}
        print("    order" + " " * 16 + "".join(f"{int(l):>11d}" for l in ORDERS))
        for body, label in BODIES:
            for phasing in PHASINGS:
                amps = results[name, phasing]["spectrum"][body] * 1e6
                print(f"    {SHORT[body]:9s} {phasing:10s} " + "".join(f"{a:11.3e}" for a in amps))
        ratios = {}
        for body, label in BODIES[:2]:
            seq = results[name, "sequential"]["spectrum"][body]
            inp = results[name, "in phase"]["spectrum"][body]
            sup = [int(l) for l in ORDERS if int(l) not in keep]
            ratios[body] = {"suppressed": max(float(seq[l - 1] / inp[l - 1]) for l in sup),
                            "surviving": [float(seq[l - 1] / inp[l - 1]) for l in keep]}
            print(f"    {label}: sequential / in phase at the suppressed orders {sup}: at most "
                  f"{ratios[body]['suppressed']:.1e}; at the orders {keep}: "
                  f"{', '.join(f'{x:.6f}' for x in ratios[body]['surviving'])}")
        entry["ratios"] = ratios
        data["stages"][name] = entry

    # ---- figure: rows = stages, columns = bodies; grouped bars per order
    fig, axes = plt.subplots(len(stages), len(BODIES), figsize=(12, 6.6), squeeze=False)
    width = 0.38
    colours = {"in phase": "tab:gray", "sequential": "tab:blue"}
    for row, (name, count) in enumerate(stages.items()):
        keep = data["stages"][name]["surviving_orders"]
        for col, (body, label) in enumerate(BODIES):
            ax = axes[row, col]
            for k, phasing in enumerate(PHASINGS):
                amps = results[name, phasing]["spectrum"][body] * 1e6
                ax.bar(ORDERS + (k - 0.5) * width, amps, width, color=colours[phasing], label=phasing, zorder=2)
            top = max(float(np.max(results[name, p]["spectrum"][body])) for p in PHASINGS) * 1e6
            ax.set_ylim(0, top * 1.18)
            if col < 2:
                for l in ORDERS:
                    if int(l) not in keep:
                        ax.text(l + 0.5 * width, top * 0.02, "≈0", ha="center", va="bottom", fontsize=8,
                                color="tab:blue")
            for l in keep:
                ax.axvspan(l - 0.5, l + 0.5, color="tab:orange", alpha=0.15, lw=0, zorder=0)
            ax.set_xticks(ORDERS)
            ax.set_xlim(0.4, len(ORDERS) + 0.6)
            ax.grid(axis="y", alpha=0.3, zorder=1)
            ax.set_axisbelow(True)
            ax.set_title(f"{label}, N = {count}", fontsize=10)
            if row == len(stages) - 1:
                ax.set_xlabel("mesh order l")
            if col == 0:
                ax.set_ylabel("rotation amplitude [µrad]")
        axes[row, 0].legend(fontsize=8, loc="upper left")
        axes[row, 1].text(0.02, 0.97, f"shaded: $l Z_s / N$ an integer (l = {', '.join(map(str, keep))})",
                          transform=axes[row, 1].transAxes, fontsize=8, va="top")
    fig.suptitle(f"Mesh phasing, $Z_s$ = 25: transmission error {ERROR * 1e6:.2f} µm at orders 1-6 on every mesh, "
                 f"Λ = {MESH_FREQUENCY}, linear regime (HB, R = {HARMONICS})", fontsize=11)
    fig.tight_layout()
    path = out / "planetary_phasing.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=1))
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
