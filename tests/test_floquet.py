"""Floquet multipliers: the product (Magnus) method and the CVODES method against
analytic limits and an independent scipy DOP853 monodromy."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from gear_casadi import load_model
from gear_casadi import fourier
from gear_casadi.model.system import MechanicalSystem, ParameterLayout
from gear_casadi.errors import ParameterError
from gear_casadi.stability.cvodes import period_of
from gear_casadi.stability.floquet import FloquetSolver, floquet_multipliers, monodromy_from_state
from gear_casadi.stability.magnus import expm_batch
from gear_casadi.stability.multipliers import (
    FOLD,
    NEIMARK_SACKER,
    PERIOD_DOUBLING,
    FloquetResult,
    critical_multiplier,
    crossing_distance,
    multiplier_kind,
    stability_change,
)
from gear_casadi.stability.switching import SwitchingRoots
from gear_casadi.stability.shooting import shoot

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------

def mathieu_system(delta: float, zeta: float, eps: float) -> MechanicalSystem:
    """x'' + 2 zeta x' + (delta + eps cos(Lambda t)) x = 0 as a one-DOF MechanicalSystem."""
    layout = ParameterLayout((("delta", ()), ("zeta", ()), ("eps", ())))
    p, v = ca.SX.sym("p", 1), ca.SX.sym("v", 1)
    t, lam, th = ca.SX.sym("t"), ca.SX.sym("mesh_frequency"), ca.SX.sym("theta", 3)
    a = -2 * th[1] * v - (th[0] + th[2] * ca.cos(lam * t)) * p
    acc = ca.Function("acceleration", [p, v, t, lam, th], [a], ["p", "v", "t", "mesh_frequency", "theta"], ["a"])
    x = ca.SX.sym("x", 2)
    xdot = ca.vertcat(x[1], acc(x[0], x[1], t, lam, th))
    rhs = ca.Function("rhs", [x, t, lam, th], [xdot], ["x", "t", "mesh_frequency", "theta"], ["xdot"])
    jac = ca.Function("rhs_jacobian", [x, t, lam, th], [ca.jacobian(xdot, x)],
                      ["x", "t", "mesh_frequency", "theta"], ["A"])
    sw = ca.Function("switching", [p, th], [ca.SX(0, 1)], ["p", "theta"], ["s"])
    return MechanicalSystem(
        name="damped Mathieu", n_dof=1, coordinate_names=("x",), layout=layout,
        theta=np.array([delta, zeta, eps]), excitation_period=1, acceleration=acc, rhs=rhs,
        rhs_jacobian=jac, switching=sw,
    )


def mathieu_scipy_monodromy(delta, zeta, eps):
    """Independent oracle: pure-numpy right-hand side, DOP853 at rtol 1e-12 over 2 pi."""
    def f(t, y):
        X = y.reshape(2, 2)
        A = np.array([[0.0, 1.0], [-(delta + eps * np.cos(t)), -2 * zeta]])
        return (A @ X).ravel()
    sol = solve_ivp(f, (0.0, 2 * np.pi), np.eye(2).ravel(), method="DOP853", rtol=1e-12, atol=1e-14)
    return sol.y[:, -1].reshape(2, 2)


def scipy_monodromy(system, x0, lam, period_multiple, theta=None):
    """Variational equation along the trajectory from x0, DOP853 at rtol 1e-12; also the switching events."""
    th = system.theta if theta is None else theta
    n = system.n_state
    P = period_of(system, lam, period_multiple)

    def f(t, y):
        x = y[:n]
        A = np.array(system.rhs_jacobian(x, t, lam, th))
        return np.concatenate([np.array(system.rhs(x, t, lam, th)).ravel(), (A @ y[n:].reshape(n, n)).ravel()])

    S = system.switching.size1_out(0)
    events = [(lambda i: (lambda t, y: float(np.array(system.switching(y[:system.n_dof], th))[i, 0])))(i)
              for i in range(S)]
    sol = solve_ivp(f, (0.0, P), np.concatenate([x0, np.eye(n).ravel()]), method="DOP853",
                    rtol=1e-12, atol=1e-13, events=events or None)
    times = np.sort(np.concatenate(sol.t_events)) if S else np.zeros(0)
    return sol.y[n:, -1].reshape(n, n), sol.y[:n, -1], times


