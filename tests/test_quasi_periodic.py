"""Quasi-periodic harmonic balance against what is known: linear superposition, first-order
sidebands of a parametric excitation, the discrete orthogonality of the hypertime grid."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gear_casadi.errors import ParameterError
from gear_casadi.periodic.quasi import HarmonicSet, HypertimeGrid, QuasiPeriodicBalance


def _D(w, w0, zeta):
    """The dynamic stiffness of x'' + 2 zeta w0 x' + w0^2 x at frequency w."""
    return w0 ** 2 - w ** 2 + 2j * zeta * w0 * w


@pytest.mark.parametrize("hset", [HarmonicSet.box(3, 2), HarmonicSet.diamond(4)])
def test_the_grid_inverts_the_synthesis_on_the_set(hset):
    grid = HypertimeGrid.for_set(hset)
    E, A = grid.synthesis(hset), grid.analysis(hset)
    np.testing.assert_allclose(A @ E, np.eye(hset.size), atol=1e-13)
    assert hset.size == (7 * 5 if hset.kind == "box" else 2 * 4 * 5 + 1)


def test_a_grid_that_aliases_the_set_is_refused():
    with pytest.raises(ParameterError, match="aliases"):
        HypertimeGrid(6, 8).synthesis(HarmonicSet.box(3, 2))


def test_the_derivative_matrix_differentiates_a_series():
    hset = HarmonicSet.box(2, 2)
    rng = np.random.default_rng(1)
    c = rng.normal(size=hset.size)
    w1, w2 = 1.3, 1.3 * np.sqrt(2)
    t = np.linspace(0, 7, 50)
    grid_t = np.array(hset.pairs, float)

    def x(c, t):
        arg = np.outer(t, grid_t[:, 0] * w1 + grid_t[:, 1] * w2)
        return c[0] + np.cos(arg) @ c[1::2] + np.sin(arg) @ c[2::2]

    h = 1e-6
    numeric = (x(c, t + h) - x(c, t - h)) / (2 * h)
    np.testing.assert_allclose(x(hset.derivative_matrix(w1, w2) @ c, t), numeric, atol=1e-7)


def test_linear_response_to_two_incommensurate_forcings_is_the_superposition():
    w0, zeta, F1, F2 = 1.0, 0.05, 0.7, 0.3
    p, v, t1, t2, par = (ca.SX.sym(n) for n in ("p", "v", "t1", "t2", "par"))
    f = ca.Function("f", [p, v, t1, t2, par], [-2 * zeta * w0 * v - w0 ** 2 * p + par * (F1 * ca.cos(t1) + F2 * ca.cos(t2))])
    hset = HarmonicSet.box(3, 3)
    qp = QuasiPeriodicBalance(f, 1, hset)
    W1 = 0.93
    W2 = W1 * (1 + np.sqrt(5)) / 2
    torus = qp.solve((W1, W2), [1.0])
    assert torus.residual_norm < 1e-12
    np.testing.assert_allclose(torus.amplitude(0, 1, 0), F1 / _D(W1, w0, zeta), rtol=1e-12)
    np.testing.assert_allclose(torus.amplitude(0, 0, 1), F2 / _D(W2, w0, zeta), rtol=1e-12)
    others = [hset.index(k1, k2) for k1, k2 in hset.pairs if (k1, k2) not in ((1, 0), (0, 1))]
    assert np.max(np.abs(torus.coefficients[0, [i for j in others for i in (j, j + 1)]])) < 1e-14
    assert abs(torus.mean[0]) < 1e-14


def test_parametric_stiffness_gives_the_first_order_sidebands():
    """x'' + 2 zeta x' + (1 + eps cos theta1) x = F cos theta2: X+- = -(eps/2) X0 / D(Wf +- Wp)."""
    zeta, F, eps = 0.05, 1.0, 1e-3
    p, v, t1, t2, par = (ca.SX.sym(n) for n in ("p", "v", "t1", "t2", "par"))
    f = ca.Function("f", [p, v, t1, t2, par], [-2 * zeta * v - (1 + par * ca.cos(t1)) * p + F * ca.cos(t2)])
    hset = HarmonicSet.diamond(4)
    qp = QuasiPeriodicBalance(f, 1, hset)
    Wp, Wf = 2.9, 2.9 / np.sqrt(7)
    torus = qp.solve((Wp, Wf), [eps])
    X0 = F / _D(Wf, 1.0, zeta)
    plus = -(eps / 2) * X0 / _D(Wf + Wp, 1.0, zeta)
    minus = -(eps / 2) * X0 / _D(Wf - Wp, 1.0, zeta)
    assert abs(torus.amplitude(0, 0, 1) - X0) < 10 * eps ** 2 * abs(X0)
    assert abs(torus.amplitude(0, 1, 1) - plus) < 10 * eps ** 2 * abs(X0)
    # the sideband at Wf - Wp: the pair (-1, 1), stored as its mirror (1, -1)
    assert abs(torus.amplitude(0, -1, 1) - minus) < 10 * eps ** 2 * abs(X0)


def test_a_torus_with_contact_loss_matches_long_integration():
    """A dead zone (backlash 2, exact, no smoothing) with stiffness varying at two incommensurate
    frequencies: the HB torus's mean and Eq. (14a) r.m.s. against the time averages of a long
    integration (scipy's DOP853, the test oracle), to 1e-3."""
    from scipy.integrate import solve_ivp

    zeta, F, k1, k2 = 0.05, 0.1, 0.2, 0.15
    W1 = 1.55
    W2 = W1 * (np.sqrt(5) - 1) / 2
    p, v, t1, t2, par = (ca.SX.sym(n) for n in ("p", "v", "t1", "t2", "par"))
    g = ca.if_else(p > 1, p - 1, ca.if_else(p < -1, p + 1, 0))
    f = ca.Function("f", [p, v, t1, t2, par], [-2 * zeta * v - (1 + k1 * ca.cos(t1) + k2 * ca.cos(t2)) * g + par])
    hset = HarmonicSet.box(8, 8)
    qp = QuasiPeriodicBalance(f, 1, hset)
    start = np.zeros((1, hset.size))
    start[0, 0] = 1 + F                        # the static deflection
    torus = qp.solve((W1, W2), [F], initial_coefficients=start)

    def rhs(t, y):
        x, xd = y
        gg = x - 1 if x > 1 else (x + 1 if x < -1 else 0.0)
        return [xd, -2 * zeta * xd - (1 + k1 * np.cos(W1 * t) + k2 * np.cos(W2 * t)) * gg + F]

    T = 2 * np.pi / W2
    sol = solve_ivp(rhs, (0, 160 * T), [1 + F, 0.0], method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    x = sol.sol(np.linspace(60 * T, 160 * T, 200_000))[0]
    assert x.min() < 1.0                      # the teeth separate: the dead zone is active
    assert abs(torus.mean[0] - x.mean()) < 1e-3 * abs(x.mean())
    assert abs(torus.rms[0] - np.sqrt(2) * x.std()) < 1e-3 * torus.rms[0]
