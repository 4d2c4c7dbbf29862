"""A hostile run of the command line, as a new user trying to break it would do it.

Every case runs ``gear-casadi`` in a subprocess (real exit codes, real signals) and is
classified:

* clear error -- exit 2, one line ``error: ...`` that names the file and field, or the option,
  and says what was expected;
* handled -- a damaged output recomputed with a one-line warning (exit 0), or an interruption
  ending with exit 130 and the finished work kept;
* traceback, internal error, accepted invalid (exit 0 where the input is invalid), other.

Prints one line per case and the counts.  ``--keep DIR`` keeps the work files.

    python examples/hostile_run.py
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE = (ROOT / "models" / "al_shyyab_2005.toml").read_text()
TOPOLOGY = (ROOT / "models" / "three_mesh_chain.toml").read_text()


def cli(*args, timeout=300, env=None):
    return subprocess.run([sys.executable, "-m", "gear_casadi", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "MPLBACKEND": "Agg", **(env or {})}, cwd=ROOT)


def interrupted(args, ready, timeout=120):
    proc = subprocess.Popen([sys.executable, "-m", "gear_casadi", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "MPLBACKEND": "Agg"}, cwd=ROOT)
    t0 = time.monotonic()
    while not ready() and proc.poll() is None and time.monotonic() - t0 < timeout:
        time.sleep(0.05)
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=timeout)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def replaced(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def classify(run, expect: str) -> str:
    err = run.stderr
    if "Traceback" in err:
        return "traceback"
    if "internal error" in err:
        return "internal error"
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    if expect == "error":
        if run.returncode == 0:
            return "accepted invalid"
        if run.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: ") and (
                "expected" in lines[0] or "must be" in lines[0]):
            return "clear error"
        return f"other (exit {run.returncode}: {lines[-1][:100] if lines else ''})"
    if expect == "recompute":
        ok = run.returncode == 0 and any(w in err for w in ("damaged", "recomput", "starting afresh", "afresh"))
        return "handled" if ok else f"other (exit {run.returncode}: {lines[-1][:100] if lines else ''})"
    if expect == "interrupt":
        return "handled" if run.returncode == 130 else f"other (exit {run.returncode})"
    raise ValueError(expect)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", default=None, help="keep the work files in this folder")
    args = ap.parse_args(argv)
    work = Path(args.keep or tempfile.mkdtemp(prefix="gear_casadi_hostile_"))
    work.mkdir(parents=True, exist_ok=True)

    def model(name: str, text: str) -> Path:
        p = work / f"{name}.toml"
        p.write_text(text)
        return p

    cases: list[tuple[str, str, callable]] = []

    def case(label, expect, fn):
        cases.append((label, expect, fn))

    # Models that used to load although invalid
    case("kappa's minimum between the samples", "error", lambda: cli("info", model("kappa", replaced(
        BASELINE, "stiffness_harmonics = [[[0.3, 0.0]], [[0.3, 0.0]]]",
        "stiffness_harmonics = [[[0.9999952, 0.049087]], [[0.3, 0.0]]]"))))
    case("b_c = 5e-324", "error", lambda: cli("info", model("bc", replaced(BASELINE, "length = 30e-6", "length = 5e-324"))))
    case("transmission error 1e308 m", "error", lambda: cli("info", model("te", replaced(
        BASELINE, "frequency_ratio = 1", "frequency_ratio = 1\ntransmission_error_harmonics = [[[1e308, 0.0]], []]"))))
    case("input torque 1e308 N m", "error", lambda: cli("info", model("t", replaced(BASELINE, "input_torque = 100.0",
                                                                                    "input_torque = 1e308"))))
    # Models that used to end in an internal error
    for label, old, new in [
        ("inertia 1e-300", "inertia = [0.074,", "inertia = [1e-300,"),
        ("inertia 1e300", "inertia = [0.074, 0.0046, 0.0375, 0.0023]", "inertia = [1e300, 1e300, 1e300, 1e300]"),
        ("radius 1e-300", "base_radius = [0.10,", "base_radius = [1e-300,"),
        ("radius 1e300", "base_radius = [0.10, 0.05, 0.10, 0.05]", "base_radius = [1e300, 1e300, 1e300, 1e300]"),
        ("omega_c 1e-300", "frequency = 9874.0", "frequency = 1e-300"),
        ("omega_c 1e300", "frequency = 9874.0", "frequency = 1e300"),
    ]:
        case(label, "error", lambda o=old, n=new, lb=label: cli("info", model(lb.replace(" ", "_"), replaced(BASELINE, o, n))))
    case("TOML nested 100 000 deep", "error",
         lambda: cli("info", model("deep", "x = " + "[" * 100_000 + "]" * 100_000 + "\n")))
    case("20 000 stiffness harmonics", "error", lambda: cli("info", model("many", replaced(
        BASELINE, "stiffness_harmonics = [[[0.3, 0.0]], [[0.3, 0.0]]]",
        "stiffness_harmonics = [[" + ", ".join(["[0.0, 0.0]"] * 20_000) + "], [[0.3, 0.0]]]"))))
    case("info /dev/zero", "error", lambda: cli("info", "/dev/zero"))
    case("hbm --harmonics 10000", "error", lambda: cli("hbm", "al_shyyab_2005", "--harmonics", "10000"))
    case("mesh stiffness 1e308", "error", lambda: cli("hbm", model("k", replaced(
        BASELINE, "mean_stiffness = [5e8, 2.5e8]", "mean_stiffness = [1e308, 2.5e8]")), "--from", "3", "--to", "2"))
    case("mesh damping 1e308", "error", lambda: cli("hbm", model("c", replaced(
        BASELINE, "damping = [2721.0, 1360.0]", "damping = [1e308, 1360.0]")), "--from", "3", "--to", "2"))
    case("zero load, no excitation", "error", lambda: cli("hbm", model("unloaded", replaced(
        TOPOLOGY, "torque = 50.0", "torque = 0.0")), "--from", "1", "--to", "0.5"))
    case("topology: a loop of meshes", "error", lambda: cli("info", model("loop", TOPOLOGY + """