def match_distance(a, b):
    """Largest distance between two multiplier sets after nearest-neighbour matching."""
    b = list(b)
    d = 0.0
    for mu in a:
        j = int(np.argmin(np.abs(np.array(b) - mu)))
        d = max(d, abs(b[j] - mu))
        b.pop(j)
    return d


def eigs(M):
    return np.linalg.eigvals(M)


def orbit_coefficients(system, x0, lam, period_multiple, harmonics, samples=2048):
    """Fourier coefficients of the trajectory from x0 over one period (tight CVODES)."""
    from gear_casadi.stability.cvodes import flow_parameters, period_integrator
    P = period_of(system, lam, period_multiple)
    F = period_integrator(system.rhs, system.n_state, system.layout.size, 1e-12, "adams", samples)
    X = np.array(F(x0=x0, p=flow_parameters(lam, system.theta, P))["xf"])
    X = np.concatenate([x0[:, None], X[:, :-1]], axis=1)
    return fourier.coefficients_from_samples(X[: system.n_dof].T, harmonics)


@pytest.fixture(scope="module")
def baseline():
    return load_model(MODEL).system()


@pytest.fixture(scope="module")
def contact_loss_orbit(baseline):
    """The stable 2T motion at Lambda = 3.8 (mesh 2 loses contact twice per period),
    from a long simulation from rest refined by shooting."""
    from gear_casadi.ni.integration import simulate
    sim = simulate(baseline, 3.8, transient=400, periods=8)
    assert sim.period_multiple == 2
    sh = shoot(baseline, sim.poincare[-1], 3.8, period_multiple=2)
    assert sh.success
    return sh


# ---------------------------------------------------------------------------
# Mathieu limit
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["product", "cvodes"])
def test_unforced_oscillator_analytic_multipliers(method):
    # eps = 0: x'' + 2 zeta x' + delta x = 0, multipliers exp(2 pi (-zeta +- i sqrt(delta - zeta^2)))
    delta, zeta = 0.3, 0.02
    sys = mathieu_system(delta, zeta, 0.0)
    res = floquet_multipliers(sys, np.zeros((1, 5)), 1.0, 1, method=method)
    lam = -zeta + 1j * math.sqrt(delta - zeta**2)
    expected = np.exp(2 * np.pi * np.array([lam, np.conj(lam)]))
    assert res.success
    assert match_distance(res.multipliers, expected) < (1e-12 if method == "product" else 2e-8)


@pytest.mark.parametrize("delta", [0.1, 0.25, 0.45])
@pytest.mark.parametrize("method", ["product", "cvodes"])
def test_mathieu_against_scipy(method, delta):
    zeta, eps = 0.01, 0.2
    sys = mathieu_system(delta, zeta, eps)
    res = FloquetSolver(sys, period_multiple=1, harmonics=3, method=method).compute(np.zeros((1, 7)), 1.0)
    M_ref = mathieu_scipy_monodromy(delta, zeta, eps)
    # automatic steps aim at ~1e-8 (h * max(rho, Lambda) <= 0.3); CVODES at tol 1e-10
    tol = 5e-8 if method == "product" else 1e-7
    assert_allclose(res.monodromy, M_ref, rtol=0, atol=tol * np.abs(M_ref).max())
    assert match_distance(res.multipliers, eigs(M_ref)) < tol * max(1.0, np.abs(eigs(M_ref)).max())
    # Liouville: det M = exp(int tr A) = exp(-2 zeta 2 pi); Magnus keeps it to rounding
    assert abs(np.prod(res.multipliers) - math.exp(-4 * np.pi * zeta)) < (1e-12 if method == "product" else 1e-7)


