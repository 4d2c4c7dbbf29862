"""Harmonic balance: the AFT residual, its Jacobian, Newton, and analytic limits."""

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from gear_casadi import fourier
from gear_casadi.errors import ParameterError
from gear_casadi.periodic.harmonic_balance import default_samples, hb_functions
from gear_casadi.periodic.orbit import embed_coefficients, solve_orbit
from gear_casadi.model.modelfile import load_model, parse_model

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "models" / "al_shyyab_2005.toml"


def linear_model(force_harmonic=(0.02, 0.01), mean_force=(2.0, 2.5), kappa=0.0):
    """The baseline's Eq. (5) coefficients, loaded hard enough that the gears never separate."""
    base = load_model(BASELINE).parameters
    doc = {
        "model": {"name": "lti"},
        "dimensionless": {
            "omega_squared": base.omega_squared.tolist(),
            "zeta": base.zeta.tolist(),
            "force": list(mean_force),
            "backlash": [1.0, 1.0],
            "stiffness_harmonics": [[[kappa, 0.0]], [[kappa, 0.0]]],
            "frequency_ratio": 1,
            "force_harmonics": [[list(force_harmonic)], [[0.004, -0.006]]],
        },
    }
    return parse_model(doc)


def analytic_linear_response(params, lam):
    """Steady response of the LTI system in contact: Omega^2 (p - b) + C p' + p'' = f."""
    W2 = params.omega_squared
    C = 2 * params.zeta * np.sqrt(W2)
    mean = params.backlash + np.linalg.solve(W2, params.force)
    fh = params.force_harmonics[:, 0, :]  # f = c cos + s sin = Re((c - i s) e^{i lam t})
    F = fh[:, 0] - 1j * fh[:, 1]
    X = np.linalg.solve(-lam**2 * np.eye(2) + 1j * lam * C + W2, F)
    return mean, X.real, -X.imag


