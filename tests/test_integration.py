"""Numerical integration with CVODES: independent oracles and analytic limits.

Oracles: scipy's DOP853 at rtol 1e-11 on a right-hand side written here from
Eq. (5a)-(6d) with numpy (not from the CasADi graph), the analytic steady
response of the linear time-invariant limit, and the paper's Fig. 9 (2T motion
at Lambda = 3.8).
"""

from __future__ import annotations

import json
import math

import casadi as ca
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from gear_casadi import ParameterError, load_model, parse_model  # noqa: E402
from gear_casadi.ni.integration import SimulationResult, flow_map, simulate, trajectory_map  # noqa: E402
from gear_casadi.plotting.orbit import plot_orbit  # noqa: E402

BASELINE = "models/al_shyyab_2005.toml"


@pytest.fixture(scope="module")
def baseline():
    return load_model(BASELINE)


@pytest.fixture(scope="module")
def orbit_2t(baseline):
    """Lambda = 3.8 from rest: the paper's Fig. 9 motion."""
    return simulate(baseline, 3.8)


def numpy_rhs(prm, lam):
    """Eq. (5a) with Eq. (5b), (6a-d) and e'' written out in numpy: the oracle's right-hand side."""
    om2 = np.asarray(prm.omega_squared)
    damping = 2.0 * np.asarray(prm.zeta) * np.sqrt(om2)
    b = np.asarray(prm.backlash)
    freqs = np.array([lam, float(prm.frequency_ratio) * lam])  # Lambda_1, Lambda_2
    kh, fh, te = prm.stiffness_harmonics, prm.force_harmonics, prm.transmission_error_harmonics

    def f(t, y):
        p, v = y[:2], y[2:]
        kappa = np.ones(2)
        force = np.array(prm.force, dtype=float)
        for i in range(2):
            for h in range(kh.shape[1]):
                w = (h + 1) * freqs[i]
                kappa[i] += kh[i, h, 0] * math.cos(w * t) + kh[i, h, 1] * math.sin(w * t)
            for ell in range(fh.shape[1]):
                w = (ell + 1) * lam
                force[i] += fh[i, ell, 0] * math.cos(w * t) + fh[i, ell, 1] * math.sin(w * t)
            for h in range(te.shape[1]):  # + e_i''
                w = (h + 1) * freqs[i]
                force[i] -= w * w * (te[i, h, 0] * math.cos(w * t) + te[i, h, 1] * math.sin(w * t))
        g = np.where(p > b, p - b, np.where(p < -b, p + b, 0.0))
        return np.concatenate([v, force - damping @ v - om2 @ (kappa * g)])

    return f


def reference(prm, lam, t, x0):
    sol = solve_ivp(numpy_rhs(prm, lam), (t[0], t[-1]), x0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t)
    assert sol.success
    return sol.y.T


# ---------------------------------------------------------------------------
# Against scipy DOP853
# ---------------------------------------------------------------------------

def test_cvodes_matches_dop853_on_impacting_2t_orbit(baseline, orbit_2t):
    r = simulate(baseline, 3.8, transient=400, periods=4)
    b = baseline.parameters.backlash
    assert np.min(r.x[:, 1]) < b[1], "the orbit must lose contact for this test to exercise the dead zone"
    ref = reference(baseline.parameters, 3.8, r.t, r.x[0])
    assert np.max(np.abs(r.x - ref)) < 3e-7  # measured 9e-8 at the default rtol 1e-8


def test_cvodes_matches_dop853_from_rest_through_free_flight(baseline):
    # From rest both meshes start inside the backlash (|p| < b) and hit the flanks.
    r = simulate(baseline, 3.8, transient=0, periods=10, samples_per_period=16)
    assert np.min(np.abs(r.x[:, 0])) < 0.5 * baseline.parameters.backlash[0]
    ref = reference(baseline.parameters, 3.8, r.t, np.zeros(4))
    # States range over ~1; the impacts of the start-up raise the error to
    # ~1.6e-6 at rtol 1e-8, and it falls with the tolerance (3.7e-9 at 1e-11).
    assert np.max(np.abs(r.x - ref)) < 3e-6
    tight = simulate(baseline, 3.8, transient=0, periods=10, samples_per_period=16, rtol=1e-11, atol=1e-13)
    assert np.max(np.abs(tight.x - ref)) < 1e-8