def test_mathieu_first_tongue_and_crossing():
    zeta, eps = 0.01, 0.2
    solver = {d: FloquetSolver(mathieu_system(d, zeta, eps), period_multiple=1, harmonics=0) for d in (0.1, 0.25, 0.45)}
    res = {d: s.compute(np.zeros((1, 1)), 1.0) for d, s in solver.items()}
    assert res[0.1].stable and res[0.45].stable
    inside = res[0.25]
    assert not inside.stable and inside.n_unstable == 1
    crit = critical_multiplier(inside)
    assert crit.kind == PERIOD_DOUBLING and crit.value.real < -1.0
    # the instability is lost entering the tongue, regained leaving it, both at -1
    lost = stability_change(res[0.1], inside)
    gained = stability_change(inside, res[0.45])
    assert (lost.changed, lost.kind, lost.direction) == (True, PERIOD_DOUBLING, "lost")
    assert (gained.changed, gained.kind, gained.direction) == (True, PERIOD_DOUBLING, "gained")
    assert lost.distance_before < 0 < lost.distance_after
    assert not stability_change(res[0.1], res[0.45]).changed

    # locate the lower tongue edge by bisection on the test function
    def g(d):
        r = FloquetSolver(mathieu_system(d, zeta, eps), period_multiple=1, harmonics=0, steps=64).compute(
            np.zeros((1, 1)), 1.0)
        return crossing_distance(r, lost.index)

    lo, hi = 0.1, 0.25
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(mid) < 0 else (lo, mid)
    edge = 0.5 * (lo + hi)
    mu_ref = eigs(mathieu_scipy_monodromy(edge, zeta, eps))
    assert abs(np.max(np.abs(mu_ref)) - 1.0) < 1e-7
    # first-order tongue edge delta = 1/4 - sqrt(eps^2/4 - zeta^2 ...) lies near 0.15
    assert 0.12 < edge < 0.2


def test_magnus_sixth_order_convergence():
    sys = mathieu_system(0.3, 0.05, 0.5)
    M_ref = mathieu_scipy_monodromy(0.3, 0.05, 0.5)
    err = []
    for K in (8, 16, 32):
        r = FloquetSolver(sys, period_multiple=1, harmonics=0, steps=K).compute(np.zeros((1, 1)), 1.0)
        err.append(np.abs(r.monodromy - M_ref).max())
    # sixth order: halving h divides the error by ~64
    assert err[0] / err[1] > 35 and err[1] / err[2] > 35


def test_batched_exponential_matches_scipy():
    rng = np.random.default_rng(1)
    W = rng.normal(size=(20, 4, 4)) * np.linspace(0.01, 3.0, 20)[:, None, None]
    E = expm_batch(W)
    for k in range(20):
        assert_allclose(E[k], expm(W[k]), rtol=0, atol=1e-12 * np.abs(expm(W[k])).max())


# ---------------------------------------------------------------------------
# roots of the switching functions
# ---------------------------------------------------------------------------

def test_switching_roots_analytic(baseline):
    # p1(t) = 1.2 + 0.5 cos(omega t) crosses b1 = 1 where cos = -0.4; p2 stays in contact
    R = 4
    C = np.zeros((2, 2 * R + 1))
    C[0, 0], C[0, 1] = 1.2, 0.5
    C[1, 0] = 1.5
    roots = SwitchingRoots(baseline, R, 64)
    assert roots.affine is not None
    ph = roots.phases(C, baseline.theta)
    expected = np.sort([np.arccos(-0.4), 2 * np.pi - np.arccos(-0.4)])
    assert_allclose(ph, expected, atol=1e-12)


