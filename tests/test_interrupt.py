"""Ctrl-C is an interruption everywhere: a real SIGINT sent to a subprocess while CVODES runs.

The subprocesses come from the ``child_processes`` fixture (tests/conftest.py): SIGINT at its default in
them even when this test run inherited it ignored, and killed when they outlive a timeout."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _interrupt_after(children, code: str, delay: float, marker: str = "started") -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter, SIGINT it ``delay`` s after it prints ``marker``."""
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
    proc = children.start([sys.executable, "-c", textwrap.dedent(code)], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    assert proc.stdout.readline().strip() == marker
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    out, err = children.communicate(proc, timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def test_sigint_inside_cvodes_is_a_keyboard_interrupt_not_a_numerical_failure(child_processes):
    # Without the guard CasADi turns the interrupt into "CV_RHSFUNC_FAIL" and simulate reports
    # a failed integration (success False) as if the model had failed.
    code = """
        import gear_casadi as gc
        system = gc.load_model("models/al_shyyab_2005.toml").system()
        print("started", flush=True)
        try:
            r = gc.simulate(system, 3.8, periods=1_000_000, transient=0, samples_per_period=4)
            print("returned", r.success, r.message)
        except KeyboardInterrupt:
            print("interrupted")
    """
    run = _interrupt_after(child_processes, code, 2.0)
    assert run.stdout.strip().splitlines()[-1] == "interrupted", (run.stdout, run.stderr)


def test_guard_turns_a_swallowed_interrupt_into_keyboard_interrupt(child_processes):
    code = """
        import signal, os
        from gear_casadi.interrupt import guard, interrupted
        print("started", flush=True)
        try:
            with guard():
                try:
                    signal.pause()          # the signal arrives here; a numerical-failure handler swallows it
                except KeyboardInterrupt as exc:
                    raise RuntimeError("rhs failed") from exc
        except KeyboardInterrupt:
            print("interrupted", interrupted(), signal.getsignal(signal.SIGINT) is signal.default_int_handler)
    """
    run = _interrupt_after(child_processes, code, 0.5)
    assert run.stdout.strip().splitlines()[-1] == "interrupted True True", (run.stdout, run.stderr)


def test_guard_leaves_a_programs_own_handler_alone():
    import signal as sig

    from gear_casadi.interrupt import guard

    def mine(signum, frame):
        pass

    previous = sig.signal(sig.SIGINT, mine)
    try:
        with guard():
            assert sig.getsignal(sig.SIGINT) is mine
    finally:
        sig.signal(sig.SIGINT, previous)


@pytest.mark.parametrize("argv", [
    ["simulate", "models/al_shyyab_2005.toml", "--mesh-frequency", "3.8", "--periods", "1000000",
     "--samples-per-period", "4"],
])
def test_cli_exits_130_on_sigint(argv, child_processes):
    code = f"""
        import sys
        from gear_casadi.cli import main
        print("started", flush=True)
        sys.exit(main({argv!r}))
    """
    run = _interrupt_after(child_processes, code, 2.0)
    assert run.returncode == 130, (run.returncode, run.stdout, run.stderr)
    assert "Traceback" not in run.stderr
    assert "interrupted" in run.stderr


def _interrupt_cli_when(children, argv: list[str], ready, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Start the CLI, SIGINT it as soon as ``ready()`` is true (polled), return the finished process."""
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
    proc = children.start([sys.executable, "-m", "gear_casadi", *argv], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    t0 = time.monotonic()
    while not ready():
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"finished before it could be interrupted: {proc.returncode} {err}")
        if time.monotonic() - t0 > timeout:
            children.kill(proc)
            raise AssertionError("never became ready")
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = children.communicate(proc, timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def test_hbm_switch_interrupted_keeps_its_finished_branches(tmp_path, child_processes):
    import json

    out = tmp_path / "hbm"
    argv = ["hbm", "models/al_shyyab_2005.toml", "--harmonics", "12", "--from", "4.5", "--to", "0.5", "--switch",
            "--max-period-multiple", "8", "--out", str(out)]
    # the signal lands the moment the first branch file appears: between it and its manifest
    run = _interrupt_cli_when(child_processes, argv, lambda: (out / "branch_0.csv").exists())
    assert run.returncode == 130 and "interrupted" in run.stderr and "Traceback" not in run.stderr, run.stderr
    manifest = json.loads((out / "branch.json").read_text())
    from gear_casadi.results import load_branch

    assert manifest["complete"] is False and len(manifest["branches"]) >= 1
    assert sorted(p.name for p in out.glob("branch_*.csv")) == sorted(r["file"] for r in manifest["branches"])
    branches = [load_branch(out / r["file"], r) for r in manifest["branches"]]
    assert all(len(b.mesh_frequency) > 2 for b in branches)


def test_serial_study_interrupted_then_resumed(tmp_path, child_processes):
    out = tmp_path / "study"
    # twelve values: the eleven after the first take seconds, so the SIGINT sent once the first is on disk lands
    # while the study runs even on a loaded machine (four values all finished within 0.7 s of the first one)
    values = ",".join(str(v) for v in range(50, 650, 50))
    argv = ["study", "models/al_shyyab_2005.toml", "--parameter", "load.input_torque", "--values", values,
            "--harmonics", "8", "--from", "4.5", "--to", "1.5", "--executor", "serial", "--out", str(out)]
    run = _interrupt_cli_when(child_processes, argv, lambda: (out / "value_000" / "branch.json").exists())
    assert run.returncode == 130 and "Traceback" not in run.stderr, run.stderr
    resumed = child_processes.run([sys.executable, "-m", "gear_casadi", *argv, "--resume"], cwd=ROOT,
                                  env={**os.environ, "MPLBACKEND": "Agg"}, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert "read back" in resumed.stdout  # the value finished before the interruption was not recomputed


def test_children_get_sigint_back_and_are_killed_on_timeout(child_processes):
    # as in a CI job started in the background: the test process has SIGINT ignored
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        run = child_processes.run([sys.executable, "-c", "import signal; "
                                   "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)"], timeout=60)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert run.returncode == 0 and run.stdout.strip() == "True", (run.stdout, run.stderr)
    proc = child_processes.start([sys.executable, "-c", "import time; time.sleep(600)"])
    with pytest.raises(pytest.fail.Exception, match="did not finish within 0.5 s: killed"):
        child_processes.communicate(proc, timeout=0.5)
    assert proc.returncode == -signal.SIGKILL
