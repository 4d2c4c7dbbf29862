"""Largest Lyapunov exponents and the fixed-step integrator they run on.

Oracles: the analytic exponent of a damped linear oscillator; Floquet
multipliers from a CVODES monodromy matrix; CVODES at reltol 1e-10 for the
fixed-step trajectories; Ueda's chaotic forced Duffing oscillator.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from gear_casadi import load_model
from gear_casadi.model.system import MechanicalSystem, ParameterLayout
from gear_casadi.errors import ParameterError
from gear_casadi.ni.fixed_step import fixed_step_integrator
from gear_casadi.ni.lyapunov import (
    cvodes_poincare_samples, default_tangent, exponent_from_growth, largest_lyapunov_exponent,
)

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"

# A state on the chaotic attractor of the baseline model at Lambda = 2.3, reached by
# the sweep down from 4.0 (docs/ni_studies.md); any state in its basin would do.
CHAOTIC_LAMBDA = 2.3
CHAOTIC_START = [0.99759322, 0.75429207, 0.03133523, 0.13222569]


def one_dof_system(name, acceleration_of, theta, names):
    """A 1-DOF MechanicalSystem p'' = a(p, p', t; Lambda, theta) from an SX expression builder."""
    p, v, t, lam = ca.SX.sym("p"), ca.SX.sym("v"), ca.SX.sym("t"), ca.SX.sym("mesh_frequency")
    th = ca.SX.sym("theta", len(theta))
    a = acceleration_of(p, v, t, lam, th)
    acc = ca.Function("acceleration", [p, v, t, lam, th], [a], ["p", "v", "t", "mesh_frequency", "theta"], ["a"])
    x = ca.SX.sym("x", 2)
    xdot = ca.vertcat(x[1], acc(x[0], x[1], t, lam, th))
    rhs = ca.Function("rhs", [x, t, lam, th], [xdot], ["x", "t", "mesh_frequency", "theta"], ["xdot"])
    jac = ca.Function("rhs_jacobian", [x, t, lam, th], [ca.jacobian(xdot, x)],
                      ["x", "t", "mesh_frequency", "theta"], ["A"])
    sw = ca.Function("switching", [p, th], [ca.SX(0, 1)], ["p", "theta"], ["s"])
    return MechanicalSystem(name=name, n_dof=1, coordinate_names=("x",),
                            layout=ParameterLayout(tuple((n, ()) for n in names)), theta=np.asarray(theta, float),
                            excitation_period=1, acceleration=acc, rhs=rhs, rhs_jacobian=jac, switching=sw)


def ueda():
    """Ueda's oscillator x'' + 0.05 x' + x^3 = 7.5 cos t (chaotic; lambda_1 ~ 0.1)."""
    return one_dof_system("ueda", lambda p, v, t, lam, th: th[2] * ca.cos(lam * t) - th[0] * v - th[1] * p**3,
                          [0.05, 1.0, 7.5], ["damping", "cubic", "forcing"])


def linear_oscillator(zeta, omega):
    """x'' + 2 zeta omega x' + omega^2 x = cos(Lambda t): both exponents are -zeta*omega."""
    return one_dof_system(
        "linear", lambda p, v, t, lam, th: ca.cos(lam * t) - 2 * th[0] * th[1] * v - th[1] ** 2 * p,
        [zeta, omega], ["zeta", "omega"])


@pytest.fixture(scope="module")
def gear():
    return load_model(MODEL).system()


@pytest.mark.parametrize("method", ["fixed_step", "cvodes"])
def test_linear_oscillator_exponent_is_minus_zeta_omega(method):
    sysm = linear_oscillator(0.1, 1.3)
    res = largest_lyapunov_exponent(sysm, 0.7, initial_state=[0.3, 0.0], transient=10, periods=150, method=method)
    assert res.success
    # The complex pair makes |w| oscillate within a period; the average error is O(1/(K P)).
    assert res.exponent == pytest.approx(-0.13, abs=2e-3)
    assert res.per_mesh_period == pytest.approx(res.exponent * 2 * np.pi / 0.7)


def test_periodic_gear_orbit_matches_floquet_multiplier(gear):
    """2T motion at Lambda = 3.8: lambda_1 = log|mu_max| / P from a CVODES monodromy matrix."""
    lam = 3.8
    x = cvodes_poincare_samples(gear, [1.0, 1.0, 0, 0], lam, 600)[-1]
    # The two leading multipliers (-0.940, -0.902) are close: the tangent needs a long
    # transient to align before the average converges.
    fixed = largest_lyapunov_exponent(gear, lam, initial_state=x, transient=400, periods=200)
    cv = largest_lyapunov_exponent(gear, lam, initial_state=x, transient=400, periods=200, method="cvodes")
    assert fixed.exponent < -0.01 and cv.exponent < -0.01
    # Floquet multipliers of the 2T orbit (two Poincare periods) by CVODES forward sensitivities.
    X0, p = ca.MX.sym("x0", 4), ca.MX.sym("p", 1 + gear.theta.size)
    T = 2 * np.pi / p[0]
    xs, tau = ca.MX.sym("x", 4), ca.MX.sym("tau")
    F = ca.integrator("F", "cvodes", {"x": xs, "t": tau, "p": p, "ode": T * gear.rhs(xs, tau * T, p[0], p[1:])},
                      0.0, 2.0, {"reltol": 1e-11, "abstol": 1e-13})
    M = ca.Function("M", [X0, p], [ca.jacobian(F(x0=X0, p=p)["xf"], X0)])
    mu = np.linalg.eigvals(np.asarray(M(cv.final_state, np.r_[lam, gear.theta])))
    floquet = np.log(np.max(np.abs(mu))) / (2 * 2 * np.pi / lam)
    assert cv.exponent == pytest.approx(floquet, rel=0.005)
    # RK4 at 128 steps per mesh period: the kinks cost ~1% in the tangent (docs/ni_studies.md).
    assert fixed.exponent == pytest.approx(cv.exponent, rel=0.02)


def test_ueda_oscillator_is_chaotic_in_both_implementations():
    sysm = ueda()
    fixed = largest_lyapunov_exponent(sysm, 1.0, initial_state=[2.5, 0.0], transient=50, periods=600)
    cv = largest_lyapunov_exponent(sysm, 1.0, initial_state=[2.5, 0.0], transient=50, periods=300, method="cvodes")
    assert 0.07 < fixed.exponent < 0.14
    assert 0.07 < cv.exponent < 0.14


def test_gear_chaotic_lambda_has_positive_exponent(gear):
    fixed = largest_lyapunov_exponent(gear, CHAOTIC_LAMBDA, initial_state=CHAOTIC_START, transient=300, periods=1500)
    cv = largest_lyapunov_exponent(gear, CHAOTIC_LAMBDA, initial_state=CHAOTIC_START, transient=50, periods=300,
                                   method="cvodes")
    # Long averages settle near +0.018 per unit time; a periodic window would be below -0.002.
    assert fixed.exponent > 0.008
    assert cv.exponent > 0.005
    assert fixed.exponent == pytest.approx(cv.exponent, rel=0.6)


def test_exponent_from_growth_units():
    assert exponent_from_growth([0.2, 0.4], 2.0, 1) == pytest.approx(0.3 / np.pi)
    assert exponent_from_growth([0.2, 0.4], 2.0, 3) == pytest.approx(0.3 / (3 * np.pi))
    with pytest.raises(ParameterError, match="log_growth"):
        exponent_from_growth([], 1.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"method": "euler"}, "method"),
    ({"periods": 0}, "periods"),
    ({"transient": -1}, "transient"),
    ({"initial_state": [1.0, 2.0]}, "initial_state"),
    ({"tangent": [0, 0, 0, 0]}, "tangent"),
])
def test_bad_arguments_name_the_argument(gear, kwargs, match):
    args = {"initial_state": [1.0, 1.0, 0.0, 0.0]}
    args.update(kwargs)
    with pytest.raises(ParameterError, match=match):
        largest_lyapunov_exponent(gear, 3.0, **args)
    with pytest.raises(ParameterError, match="mesh_frequency"):
        largest_lyapunov_exponent(gear, -1.0, initial_state=[1.0, 1.0, 0.0, 0.0])