def test_nonlinear_switching_function_gives_same_result(baseline, contact_loss_orbit):
    # (p - b)(1 + p^2) has the roots of p - b but is not affine: the general path
    p, th = ca.SX.sym("p", 2), ca.SX.sym("theta", baseline.layout.size)
    s = baseline.switching(p, th)
    s_nl = s * (1 + ca.vertcat(p[0], p[0], p[1], p[1]) ** 2)
    sw = ca.Function("switching", [p, th], [s_nl], ["p", "theta"], ["s"])
    other = dataclasses.replace(baseline, switching=sw)
    C = orbit_coefficients(baseline, contact_loss_orbit.x0, 3.8, 2, 24)
    r_aff = FloquetSolver(baseline, period_multiple=2, harmonics=24).compute(C, 3.8)
    solver_nl = FloquetSolver(other, period_multiple=2, harmonics=24)
    assert solver_nl._roots.affine is None
    r_nl = solver_nl.compute(C, 3.8)
    assert len(r_aff.switching_times) == 2
    assert_allclose(r_nl.switching_times, r_aff.switching_times, atol=1e-10)
    assert match_distance(r_nl.multipliers, r_aff.multipliers) < 1e-9


def test_state_synthesis_matches_fourier_module(baseline):
    rng = np.random.default_rng(0)
    R = 7
    C = rng.normal(size=(2, 2 * R + 1))
    solver = FloquetSolver(baseline, period_multiple=1, harmonics=R)
    omega = 1.7
    ph = np.linspace(0, 2 * np.pi, 31)
    out = np.zeros((31, 4))
    solver._state_at(C, ph, omega, out)
    t = ph / omega
    assert_allclose(out[:, :2], fourier.evaluate(C, t, omega).T, atol=1e-12)
    assert_allclose(out[:, 2:], fourier.evaluate(C, t, omega, derivative=1).T, atol=1e-12)


# ---------------------------------------------------------------------------
# the gear model
# ---------------------------------------------------------------------------

def test_linear_time_varying_gear_case(baseline):
    # a large mean force and a small stiffness ripple keep both meshes in contact:
    # a linear time-varying system, where every method must give the same monodromy
    sys = baseline.with_parameters(force=3 * baseline.parameter("force"),
                                   stiffness_harmonics=np.array([[[0.1, 0.0]], [[0.1, 0.0]]]))
    lam = 3.0
    sh = shoot(sys, np.concatenate([sys.static_guess, [0, 0]]), lam)
    assert sh.success
    C = orbit_coefficients(sys, sh.x0, lam, 1, 16)
    M_ref, _, events = scipy_monodromy(sys, sh.x0, lam, 1)
    assert len(events) == 0
    prod = FloquetSolver(sys, period_multiple=1, harmonics=16).compute(C, lam)
    cv = FloquetSolver(sys, period_multiple=1, harmonics=16, method="cvodes").compute(C, lam)
    assert prod.success and cv.success and len(prod.switching_times) == 0
    scale = np.abs(M_ref).max()
    assert np.abs(prod.monodromy - M_ref).max() < 1e-8 * scale
    assert np.abs(cv.monodromy - M_ref).max() < 1e-7 * scale
    assert match_distance(prod.multipliers, cv.multipliers) < 1e-7


def test_contact_loss_orbit_product_vs_cvodes_vs_scipy(baseline, contact_loss_orbit):
    lam, eta = 3.8, 2
    x0 = contact_loss_orbit.x0
    M_ref, _, events = scipy_monodromy(baseline, x0, lam, eta)
    assert len(events) == 2  # mesh 2 leaves and regains contact once per period
    # the series of the shot orbit is truncated at R = 128 (kinks: coefficients decay like r^-4)
    C = orbit_coefficients(baseline, x0, lam, eta, 128)
    prod = floquet_multipliers(baseline, C, lam, eta)
    cv = monodromy_from_state(baseline, x0, lam, eta)
    assert_allclose(prod.switching_times, events, atol=1e-6)
    assert match_distance(prod.multipliers, eigs(M_ref)) < 1e-6
    assert match_distance(cv.multipliers, eigs(M_ref)) < 5e-8
    assert match_distance(prod.multipliers, cv.multipliers) < 1e-6
    assert prod.stable and cv.stable
    # the same eigenvector direction for the critical multiplier
    v_p, v_c = prod.eigenvectors[:, 0], cv.eigenvectors[:, 0]
    assert abs(abs(np.vdot(v_p, v_c)) - 1.0) < 1e-5