# ---------------------------------------------------------------------------
# Linear time-invariant limit: kappa = 1, teeth always in contact
# ---------------------------------------------------------------------------

OM2 = np.array([[0.997568, 0.304538], [0.609076, 3.39626]])
ZETA = np.array([[0.0268345, 0.0148212], [0.0209680, 0.0494951]])
OFFSET = np.array([2.0, 2.0])  # static deflection beyond the backlash: contact is never lost


def lti_model(*, ratio=1, force_harmonics=None, te_harmonics=None):
    d = {
        "omega_squared": OM2.tolist(), "zeta": ZETA.tolist(), "force": (OM2 @ OFFSET).tolist(),
        "backlash": [1.0, 1.0], "stiffness_harmonics": [[[0.0, 0.0]], [[0.0, 0.0]]], "frequency_ratio": ratio,
    }
    if force_harmonics is not None:
        d["force_harmonics"] = force_harmonics
    if te_harmonics is not None:
        d["transmission_error_harmonics"] = te_harmonics
    return parse_model({"model": {"name": "lti"}, "dimensionless": d})


def frequency_response(w, forcing):
    """Complex amplitude P of p = Re(P e^{iwt}) for p'' + C p' + K p = Re(F e^{iwt})."""
    C = 2.0 * ZETA * np.sqrt(OM2)
    return np.linalg.solve(OM2 - w**2 * np.eye(2) + 1j * w * C, forcing)


def test_lti_limit_matches_analytic_harmonic_response():
    lam = 1.3  # between the two natural frequencies 0.96 and 1.86
    fc, fs = np.array([0.05, 0.0]), np.array([0.02, -0.1])  # f_i = f0_i + fc_i cos + fs_i sin
    model = lti_model(force_harmonics=[[[fc[0], fs[0]]], [[fc[1], fs[1]]]])
    P = frequency_response(lam, fc - 1j * fs)
    static = 1.0 + OFFSET  # b + K^-1 f0
    r = simulate(model, lam, transient=200, periods=16, initial_state=np.r_[static, 0.0, 0.0])
    assert r.success and r.period_multiple == 1
    assert np.min(r.x[:, :2]) > 1.0  # in contact throughout: the linear limit holds
    np.testing.assert_allclose(r.mean, static, atol=1e-7)
    np.testing.assert_allclose(r.coefficients[:, 1], P.real, atol=1e-7)  # a_1
    np.testing.assert_allclose(r.coefficients[:, 2], -P.imag, atol=1e-7)  # b_1
    assert np.max(np.abs(r.coefficients[:, 3:])) < 1e-7  # no higher harmonics in a linear response
    # Eq. (14a) of a single harmonic is its amplitude |P|: sqrt(2) times the statistical r.m.s.
    np.testing.assert_allclose(r.rms, np.abs(P), rtol=1e-6)
    window = r.x[-1 - r.samples_per_period : -1, :2]
    np.testing.assert_allclose(r.rms, math.sqrt(2.0) * np.std(window, axis=0), rtol=1e-9)
    np.testing.assert_allclose(r.amplitude_at(1.0), np.abs(P), rtol=1e-6)


