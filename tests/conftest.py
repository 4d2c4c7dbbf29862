"""Test-session settings that must precede every import of numpy."""

import os

# The solvers' dense algebra is on small matrices, where OpenBLAS threads only contend (see
# gear_casadi/__init__.py); a test module that imports numpy before gear_casadi would miss that.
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