def test_without_kink_splitting_accuracy_drops(baseline, contact_loss_orbit):
    # the reason for splitting at the roots: with the kinks inside steps the
    # same number of steps is far less accurate
    lam, eta = 3.8, 2
    x0 = contact_loss_orbit.x0
    C = orbit_coefficients(baseline, x0, lam, eta, 128)
    M_ref, _, _ = scipy_monodromy(baseline, x0, lam, eta)
    split = FloquetSolver(baseline, period_multiple=2, harmonics=128, steps=48).compute(C, lam)
    nosplit_solver = FloquetSolver(baseline, period_multiple=2, harmonics=128, steps=48)
    nosplit_solver._roots.n_switch = 0  # pretend the orbit is smooth
    nosplit = nosplit_solver.compute(C, lam)
    e_split = match_distance(split.multipliers, eigs(M_ref))
    e_nosplit = match_distance(nosplit.multipliers, eigs(M_ref))
    assert e_nosplit > 20 * e_split


def test_hb_orbit_methods_agree_to_truncation_error(baseline, contact_loss_orbit):
    from gear_casadi.periodic.orbit import solve_orbit
    lam, eta = 3.8, 2
    gaps = {}
    for R in (6, 24):
        C0 = orbit_coefficients(baseline, contact_loss_orbit.x0, lam, eta, R)
        orb = solve_orbit(baseline, lam, harmonics=R, period_multiple=eta, initial_coefficients=C0)
        assert orb.success
        prod = floquet_multipliers(baseline, orb.coefficients, lam, eta)
        cv = floquet_multipliers(baseline, orb.coefficients, lam, eta, method="cvodes")
        gaps[R] = match_distance(prod.multipliers, cv.multipliers)
    # both see the harmonic-balance orbit; they differ by its truncation error only
    assert gaps[24] < 2e-5
    assert gaps[24] < gaps[6] / 10


def test_unstable_1T_orbit_in_parametric_instability(baseline):
    # 1T is unstable within (3.5, 3.92) (paper, Sec. 4.1): one multiplier beyond -1
    lam = 3.7
    sh = shoot(baseline, np.concatenate([baseline.static_guess, [0, 0]]), lam)
    assert sh.success
    C = orbit_coefficients(baseline, sh.x0, lam, 1, 16)
    res = floquet_multipliers(baseline, C, lam, 1)
    assert not res.stable and res.n_unstable == 1
    assert critical_multiplier(res).kind == PERIOD_DOUBLING
    assert match_distance(res.multipliers, sh.multipliers) < 1e-7


def test_solver_is_reusable_and_cached(baseline, contact_loss_orbit):
    C = orbit_coefficients(baseline, contact_loss_orbit.x0, 3.8, 2, 12)
    a = floquet_multipliers(baseline, C, 3.8, 2)
    b = floquet_multipliers(baseline, C, 3.8, 2)
    assert_allclose(a.multipliers, b.multipliers, rtol=0, atol=0)
    # a different theta goes through the same solver and changes the answer
    c = floquet_multipliers(baseline, C, 3.8, 2, theta=baseline.with_parameters(damping_matrix=0.5 * baseline.parameter("damping_matrix")).theta)
    assert match_distance(a.multipliers, c.multipliers) > 1e-3


# ---------------------------------------------------------------------------
# classification helpers
# ---------------------------------------------------------------------------