def test_lti_limit_with_excitation_period_two():
    # n = 3/2: the second mesh repeats every 2/3 T, the excitations together every 2 T.
    lam, eps = 1.1, 0.02
    model = lti_model(ratio="3/2", force_harmonics=[[[0.04, 0.0]], [[0.0, 0.0]]],
                      te_harmonics=[[[0.0, 0.0]], [[eps, 0.0]]])
    system = model.system()
    assert system.excitation_period == 2
    w2 = 1.5 * lam
    P1 = frequency_response(lam, np.array([0.04, 0.0]))
    P2 = frequency_response(w2, np.array([0.0, -(w2**2) * eps]))  # e2'' = -w2^2 eps cos(w2 t)
    static = 1.0 + OFFSET
    r = simulate(system, lam, transient=200, periods=16, initial_state=np.r_[static, 0.0, 0.0])
    assert r.period_multiple == 1 and r.analysis_periods == 2
    assert r.poincare.shape == (9, 4)  # one sample every 2 T, both ends included
    np.testing.assert_allclose(r.fundamental, lam / 2)
    np.testing.assert_allclose(r.amplitude_at(1.0), np.abs(P1), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(r.amplitude_at(1.5), np.abs(P2), rtol=1e-6, atol=1e-9)
    assert np.max(r.amplitude_at(0.5)) < 1e-8
    np.testing.assert_allclose(r.rms, np.hypot(np.abs(P1), np.abs(P2)), rtol=1e-6)
    with pytest.raises(ParameterError, match="periods must be a multiple of the excitation period"):
        simulate(system, lam, periods=15)
    with pytest.raises(ParameterError, match="transient must be a multiple"):
        simulate(system, lam, transient=3)


# ---------------------------------------------------------------------------
# Period detection on the paper's baseline
# ---------------------------------------------------------------------------

def test_lambda_3_8_from_rest_settles_on_2t_motion(orbit_2t, baseline):
    r = orbit_2t
    assert r.success, r.message
    assert r.period_multiple == 2 and r.analysis_periods == 2  # Fig. 9
    assert r.period_mismatch <= r.period_tolerance
    # Two distinct points on the Poincaré map, alternating.
    gap = np.linalg.norm(r.poincare[-1] - r.poincare[-2])
    assert gap > 0.1 and np.linalg.norm(r.poincare[-1] - r.poincare[-3]) < 1e-5
    # Fig. 9(b): the 1/2 order dominates the spectrum; the motion separates the second mesh.
    assert np.all(r.amplitude_at(0.5) > 5 * r.amplitude_at(1.0))
    assert np.min(r.x[:, 1]) < baseline.parameters.backlash[1]
    np.testing.assert_allclose(r.orders[:3], [0.5, 1.0, 1.5])
    assert r.period == pytest.approx(2 * 2 * math.pi / 3.8)


@pytest.mark.parametrize("lam", [2.475, 1.85])
def test_4t_motions_of_figs_10_and_14_from_rest(baseline, lam):
    # Paper Figs. 10 and 14: 4T motions with a visible 1/4 order.  The paper
    # reaches them by sweeping Lambda down; from rest they are reached as well.
    r = simulate(baseline, lam)
    assert r.period_multiple == 4
    a4, a2 = r.amplitude_at(0.25), r.amplitude_at(0.5)
    assert np.all(a4 > 0.05 * a2) and np.max(a2) > 0.05


def test_lambda_1_from_rest_settles_on_1t_motion(baseline):
    r = simulate(baseline, 1.0, transient=200, periods=32)
    assert r.period_multiple == 1
    assert r.analysis_periods == 1 and len(r.orders) == (r.samples_per_period - 1) // 2


def test_strict_detection_tolerance_sees_integration_noise(baseline):
    # The Poincaré samples of a settled 1T motion scatter by ~1e-7 at rtol 1e-8: a
    # tolerance below that scatter is raised above the measured noise (never to a
    # wrong period by a chance match of a long shift).
    auto = simulate(baseline, 1.0, transient=200, periods=32)
    strict = simulate(baseline, 1.0, transient=200, periods=32, period_atol=1e-12, period_rtol=0.0)
    assert auto.period_multiple == 1 and strict.period_multiple == 1
    assert 1e-12 < strict.period_mismatch <= strict.period_tolerance < auto.period_tolerance


def test_aperiodic_path_analyses_the_whole_record(orbit_2t, baseline):
    r = simulate(baseline, 3.8, max_period_multiple=1)
    assert r.period_multiple is None and "no period <= 1" in r.message
    assert r.analysis_periods == r.periods == 64
    np.testing.assert_allclose(r.fundamental, 3.8 / 64)
    # The record holds 32 whole 2T periods, so its spectrum has the same lines.
    np.testing.assert_allclose(r.amplitude_at(0.5), orbit_2t.amplitude_at(0.5), rtol=1e-5)
    np.testing.assert_allclose(r.rms, orbit_2t.rms, rtol=1e-5)
    assert np.max(r.amplitude_at(0.25)) < 1e-5


# ---------------------------------------------------------------------------
# flow_map and trajectory_map
# ---------------------------------------------------------------------------

def test_flow_map_fixed_point_and_monodromy(orbit_2t, baseline):
    system = baseline.system()
    x_star = orbit_2t.poincare[-1]
    F2 = flow_map(system, periods=2)
    assert F2 is flow_map(system, periods=2)  # built once, cached
    assert F2.name_in() == ["x0", "mesh_frequency", "theta"] and F2.name_out() == ["xf"]
    np.testing.assert_allclose(np.array(F2(x_star, 3.8, system.theta)).ravel(), x_star, atol=1e-6)
    F1 = flow_map(system)
    np.testing.assert_allclose(np.array(F1(x_star, 3.8, system.theta)).ravel(), orbit_2t.poincare[-2], atol=1e-6)

    X0 = ca.MX.sym("x0", 4)
    M = np.array(ca.Function("M", [X0], [ca.jacobian(F2(X0, 3.8, system.theta), X0)])(x_star))
    Ft = flow_map(system, periods=2, rtol=1e-12, atol=1e-14)
    h = 1e-5
    fd = np.column_stack([
        (np.array(Ft(x_star + h * e, 3.8, system.theta)) - np.array(Ft(x_star - h * e, 3.8, system.theta))).ravel()
        / (2 * h)
        for e in np.eye(4)
    ])
    np.testing.assert_allclose(M, fd, atol=1e-5)
    assert np.max(np.abs(np.linalg.eigvals(M))) < 1.0  # a stable attractor


def test_trajectory_map_matches_simulate_record(orbit_2t, baseline):
    system = baseline.system()
    G = trajectory_map(system, periods=2, samples_per_period=64)
    X = np.array(G(orbit_2t.poincare[-3], 3.8, system.theta))
    assert X.shape == (4, 128)
    np.testing.assert_allclose(X.T, orbit_2t.x[-128:], atol=1e-6)


# ---------------------------------------------------------------------------
# Options, validation, output
# ---------------------------------------------------------------------------

def test_progress_reports_every_chunk(baseline):
    class Meter:
        def __init__(self):
            self.texts = []

        def update(self, fraction, text=""):
            self.texts.append(text)

    meter = Meter()
    simulate(baseline, 3.8, transient=120, periods=8, progress=meter)
    assert meter.texts == [f"{d}/128 mesh periods" for d in (50, 100, 120, 128)]


def test_progress_meter_object_gets_fractions(baseline):
    class Meter:
        def __init__(self):
            self.seen = []

        def update(self, fraction, text=""):
            self.seen.append((fraction, text))

    meter = Meter()
    simulate(baseline, 3.8, transient=50, periods=50, progress=meter, max_transient=50)  # no extension
    assert meter.seen == [(0.5, "50/100 mesh periods"), (1.0, "100/100 mesh periods")]


def test_bdf_agrees_with_adams(baseline):
    a = simulate(baseline, 3.8, transient=0, periods=4, samples_per_period=8)
    b = simulate(baseline, 3.8, transient=0, periods=4, samples_per_period=8, method="bdf")
    assert np.max(np.abs(a.x - b.x)) < 1e-6


def test_integrator_failure_is_reported_not_raised(baseline, failing_cvodes):
    r = simulate(baseline, 3.8, transient=10, periods=2)
    assert not r.success and "CVODES failed" in r.message
    assert r.period_multiple is None and np.all(np.isnan(r.rms))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mesh_frequency": 0.0}, r"mesh_frequency must be in \(0, 10000\]"),
        ({"mesh_frequency": -1.0}, r"mesh_frequency must be in \(0, 10000\]"),
        ({"mesh_frequency": float("nan")}, r"mesh_frequency must be in \(0, 10000\]"),
        ({"mesh_frequency": 1e308}, r"mesh_frequency must be in \(0, 10000\]"),
        ({"periods": 2_000_000_000}, "expected at most 10000000"),
        ({"periods": 1_000_000}, "would need about"),
        ({"mesh_frequency": "3.8"}, "mesh_frequency must be a positive number"),
        ({"periods": 0}, "periods must be an integer >= 1"),
        ({"periods": 2.5}, "periods must be an integer"),
        ({"transient": -1}, "transient must be an integer >= 0"),
        ({"initial_state": [0.0, 0.0, 0.0]}, r"initial_state must be 4 numbers"),
        ({"initial_state": [0.0, 0.0, float("inf"), 0.0]}, "initial_state must be finite"),
        ({"samples_per_period": 2}, "samples_per_period must be an integer >= 4"),
        ({"max_period_multiple": 0}, "max_period_multiple must be an integer >= 1"),
        ({"period_rtol": -1e-3}, "period_rtol must be a non-negative"),
        ({"period_atol": float("inf")}, "period_atol must be a non-negative"),
        ({"rtol": 0.0}, r"rtol must be in \[1e-14, 0.001\]"),
        ({"rtol": 10.0}, r"rtol must be in \[1e-14, 0.001\]"),
        ({"atol": -1.0}, r"atol must be in \[1e-14, 0.001\]"),
        ({"method": "rk4"}, "method must be one of"),
        ({"progress": 3}, "progress: expected None or a meter"),
        ({"progress": lambda done, total: None}, "progress: expected None or a meter"),
    ],
)
def test_bad_arguments_name_the_argument(baseline, kwargs, match):
    args = {"mesh_frequency": 3.8, "periods": 2, "transient": 0}
    args.update(kwargs)
    lam = args.pop("mesh_frequency")
    with pytest.raises(ParameterError, match=match):
        simulate(baseline, lam, **args)