# -- the fixed-step integrator ------------------------------------------------------

@pytest.mark.parametrize("lam, start, tol", [
    (3.0, [1.1, 1.2, 0.0, 0.0], 1e-8),   # 1T, teeth stay in contact (smooth): RK4 is 4th order
    (3.8, [1.0, 1.0, 0.0, 0.0], 2e-6),   # 2T with contact loss: the kinks limit the accuracy
])
def test_fixed_step_poincare_samples_match_cvodes(gear, lam, start, tol):
    ref = cvodes_poincare_samples(gear, start, lam, 400, rtol=1e-10, atol=1e-12)
    fs = fixed_step_integrator(gear).advance(start, lam, 400)
    assert np.max(np.abs(fs[-16:] - ref[-16:])) < tol


def test_vm_backend_gives_the_compiled_results(gear):
    c = fixed_step_integrator(gear, backend="auto")
    vm = fixed_step_integrator(gear, backend="vm")
    assert vm.backend == "vm"
    a = c.advance_tangent([1.0, 1.0, 0, 0], default_tangent(4), 3.5, 20)
    b = vm.advance_tangent([1.0, 1.0, 0, 0], default_tangent(4), 3.5, 20)
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.log_growth, b.log_growth, rtol=0, atol=1e-12)


def test_blocks_and_dense_output_agree(gear):
    integ = fixed_step_integrator(gear)
    x0 = [1.0, 1.0, 0.0, 0.0]
    X = integ.advance(x0, 3.3, 77)  # 64 + 8 + 5 x 1
    Y = np.vstack([integ.advance(x0, 3.3, 13), integ.advance(integ.advance(x0, 3.3, 13)[-1], 3.3, 64)])
    np.testing.assert_allclose(X, Y, rtol=0, atol=1e-13)
    t, D = integ.dense(x0, 3.3, 3)
    assert D.shape == (3 * integ.steps_per_map + 1, 4)
    assert t[-1] == pytest.approx(3 * 2 * np.pi / 3.3)
    np.testing.assert_allclose(D[integ.steps_per_map :: integ.steps_per_map], X[:3], rtol=0, atol=1e-13)