def fake(mu):
    mu = np.asarray(mu, dtype=complex)
    order = np.argsort(-np.abs(mu), kind="stable")
    n = len(mu)
    return FloquetResult(multipliers=mu[order], monodromy=np.diag(mu.real), eigenvectors=np.eye(n, dtype=complex),
                         method="product", success=True, message="ok")


def test_multiplier_kinds():
    assert multiplier_kind(1.02) == FOLD
    assert multiplier_kind(-0.99) == PERIOD_DOUBLING
    assert multiplier_kind(0.3 + 0.9j) == NEIMARK_SACKER


@pytest.mark.parametrize("before, after, kind", [
    ([0.99, 0.5, 0.2, 0.1], [1.01, 0.5, 0.2, 0.1], FOLD),
    ([-0.98, 0.5, 0.2, 0.1], [-1.03, 0.5, 0.2, 0.1], PERIOD_DOUBLING),
    ([0.6 + 0.79j, 0.6 - 0.79j, 0.2, 0.1], [0.6 + 0.81j, 0.6 - 0.81j, 0.2, 0.1], NEIMARK_SACKER),
])
def test_stability_change_kinds(before, after, kind):
    ch = stability_change(fake(before), fake(after))
    assert ch.changed and ch.kind == kind and ch.direction == "lost"
    assert ch.distance_before < 0 < ch.distance_after
    back = stability_change(fake(after), fake(before))
    assert back.kind == kind and back.direction == "gained"
    assert back.distance_before > 0 > back.distance_after


def test_second_crossing_uses_index():
    # one multiplier already outside; a second period-doubling multiplier crosses
    ch = stability_change(fake([-1.5, -0.99, 0.2, 0.1]), fake([-1.5, -1.01, 0.2, 0.1]))
    assert ch.kind == PERIOD_DOUBLING and ch.index == 1
    assert ch.distance_before == pytest.approx(-0.01) and ch.distance_after == pytest.approx(0.01)


def test_no_change():
    ch = stability_change(fake([0.9, 0.5, 0.2, 0.1]), fake([0.95, 0.5, 0.2, 0.1]))
    assert not ch.changed and ch.kind is None


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------

def test_bad_input(baseline):
    solver = FloquetSolver(baseline, period_multiple=1, harmonics=4)
    C = np.zeros((2, 9))
    with pytest.raises(ParameterError, match="coefficients"):
        solver.compute(np.zeros((2, 7)), 1.0)
    with pytest.raises(ParameterError, match="mesh_frequency"):
        solver.compute(C, -1.0)
    with pytest.raises(ParameterError, match="theta"):
        solver.compute(C, 1.0, theta=np.zeros(3))
    with pytest.raises(ParameterError, match="method"):
        FloquetSolver(baseline, period_multiple=1, harmonics=4, method="rk4")
    with pytest.raises(ParameterError, match="period_multiple"):
        FloquetSolver(baseline, period_multiple=0, harmonics=4)
    with pytest.raises(ParameterError, match="initial_state"):
        monodromy_from_state(baseline, np.zeros(3), 1.0, 1)
    with pytest.raises(ParameterError, match="index"):
        critical_multiplier(fake([0.5, 0.4, 0.3, 0.2]), index=4)
    with pytest.raises(ParameterError, match="system"):
        floquet_multipliers("gear", C, 1.0, 1)


# ---------------------------------------------------------------------------
# kernels: compiled product, transposed numpy kernels, roots, eigenvalues
# ---------------------------------------------------------------------------

