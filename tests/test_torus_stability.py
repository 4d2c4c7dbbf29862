"""Stability of quasi-periodic motions (Lyapunov exponents along the HB torus) against what is known:
Floquet exponents of the Mathieu equation, the sum-combination tongue of a two-mode system, long
integration of a dead-zone torus and of a forced van der Pol oscillator (a free frequency), and the
Floquet exponents of a gear model's orbit with contact loss seen as a torus."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from gear_casadi.errors import ParameterError
from gear_casadi.periodic.quasi import (
    HarmonicSet,
    QuasiPeriodicBalance,
    Torus,
    stability_crossings,
    torus_stability,
)

GOLDEN = (np.sqrt(5) - 1) / 2


def _symbols(n=1):
    return ca.SX.sym("p", n), ca.SX.sym("v", n), ca.SX.sym("t1"), ca.SX.sym("t2"), ca.SX.sym("par")


# -- parametric stiffness at one frequency, forcing at another ---------------------------------------------

ZETA, EPS, FORCE = 0.02, 0.4, 0.5


def _mathieu_balance():
    p, v, t1, t2, par = _symbols()
    f = ca.Function("f", [p, v, t1, t2, par], [-2 * ZETA * v - (1 + par * ca.cos(t1)) * p + FORCE * ca.cos(t2)])
    return QuasiPeriodicBalance(f, 1, HarmonicSet.diamond(6))


def _floquet_exponents(Wp):
    """The Floquet exponents of x'' + 2 zeta x' + (1 + eps cos Wp t) x = 0: the monodromy by DOP853."""
    T = 2 * np.pi / Wp

    def rhs(t, y):
        A = np.array([[0.0, 1.0], [-(1 + EPS * np.cos(Wp * t)), -2 * ZETA]])
        return (A @ y.reshape(2, 2)).ravel()

    M = solve_ivp(rhs, (0, T), np.eye(2).ravel(), method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1].reshape(2, 2)
    return np.sort(np.log(np.abs(np.linalg.eigvals(M))))[::-1] / T


def _mathieu_stability(qp, Wp, Wf=None):
    Wf = Wp / np.sqrt(7) if Wf is None else Wf
    torus = qp.solve((Wp, Wf), [EPS])
    return torus_stability(qp, torus, [EPS])


def test_the_principal_tongue_of_the_parametric_torus_against_floquet():
    """Just inside the principal tongue (boundaries 1.7996 and 2.1902 by the Floquet exponent; first
    order 2 -+ 2 sqrt((eps/4)^2 - zeta^2) = 1.804, 2.196) the torus is unstable, just outside stable;
    both exponents equal the Mathieu equation's Floquet exponents (measured: to 1e-8)."""
    qp = _mathieu_balance()
    assert 2 - 2 * np.sqrt((EPS / 4) ** 2 - ZETA ** 2) == pytest.approx(1.804, abs=1e-3)
    for Wp, verdict in ((1.78, "stable"), (1.82, "unstable"), (2.0, "unstable"), (2.17, "unstable"),
                        (2.21, "stable")):
        st = _mathieu_stability(qp, Wp)
        assert st.verdict == verdict, (Wp, st)
        assert st.stable is (verdict == "stable")
        np.testing.assert_allclose(st.exponents, _floquet_exponents(Wp), atol=1e-6)
        assert np.all(st.error < 1e-4)
        assert np.all(np.abs(st.exponents - _floquet_exponents(Wp)) <= st.error)    # the estimate covers the error


def test_the_stability_does_not_depend_on_the_forcing_frequency_nor_on_the_start_phases():
    qp = _mathieu_balance()
    a = _mathieu_stability(qp, 1.9, 1.9 / np.sqrt(7))
    b = _mathieu_stability(qp, 1.9, 1.9 * GOLDEN / 3)
    np.testing.assert_allclose(a.exponents, b.exponents, atol=1e-7)
    torus = qp.solve((1.9, 1.9 / np.sqrt(7)), [EPS])
    c = torus_stability(qp, torus, [EPS], phases=(1.0, 2.5))
    np.testing.assert_allclose(a.exponents, c.exponents, atol=1e-7)