def test_bad_system_and_flow_map_arguments(baseline):
    with pytest.raises(ParameterError, match="system_or_model must be a MechanicalSystem or a GearTrainModel"):
        simulate("models/al_shyyab_2005.toml", 3.8)
    with pytest.raises(ParameterError, match="periods must be an integer >= 1"):
        flow_map(baseline, periods=0)
    with pytest.raises(ParameterError, match="samples_per_period must be an integer >= 1"):
        trajectory_map(baseline, periods=1, samples_per_period=0)


def test_amplitude_at_rejects_orders_outside_the_series(orbit_2t):
    with pytest.raises(ParameterError, match="order must be a positive multiple of 1/2"):
        orbit_2t.amplitude_at(1.0 / 3.0)
    with pytest.raises(ParameterError, match="order must be"):
        orbit_2t.amplitude_at(100.0)


def test_result_is_frozen_and_json_ready(orbit_2t):
    assert isinstance(orbit_2t, SimulationResult)
    with pytest.raises(Exception):
        orbit_2t.period_multiple = 3
    d = orbit_2t.to_dict(max_order=2.0)
    text = json.dumps(d)
    back = json.loads(text)
    assert back["period_multiple"] == 2 and len(back["rms"]) == 2 and back["orders"] == [0.5, 1.0, 1.5, 2.0]
    assert len(back["poincare"]) == 65 and len(back["poincare"][0]) == 4
    assert "x" not in back
    full = orbit_2t.to_dict(record=True)
    assert np.asarray(full["x"]).shape == orbit_2t.x.shape