def test_transposed_kernels_match_the_plain_ones():
    from gear_casadi.stability.magnus import magnus6, magnus6_t, ordered_product

    rng = np.random.default_rng(4)
    K, n = 24, 4
    A = rng.normal(size=(K, 3, n, n))
    h = rng.uniform(0.05, 0.2, K)
    W = magnus6(A, h)
    Wt = magnus6_t(np.ascontiguousarray(A.transpose(1, 0, 3, 2)), h)
    assert_allclose(Wt, W.transpose(0, 2, 1), rtol=0, atol=1e-14 * np.abs(W).max())
    E = expm_batch(W)
    Et = expm_batch(np.ascontiguousarray(W.transpose(0, 2, 1)), transposed=True)
    assert_allclose(Et, E.transpose(0, 2, 1), rtol=0, atol=1e-13 * np.abs(E).max())
    M = ordered_product(E)
    assert_allclose(ordered_product(Et, transposed=True).T, M, rtol=0, atol=1e-13 * np.abs(M).max())


def test_eigen_matches_numpy_eig():
    from gear_casadi.stability.multipliers import sorted_eigen

    rng = np.random.default_rng(5)
    for _ in range(20):
        M = rng.normal(size=(4, 4))
        w, V = sorted_eigen(M)
        w_np, V_np = np.linalg.eig(M)
        order = np.argsort(-np.abs(w_np), kind="stable")
        assert_allclose(w, w_np[order], rtol=0, atol=1e-13)
        assert_allclose(V, V_np[:, order], rtol=0, atol=1e-12)
        assert_allclose(sorted_eigen(M, vectors=False)[0], w, rtol=0, atol=0)


def test_switching_roots_casadi_iteration_matches_numpy(baseline):
    R = 12
    for compiled in (False, True):
        roots = SwitchingRoots(baseline, R, 16 * R, compiled=compiled)
        rng = np.random.default_rng(6)
        found = 0
        for _ in range(30):
            C = np.zeros((2, 2 * R + 1))
            C[:, 0] = 1.0 + 0.3 * rng.standard_normal(2)
            C[:, 1:] = 0.3 * rng.standard_normal((2, 2 * R)) / np.repeat(np.arange(1, R + 1), 2) ** 2
            S, s0 = roots._affine_parts(baseline.theta)
            D = S @ C
            D[:, 0] += s0
            G = D @ roots.E_T
            a, b = roots._refine_affine(D, G), roots._refine_affine_numpy(D, G)
            assert a.shape == b.shape
            assert_allclose(a, b, rtol=0, atol=1e-12)
            found += a.size
        assert found > 20


@pytest.mark.parametrize("lam, eta", [(3.0, 1), (1.9, 1), (0.6, 1), (3.8, 2)])
def test_compiled_product_matches_the_numpy_kernels(baseline, lam, eta):
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("gcc not available")
    from gear_casadi.periodic.orbit import solve_orbit

    R = 12
    orbit = solve_orbit(baseline, lam, harmonics=R, period_multiple=eta)
    assert orbit.success
    c = FloquetSolver(baseline, period_multiple=eta, harmonics=R, compiled=True)
    vm = FloquetSolver(baseline, period_multiple=eta, harmonics=R, compiled=False)
    assert c.compiled and c._folds is not None and not vm.compiled
    rc, rv = c.compute(orbit.coefficients, lam), vm.compute(orbit.coefficients, lam)
    assert rc.steps == rv.steps
    assert_allclose(rc.switching_times, rv.switching_times, rtol=0, atol=1e-12)
    scale = np.abs(rv.monodromy).max()
    assert_allclose(rc.monodromy, rv.monodromy, rtol=0, atol=1e-13 * scale)
    # the continuation's entry: multipliers (and vectors) without a FloquetResult
    m, V = c.multipliers(np.ascontiguousarray(orbit.coefficients), lam, baseline.theta)
    assert_allclose(m, rc.multipliers, rtol=0, atol=0)
    assert_allclose(V, rc.eigenvectors, rtol=0, atol=0)
    m2, none = vm.multipliers(np.ascontiguousarray(orbit.coefficients), lam, baseline.theta, vectors=False)
    assert none is None
    assert_allclose(m2, rv.multipliers, rtol=0, atol=0)