def test_a_boundary_located_along_a_branch_matches_the_floquet_boundary():
    """The sign change of the largest exponent over a sweep of Wp in steps of 0.03, interpolated,
    against the root of the Floquet exponent (1.79961): within 1e-3 (measured 5.6e-4; the secant alone 9.4e-4)."""
    qp = _mathieu_balance()
    values = np.arange(1.71, 1.86, 0.03)
    largest = [_mathieu_stability(qp, Wp).largest for Wp in values]
    crossings = stability_crossings(values, largest)
    assert len(crossings) == 1
    c = crossings[0]
    boundary = brentq(lambda w: _floquet_exponents(w)[0], 1.7, 1.9, xtol=1e-10)
    assert values[c.index] < boundary < values[c.index + 1]
    assert c.direction == "loses stability"
    assert abs(c.value - boundary) < 1e-3


# -- the sum-combination instability of a two-mode system ----------------------------------------------------

W_1, W_2, COUPLING = 1.0, 1.7, 0.1


def _two_mode(zeta):
    p, v, t1, t2, par = _symbols(2)
    c = par * ca.cos(t1)
    a = ca.vertcat(-2 * zeta * W_1 * v[0] - W_1 ** 2 * p[0] - c * p[1] + 0.05 * ca.cos(t2),
                   -2 * zeta * W_2 * v[1] - W_2 ** 2 * p[1] - c * p[0] + 0.05 * ca.cos(t2))
    return QuasiPeriodicBalance(ca.Function("f", [p, v, t1, t2, par], [a]), 2, HarmonicSet.diamond(4))


def _two_mode_stability(qp, Wp):
    torus = qp.solve((Wp, 1.3 * GOLDEN), [COUPLING])
    return torus_stability(qp, torus, [COUPLING], exponents=4)


def test_the_sum_combination_tongue_of_an_undamped_two_mode_system():
    """Undamped, the exponents of a stable motion are all zero: the verdict is "neutral" there (zero
    within the error estimate), "unstable" inside the tongue [2.662, 2.738] (first order: omega1 + omega2
    -+ (eps/2)/sqrt(omega1 omega2)), with the first-order growth eps / (4 sqrt(omega1 omega2)) at its
    centre; no difference-type instability near omega2 - omega1 = 0.7."""
    qp = _two_mode(0.0)
    half = (COUPLING / 2) / np.sqrt(W_1 * W_2)
    assert (W_1 + W_2 - half, W_1 + W_2 + half) == pytest.approx((2.662, 2.738), abs=1e-3)
    for Wp in (0.65, 0.7, 0.75, 2.64, 2.76):
        st = _two_mode_stability(qp, Wp)
        assert st.verdict == "neutral" and st.stable is None, (Wp, st)
        assert np.all(np.abs(st.exponents) <= st.error) and np.all(st.error < 1e-3)
    for Wp in (2.67, 2.70, 2.73):
        st = _two_mode_stability(qp, Wp)
        assert st.verdict == "unstable" and st.stable is False, (Wp, st)
        assert st.largest > 0.01
        assert abs(np.sum(st.exponents)) < 1e-6          # a conservative flow: the exponents sum to zero
    centre = _two_mode_stability(qp, W_1 + W_2)
    assert centre.largest == pytest.approx(COUPLING / (4 * np.sqrt(W_1 * W_2)), rel=2e-2)


def test_a_tiny_damping_makes_the_neutral_points_stable():
    """With zeta = 0.001 the exponents outside the tongue are about -zeta omega_i, well beyond their
    error: the same points are "stable"; inside, still unstable."""
    qp = _two_mode(0.001)
    for Wp in (0.7, 2.62, 2.78):
        st = _two_mode_stability(qp, Wp)
        assert st.verdict == "stable", (Wp, st)
        assert np.sum(st.exponents) == pytest.approx(-2 * 0.001 * (W_1 + W_2), rel=1e-6)
    assert _two_mode_stability(qp, 2.70).verdict == "unstable"


# -- a dead-zone torus with contact loss -----------------------------------------------------------------------

DZ_ZETA, DZ_F, DZ_K1, DZ_K2, DZ_W1 = 0.05, 0.1, 0.3, 0.15, 1.0


def _dead_zone_torus(h=10):
    p, v, t1, t2, par = _symbols()
    g = ca.if_else(p > 1, p - 1, ca.if_else(p < -1, p + 1, 0))
    f = ca.Function("f", [p, v, t1, t2, par],
                    [-2 * DZ_ZETA * v - (1 + DZ_K1 * ca.cos(t1) + DZ_K2 * ca.cos(t2)) * g + par])
    hset = HarmonicSet.box(h, h)
    qp = QuasiPeriodicBalance(f, 1, hset)
    start = np.zeros((1, hset.size))
    start[0, 0] = 1 + DZ_F
    return qp, qp.solve((DZ_W1, DZ_W1 * GOLDEN), [DZ_F], initial_coefficients=start)


