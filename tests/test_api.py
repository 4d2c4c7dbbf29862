"""The curated public API: one entry per task and the result types at the package root."""

from __future__ import annotations

import subprocess
import sys

import pytest

import gear_casadi as gc

ENTRIES = ("load_model", "simulate", "sweep", "coexisting_motions", "largest_lyapunov_exponent", "solve_orbit",
           "frequency_response", "continue_branch", "floquet_multipliers", "shoot", "certify_special_points",
           "run_study", "stability_chart", "generate_code", "save_branches", "load_branches", "load_branch")
OPTIONS = ("HarmonicBalanceOptions", "ContinuationOptions", "StabilityOptions", "CertifyOptions")
RESULTS = ("SimulationResult", "SweepResult", "PeriodicOrbit", "Branch", "BranchEnd", "SpecialPoint",
           "FrequencyResponse", "FloquetResult", "ShootingResult", "StudyResult", "SpecialPointCurve")


@pytest.mark.parametrize("name", ENTRIES + OPTIONS + RESULTS)
def test_the_root_exports_every_task_option_and_result(name):
    assert name in gc.__all__
    assert getattr(gc, name) is not None


def test_internals_are_not_exported_and_their_old_root_names_warn():
    for name in ("hb_functions", "build_system", "two_mesh_system"):
        assert name not in gc.__all__
        with pytest.warns(DeprecationWarning, match=f"gear_casadi.{name}' is deprecated"):
            getattr(gc, name)
    with pytest.raises(AttributeError):
        gc.no_such_name  # noqa: B018


def test_importing_the_package_changes_no_environment_and_loads_no_solver():
    code = ("import os, sys; before = dict(os.environ); import gear_casadi; "
            "assert dict(os.environ) == before; "
            "assert 'casadi' not in sys.modules and 'numpy' not in sys.modules, sorted(sys.modules)")
    env = {k: v for k, v in __import__("os").environ.items() if k != "OPENBLAS_NUM_THREADS"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


def test_old_module_paths_of_moved_names_still_work_and_warn():
    from gear_casadi.periodic import orbit
    from gear_casadi.stability import multipliers

    with pytest.warns(DeprecationWarning, match="periodic.orbit.solve_orbit"):
        from gear_casadi.periodic.harmonic_balance import solve_orbit
    assert solve_orbit is orbit.solve_orbit
    with pytest.warns(DeprecationWarning, match="stability.multipliers.multiplier_distance"):
        from gear_casadi.stability.floquet import multiplier_distance
    assert multiplier_distance is multipliers.multiplier_distance