@pytest.mark.parametrize("compiled", [False, True])
def test_a_period_too_long_for_the_product_fails_with_a_message(baseline, compiled):
    # Lambda = 1e-30: the step rule asks for ~1e31 Magnus steps; the product refuses (a result,
    # not a MemoryError or an overflowing step count) and names the way out
    import shutil

    if compiled and shutil.which("gcc") is None:
        pytest.skip("gcc not available")
    C = np.zeros((baseline.n_dof, 9))
    C[:, 0] = baseline.static_guess
    solver = FloquetSolver(baseline, period_multiple=1, harmonics=4, compiled=compiled)
    res = solver.compute(C, 1e-30)
    assert not res.success and "Magnus steps" in res.message and "'cvodes'" in res.message, res.message
    assert np.all(np.isnan(res.multipliers))
    mu, _ = solver.multipliers(C, 1e-30, np.asarray(baseline.theta, float), vectors=False)
    assert np.all(np.isnan(mu))
    # the same solver is fine again at an ordinary frequency
    assert solver.compute(C, 3.0).success


def test_monodromy_from_state_old_keywords_warn_and_agree(baseline):
    x0 = np.concatenate([baseline.static_guess, [0.0, 0.0]])
    new = monodromy_from_state(baseline, initial_state=x0, mesh_frequency=3.0, method="bdf")
    with pytest.warns(DeprecationWarning, match="'x0' is deprecated, use 'initial_state'"):
        old = monodromy_from_state(baseline, x0=x0, mesh_frequency=3.0)
    assert np.array_equal(old.monodromy, new.monodromy)
    with pytest.warns(DeprecationWarning, match="'integrator' is deprecated, use 'method'"):
        old = monodromy_from_state(baseline, x0, 3.0, integrator="bdf")
    assert np.array_equal(old.monodromy, new.monodromy)


def test_one_classification_of_multipliers():
    from gear_casadi.stability.multipliers import (
        BRACKET_REAL_TOLERANCE, BRANCH_POINT, classify_crossing, is_stable, n_unstable)

    assert n_unstable([1.2, 1.0, -0.5, np.nan]) == 1
    assert is_stable([0.5, -0.9]) and not is_stable([1.0 - 1e-10, 0.5]) and not is_stable([np.nan])
    assert is_stable([1.0 - 1e-10, 0.5], margin=0.0)
    rows = is_stable(np.array([[0.5, 0.2], [1.1, 0.2]]), margin=0.0, axis=1)
    assert rows.tolist() == [True, False]
    assert classify_crossing([0.9, 0.5], [0.8, 0.5]) is None
    assert classify_crossing([0.9, 0.5], [1.1, 0.5]) == (BRANCH_POINT, 1.1 + 0j)
    assert classify_crossing([-1.1, 0.5], [-0.9, 0.5])[0] == PERIOD_DOUBLING
    pair = [1.01 + 0.2j, 1.01 - 0.2j]
    assert classify_crossing([0.95 + 0.2j, 0.95 - 0.2j], pair)[0] == NEIMARK_SACKER
    # a pair just off the real axis: real for the continuation's bracket tolerance, complex for a FloquetResult
    mu = 1.05 + 0.5 * BRACKET_REAL_TOLERANCE * 1j
    assert classify_crossing([0.9], [mu])[0] == BRANCH_POINT
    assert multiplier_kind(mu) == NEIMARK_SACKER and multiplier_kind(mu.real) == FOLD


def test_the_c_of_the_compiled_product_ships_as_package_data():
    import fnmatch
    import tomllib

    import gear_casadi.stability as stability

    root = Path(stability.__file__).parent
    sources = sorted(str(p.relative_to(root)) for p in (root / "_c").glob("*.c"))
    assert sources == ["_c/floquet_product.c", "_c/switching_pieces.c"]
    data = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    patterns = data["tool"]["setuptools"]["package-data"]["gear_casadi.stability"]
    assert all(any(fnmatch.fnmatch(s, pat) for pat in patterns) for s in sources)