@pytest.mark.parametrize("lam", [0.4, 0.96, 1.5, 3.0])
def test_linear_time_invariant_limit_equals_analytic_response(lam):
    model = linear_model()
    system = model.system()
    orbit = solve_orbit(system, lam, harmonics=4)
    assert orbit.success, orbit.message
    mean, a1, b1 = analytic_linear_response(model.parameters, lam)
    np.testing.assert_allclose(orbit.coefficients[:, 0], mean, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(orbit.coefficients[:, 1], a1, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(orbit.coefficients[:, 2], b1, rtol=1e-10, atol=1e-12)
    # every higher harmonic vanishes in the linear limit
    assert np.max(np.abs(orbit.coefficients[:, 3:])) < 1e-12
    # Eq. (14a) of a single harmonic is its amplitude
    np.testing.assert_allclose(orbit.rms, np.hypot(a1, b1), rtol=1e-10)
    # the orbit indeed stays in contact, so the linear limit applies
    t = np.linspace(0, orbit.period, 200)
    assert np.min(fourier.evaluate(orbit.coefficients, t, orbit.fundamental)) > 1.0


def test_exact_jacobian_matches_automatic_differentiation_of_the_whole_graph():
    system = load_model(BASELINE).system()
    fns = hb_functions(system, harmonics=5, period_multiple=2, samples=64)
    rng = np.random.default_rng(1)
    u = np.zeros(fns.n_unknowns)
    u[0], u[fns.n_coefficients] = 1.02, 1.03
    u += 0.4 * rng.standard_normal(fns.n_unknowns) / (1 + np.arange(fns.n_unknowns) % fns.n_coefficients)
    U = ca.MX.sym("U", fns.n_unknowns)
    L = ca.MX.sym("L")
    S = fns.residual(U, L, system.theta)
    ad = ca.Function("ad", [U, L], [ca.jacobian(S, U), ca.jacobian(S, L)])
    ju_ad, jl_ad = (np.array(x) for x in ad(u, 2.3))
    r, ju, jl = fns.evaluate(u, 2.3, system.theta)
    # the trial point straddles the backlash edges, so the dead zone's kinks are exercised
    p = fourier.synthesis_matrix(5, 64) @ u.reshape(2, -1).T
    assert np.any(np.abs(p) < 1.0) and np.any(p > 1.0)
    np.testing.assert_allclose(ju, ju_ad, atol=1e-12)
    np.testing.assert_allclose(jl, jl_ad.ravel(), atol=1e-12)


def test_jacobian_matches_finite_differences_away_from_kinks():
    system = load_model(BASELINE).system()
    fns = hb_functions(system, harmonics=4, samples=64)
    orbit = solve_orbit(system, 3.0, harmonics=4, samples=64)
    u = orbit.coefficients.ravel()
    _, ju, jl = fns.evaluate(u, 3.0, system.theta)
    h = 1e-6
    fd = np.column_stack([
        (fns.evaluate(u + h * e, 3.0, system.theta)[0] - fns.evaluate(u - h * e, 3.0, system.theta)[0]) / (2 * h)
        for e in np.eye(len(u))
    ])
    np.testing.assert_allclose(ju, fd, atol=1e-6)
    fdl = (fns.evaluate(u, 3.0 + h, system.theta)[0] - fns.evaluate(u, 3.0 - h, system.theta)[0]) / (2 * h)
    np.testing.assert_allclose(jl, fdl, atol=1e-6)


def test_newton_reports_failure_instead_of_a_wrong_point():
    system = load_model(BASELINE).system()
    orbit = solve_orbit(system, 0.84, harmonics=8, max_iter=3,
                        initial_coefficients=np.array([[1.0, 5.0, 5.0] + [0.0] * 14, [1.0, -5.0, 5.0] + [0.0] * 14]))
    assert not orbit.success
    assert orbit.residual_norm > 1e-10
    assert "did not reach" in orbit.message


def test_sub_harmonic_series_embeds_the_period_one_orbit():
    """A 1T orbit written as a 2T series (only even harmonics) solves the 2T equations too."""
    system = load_model(BASELINE).system()
    one = solve_orbit(system, 3.0, harmonics=12)
    two = solve_orbit(system, 3.0, harmonics=24, period_multiple=2,
                      initial_coefficients=embed_coefficients(one.coefficients, 24, 2))
    assert one.success and two.success
    np.testing.assert_allclose(two.coefficients[:, 3::4], one.coefficients[:, 1::2], atol=1e-9)  # a_{2r} = a_r
    np.testing.assert_allclose(two.coefficients[:, 4::4], one.coefficients[:, 2::2], atol=1e-9)  # b_{2r} = b_r
    odd = np.concatenate([two.coefficients[:, 1::4], two.coefficients[:, 2::4]])
    assert np.max(np.abs(odd)) < 1e-12  # odd harmonics stay zero
    np.testing.assert_allclose(two.rms, one.rms, rtol=1e-9)


def test_default_samples_and_argument_checks():
    assert default_samples(6) == 128
    assert default_samples(48) == 512
    assert default_samples(12, 3) == 128
    system = load_model(BASELINE).system()
    with pytest.raises(ParameterError, match="harmonics"):
        hb_functions(system, harmonics=0)
    with pytest.raises(ParameterError, match="samples"):
        hb_functions(system, harmonics=8, samples=16)
    with pytest.raises(ParameterError, match="period_multiple"):
        hb_functions(system, harmonics=8, period_multiple=0)
    with pytest.raises(ParameterError, match="mesh_frequency"):
        solve_orbit(system, -1.0)
    with pytest.raises(ParameterError, match="initial"):
        solve_orbit(system, 1.0, initial_coefficients=np.zeros((3, 5)))


def test_functions_are_built_once_per_structure():
    system = load_model(BASELINE).system()
    a = hb_functions(system, harmonics=6)
    b = hb_functions(system.with_parameters(damping_matrix=np.full((2, 2), 0.05)), harmonics=6)
    assert a is b  # parameters are inputs, not constants of the graph


def test_casadi_rootfinder_reaches_the_same_orbit():
    system = load_model(BASELINE).system()
    a = solve_orbit(system, 3.8, harmonics=8, period_multiple=2,
                    initial_coefficients=solve_orbit(system, 3.8, harmonics=8, period_multiple=2).coefficients * 1.01)
    b = solve_orbit(system, 3.8, harmonics=8, period_multiple=2, newton="rootfinder",
                    initial_coefficients=a.coefficients * 1.01)
    assert a.success and b.success
    np.testing.assert_allclose(b.coefficients, a.coefficients, atol=1e-11)
    with pytest.raises(ParameterError, match="newton"):
        solve_orbit(system, 3.8, harmonics=8, newton="secant")


def test_rational_frequency_ratio_uses_the_common_period():
    """n = 3/2: the excitation repeats every 2 mesh periods; HB and NI agree on that orbit."""
    doc = {
        "model": {"name": "n = 3/2"},
        "dimensionless": {
            "omega_squared": [[0.997568, 0.304538], [0.609076, 3.39626]],
            "zeta": 0.05, "force": [0.5, 0.6], "backlash": [1.0, 1.0],
            "stiffness_harmonics": [[[0.2, 0.0]], [[0.2, 0.05]]],
            "frequency_ratio": "3/2",
        },
    }
    system = parse_model(doc).system()
    assert system.excitation_period == 2
    orbit = solve_orbit(system, 0.7, harmonics=16)
    assert orbit.success
    assert orbit.period == pytest.approx(2 * 2 * np.pi / 0.7)
    # kappa_2 oscillates at n Lambda = 3/2 Lambda: harmonic 3 of the common fundamental Lambda/2
    amps = orbit.amplitudes
    assert amps[1, 2] > 1e-3 and amps[1, 2] > 2 * amps[1, 0]  # odd harmonics of Lambda/2 are real content
    from gear_casadi.ni.integration import simulate

    sim = simulate(system, 0.7, initial_state=orbit.state(0.0), transient=40, periods=16)
    assert sim.period_multiple == 1  # one common excitation period
    np.testing.assert_allclose(sim.rms, orbit.rms, rtol=1e-3)


# ---------------------------------------------------------------------------
# The numpy evaluator against the MX graph it replaces in the solvers
# ---------------------------------------------------------------------------

def _with_nonlinear_damping(system):
    """The baseline plus a cubic damper on coordinate 0 and a time-varying one coupling both:
    da/dv varies over the orbit, so the evaluator's da/dv gathers are exercised too."""
    import dataclasses

    acc = system.acceleration
    p, v = ca.SX.sym("p", 2), ca.SX.sym("v", 2)
    t, lam, th = ca.SX.sym("t"), ca.SX.sym("mesh_frequency"), ca.SX.sym("theta", system.layout.size)
    a = acc(p, v, t, lam, th) - ca.vertcat(0.05 * v[0] ** 3, 0.02 * ca.sin(lam * t) * v[0])
    new = ca.Function("acceleration", [p, v, t, lam, th], [a], ["p", "v", "t", "mesh_frequency", "theta"], ["a"])
    return dataclasses.replace(system, acceleration=new)


@pytest.mark.parametrize("variant", ["baseline", "nonlinear damping"])
@pytest.mark.parametrize("R, eta, Q", [(5, 2, 64), (12, 1, None)])
def test_evaluator_matches_the_casadi_jacobian_function(variant, R, eta, Q):
    from gear_casadi.periodic.evaluators import BufferedJacobian

    system = load_model(BASELINE).system()
    if variant != "baseline":
        system = _with_nonlinear_damping(system)
    fns = hb_functions(system, harmonics=R, period_multiple=eta, samples=Q)
    kinds = {k for k, _, _ in dict(fns.sample_layout)["varying"]}
    assert kinds == ({"p"} if variant == "baseline" else {"p", "v"})
    ref = BufferedJacobian(fns.jacobian)
    rng = np.random.default_rng(3)
    u = np.zeros(fns.n_unknowns)
    u[0], u[fns.n_coefficients] = 1.02, 1.03
    for lam in (0.7, 2.3):
        x = u + 0.4 * rng.standard_normal(fns.n_unknowns) / (1 + np.arange(fns.n_unknowns) % fns.n_coefficients)
        r0, ju0, jl0 = ref(x, lam, system.theta)
        r, ju, jl = fns.evaluate(x, lam, system.theta)
        scale = np.abs(ju0).max()
        np.testing.assert_allclose(r, r0, rtol=0, atol=1e-13 * max(1.0, np.abs(r0).max()))
        np.testing.assert_allclose(ju, ju0, rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(jl, jl0, rtol=0, atol=1e-13 * max(1.0, np.abs(jl0).max()))
        # the bordered form writes the same numbers into one column-major matrix
        ev = fns.bordered()
        rb = ev.into(x, lam, system.theta)
        n = fns.n_unknowns
        assert ev.matrix.flags.f_contiguous
        np.testing.assert_array_equal(rb, r)
        np.testing.assert_array_equal(ev.matrix[:n, :n], ju)
        np.testing.assert_array_equal(ev.matrix[:n, n], jl)


def test_compiled_evaluator_matches_the_virtual_machine(tmp_path):
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("gcc not available")
    from gear_casadi.periodic.compiled import compiled_hb_functions

    system = load_model(BASELINE).system()
    vm = hb_functions(system, harmonics=6, period_multiple=1)
    c = compiled_hb_functions(system, harmonics=6, period_multiple=1, cache_dir=tmp_path)
    assert c.compiled and not vm.compiled and c.sample_function.is_a("External")
    u = solve_orbit(system, 1.9, harmonics=6).coefficients.ravel()
    for a, b in zip(c.evaluate(u, 1.9, system.theta), vm.evaluate(u, 1.9, system.theta)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * max(1.0, np.abs(b).max()))


def test_solve_orbit_takes_the_old_keyword_initial_with_a_warning():
    system = load_model(BASELINE).system()
    start = solve_orbit(system, 3.0, harmonics=6)
    with pytest.warns(DeprecationWarning, match="initial_coefficients"):
        old = solve_orbit(system, 3.0, harmonics=6, initial=start.coefficients)
    new = solve_orbit(system, 3.0, harmonics=6, initial_coefficients=start.coefficients)
    np.testing.assert_array_equal(old.coefficients, new.coefficients)


def test_the_periodic_package_exports_its_public_names():
    import gear_casadi.periodic as periodic
    from gear_casadi.periodic.compiled import compiled_hb_functions

    assert all(hasattr(periodic, name) for name in periodic.__all__)
    assert periodic.solve_orbit is solve_orbit and periodic.compiled_hb_functions is compiled_hb_functions