[[coupling]]
name = "loop"
shafts = ["input", "output"]
stiffness = 1e5
""")))
    # Output paths
    existing = work / "existing_file"
    existing.write_text("x")
    case("hbm --out an existing file", "error", lambda: cli("hbm", "gear_pair", "--out", existing))
    case("hbm --out under a file", "error", lambda: cli("hbm", "gear_pair", "--out", existing / "sub"))
    case("bifurcation --out an existing file", "error",
         lambda: cli("bifurcation", "gear_pair", "--from", "1.2", "--to", "1.0", "--step", "-0.1", "--out", existing))
    case("study --out an existing file", "error", lambda: cli("study", "gear_pair", "--parameter",
                                                               "shaft.input.torque", "--values", "50,100", "--out",
                                                               existing))
    case("hbm --plot under a file", "error", lambda: cli("hbm", "gear_pair", "--plot", existing / "x.png"))
    # Accepted but meaningless
    case("--rtol 10", "error", lambda: cli("simulate", "al_shyyab_2005", "-L", "3.8", "--rtol", "10"))
    case("--mesh-frequency 1e308", "error", lambda: cli("simulate", "al_shyyab_2005", "--mesh-frequency", "1e308"))
    case("--period-multiple 1024", "error", lambda: cli("hbm", "al_shyyab_2005", "--period-multiple", "1024"))
    case("--periods 2000000000", "error", lambda: cli("simulate", "al_shyyab_2005", "-L", "3.8", "--periods",
                                                      "2000000000"))
    case("model name with a newline and ANSI escapes", "error", lambda: cli("info", model("ansi", replaced(
        BASELINE, 'name = "al-shyyab-kahraman-2005"', 'name = "x\\n\\u001b[31mred"'))))

    # Damaged outputs: a small sweep and a small study, damaged, then resumed
    sweep = work / "sweep"
    sweep_args = ("bifurcation", "al_shyyab_2005", "--from", "3.9", "--to", "3.5", "--step", "-0.1",
                  "--transient", "40", "--record", "8", "--out", sweep)

    def damaged_sweep(how):
        def run():
            import shutil

            shutil.rmtree(sweep, ignore_errors=True)
            first = cli(*sweep_args)
            assert first.returncode == 0, first.stderr
            records = sorted((sweep / "records").glob("*.npz"))
            if how == "truncate":
                records[0].write_bytes(records[0].read_bytes()[:50])
            elif how == "random":
                records[-1].write_bytes(os.urandom(2000))
            else:
                (sweep / "sweep.json").write_text((sweep / "sweep.json").read_text()[:40])
            return cli(*sweep_args, "--resume")
        return run

    case("sweep record truncated, --resume", "recompute", damaged_sweep("truncate"))
    case("sweep record random bytes, --resume", "recompute", damaged_sweep("random"))
    case("sweep.json half written, --resume", "recompute", damaged_sweep("manifest"))
    study = work / "study"
    study_args = ("study", "al_shyyab_2005", "--parameter", "load.input_torque", "--values", "50,150",
                  "--harmonics", "6", "--from", "4.5", "--to", "3.5", "--executor", "serial", "--out", study)

    def cut_study():
        import shutil

        shutil.rmtree(study, ignore_errors=True)
        first = cli(*study_args)
        assert first.returncode == 0, first.stderr
        csv = sorted(study.glob("value_*/branch_0.csv"))[0]
        csv.write_text("\n".join(csv.read_text().splitlines()[:4]) + "\n")  # the header and 3 rows
        return cli(*study_args, "--resume")

    case("study branch CSV cut to 3 rows, --resume", "recompute", cut_study)
    case("study into a used folder without --resume", "error", lambda: cli(*study_args))

    # Interruptions
    case("Ctrl-C in simulate (inside CVODES)", "interrupt", lambda: interrupted(
        ("simulate", "al_shyyab_2005", "-L", "3.8", "--periods", "1000000", "--samples-per-period", "4"),
        lambda: False, timeout=3))
    hbm_out = work / "hbm"
    case("Ctrl-C in hbm --switch", "interrupt", lambda: interrupted(
        ("hbm", "al_shyyab_2005", "--switch", "--max-period-multiple", "8", "--out", hbm_out),
        lambda: (hbm_out / "branch_0.csv").exists()))
    st_out = work / "study_int"
    case("Ctrl-C in a serial study", "interrupt", lambda: interrupted(
        ("study", "al_shyyab_2005", "--parameter", "load.input_torque", "--values", "50,100,150,200", "--harmonics",
         "8", "--executor", "serial", "--out", st_out), lambda: (st_out / "value_000" / "branch.json").exists()))

    counts: dict[str, int] = {}
    for label, expect, fn in cases:
        try:
            run = fn()
            outcome = classify(run, expect)
        except (AssertionError, subprocess.TimeoutExpired) as exc:
            outcome = f"other ({type(exc).__name__}: {exc})"
        key = outcome.split(" (")[0]
        counts[key] = counts.get(key, 0) + 1
        print(f"{outcome:18.18s}  {label}")
    print()
    print(f"cases: {len(cases)}; " + ", ".join(f"{k}: {v}" for k, v in sorted(counts.items())))
    for bad in ("traceback", "internal error", "accepted invalid"):
        print(f"{bad}: {counts.get(bad, 0)}")
    print(json.dumps({"cases": len(cases), **counts}))
    return 0 if all(k in ("clear error", "handled") for k in counts) else 1


if __name__ == "__main__":
    raise SystemExit(main())
