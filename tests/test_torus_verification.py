"""Tori against what is known: the rational limit, integration of the hunting-tooth reducer, the baseline's torus.

* The rational limit: with base frequencies (1, 1/3) Lambda the torus X(theta1, theta2) restricted to the
  line theta2 = theta1 / 3 is the periodic motion of period 3 (2 pi / Lambda); it is compared on a common
  time grid with the periodic harmonic balance of that period (an independent 1-D AFT here) and with the
  exact orbit (shooting with scipy's DOP853).
* The hunting-tooth reducer (models/two_stage_hunting.toml): r.m.s. and mean against long CVODES runs
  (:func:`torus_accuracy`), and the torus's Lyapunov exponent against the integration's.
* The baseline's torus born at the 4T Neimark-Sacker point: its own frequency against the rotation
  number of the integrated section, and its birth at the certified point.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import root

from gear_casadi import load_model
from gear_casadi.errors import ParameterError
from gear_casadi.periodic.quasi import HarmonicSet, QuasiPeriodicBalance, torus_branch
from gear_casadi.periodic.quasi.accuracy import (birkhoff_mean, choose_harmonic_set, relative_changes,
                                                 torus_accuracy)

ROOT = Path(__file__).resolve().parents[1]
HUNTING = ROOT / "models" / "two_stage_hunting.toml"

# -- the rational limit ------------------------------------------------------------------------------------
P_Q = (1, 3)          # the second base is p/q = 1/3 of the first
LAM = 0.8


def _acceleration(p, v, t1, t2, cos, sin):
    """A 2-DOF with a stiffness at theta1 = Lambda t, another at theta2 = Lambda t / 3, a cubic spring, forcing at both."""
    k1 = 1 + 0.1 * cos(t1)
    k2 = 0.5 * (1 + 0.1 * cos(t2))
    a1 = -0.1 * v[0] - 0.3 * p[0] - k1 * (p[0] - p[1]) - 0.01 * p[0] ** 3 + cos(t1)
    a2 = -0.08 * v[1] - k1 * (p[1] - p[0]) - k2 * p[1] + 0.2 * sin(t2)
    return a1, a2


def _casadi_acceleration():
    p, v = ca.SX.sym("p", 2), ca.SX.sym("v", 2)
    t1, t2, par = ca.SX.sym("theta1"), ca.SX.sym("theta2"), ca.SX.sym("params", 1)
    return ca.Function("a", [p, v, t1, t2, par], [ca.vertcat(*_acceleration(p, v, t1, t2, ca.cos, ca.sin))])


def _periodic_hb(R: int, w: float, x0_series):
    """The periodic harmonic balance of period 2 pi / w, harmonics 0..R of w, by a 1-D AFT (its own code).

    Returns (coefficients (2, 2R+1) as [c0, a1, b1, ...], residual max)."""
    M = 8 * (R + 1)
    t = 2 * np.pi * np.arange(M) / (M * w)
    r = np.arange(1, R + 1)
    cos, sin = np.cos(np.outer(r, w * t)), np.sin(np.outer(r, w * t))

    def series(C):
        c0, a, b = C[:, :1], C[:, 1::2], C[:, 2::2]
        x = c0 + a @ cos + b @ sin
        dx = (b * r * w) @ cos - (a * r * w) @ sin
        ddx = -(a * (r * w) ** 2) @ cos - (b * (r * w) ** 2) @ sin
        return x, dx, ddx

    def residual(flat):
        C = flat.reshape(2, -1)
        x, dx, ddx = series(C)
        f = np.array(_acceleration(x, dx, w * P_Q[1] * t, w * P_Q[0] * t, np.cos, np.sin))
        e = ddx - f
        out = np.empty_like(C)
        out[:, 0] = e.mean(axis=1)
        out[:, 1::2] = 2 * e @ cos.T / M
        out[:, 2::2] = 2 * e @ sin.T / M
        return out.ravel()

    y = np.asarray(x0_series, float).ravel().copy()
    for _ in range(8):                            # Newton, central-difference Jacobian
        r0 = residual(y)
        if np.abs(r0).max() < 1e-13:
            break
        h = 1e-6
        J = np.column_stack([(residual(y + h * e) - residual(y - h * e)) / (2 * h) for e in np.eye(y.size)])
        y = y - np.linalg.solve(J, r0)
    return y.reshape(2, -1), float(np.abs(residual(y)).max())


def _rational_torus(h):
    balance = QuasiPeriodicBalance(_casadi_acceleration(), 2, HarmonicSet.box(h, h))
    return balance.solve((LAM, LAM * P_Q[0] / P_Q[1]), [0.0], tol=1e-13)


@pytest.fixture(scope="module")
def rational_torus():
    return _rational_torus(10)


def test_rational_limit_torus_is_the_periodic_orbit_of_period_q(rational_torus):
    """Pairs k and k + (1, -3) share a frequency, so the two series are compared as time series on one grid."""
    torus = rational_torus
    assert torus.residual_norm < 1e-13
    q = P_Q[1]
    w = LAM / q                                   # the periodic motion's fundamental
    # the periodic HB's start: the torus's own series mapped to harmonics of w (pair k -> q k1 + p k2)
    R = q * 10 + 10
    C0 = np.zeros((2, 2 * R + 1))
    C0[:, 0] = torus.coefficients[:, 0]
    for j, (k1, k2) in enumerate(torus.harmonic_set.pairs):
        n = q * k1 + P_Q[0] * k2
        a, b = torus.coefficients[:, 1 + 2 * j], torus.coefficients[:, 2 + 2 * j]
        if n > 0:
            C0[:, 2 * n - 1] += a
            C0[:, 2 * n] += b
        elif n < 0:
            C0[:, -2 * n - 1] += a
            C0[:, -2 * n] -= b
        else:
            C0[:, 0] += a
    C, res = _periodic_hb(R, w, C0 * (1 + 1e-3))   # perturbed: Newton finds it on its own
    assert res < 1e-12
    ts = np.linspace(0.0, 2 * np.pi / w, 301)
    p_torus, v_torus = torus.state_at(LAM * ts, LAM * P_Q[0] / P_Q[1] * ts)
    r = np.arange(1, R + 1)
    p_hb = C[:, :1] + C[:, 1::2] @ np.cos(np.outer(r, w * ts)) + C[:, 2::2] @ np.sin(np.outer(r, w * ts))
    scale = np.abs(p_hb).max()
    assert np.abs(p_torus - p_hb).max() < 1e-11 * scale
    # and both are the exact orbit (shooting, DOP853)
    period = 2 * np.pi / w

    def rhs(t, x):
        a = _acceleration(x[:2], x[2:], LAM * t, LAM * P_Q[0] / P_Q[1] * t, np.cos, np.sin)
        return [x[2], x[3], a[0], a[1]]

    def flow(x0, t_eval=None):
        return solve_ivp(rhs, (0, period), x0, method="DOP853", rtol=1e-13, atol=1e-14, t_eval=t_eval).y

    x_start = np.r_[p_torus[:, 0], v_torus[:, 0]]
    x_orbit = root(lambda x: flow(x)[:, -1] - x, x_start, tol=1e-14).x
    exact = flow(x_orbit, ts)
    assert np.abs(p_torus - exact[:2]).max() < 1e-10 * scale
    assert np.abs(v_torus - exact[2:]).max() < 1e-10 * scale


def test_rational_limit_detects_a_truncated_torus(rational_torus):
    """The same comparison fails for a set too small to hold the motion (the test can fail)."""
    small, good = _rational_torus(3), rational_torus
    ts = np.linspace(0.0, 3 * 2 * np.pi / LAM, 101)
    a, _ = small.state_at(LAM * ts, LAM * ts / 3)
    b, _ = good.state_at(LAM * ts, LAM * ts / 3)
    assert np.abs(a - b).max() > 1e-6 * np.abs(b).max()


# -- the helpers of torus_accuracy ------------------------------------------------------------------------
def test_birkhoff_mean_of_a_quasi_periodic_signal_converges_faster_than_the_plain_mean():
    t = np.linspace(0.0, 2000.0, 200001)
    x = 1.0 + np.cos(t) + 0.5 * np.sin(np.sqrt(2.0) * t) ** 2     # mean 1.25
    assert abs(birkhoff_mean(x) - 1.25) < 1e-9
    assert abs(x.mean() - 1.25) > 1e-5


def test_relative_changes_are_per_coordinate_worst():
    dr, dm = relative_changes([1.0, 2.02], [0.0, 5.0], [1.0, 2.0], [0.001, 5.0])
    assert dr == pytest.approx(0.01)
    assert dm == pytest.approx(0.001 / 1.0)      # |mean| < rms: relative to the rms


# -- the hunting-tooth reducer ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def hunting():
    return load_model(HUNTING).system()


def test_torus_accuracy_of_the_hunting_reducer_away_from_resonance(hunting):
    branch = torus_branch(hunting, start=0.44, stop=0.45, harmonic_set=HarmonicSet.box(6, 6), stability=None)
    acc = torus_accuracy(hunting, branch, points=1, periods=200, transient=20, section_periods=0)
    assert len(acc.points) == 1 and not acc.unmeasured
    assert acc.rms_error < 1e-4 and acc.mean_error < 1e-6
    pt = acc.points[0]
    assert pt.rms_error == acc.rms_error and np.isnan(pt.exponent)      # no stability computed
    d = acc.to_dict()
    assert d["points"][0]["index"] == pt.index and d["frequency_error"] is None


def test_torus_accuracy_rejects_bad_arguments(hunting):
    with pytest.raises(ParameterError, match="branch"):
        torus_accuracy(hunting, "not a branch")


def test_choose_harmonic_set_grows_until_the_torus_settles(hunting):
    choice = choose_harmonic_set(hunting, 0.7, orders=(2, 2), target=1e-3)
    assert choice.converged, choice.message
    assert choice.harmonic_set.orders != (2, 2)          # (2, 2) is too small at 0.7
    assert choice.rms_change < 1e-3 and choice.mean_change < 1e-3
    assert choice.history[0][0] == (4, 2)
    with pytest.raises(ParameterError, match="kind"):
        choose_harmonic_set(hunting, 0.7, kind="circle")


def _loses_contact(system, torus) -> bool:
    """Some switching function of the model (a mesh's dead zone) changes sign over the torus."""
    g = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
    p, _ = torus.state_at(*np.meshgrid(g, g, indexing="ij"))
    s = np.asarray(system.switching.map(p[0].size)(p.reshape(system.n_dof, -1), system.theta))
    return bool(np.any((s.min(axis=1) < 0) & (s.max(axis=1) > 0)))


# (mesh frequency, box order, contact loss): the set each needs for 1e-3 against integration (box 6 x 6
# gives 9.5e-4 at 1.2: too close); 1.0 is reached by continuation from 1.1 (Newton from the static
# configuration fails there)
# at 0.67 the stage-2 mesh (19/67 Lambda = 0.19) drives the first mode (0.180): many orders of the second base
HUNTING_POINTS = [(0.45, (6, 6), False), (0.67, (6, 18), True), (1.0, (10, 10), True), (1.2, (10, 10), True)]


@pytest.mark.slow
@pytest.mark.parametrize("lam, orders, contact_loss", HUNTING_POINTS)
def test_hunting_reducer_tori_against_long_integration(hunting, lam, orders, contact_loss):
    hset = HarmonicSet.box(*orders)
    init = None
    if lam == 1.0:
        lead = torus_branch(hunting, start=1.1, stop=1.0, harmonic_set=hset, stability=None)
        init = lead.coefficients[-1]
        lam = float(lead.mesh_frequency[-1])
    branch = torus_branch(hunting, start=lam, stop=lam + 1e-3, harmonic_set=hset, initial_coefficients=init)
    acc = torus_accuracy(hunting, branch, points=1, periods=2000, transient=200)
    assert not acc.unmeasured
    pt = acc.points[0]
    assert _loses_contact(hunting, branch.torus(pt.index)) == contact_loss
    assert pt.rms_error < 1e-3 and pt.mean_error < 1e-3
    # stability: the integration settles on the torus (exponent < 0 by its error), and the torus's
    # exponents agree: same sign or neutral within its error, the difference within the two errors
    assert pt.ni_lyapunov + 2 * pt.ni_lyapunov_error < 0
    assert branch.stable[pt.index] is not False
    assert pt.exponent < pt.exponent_error
    assert abs(pt.exponent - pt.ni_lyapunov) < 2 * (pt.exponent_error + pt.ni_lyapunov_error)


# -- the baseline's torus born at the 4T Neimark-Sacker point ------------------------------------------------
BIRTH_TOL = 2.5e-3      # |first torus - certified NS| (mesh frequency): measured 1.6e-3
# the torus's own frequency against the section's rotation number, relative: 4.2e-2 on the box 24 x 4 at 2.39
# (w2 = 0.06025 Lambda against NI's 0.05771 Lambda, the r.m.s. within 2.4e-4 all the same); the box 48 x 4
# holds all the orbit's harmonics: 3.9e-3 (0.05749 Lambda), the r.m.s. within 6.9e-5, the mean 3.1e-5
FREQUENCY_TOL = 1e-2
@pytest.fixture(scope="module")
def baseline_tori():
    from gear_casadi.periodic.analysis import frequency_response
    from gear_casadi.periodic.certify import CertifyOptions
    from gear_casadi.periodic.quasi import tori_from_neimark_sacker

    system = load_model(ROOT / "models" / "al_shyyab_2005.toml").system()
    fr = frequency_response(system, start=0.5, stop=4.5, harmonics=12, switch=True, max_period_multiple=4,
                            certify=CertifyOptions())
    ns = min((p for b in fr.branches for p in b.neimark_sackers() if p.period_multiple == 4),
             key=lambda p: abs(p.mesh_frequency - 2.4))
    tori = tori_from_neimark_sacker(system, ns, start=2.385, stop=2.41, harmonic_set=HarmonicSet.box(48, 4),
                                    stability=None)
    return system, ns, tori


@pytest.mark.slow
def test_baseline_torus_is_born_at_the_certified_neimark_sacker_point(baseline_tori):
    """The branch starts at the torus of amplitude 0.01 x the orbit's r.m.s., near the certified point.

    Measured (box 48 x 4, all the orbit's 48 harmonics of Lambda / 4): the certified point at 2.40020
    (the HB's R = 12 location: 2.40079), the first torus at 2.40182, its rotation number w2 / w1 =
    0.23768 against 0.23713 from the critical multiplier's angle.  The amplitude-held tori closer
    to the point do not converge on it cleanly (box 48 x 4: 2.4018, 2.4026, 2.4033 at 0.01, 0.007,
    0.005 of the r.m.s.; box 24 x 4: 2.3972, 2.4007 and no Newton convergence at 0.005), so the
    bound here is the measured distance, not a limit.
    """
    system, ns, tori = baseline_tori
    assert ns.certification == "shooting" and abs(ns.certified_mesh_frequency - 2.4002) < 2e-4
    assert abs(tori.mesh_frequency[0] - ns.certified_mesh_frequency) < BIRTH_TOL
    rotation = tori.base_frequencies[0, 1] / tori.base_frequencies[0, 0]
    angle = abs(np.angle(ns.multiplier)) / (2 * np.pi)
    assert abs(rotation - angle) < 2e-3
    assert tori.mesh_frequency[-1] < tori.mesh_frequency[0]       # the tori grow below the point


@pytest.mark.slow
def test_baseline_torus_frequency_against_the_integrated_section(baseline_tori):
    from dataclasses import replace

    from gear_casadi.periodic.quasi import TorusProblem
    from gear_casadi.periodic.quasi.continuation import correct_at_value

    system, ns, tori = baseline_tori
    # the torus at 2.39 from the branch's first one (Newton at fixed mesh frequency)
    problem = TorusProblem(system, tori.harmonic_set, period_multiple=4)
    j = int(np.argmin(np.abs(tori.mesh_frequency - 2.39)))
    C0 = tori.coefficients[j]
    y, norm, _ = correct_at_value(problem, problem.pack(C0, 2.39, tori.base_frequencies[j, 1]), phase_reference=C0)
    torus = problem.torus(y, norm)
    # a torus, not the 4T orbit (on which Newton may land: its w2 is then arbitrary)
    k2 = np.repeat([k[1] != 0 for k in tori.harmonic_set.pairs], 2)
    assert np.sqrt(np.sum(torus.coefficients[:, 1:][:, k2] ** 2)) > 1e-3
    one = replace(tori, parameter_values=np.array([2.39]), mesh_frequency=np.array([2.39]),
                  base_frequencies=np.array([torus.base_frequencies]), coefficients=torus.coefficients[None],
                  residual_norm=np.array([norm]), arclength=np.zeros(1), special_points=())
    acc = torus_accuracy(system, one, points=1, periods=2000, transient=400)
    pt = acc.points[0]
    assert pt.motion == "quasi-periodic"
    assert pt.frequency_error < FREQUENCY_TOL
    # NI finds the second base 0.30771 Lambda there, 0.05771 Lambda modulo Lambda / 4
    assert abs(pt.ni_second_frequency % 0.25 - 0.05771) < 1e-4 or abs(-pt.ni_second_frequency % 0.25 - 0.05771) < 1e-4
    assert pt.rms_error < 1e-3 and pt.mean_error < 1e-3