def test_compiled_library_is_cached_in_the_configured_directory(gear, tmp_path, monkeypatch):
    if fixed_step_integrator(gear).backend != "c":
        pytest.skip("no C compiler")
    monkeypatch.setenv("GEAR_CASADI_CACHE", str(tmp_path))
    integ = fixed_step_integrator(gear, steps_per_period=48)
    assert integ.library is not None and integ.library.parent == tmp_path and integ.library.exists()
    assert len(list(tmp_path.glob("*.so"))) == 1


def test_old_tolerance_keywords_warn_and_agree(gear):
    start = [1.0, 1.0, 0.0, 0.0]
    new = cvodes_poincare_samples(gear, start, 3.0, 3, rtol=1e-9, atol=1e-11)
    with pytest.warns(DeprecationWarning, match="'reltol' is deprecated, use 'rtol'"):
        old = cvodes_poincare_samples(gear, start, 3.0, 3, reltol=1e-9, atol=1e-11)
    assert np.array_equal(old, new)
    new = largest_lyapunov_exponent(gear, 3.0, initial_state=start, transient=1, periods=2, method="cvodes",
                                    rtol=1e-9, atol=1e-11)
    with pytest.warns(DeprecationWarning, match="'abstol' is deprecated, use 'atol'"):
        old = largest_lyapunov_exponent(gear, 3.0, initial_state=start, transient=1, periods=2, method="cvodes",
                                        rtol=1e-9, abstol=1e-11)
    assert np.array_equal(old.history, new.history)