def test_a_dead_zone_torus_refines_the_steps_that_hold_a_switching():
    """The torus loses contact twice per base period: those steps are refined, and the exponents
    do not move when the steps are 4x shorter (1e-5); they sum to -2 zeta (the trace of A)."""
    qp, torus = _dead_zone_torus()
    P, _ = torus.state_at(*np.meshgrid(np.linspace(0, 2 * np.pi, 60), np.linspace(0, 2 * np.pi, 60)))
    assert P.min() < 0.95                                   # contact loss
    st = torus_stability(qp, torus, [DZ_F])
    assert st.refined_steps >= st.periods
    fine = torus_stability(qp, torus, [DZ_F], steps_per_period=4 * st.steps_per_period)
    np.testing.assert_allclose(st.exponents, fine.exponents, atol=1e-5)
    assert np.sum(st.exponents) == pytest.approx(-2 * DZ_ZETA, rel=1e-9)
    assert st.verdict == "stable"
    assert st.exponents[0] - st.exponents[1] > 5e-3       # a hyperbolic pair, not the trivial -zeta, -zeta


@pytest.mark.slow
def test_a_dead_zone_torus_against_the_lyapunov_exponents_of_long_integration():
    """The exponents of the HB torus (box 10 x 10) against those of DOP853 on the non-linear system and
    its variational equation over 300 base periods after a transient (QR every period, the same
    bump-weighted average): to 1e-2 relative (measured: 3e-3)."""
    qp, torus = _dead_zone_torus()
    st = torus_stability(qp, torus, [DZ_F])
    W1, W2 = DZ_W1, DZ_W1 * GOLDEN

    def rhs(t, y):
        x, xd = y[0], y[1]
        k = 1 + DZ_K1 * np.cos(W1 * t) + DZ_K2 * np.cos(W2 * t)
        gg = x - 1 if x > 1 else (x + 1 if x < -1 else 0.0)
        A = np.array([[0.0, 1.0], [-k * (abs(x) > 1), -2 * DZ_ZETA]])
        return np.concatenate([[xd, -2 * DZ_ZETA * xd - k * gg + DZ_F], (A @ y[2:].reshape(2, 2)).ravel()])

    exponents = _integrated_exponents(rhs, np.array([1 + DZ_F, 0.0]), 2 * np.pi / W1, 100, 300)
    np.testing.assert_allclose(st.exponents, exponents, rtol=1e-2)


def _integrated_exponents(rhs, x0, T, transient, periods):
    """Lyapunov exponents of DOP853 on (x, Y): QR of Y every T, the bump-weighted mean of the logs."""
    y = np.concatenate([x0, np.eye(2).ravel()])
    y = solve_ivp(rhs, (0, transient * T), y, method="DOP853", rtol=1e-10, atol=1e-12).y[:, -1]
    y[2:] = np.eye(2).ravel()
    logs = []
    t0 = transient * T
    for _ in range(periods):
        y = solve_ivp(rhs, (t0, t0 + T), y, method="DOP853", rtol=1e-10, atol=1e-12).y[:, -1].copy()
        t0 += T
        Q, R = np.linalg.qr(y[2:].reshape(2, 2))
        s = np.sign(np.diag(R))
        y[2:] = (Q * s).ravel()
        logs.append(np.log(np.abs(np.diag(R))))
    x = (np.arange(periods) + 0.5) / periods
    w = np.exp(-1 / (x * (1 - x)))
    return (w / w.sum()) @ np.array(logs) / T


# -- a gear train: the baseline's 2T orbit with contact loss, seen as a torus -------------------------------------

