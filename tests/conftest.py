"""Test-session settings that must precede every import of numpy."""

import os

# The solvers' dense algebra is on small matrices, where OpenBLAS threads only contend (see
# gear_casadi/__init__.py); the tests run the solvers as the `gear-casadi` command does.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


import pytest  # noqa: E402


@pytest.fixture
def failing_cvodes(monkeypatch):
    """Every CVODES integration of gear_casadi.ni.integration fails as CVODES does (CV_TOO_MUCH_WORK)."""
    import gear_casadi.ni.integration as integration

    def failing(*args, **kwargs):
        def call(**_):
            raise RuntimeError('cvodes_interface.cpp: CVode returned "CV_TOO_MUCH_WORK"')
        call.stats = lambda: {}
        return call

    monkeypatch.setattr(integration, "_integrator_for", failing)


# ---------------------------------------------------------------------------
# child processes of a test

import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

# Exec'd in front of every child: SIGINT back to its default disposition first.  A job started in
# the background by a non-interactive shell (`cmd &`, nohup, many CI runners) has SIGINT ignored,
# and an ignored signal stays ignored across fork and exec; Python then installs no
# KeyboardInterrupt handler and a test's SIGINT would do nothing.  (A wrapper, not preexec_fn,
# which is unsafe when the test process has threads.)
_DEFAULT_SIGINT = ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
                   "os.execv(sys.argv[1], sys.argv[1:])")


class ChildProcesses:
    """Start, wait for and clean up the subprocesses of one test (the ``child_processes`` fixture).

    Every child runs with SIGINT at its default disposition whatever the test process inherited,
    in its own session (its own process group: a Ctrl-C typed at the terminal reaches the test
    runner only, and a timeout kills the child's whole group), and is killed at the end of the
    test if it is still running.
    """

    def __init__(self):
        self._procs: list[subprocess.Popen] = []

    def start(self, argv, **popen) -> subprocess.Popen:
        """``subprocess.Popen(argv, **popen)`` with SIGINT restored and a process group of its own."""
        argv = [str(a) for a in argv]
        proc = subprocess.Popen([sys.executable, "-c", _DEFAULT_SIGINT, *argv], start_new_session=True, **popen)
        self._procs.append(proc)
        return proc

    def kill(self, proc: subprocess.Popen) -> None:
        """SIGKILL the child's process group (the child and whatever it started) and reap it."""
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        try:
            proc.communicate(timeout=30)
        except (subprocess.TimeoutExpired, ValueError):
            proc.wait(timeout=30)

    def communicate(self, proc: subprocess.Popen, timeout: float = 120.0):
        """``proc.communicate()``; on timeout the child is killed and the test fails, saying so."""
        try:
            return proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill(proc)
            pytest.fail(f"{proc.args[3:]} did not finish within {timeout:g} s: killed")

    def run(self, argv, timeout: float = 300.0, **popen) -> subprocess.CompletedProcess:
        """Like ``subprocess.run(argv, capture_output=True, text=True, timeout=timeout)``."""
        proc = self.start(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)
        out, err = self.communicate(proc, timeout)
        return subprocess.CompletedProcess(argv, proc.returncode, out, err)

    def close(self) -> None:
        for proc in self._procs:
            self.kill(proc)
            try:  # what the child started in its group and left behind (its pid stays the group's id)
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


@pytest.fixture
def child_processes():
    """A :class:`ChildProcesses`; every child still running at the end of the test is killed."""
    children = ChildProcesses()
    try:
        yield children
    finally:
        children.close()
