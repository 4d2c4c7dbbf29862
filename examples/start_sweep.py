"""Frequency responses started everywhere over the first resonances of every shipped model.

Run:  python examples/start_sweep.py [--models gear_pair idler_train] [--spacing 0.05] [--stability none]

For each shipped model (``models/*.toml``) the range of the sweep is the first resonance of
its first mode: Lambda from 0.5 omega_1 to 1.25 omega_1 (omega_1 the lowest natural frequency
of the model in contact, rounded outwards to the spacing).  ``gear-casadi hbm MODEL
--period-multiple 1 --from A --to B`` is run as a user would (a subprocess, its exit code and
its ``--json`` output) for every start A of the grid with B the upper end, and once from the
upper end down to the lower one.  The table prints, per run, the exit code, the range of Lambda
the branch covered, whether that is the requested one, and why a run ended short (the
branch's ``end`` and message).  A start where the first orbit does not converge is listed
with its error: making those converge is the start's business, not the continuation's.

Exit status: 0 when every run whose first orbit converged exited 0 and covered [A, B], else 1.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"


# A train with no mean load has no natural frequency "in contact" to centre its range on: its
# teeth float in the backlash.  gear_rattle's 1T motion impacts both flanks from Lambda = 0.5 up to
# the grazing fold at 0.89, above which it floats free of contact (no impacts: its mean is
# undetermined, no isolated orbit); below 0.5 integration finds 3T, 2T and chaos.
RANGES = {"gear_rattle": (0.5, 0.85)}


def sweep_range(model_path: Path, spacing: float) -> tuple[float, float]:
    """(low, high): 0.5 to 1.25 times the lowest natural frequency, rounded outwards to ``spacing``
    (or the model's entry in RANGES)."""
    from gear_casadi import load_model

    if model_path.stem in RANGES:
        return RANGES[model_path.stem]

    w1 = float(min(load_model(model_path).natural_frequencies))
    lo = max(spacing, spacing * math.floor(0.5 * w1 / spacing + 1e-9))
    hi = spacing * math.ceil(1.25 * w1 / spacing - 1e-9)
    return round(lo, 10), round(hi, 10)


def run_one(model_path: Path, a: float, b: float, *, stability: str, timeout: float) -> dict:
    """One ``hbm`` run: {"exit", "covered", "complete", "why"}."""
    cmd = [sys.executable, "-m", "gear_casadi", "hbm", str(model_path), "--period-multiple", "1",
           "--from", f"{a:g}", "--to", f"{b:g}", "--stability", stability, "--json"]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return {"exit": None, "covered": None, "complete": False, "why": f"timed out after {timeout:g} s",
                "start": True}
    rec = {"exit": done.returncode, "covered": None, "complete": False, "why": "", "start": True}
    try:
        out = json.loads(done.stdout)
    except json.JSONDecodeError:
        err = done.stderr.strip().splitlines()
        rec["why"] = err[-1] if err else "no output"
        rec["start"] = not ("no 1T orbit" in rec["why"] or "Newton did not reach" in rec["why"])
        return rec
    br = out["branches"][0]
    lam = br["mesh_frequency"]
    lo, hi = min(lam), max(lam)
    rec["covered"] = (lo, hi)
    want_lo, want_hi = min(a, b), max(a, b)
    rec["complete"] = bool(lo <= want_lo + 1e-9 and hi >= want_hi - 1e-9)
    rec["why"] = "" if (done.returncode == 0 and rec["complete"]) else f"{br['end']}: {br['message']}"
    return rec


def sweep(names, *, spacing: float = 0.05, stability: str = "product", timeout: float = 600.0):
    """Yield one record per run: {"model", "from", "to", "exit", "covered", "complete", "why", "start"}."""
    for name in names:
        path = MODELS / f"{name}.toml"
        lo, hi = sweep_range(path, spacing)
        n = int(round((hi - lo) / spacing))
        runs = [(round(lo + k * spacing, 10), hi) for k in range(n)] + [(hi, lo)]
        for a, b in runs:
            yield {"model": name, "from": a, "to": b,
                   **run_one(path, a, b, stability=stability, timeout=timeout)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=None,
                    help="shipped model names (default: every models/*.toml)")
    ap.add_argument("--spacing", type=float, default=0.05, help="spacing of the starts A (default 0.05)")
    ap.add_argument("--stability", choices=("product", "cvodes", "none"), default="product")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per run at most (default 600)")
    args = ap.parse_args(argv)
    names = args.models or sorted(p.stem for p in MODELS.glob("*.toml"))
    print(f"{'model':34s} {'A':>6s} {'B':>6s} {'exit':>4s}  {'covered':19s} why")
    bad = no_start = total = 0
    for rec in sweep(names, spacing=args.spacing, stability=args.stability, timeout=args.timeout):
        total += 1
        cov = "-" if rec["covered"] is None else f"[{rec['covered'][0]:.4f}, {rec['covered'][1]:.4f}]"
        if not rec["start"]:
            no_start += 1
            mark = "start"
        elif rec["exit"] == 0 and rec["complete"]:
            mark = ""
        else:
            bad += 1
            mark = "SHORT"
        print(f"{rec['model']:34s} {rec['from']:6.2f} {rec['to']:6.2f} {str(rec['exit']):>4s}  {cov:19s} {mark} "
              f"{rec['why'][:160]}", flush=True)
    print(f"{total} runs: {total - bad - no_start} complete, {bad} ended short during continuation, "
          f"{no_start} without a first orbit")
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