def test_plot_orbit_draws_four_panels(orbit_2t, tmp_path):
    fig = plot_orbit(orbit_2t, coordinate=1, edges=(-1.0, 1.0))
    axes = fig.get_axes()
    assert len(axes) == 4
    assert "2T motion" in fig._suptitle.get_text() and "3.8" in fig._suptitle.get_text()
    assert axes[1].get_xlim() == (0.0, 3.0)
    assert "order of the mesh frequency" in axes[1].get_xlabel()
    assert axes[3].get_lines()[0].get_xdata().size == len(orbit_2t.poincare)
    path = tmp_path / "orbit.png"
    fig.savefig(path)
    assert path.stat().st_size > 10_000
    plt.close(fig)
    with pytest.raises(ParameterError, match="coordinate must be an integer in"):
        plot_orbit(orbit_2t, coordinate=2)


def test_simulate_takes_the_old_keywords_and_attributes_with_a_warning(baseline):
    new = simulate(baseline, 3.8, transient=0, periods=2, initial_state=[1.0, 1.0, 0.0, 0.0], max_period_multiple=2)
    with pytest.warns(DeprecationWarning, match="initial_state"):
        old = simulate(baseline, 3.8, transient=0, periods=2, initial=[1.0, 1.0, 0.0, 0.0], max_period_multiple=2)
    with pytest.warns(DeprecationWarning, match="max_period_multiple"):
        old2 = simulate(baseline, 3.8, transient=0, periods=2, initial_state=[1.0, 1.0, 0.0, 0.0], max_period=2)
    np.testing.assert_array_equal(old.x, new.x)
    np.testing.assert_array_equal(old2.x, new.x)
    with pytest.warns(DeprecationWarning, match="initial_state"):
        np.testing.assert_array_equal(new.initial, new.initial_state)
    with pytest.warns(DeprecationWarning, match="max_period_multiple"):
        assert new.max_period == new.max_period_multiple == 2
    assert new.to_dict()["initial"] == [1.0, 1.0, 0.0, 0.0] and new.to_dict()["max_period"] == 2