def test_a_periodic_orbit_of_the_gear_model_seen_as_a_torus_has_its_floquet_exponents():
    """The baseline model (al_shyyab_2005) at Lambda = 3.8: its stable 2T orbit, where mesh 2 loses
    contact twice per period, as a torus whose second phase the acceleration ignores (its series on
    the pairs (r, 0), r <= 128, from a tight CVODES period).  The Lyapunov exponents are the Floquet
    exponents log|mu| / T of the CVODES monodromy, within their error (measured: 2e-6)."""
    from gear_casadi import fourier, load_model
    from gear_casadi.ni.integration import simulate
    from gear_casadi.stability import monodromy_from_state, period_of, shoot
    from gear_casadi.stability.cvodes import flow_parameters, period_integrator

    model = load_model(Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml")
    system = model.system()
    lam, eta, R = 3.8, 2, 128
    orbit = shoot(system, simulate(system, lam, transient=400, periods=8).poincare[-1], lam, period_multiple=eta)
    assert orbit.success
    P = period_of(system, lam, eta)
    F = period_integrator(system.rhs, system.n_state, system.layout.size, 1e-12, "adams", 2048)
    X = np.array(F(x0=orbit.x0, p=flow_parameters(lam, system.theta, P))["xf"])
    X = np.concatenate([orbit.x0[:, None], X[:, :-1]], axis=1)
    C = fourier.coefficients_from_samples(X[: system.n_dof].T, R)
    floquet = np.sort(np.log(np.abs(monodromy_from_state(system, orbit.x0, lam, eta).multipliers)))[::-1] / P

    w, n = 2 * np.pi / P, system.n_dof
    p, v, t1, t2 = ca.SX.sym("p", n), ca.SX.sym("v", n), ca.SX.sym("t1"), ca.SX.sym("t2")
    none = ca.SX.sym("params", 0)
    acc = ca.Function("a", [p, v, t1, t2, none], [system.acceleration(p, v, t1 / w, lam, system.theta)])
    hset = HarmonicSet.box(R, 0)
    torus = Torus((w, w * GOLDEN), hset, C, 0.0, 0)
    st = torus_stability(QuasiPeriodicBalance(acc, n, hset), torus, [], exponents=2 * n)
    assert st.refined_steps > 0 and st.verdict == "stable"
    assert np.all(np.abs(st.exponents - floquet) <= st.error)
    np.testing.assert_allclose(st.exponents, floquet, atol=2e-5)


# -- a free frequency: a forced van der Pol oscillator ------------------------------------------------------

MU, VDP_F, VDP_WF = 0.2, 0.3, 1.6


def _van_der_pol(mu):
    """The torus of x'' - mu (1 - x^2) x' + x = F cos(theta1), theta2 the free limit-cycle phase: the
    balance with the second frequency found by Newton on [R(C, w2); b_(0,1)] (the phase condition fixes
    the sine coefficient of (0, 1)), then solved at that w2."""
    p, v, t1, t2, par = _symbols()
    f = ca.Function("f", [p, v, t1, t2, par], [mu * (1 - p ** 2) * v - p + par * ca.cos(t1)])
    hset = HarmonicSet.diamond(7)
    qp = QuasiPeriodicBalance(f, 1, hset)
    S, i01 = hset.size, hset.index(0, 1)

    def G(z):
        C = z[:S].reshape(1, S)
        return np.concatenate([qp.residual(C, (VDP_WF, z[S]), [VDP_F]).ravel(), [C[0, i01 + 1]]])

    z = np.zeros(S + 1)
    z[i01], z[hset.index(1, 0)], z[S] = 2.0, VDP_F / (1 - VDP_WF ** 2), 1.0
    for _ in range(12):
        g = G(z)
        if np.sqrt(np.mean(g ** 2)) < 1e-11:
            break
        J = np.column_stack([(G(z + d) - G(z - d)) / 2e-7 for d in 1e-7 * np.eye(S + 1)])
        z = z - np.linalg.solve(J, g)
    torus = qp.solve((VDP_WF, z[S]), [VDP_F], initial_coefficients=z[:S].reshape(1, S))
    return qp, torus


def _mean_trace(mu, torus):
    P, _ = torus.state_at(*np.meshgrid(*(np.linspace(0, 2 * np.pi, 64, endpoint=False),) * 2))
    return mu * np.mean(1 - P ** 2)


def test_a_free_frequency_torus_has_a_zero_tangent_exponent_and_is_decided_by_the_next():
    """The tangent along theta2 keeps exponent 0 (1e-5); the next one is the whole trace average
    mu <1 - x^2> over the torus (the exponents sum to it), and decides: stable for mu > 0, unstable
    for the time-reversed mu < 0, though the tangent's exponent is the largest there."""
    for mu, verdict in ((MU, "stable"), (-MU, "unstable")):
        qp, torus = _van_der_pol(mu)
        assert 0.95 < torus.base_frequencies[1] < 1.0
        st = torus_stability(qp, torus, [VDP_F], free_frequency=2)
        assert abs(st.exponents[0]) < 1e-5
        assert st.largest == pytest.approx(_mean_trace(mu, torus), abs=1e-6)
        assert st.verdict == verdict and st.deciding == 1
        if mu < 0:
            assert st.largest > 0.1


def test_a_free_frequency_is_refused_when_the_flow_forces_theta2():
    qp = _mathieu_balance()
    torus = qp.solve((1.9, 1.9 / np.sqrt(7)), [EPS])
    with pytest.raises(ParameterError, match="free_frequency.*depends on theta2"):
        torus_stability(qp, torus, [EPS], free_frequency=2)


@pytest.mark.slow
def test_a_free_frequency_torus_against_long_integration():
    """Both exponents against DOP853 on the oscillator and its variational equation (measured: 3e-7)."""
    qp, torus = _van_der_pol(MU)
    st = torus_stability(qp, torus, [VDP_F], free_frequency=2)

    def rhs(t, y):
        x, xd = y[:2]
        A = np.array([[0.0, 1.0], [-1 - 2 * MU * x * xd, MU * (1 - x * x)]])
        return np.concatenate([[xd, MU * (1 - x * x) * xd - x + VDP_F * np.cos(VDP_WF * t)],
                               (A @ y[2:].reshape(2, 2)).ravel()])

    exponents = _integrated_exponents(rhs, np.array([2.0, 0.0]), 2 * np.pi / VDP_WF, 60, 300)
    np.testing.assert_allclose(st.exponents, exponents, atol=1e-5)


# -- locating sign changes, options ----------------------------------------------------------------------------

def test_crossings_are_located_by_interpolation():
    """A smooth (quadratic) exponent's zeros exactly; a tongue-edge exponent
    -0.02 + sqrt(max(0, 0.01 - (x - 2)^2)), constant outside and a square root inside, zeros at
    2 -+ sqrt(0.0096), to 0.3 of the spacing (the secant there; measured 0.24-0.29 over offsets of the
    samples); an exact zero between opposite signs at its point; no crossing without a sign change."""
    h = 0.02
    x = np.arange(1.853, 2.16, h)
    found = stability_crossings(x, 0.01 - (x - 2) ** 2)
    assert [c.direction for c in found] == ["loses stability", "gains stability"]
    np.testing.assert_allclose([c.value for c in found], [1.9, 2.1], atol=1e-12)
    edge = np.sqrt(np.maximum(0.0, 0.01 - (x - 2) ** 2)) - 0.02
    found = stability_crossings(x, edge)
    np.testing.assert_allclose([c.value for c in found], [2 - np.sqrt(0.0096), 2 + np.sqrt(0.0096)], atol=0.3 * h)
    for c in found:
        assert x[c.index] <= c.value <= x[c.index + 1]
        assert c.fraction == pytest.approx((c.value - x[c.index]) / (x[c.index + 1] - x[c.index]))
    (lin,) = stability_crossings([0.0, 1.0, 2.0, 3.0], [-0.3, -0.1, 0.1, 0.3])
    assert lin.value == pytest.approx(1.5, abs=1e-12) and lin.index == 1
    (zero,) = stability_crossings([0.0, 1.0, 2.0], [0.1, 0.0, -0.1])
    assert (zero.index, zero.value, zero.direction) == (1, 1.0, "gains stability")
    assert stability_crossings([0.0, 1.0, 2.0], [-0.1, -0.2, -0.1]) == ()
    with pytest.raises(ParameterError, match="exponents"):
        stability_crossings([0.0, 1.0], [0.1])


def test_bad_options_are_refused():
    qp = _mathieu_balance()
    torus = qp.solve((1.9, 1.9 / np.sqrt(7)), [EPS])
    for kwargs, match in (({"exponents": 3}, "exponents"), ({"periods": 2}, "periods"),
                          ({"steps_per_period": 0}, "steps_per_period"), ({"free_frequency": 1}, "free_frequency"),
                          ({"phases": (0.0,)}, "phases")):
        with pytest.raises(ParameterError, match=match):
            torus_stability(qp, torus, [EPS], **kwargs)
    with pytest.raises(ParameterError, match="params"):
        torus_stability(qp, torus, [EPS, 1.0])
