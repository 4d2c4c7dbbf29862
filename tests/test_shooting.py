"""Shooting: periodic orbits on the CVODES flow map, stable and unstable, checked
against long integration and an independent scipy DOP853 integration."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from gear_casadi import load_model
from gear_casadi.errors import ParameterError
from gear_casadi.stability.cvodes import period_of
from gear_casadi.stability.multipliers import PERIOD_DOUBLING, multiplier_kind
from gear_casadi.ni.integration import simulate
from gear_casadi.stability.shooting import orbit_distance, shoot

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"


@pytest.fixture(scope="module")
def baseline():
    return load_model(MODEL).system()


def scipy_flow(system, x0, lam, period_multiple, theta=None):
    """Flow and variational equation over one period with DOP853 at rtol 1e-12."""
    th = system.theta if theta is None else theta
    n = system.n_state
    P = period_of(system, lam, period_multiple)

    def f(t, y):
        x = y[:n]
        A = np.array(system.rhs_jacobian(x, t, lam, th))
        return np.concatenate([np.array(system.rhs(x, t, lam, th)).ravel(), (A @ y[n:].reshape(n, n)).ravel()])

    sol = solve_ivp(f, (0.0, P), np.concatenate([x0, np.eye(n).ravel()]), method="DOP853", rtol=1e-12, atol=1e-13)
    return sol.y[:n, -1], sol.y[n:, -1].reshape(n, n)


def test_shooting_converges_to_the_long_integration_orbit(baseline):
    # stable 2T at Lambda = 3.8 with contact loss on mesh 2: settle from rest, then shoot
    # from a state 2 mesh periods earlier than the last Poincare sample.  Its largest
    # multiplier is -0.94, so the transient decays slowly: 1200 mesh periods
    # (0.94^600 ~ 1e-16) make the simulated motion periodic to integration accuracy.
    sim = simulate(baseline, 3.8, transient=1200, periods=8, rtol=1e-10, atol=1e-12)
    assert sim.period_multiple == 2
    sh = shoot(baseline, sim.poincare[-3], 3.8, period_multiple=2)
    # (the settled guess may close to tol already: zero Newton steps)
    assert sh.success and sh.residual <= 1e-9 and 0 <= sh.iterations <= 6
    # the converged x0 is where the simulation's 2T motion passes the section
    # (either of its two Poincare points; the guess picks the one it started at)
    assert_allclose(sh.x0, sim.poincare[-1], atol=1e-7)
    assert sh.stable and sh.max_multiplier < 1
    # independent check of periodicity and multipliers
    xP, M = scipy_flow(baseline, sh.x0, 3.8, 2)
    assert np.max(np.abs(xP - sh.x0)) < 1e-8
    mu_ref = np.linalg.eigvals(M)
    assert np.max(np.abs(np.sort_complex(sh.multipliers) - np.sort_complex(mu_ref))) < 1e-7


def test_shooting_finds_the_unstable_1T_orbit(baseline):
    # inside the parametric instability (3.5, 3.92) of the paper the 1T orbit is
    # unstable: a long integration never reaches it, shooting from the static state does
    lam = 3.7
    guess = np.concatenate([baseline.static_guess, [0.0, 0.0]])
    sh = shoot(baseline, guess, lam)
    assert sh.success and sh.residual <= 1e-9
    assert not sh.stable
    assert sh.max_multiplier > 1.01
    assert multiplier_kind(sh.multipliers[0]) == PERIOD_DOUBLING
    xP, M = scipy_flow(baseline, sh.x0, lam, 1)
    assert np.max(np.abs(xP - sh.x0)) < 1e-8
    assert abs(np.max(np.abs(np.linalg.eigvals(M))) - sh.max_multiplier) < 1e-7
    # the same orbit is reached from a different guess
    sh2 = shoot(baseline, sh.x0 + np.array([0.01, -0.01, 0.005, 0.0]), lam)
    assert sh2.success
    assert_allclose(sh2.x0, sh.x0, atol=1e-8)


def test_1T_instability_range_matches_the_paper(baseline):
    # Sec. 4.1: the 1T motion is unstable within Lambda in (3.5, 3.92), a period doubling
    from gear_casadi.stability.floquet import monodromy_from_state
    from gear_casadi.stability.multipliers import stability_change
    guess = np.concatenate([baseline.static_guess, [0.0, 0.0]])
    res = {}
    for lam in (3.48, 3.53, 3.90, 3.95):
        sh = shoot(baseline, guess, lam, multipliers=False)
        assert sh.success
        res[lam] = monodromy_from_state(baseline, sh.x0, lam)
    assert res[3.48].stable and res[3.95].stable
    assert not res[3.53].stable and not res[3.90].stable
    lost, regained = stability_change(res[3.48], res[3.53]), stability_change(res[3.90], res[3.95])
    assert (lost.kind, lost.direction) == (PERIOD_DOUBLING, "lost")
    assert (regained.kind, regained.direction) == (PERIOD_DOUBLING, "gained")


def test_shooting_reports_failure_instead_of_raising(baseline):
    guess = np.concatenate([baseline.static_guess, [0.3, -0.2]])
    sh = shoot(baseline, guess, 3.8, period_multiple=2, max_iter=1, tol=1e-13)
    assert not sh.success
    assert "did not reach" in sh.message
    assert np.all(np.isnan(sh.multipliers))


def test_orbit_distance_of_harmonic_balance_orbits(baseline):
    from gear_casadi.periodic.orbit import solve_orbit
    lam = 3.8
    sim = simulate(baseline, lam, transient=400, periods=8)
    sh = shoot(baseline, sim.poincare[-1], lam, period_multiple=2)
    d = {}
    for R in (6, 24):
        orb = solve_orbit(baseline, lam, harmonics=R, period_multiple=2, initial_coefficients=sim.coefficients)
        assert orb.success
        d[R] = orbit_distance(baseline, orb.coefficients, lam, 2)
        assert d[R].success
        assert d[R].displacement <= d[R].absolute
        assert d[R].relative == pytest.approx(d[R].absolute / np.max(np.abs(sh.x0)), rel=0.5)
    # contact loss: the series converges algebraically, roughly like R^-2 or faster
    assert d[24].absolute < d[6].absolute / 8
    assert 1e-7 < d[24].absolute < 1e-3


def test_orbit_distance_without_contact_loss_is_at_integration_level(baseline):
    from gear_casadi.periodic.orbit import solve_orbit
    # 1T at Lambda = 3.0 stays in contact: the orbit is smooth and HB is exact to rounding
    orb = solve_orbit(baseline, 3.0, harmonics=12)
    assert orb.success
    d = orbit_distance(baseline, orb.coefficients, 3.0, 1)
    assert d.success and d.absolute < 1e-8


def test_bad_input(baseline):
    x0 = np.concatenate([baseline.static_guess, [0.0, 0.0]])
    with pytest.raises(ParameterError, match="initial_state"):
        shoot(baseline, np.zeros(3), 3.0)
    with pytest.raises(ParameterError, match="mesh_frequency"):
        shoot(baseline, x0, 0.0)
    with pytest.raises(ParameterError, match="period_multiple"):
        shoot(baseline, x0, 3.0, period_multiple=0)
    with pytest.raises(ParameterError, match="tol"):
        shoot(baseline, x0, 3.0, tol=-1)
    with pytest.raises(ParameterError, match="coefficients"):
        orbit_distance(baseline, np.zeros((3, 5)), 3.0, 1)


def test_cvodes_failures_are_results_and_print_nothing(baseline, capfd):
    # a tolerance CVODES refuses at t = 0 on every flow map of the fallback ladder: each entry
    # point returns a failed result naming every setting tried, and nothing reaches stdout/stderr
    from gear_casadi.periodic.orbit import solve_orbit
    from gear_casadi.stability.floquet import monodromy_from_state
    from gear_casadi.stability.shooting import flow_jacobian
    orb = solve_orbit(baseline, 3.0, harmonics=6)
    assert orb.success
    x0 = orb.state(0.0)
    capfd.readouterr()
    sh = shoot(baseline, x0, 3.0, flow_tol=1e-20)
    assert not sh.success and "did not reach" in sh.message
    assert all(s in sh.message for s in ("adams at 1e-20", "adams at 1e-21", "bdf at 1e-20", "CV_TOO_MUCH_ACC"))
    assert np.all(np.isnan(sh.multipliers))
    fl = monodromy_from_state(baseline, x0, 3.0, tol=1e-20)
    assert not fl.success and "CV_TOO_MUCH_ACC" in fl.message and np.all(np.isnan(fl.monodromy))
    fj = flow_jacobian(baseline, x0, 3.0, flow_tol=1e-20)
    assert not fj.success and "CV_TOO_MUCH_ACC" in fj.message and np.all(np.isnan(fj.xf))
    d = orbit_distance(baseline, orb.coefficients, 3.0, 1, flow_tol=1e-20)
    assert not d.success and np.isnan(d.absolute) and d.message.startswith("shooting failed")
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    # the same calls at sane settings succeed on the first flow map
    sh = shoot(baseline, x0, 3.0)
    assert sh.success and (sh.method, sh.flow_tol) == ("adams", 1e-11) and sh.message == "converged"


def test_old_keywords_warn_and_agree(baseline):
    from gear_casadi.stability.shooting import flow_jacobian
    from gear_casadi.periodic.orbit import solve_orbit
    x0 = solve_orbit(baseline, 3.0, harmonics=6).state(0.0)
    new = shoot(baseline, initial_state=x0, mesh_frequency=3.0, method="adams", multipliers=False)
    with pytest.warns(DeprecationWarning, match="'x0_guess' is deprecated, use 'initial_state'"):
        old = shoot(baseline, x0_guess=x0, mesh_frequency=3.0, multipliers=False)
    assert np.array_equal(old.x0, new.x0)
    with pytest.warns(DeprecationWarning, match="'integrator' is deprecated, use 'method'"):
        old = shoot(baseline, x0, 3.0, integrator="adams", multipliers=False)
    assert np.array_equal(old.x0, new.x0)
    with pytest.warns(DeprecationWarning, match="'integrator' is deprecated, use 'method'"):
        assert new.integrator == new.method == "adams"
    fj = flow_jacobian(baseline, initial_state=new.x0, mesh_frequency=3.0, method="bdf")
    with pytest.warns(DeprecationWarning, match="'x0' is deprecated, use 'initial_state'"):
        old = flow_jacobian(baseline, x0=new.x0, mesh_frequency=3.0)
    assert np.array_equal(old.monodromy, fj.monodromy)
    with pytest.warns(DeprecationWarning, match="'integrator' is deprecated, use 'method'"):
        old = flow_jacobian(baseline, new.x0, 3.0, integrator="bdf")
    assert np.array_equal(old.parameter_derivative, fj.parameter_derivative)
