"""Coexisting motions at one Lambda; oracle: scipy's DOP853 on the same orbits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gear_casadi import load_model
from gear_casadi.ni.coexistence import coexisting_motions, grid_initial_states, random_initial_states
from gear_casadi.errors import ParameterError
from gear_casadi.ni.fixed_step import fixed_step_integrator
from gear_casadi.fourier import evaluate

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"
LAMBDA = 1.35
# States on three of the motions that coexist at Lambda = 1.35 (docs/ni_studies.md): the
# linear 1T, the 1T with contact loss and the small 2T.  Rounded: only their basins matter.
LINEAR_1T = [1.0332, 1.012, -0.0017, -0.0074]
IMPACT_1T = [1.0379, 0.9834, -0.0461, -0.2381]
SMALL_2T = [1.1002, 0.9957, -0.0512, -0.0081]


@pytest.fixture(scope="module")
def gear():
    return load_model(MODEL).system()


@pytest.fixture(scope="module")
def found(gear):
    # The 2T start also one Poincare period later: the same motion entered at the other phase.
    shifted = fixed_step_integrator(gear).advance(SMALL_2T, LAMBDA, 301)[-1]
    starts = np.array([LINEAR_1T, IMPACT_1T, SMALL_2T, shifted, LINEAR_1T])
    return coexisting_motions(gear, LAMBDA, starts, transient=600, record=32)


def scipy_orbit(gear, x0, lam, periods, samples):
    """DOP853 at rtol 1e-11 over ``periods`` Poincare periods, ``samples`` uniform samples (endpoint excluded)."""
    th = gear.theta

    def f(t, x):
        return np.asarray(gear.rhs(x, t, lam, th)).ravel()

    P = 2 * np.pi / lam * periods
    t = np.arange(samples) * P / samples
    sol = solve_ivp(f, (0, P), x0, method="DOP853", t_eval=t, rtol=1e-11, atol=1e-13)
    return sol.y.T


def test_three_motions_two_1T_and_one_2T(found):
    assert found.success
    kinds = sorted((m.kind, m.switching_crossings > 0) for m in found.motions)
    assert kinds == [("1T", False), ("1T", True), ("2T", True)]
    assert sum(m.basin_share for m in found.motions) == pytest.approx(1.0)
    by_kind = {(m.kind, m.switching_crossings > 0): m for m in found.motions}
    assert by_kind[("2T", True)].count == 2  # both phases of the 2T grouped together
    assert by_kind[("1T", False)].count == 2
    assert np.all(found.labels[[2, 3]] == found.labels[2]) and found.labels[0] == found.labels[4]
    for m in found.motions:
        assert m.lyapunov < 0


def test_rms_mean_and_fourier_match_an_independent_integration(gear, found):
    for m in found.motions:
        eta = m.period_multiple
        Q = 256 * eta
        ref = scipy_orbit(gear, m.orbit_state, LAMBDA, eta, Q)[:, :2]
        # Eq. (14a): sqrt(sum A_r^2) = sqrt(2) * standard deviation of the samples.
        np.testing.assert_allclose(m.rms, np.sqrt(2) * ref.std(axis=0), rtol=2e-4, atol=1e-7)
        np.testing.assert_allclose(m.mean, ref.mean(axis=0), rtol=0, atol=5e-6)  # RK4 at the kinks: ~1e-6
        assert m.fourier.shape == (2, 2 * 6 * eta + 1)
        assert m.fundamental == pytest.approx(LAMBDA / eta)
        # The truncated series (up to 6 Lambda) reproduces the orbit to the size of the dropped harmonics.
        t = np.arange(Q) * (2 * np.pi * eta / LAMBDA) / Q
        fit = evaluate(m.fourier, t, m.fundamental).T
        assert np.max(np.abs(fit - ref)) < 0.02 * max(1e-3, float(np.max(np.ptp(ref, axis=0))))


def test_initial_state_generators():
    g = grid_initial_states([(0, 1), (2, 2), (-1, 1), (0, 0)], [3, 1, 2, 1])
    assert g.shape == (6, 4)
    assert set(np.round(g[:, 0], 12)) == {0.0, 0.5, 1.0} and np.all(g[:, 1] == 2)
    a = random_initial_states([(0, 1)] * 4, 10, seed=3)
    b = random_initial_states([(0, 1)] * 4, 10, seed=3)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (10, 4) and np.all((a >= 0) & (a <= 1))
    with pytest.raises(ParameterError, match="bounds"):
        grid_initial_states([(1, 0)], 2)
    with pytest.raises(ParameterError, match="points"):
        grid_initial_states([(0, 1), (0, 1)], [2])
    with pytest.raises(ParameterError, match="count"):
        random_initial_states([(0, 1)], 0)


def test_bad_arguments(gear):
    with pytest.raises(ParameterError, match="initial_states"):
        coexisting_motions(gear, 1.35, np.zeros((3, 2)))
    with pytest.raises(ParameterError, match="mesh_frequency"):
        coexisting_motions(gear, 0.0, np.zeros((1, 4)))
    with pytest.raises(ParameterError, match="harmonics"):
        coexisting_motions(gear, 1.35, np.zeros((1, 4)), harmonics=0)


@pytest.mark.slow
def test_grid_search_at_1_35(gear):
    """The paper's three motions at Lambda = 1.35 are among those a 525-state grid finds."""
    X0 = grid_initial_states([(-2, 3), (-1, 3), (-1.5, 1.5), (-1.5, 1.5)], [7, 5, 5, 3])
    res = coexisting_motions(gear, 1.35, X0)
    kinds = [(m.kind, m.switching_crossings > 0) for m in res.motions]
    assert ("1T", False) in kinds and ("1T", True) in kinds and ("2T", True) in kinds
    assert any(m.kind == "chaotic" for m in res.motions)


def test_max_period_is_the_deprecated_name_of_max_period_multiple(gear):
    X0 = np.array([[1.0, 1.0, 0.0, 0.0]])
    new = coexisting_motions(gear, 3.8, X0, transient=40, record=16, max_period_multiple=2)
    with pytest.warns(DeprecationWarning, match="'max_period' is deprecated, use 'max_period_multiple'"):
        old = coexisting_motions(gear, 3.8, X0, transient=40, record=16, max_period=2)
    assert old.summary() == new.summary() and old.options == new.options
