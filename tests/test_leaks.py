"""Small leaks: back-side impacts in the text, nothing on stderr before an error, exit 130 after Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gear_casadi.cli import main

ROOT = Path(__file__).resolve().parents[1]
BASELINE = (ROOT / "models" / "al_shyyab_2005.toml").read_text()
GEAR_PAIR = (ROOT / "models" / "gear_pair.toml").read_text()
TOPOLOGY = (ROOT / "models" / "three_mesh_chain.toml").read_text()


def _cli(*argv, timeout=300) -> subprocess.CompletedProcess:
    """The CLI in a fresh interpreter: warnings are shown there as a user sees them (once per place)."""
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)}
    env.pop("PYTHONWARNINGS", None)
    return subprocess.run([sys.executable, "-m", "gear_casadi", *map(str, argv)], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=ROOT)


def _replaced(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


# --- back-side impacts ----------------------------------------------------------------------

def test_simulate_text_reports_back_side_impacts_as_the_json_does(tmp_path, capsys):
    # 40 um of transmission error on a 30 um half backlash near resonance: double-sided impacts
    model = tmp_path / "pair.toml"
    model.write_text(_replaced(GEAR_PAIR, "stiffness_harmonics = [[0.3, 0.0]]",
                               "stiffness_harmonics = [[0.3, 0.0]]\ntransmission_error_harmonics = [[40e-6, 0.0]]"))
    assert main(["simulate", str(model), "-L", "0.9", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["back_contact"] == [True] and doc["contact_loss"] == [True]
    assert main(["simulate", str(model), "-L", "0.9"]) == 0
    rows = {ln[:42].strip(): ln[42:].split() for ln in capsys.readouterr().out.splitlines() if len(ln) > 42}
    assert rows["back-side impacts (p < -b somewhere)"] == ["True"]
    assert rows["contact loss (|p| < b somewhere)"] == ["True"]


def test_simulate_text_names_back_side_impacts_per_mesh(capsys):
    # a topology model: one entry per named element, the same values as the JSON
    assert main(["simulate", "three_mesh_chain", "-L", "0.6", "--json", "--periods", "16", "--transient", "64"]) in (0, 1)
    doc = json.loads(capsys.readouterr().out)
    main(["simulate", "three_mesh_chain", "-L", "0.6", "--periods", "16", "--transient", "64"])
    out = capsys.readouterr().out
    def row(start):
        values = next(ln for ln in out.splitlines() if ln.startswith(start))[42:]
        # one aligned column per coordinate-element, or "name value" pairs for other elements
        return values.split() if "," not in values else [p.split()[-1] for p in values.split(",")]

    assert row("back-side impacts") == [str(v) for v in doc["back_contact"]]
    assert row("contact loss") == [str(v) for v in doc["contact_loss"]]


# --- nothing before the error ---------------------------------------------------------------

NOISY = [
    # the balancing torque overflows in the reduction (was: RuntimeWarning from topology.py)
    ("gear_pair torque 1e308", "pair_t", lambda: _replaced(GEAR_PAIR, "torque = 100.0", "torque = 1e308"), ["info"]),
    # k b_c overflows: the force per unit deflection (was: a warning, then exit 0 with inf forces)
    ("b_c 1e300 m", "base_bc", lambda: _replaced(BASELINE, "length = 30e-6", "length = 1e300"), ["simulate", "-L", "1"]),
    ("topology b_c 1e300 m", "chain_bc", lambda: _replaced(TOPOLOGY, "length = 30e-6", "length = 1e300"),
     ["simulate", "-L", "1"]),
]


@pytest.mark.parametrize("label, name, text, argv", NOISY, ids=[c[0] for c in NOISY])
def test_overflowing_model_values_give_one_error_line(tmp_path, label, name, text, argv):
    path = tmp_path / f"{name}.toml"
    path.write_text(text())
    run = _cli(argv[0], path, *argv[1:])
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    assert run.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), run.stderr
    assert "Warning" not in run.stderr and str(path) in lines[0]


@pytest.mark.parametrize("argv", [
    ["simulate", "al_shyyab_2005", "-L", "1", "--initial", "1e308,1e308,1e308,1e308", "--periods", "8"],
    ["simulate", "al_shyyab_2005", "-L", "1", "--initial", "1e200,0,0,0", "--periods", "8"],
    ["simulate", "al_shyyab_2005", "-L", "1e-300", "--periods", "8"],
    ["hbm", "gear_pair", "--start-state", "1e300,0", "--at", "1", "--from", "1", "--to", "0.9", "--harmonics", "4"],
], ids=["initial 1e308", "initial 1e200", "Lambda 1e-300", "start state 1e300"])
def test_overflowing_arguments_give_one_error_line(argv):
    # these used to print CasADi/CVODES warnings or numpy RuntimeWarnings before failing
    run = _cli(*argv)
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    assert run.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), run.stderr
    assert ("--initial" in lines[0] or "--start-state" in lines[0] or "mesh_frequency" in lines[0])


# --- exit 130 after Ctrl-C --------------------------------------------------------------------

def _sigint_when(children, argv, ready, *, delay: float = 0.0, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """Run the CLI as a child of ``children`` (SIGINT at its default, its own process group, killed on
    timeout), SIGINT it ``delay`` s after ``ready()`` holds."""
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(ROOT)}
    proc = children.start([sys.executable, "-m", "gear_casadi", *map(str, argv)], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    t0 = time.monotonic()
    while not ready():
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"finished before it could be interrupted: exit {proc.returncode}: {err}")
        if time.monotonic() - t0 > timeout:
            children.kill(proc)
            raise AssertionError("never became ready")
        time.sleep(0.05)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    out, err = children.communicate(proc, timeout=timeout)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.mark.slow
def test_hbm_switch_stopped_during_continuation_exits_130(tmp_path, child_processes):
    # the first branch is written, then the signal lands while its period-doubling children
    # are continued: the continuation ends INTERRUPTED, the command exits 130 keeping branch 0
    out = tmp_path / "hbm"
    argv = ["hbm", "al_shyyab_2005", "--harmonics", "12", "--from", "4.5", "--to", "0.5", "--switch",
            "--max-period-multiple", "8", "--no-certify", "--out", out]
    run = _sigint_when(child_processes, argv, lambda: (out / "branch_0.csv").exists(), delay=1.0)
    assert run.returncode == 130, (run.returncode, run.stderr)
    assert "Traceback" not in run.stderr and "interrupted" in run.stderr
    manifest = json.loads((out / "branch.json").read_text())
    assert manifest["complete"] is False and len(manifest["branches"]) >= 1
