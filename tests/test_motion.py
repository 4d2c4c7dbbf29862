"""The classification of integrated motions: periodic, quasi-periodic, chaotic (gear_casadi.ni.motion).

Checked against what is known: a forced torus of a linear oscillator with two incommensurate
forcings (rotation number r mod 1 exactly, lines F/|D| analytically), the same with a cubic
spring (a forced torus: negative exponent), the baseline paper model's torus below the
Neimark-Sacker point of its 4T branch (Lambda = 2.39: four closed curves, exponent ~ 0, a rotation
number that settles with the record), its chaotic motion at Lambda = 2.3 and its 2T motion at 3.8,
the hunting-tooth reducer's forced torus (bases 1 and 19/67: the section repeats every 67 periods
on one closed curve; against the harmonic balance torus), and synthetic sections (a rotation of a
circle, the Henon map, noise, a curve sampled at a rational rotation).
"""

from __future__ import annotations

import json
import math
from fractions import Fraction
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from gear_casadi import load_model
from gear_casadi.cli import main
from gear_casadi.errors import ParameterError
from gear_casadi.model.system import MechanicalSystem, ParameterLayout
from gear_casadi.ni.integration import simulate
from gear_casadi.ni.motion import (
    classify_motion, combination_spectrum, forced_curve, lyapunov_estimate, lyapunov_threshold, section_curves,
    section_rotation,
)
from gear_casadi.ni.sweep import classify_poincare

ROOT = Path(__file__).resolve().parents[1]
BASELINE = str(ROOT / "models" / "al_shyyab_2005.toml")
HUNTING = str(ROOT / "models" / "two_stage_hunting.toml")

# A state on the baseline's torus at Lambda = 2.39: the fixed-step sweep down from 4.0 (step 0.01,
# from rest) followed the 2T and then the 4T branch to 2.39; 4000 more mesh periods by CVODES.
TORUS_LAMBDA = 2.39
TORUS_STATE = [1.0025365352813098, 0.7686492475846797, 0.027767619708251434, 0.11849220508305232]
# On the chaotic attractor at Lambda = 2.3 (as in tests/test_lyapunov.py).
CHAOTIC_LAMBDA = 2.3
CHAOTIC_STATE = [0.99759322, 0.75429207, 0.03133523, 0.13222569]

R = math.sqrt(2.0)  # the second forcing's frequency ratio (irrational)
ZETA, F1, F2 = 0.05, 0.3, 0.2


class TwoForcings(MechanicalSystem):
    """Its excitation is not periodic with the excitation period: integrated in absolute time."""

    @property
    def is_quasi_periodic(self) -> bool:
        return True


class DeclaredForcings(TwoForcings):
    """The same, its excitation's base frequencies declared (as a train with incommensurate meshes does)."""

    @property
    def base_frequencies(self) -> tuple:
        return (Fraction(1), Fraction(R).limit_denominator(10**12))


def two_forcings(cubic: float = 0.0, cls=None) -> MechanicalSystem:
    """x'' + 2 zeta x' + x + cubic x^3 = F1 cos(Lambda t) + F2 cos(r Lambda t), a hand-built 1-DOF system."""
    p, v, t, lam = ca.SX.sym("p"), ca.SX.sym("v"), ca.SX.sym("t"), ca.SX.sym("mesh_frequency")
    th = ca.SX.sym("theta", 3)
    a = -2 * th[0] * v - p - th[1] * p ** 3 + th[2] * (F1 * ca.cos(lam * t) + F2 * ca.cos(R * lam * t))
    acc = ca.Function("acceleration", [p, v, t, lam, th], [a], ["p", "v", "t", "mesh_frequency", "theta"], ["a"])
    x = ca.SX.sym("x", 2)
    xdot = ca.vertcat(x[1], acc(x[0], x[1], t, lam, th))
    rhs = ca.Function("rhs", [x, t, lam, th], [xdot], ["x", "t", "mesh_frequency", "theta"], ["xdot"])
    jac = ca.Function("rhs_jacobian", [x, t, lam, th], [ca.jacobian(xdot, x)],
                      ["x", "t", "mesh_frequency", "theta"], ["A"])
    sw = ca.Function("switching", [p, th], [ca.SX(0, 1)], ["p", "theta"], ["s"])
    return (cls or TwoForcings)(name="two_forcings", n_dof=1, coordinate_names=("x",),
                            layout=ParameterLayout((("zeta", ()), ("cubic", ()), ("force", ()))),
                            theta=np.array([ZETA, cubic, 1.0]), excitation_period=1, acceleration=acc, rhs=rhs,
                            rhs_jacobian=jac, switching=sw)


def D(w: float) -> complex:
    return 1.0 - w ** 2 + 2j * ZETA * w


# -- synthetic sections ---------------------------------------------------------------------------

def test_rotation_of_an_ellipse_gives_its_rotation_number_and_chaos_does_not_close():
    rho = (math.sqrt(5) - 1) / 2
    k = np.arange(400)
    phase = 2 * np.pi * rho * k
    # a distorted closed curve in 3-D, the angle along it not uniform
    X = np.column_stack([np.cos(phase) + 0.2 * np.cos(2 * phase), 0.3 * np.sin(phase), 0.1 * np.sin(phase + 1)])
    c = section_curves(X)
    assert c.closed and c.curves == 1 and c.violations == 0.0
    assert min(abs(c.rotation_number - rho), abs(c.rotation_number - (1 - rho))) < 1e-9 and c.rotation_error < 1e-9
    # the same curve visited as three curves in turn (a torus born from a 3T orbit)
    Y = np.repeat(X, 3, axis=0) + np.tile(np.array([[0.0, 0, 0], [5, 0, 0], [0, 5, 0]]), (400, 1))
    assert section_curves(Y).curves == 3
    henon = np.empty((500, 2))
    henon[0] = [0.1, 0.2]
    for i in range(499):
        henon[i + 1] = [1 - 1.4 * henon[i, 0] ** 2 + henon[i, 1], 0.3 * henon[i, 0]]
    assert not section_curves(henon).closed and section_curves(henon).violations > 0.3
    noise = np.random.default_rng(1).normal(size=(500, 4))
    assert not section_curves(noise).closed
    # the classification: a closed curve with a negative exponent is a forced torus, a positive
    # exponent beyond its error chaos; no exponent and no curve: "aperiodic"
    q = classify_motion(X, lyapunov=-0.1, lyapunov_error=1e-3, section_period=2 * np.pi)
    assert q.motion == "quasi-periodic" and q.torus == "forced" and q.label == "quasi-periodic"
    assert classify_motion(henon, lyapunov=0.4, lyapunov_error=0.01, section_period=1.0).motion == "chaotic"
    assert classify_motion(henon).motion == "aperiodic"
    # without the section period the exponent's sign decides (as the sweeps' labels do)
    assert classify_motion(henon, lyapunov=0.01).motion == "chaotic"


def test_lyapunov_error_from_sub_windows_and_the_threshold():
    rng = np.random.default_rng(0)
    g = 0.05 + 0.5 * rng.normal(size=4096)  # per-period log growths, P = 2
    lam, err = lyapunov_estimate(g, 2.0)
    assert lam == pytest.approx(np.mean(g) / 2)
    # independent growths: the block error is the standard error of the mean
    assert err == pytest.approx(0.5 / 2 / math.sqrt(4096), rel=0.5)
    assert lyapunov_threshold(err, 4096, 2.0) == pytest.approx(max(3 * err, 2 * math.log(4096) / (4096 * 2.0)))
    assert lyapunov_threshold(float("nan"), 100, 1.0) == pytest.approx(2 * math.log(100) / 100)


def test_combination_spectrum_recovers_exact_lines():
    t = np.linspace(0.0, 400.0, 20001)
    w1, w2 = 1.0, R
    x = 0.5 + 2.0 * np.cos(w1 * t + 0.3) + 0.7 * np.sin(w2 * t) + 0.1 * np.cos((2 * w1 - w2) * t)
    sp = combination_spectrum(t, x, (w1, w2), order=2)
    assert sp.amplitude(1, 0)[0] == pytest.approx(2.0, abs=1e-9)
    assert sp.amplitude(0, 1)[0] == pytest.approx(0.7, abs=1e-9)
    assert sp.amplitude(2, -1)[0] == pytest.approx(0.1, abs=1e-9)
    assert sp.amplitude(-2, 1)[0] == pytest.approx(0.1, abs=1e-9)
    assert sp.mean[0] == pytest.approx(0.5, abs=1e-9) and sp.residual[0] < 1e-9
    assert np.max(sp.amplitude(1, 1)) < 1e-9
    with pytest.raises(ParameterError, match="not a line"):
        sp.amplitude(5, 0)
    with pytest.raises(ParameterError, match="order"):
        combination_spectrum(t, x, (w1, w2), order=0)


# -- a forced torus by integration -------------------------------------------------------------------

@pytest.mark.parametrize("lam", [0.7, 1.3])
def test_two_incommensurate_forcings_give_a_forced_torus_with_the_linear_lines(lam):
    r = simulate(two_forcings(), lam, transient=150, periods=300, samples_per_period=32, section_periods=512)
    assert r.success and r.period_multiple is None
    assert r.motion == "quasi-periodic" and r.torus == "forced" and r.section_curves == 1
    assert abs(r.rotation_number - R % 1.0) < 1e-6  # measured 3e-12
    # the exponent is the damping's: -zeta
    assert r.lyapunov == pytest.approx(-ZETA, abs=5e-3)
    assert r.base_frequencies == pytest.approx((1.0, R), abs=1e-6)
    sp = r.spectrum
    # the linear amplitudes F/|D(w)| (measured to 3e-8; CVODES at rtol 1e-8)
    assert sp.amplitude(1, 0)[0] == pytest.approx(F1 / abs(D(lam)), rel=1e-5)
    assert sp.amplitude(0, 1)[0] == pytest.approx(F2 / abs(D(R * lam)), rel=1e-5)
    others = [i for i, (k1, k2) in enumerate(sp.pairs) if (k1, k2) not in ((1, 0), (0, 1))]
    assert np.max(sp.amplitudes[:, others]) < 1e-4 * F1 / abs(D(lam))
    d = r.to_dict()
    assert d["motion"] == "quasi-periodic" and d["spectrum"]["pairs"][0] and len(d["base_frequencies"]) == 2
    json.dumps(d)


def test_declared_base_frequencies_are_the_torus_frequencies():
    # the second forcing declared as a base of the excitation: the torus is that forced one, no new frequency
    r = simulate(two_forcings(cls=DeclaredForcings), 0.7, transient=150, periods=100, samples_per_period=32,
                 section_periods=256)
    assert r.motion == "quasi-periodic" and r.torus == "forced"
    assert r.base_frequencies == pytest.approx((1.0, R), abs=1e-12)
    assert abs(r.rotation_number - R % 1.0) < 1e-9


def test_cubic_spring_keeps_the_forced_torus():
    r = simulate(two_forcings(cubic=0.5), 0.7, transient=150, periods=200, samples_per_period=32,
                 section_periods=512)
    assert r.motion == "quasi-periodic" and r.torus == "forced"
    assert abs(r.rotation_number - R % 1.0) < 1e-3
    # the cubic term makes combination lines: 2 w1 - w2 among them
    assert r.spectrum.amplitude(2, -1)[0] > 1e-4


# -- the baseline paper model ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def baseline():
    return load_model(BASELINE).system()


def test_baseline_torus_below_the_neimark_sacker_point(baseline):
    short = simulate(baseline, TORUS_LAMBDA, transient=0, periods=64, initial_state=TORUS_STATE, section_periods=512)
    assert short.period_multiple is None and short.period_status == "aperiodic"
    assert short.motion == "quasi-periodic" and short.section_curves == 4 and short.torus == "autonomous"
    # Lyapunov exponent ~ 0: within its threshold of zero (a torus of the motion's own second frequency)
    assert abs(short.lyapunov) < short.lyapunov_threshold and abs(short.lyapunov) < 1e-3
    assert short.base_frequencies[0] == pytest.approx(0.25)
    assert "quasi-periodic" in short.message


def test_baseline_torus_rotation_number_settles_with_the_record(baseline):
    # measured: 0.2308542 (64 + 1024 periods), 0.2308559 (256 + 2048); here 64 + 512 against 128 + 1024
    runs = [simulate(baseline, TORUS_LAMBDA, transient=0, periods=periods, initial_state=TORUS_STATE,
                     section_periods=k) for periods, k in ((64, 512), (128, 1024))]
    a, b = runs
    assert a.motion == b.motion == "quasi-periodic"
    assert abs(a.rotation_number - b.rotation_number) < 2e-5
    assert a.rotation_error < 2e-5 and b.rotation_error < 1e-5
    assert a.base_frequencies == pytest.approx(b.base_frequencies, abs=2e-5)
    # the 4T motion's lines (multiples of Lambda/4) dominate; the torus's own line is there too
    assert b.spectrum.amplitude(2, 0)[1] > 10 * b.spectrum.amplitude(0, 1)[1] > 0


def test_baseline_chaos_and_periodic_motion(baseline):
    chaos = simulate(baseline, CHAOTIC_LAMBDA, transient=200, initial_state=CHAOTIC_STATE, section_periods=512)
    assert chaos.motion == "chaotic" and chaos.lyapunov > chaos.lyapunov_threshold > 0
    assert chaos.spectrum is None and np.isnan(chaos.rotation_number)
    periodic = simulate(baseline, 3.8, transient=400, periods=16)
    assert periodic.motion == "periodic" and periodic.period_multiple == 2 and np.isnan(periodic.lyapunov)
    # a period longer than the detection is told: its section is two points, no curve; the
    # exponent is negative, so the motion is neither chaotic nor quasi-periodic
    long = simulate(baseline, 3.8, transient=400, periods=16, max_period_multiple=1, section_periods=128)
    assert long.motion == "aperiodic" and long.lyapunov < 0
    # from rest with no transient: not settled, and the classification says so too
    unsettled = simulate(baseline, 3.8, transient=0, periods=16, max_transient=0)
    assert unsettled.period_status == unsettled.motion == "not settled" and np.isnan(unsettled.lyapunov)


def test_sweep_labels_use_the_same_classification():
    k = np.arange(256)
    phase = 2 * np.pi * 0.3819660112501051 * k
    X = np.column_stack([np.cos(phase), np.sin(phase), 0.1 * np.cos(phase), 0 * k])
    assert classify_poincare(X, -0.01) == (None, "quasi-periodic")


def test_cli_prints_and_reports_the_classification(capsys):
    init = ",".join(map(str, TORUS_STATE))
    code = main(["simulate", BASELINE, "-L", str(TORUS_LAMBDA), "--transient", "0", "--initial", init,
                 "--section-periods", "256", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert code == 0 and d["motion"] == "quasi-periodic" and d["period_status"] == "aperiodic"
    assert 0 <= d["rotation_number"] < 1 and d["section_curves"] == 4 and d["torus"] == "autonomous"
    assert d["base_frequencies"][0] == 0.25 and len(d["spectrum"]["amplitudes"]) == 2
    code = main(["simulate", BASELINE, "-L", str(TORUS_LAMBDA), "--transient", "0", "--initial", init,
                 "--section-periods", "256"])
    out = capsys.readouterr().out
    assert code == 0 and "motion: quasi-periodic" in out and "rotation number" in out and "(0, 1) at" in out


# -- an excitation with two rational bases: the hunting-tooth reducer ----------------------------------

def _rational_curve(rotation: Fraction, K: int, curves: int = 1) -> np.ndarray:
    """K samples of a closed curve with harmonics 1..3 at the phases 2 pi rotation k (every other one
    shifted where there are two curves)."""
    phase = 2 * np.pi * float(rotation) * np.arange(K)
    X = np.column_stack([np.cos(phase) + 0.5 * np.cos(2 * phase), np.sin(phase) - 0.4 * np.sin(3 * phase),
                         0.3 * np.cos(3 * phase + 1)])
    if curves == 2:
        X[1::2] += [3.0, 0.0, 0.0]
    return X


def test_section_rotation_of_two_bases():
    assert section_rotation((Fraction(1), Fraction(19, 67)), 1) == Fraction(19, 67)
    assert section_rotation((Fraction(1, 2), Fraction(23, 10)), 2) == Fraction(3, 5)
    assert section_rotation((Fraction(1),), 1) is None  # a periodic train
    assert section_rotation((Fraction(1), Fraction(3)), 1) is None  # the second base a harmonic of the first
    assert section_rotation((1.0, R), 1) is None  # not exact: no rotation to repeat with


def test_forced_curve_of_a_rational_rotation():
    r = Fraction(19, 67)
    X = _rational_curve(r, 400)
    # the curve has harmonics up to 3 (not star-shaped round its centroid): the general test cannot order it
    assert not section_curves(X).closed
    f = forced_curve(X, r, tolerance=1e-9)
    assert f.closed and f.roughness < 1e-20 and f.mismatch < 1e-12
    # the same points in the opposite orientation: the same curve
    g = forced_curve(X, Fraction(48, 67), tolerance=1e-9)
    assert g.closed and g.roughness == pytest.approx(f.roughness, abs=1e-20)
    # rotations the section does not make: its points so ordered are rough
    for wrong in (Fraction(20, 67), Fraction(1, 67), Fraction(33, 67)):
        w = forced_curve(X, wrong, tolerance=1e-9)
        assert not w.closed and w.roughness > 0.2
    # the 67 points in no order (repeated): they repeat, but form no curve in any ordering
    rng = np.random.default_rng(1)
    Y = np.tile(rng.normal(size=(67, 3)), (6, 1))
    h = forced_curve(Y, r, tolerance=1e-9)
    assert h.mismatch == 0.0 and not h.closed and h.roughness > 0.3
    # a section that does not repeat with the excitation
    assert not forced_curve(X + 1e-3 * rng.normal(size=X.shape), r, tolerance=1e-6).closed
    with pytest.raises(ParameterError, match="rotation"):
        forced_curve(X, "a half", tolerance=1e-9)


def test_classification_with_two_rational_bases():
    r = Fraction(19, 67)
    X = _rational_curve(r, 400)
    c = classify_motion(X, rotation=r, lyapunov=-0.1, lyapunov_error=1e-3, section_period=2 * np.pi)
    assert c.motion == "quasi-periodic" and c.torus == "forced" and c.curves == 1
    assert c.rotation_number == 19 / 67 and c.rotation_error == 0.0 and "19/67" in c.reason
    # a period test that reaches 67 calls the section 67-periodic: it is still the forced torus
    assert classify_motion(X, max_period_multiple=80).label == "67T"
    long = classify_motion(X, rotation=r, max_period_multiple=80, lyapunov=-0.1)
    assert long.motion == "quasi-periodic" and long.period_multiple is None and long.rotation_number == 19 / 67
    # without the bases the repeated points are no closed curve
    assert classify_motion(X, lyapunov=-0.1).motion == "aperiodic"
    # a positive exponent beyond its error is still chaos
    assert classify_motion(X, rotation=r, lyapunov=0.5, lyapunov_error=1e-3, section_period=1.0).motion == "chaotic"
    # two circles visited in turn, each at rotation 2 x 19/67, repeating every 134 sections: not on one
    # closed curve with the excitation, so the general test (on one cycle of its distinct points)
    k = np.arange(600)
    phase = 2 * np.pi * float(r) * k
    rng = np.random.default_rng(2)
    Z = np.column_stack([np.cos(phase) + 3.0 * (k % 2), np.sin(phase), 0.2 * np.cos(phase)])
    Z += 1e-10 * rng.normal(size=Z.shape)  # the repeats equal to the integration's noise
    two = classify_motion(Z, rotation=r, lyapunov=-0.1, atol=1e-8)
    assert two.motion == "quasi-periodic" and two.curves == 2 and two.torus == "forced"
    assert min(abs(two.rotation_number - (2 * r) % 1), abs(two.rotation_number - (1 - (2 * r) % 1))) < 1e-6
    # the repeated points, in noisy order where they coincide, spoil the general test
    assert classify_motion(Z, lyapunov=-0.1, atol=1e-8).motion == "aperiodic"
    with pytest.raises(ParameterError, match="rotation"):
        classify_motion(X, rotation="a half")
    # noise: no repeat, no curve
    assert classify_motion(rng.normal(size=(400, 3)), rotation=r, lyapunov=-0.1).motion == "aperiodic"


@pytest.fixture(scope="module")
def hunting():
    system = load_model(HUNTING).system()
    # away from the resonances and contact loss: well damped (exponent -0.0077 per unit time)
    return system, simulate(system, 0.3, transient=201, periods=134, samples_per_period=32, section_periods=128)


def test_hunting_reducer_forced_torus(hunting):
    system, r = hunting
    assert system.base_frequencies == (1, Fraction(19, 67)) and system.excitation_period == 1
    assert r.success and r.motion == "quasi-periodic" and r.torus == "forced" and r.section_curves == 1
    assert r.rotation_number == 19 / 67 and r.rotation_error == 0.0
    assert r.base_frequencies == (1.0, 19 / 67)
    # the damping's exponent (measured -0.0077), clearly below zero
    assert r.lyapunov < -r.lyapunov_threshold < 0 and r.lyapunov == pytest.approx(-0.0077, abs=1e-3)
    assert "quasi-periodic" in r.message and "19/67" in r.message
    # the section itself: it repeats every 67 periods and on no shorter shift
    S = r.section
    assert np.max(np.abs(S[67:] - S[:-67])) < 1e-5
    assert min(np.max(np.abs(S[m:] - S[:-m])) for m in range(1, 67)) > 0.05  # measured 0.084
    d = r.to_dict()
    assert d["motion"] == "quasi-periodic" and d["base_frequencies"] == [1.0, 19 / 67]
    json.dumps(d)


def test_hunting_reducer_torus_against_harmonic_balance(hunting):
    from gear_casadi import HarmonicSet, solve_torus

    system, r = hunting
    torus = solve_torus(system, 0.3, harmonic_set=HarmonicSet.box(10, 10))
    assert torus.base_frequencies == pytest.approx((0.3, 0.3 * 19 / 67), rel=1e-12)
    # section k at t = (201 + k) mesh periods: theta1 = 0, theta2 = 2 pi 19/67 (201 + k) -- the rotation
    # number's orientation; the other one (48/67) is far off
    k = 201 + np.arange(len(r.section))
    extent = np.ptp(r.section, axis=0)
    for rot, close in ((Fraction(19, 67), True), (Fraction(48, 67), False)):
        p, v = torus.state_at(np.zeros(len(k)), 2 * np.pi * np.asarray([float((rot * int(j)) % 1) for j in k]))
        error = np.max(np.abs(np.vstack([p, v]).T - r.section) / extent)
        assert (error < 2e-5) == close  # measured 3.4e-6 of the section's extent (0.85 for 48/67; box 10 x 10)
    # the spectrum at k1 + k2 19/67 (multiples of Lambda): the lines of the harmonic balance torus
    sp = r.spectrum
    assert sp.base_frequencies == (1.0, 19 / 67) and sp.order == (3, 3)
    assert sp.frequencies == pytest.approx(sorted(abs(k1 + k2 * 19 / 67) for k1, k2 in sp.pairs), abs=1e-12)
    top = max(float(np.max(sp.amplitudes[i])) for i in range(2))
    worst = 0.0
    for k1, k2 in ((1, 0), (0, 1), (2, 0), (0, 2), (3, 0), (1, -1), (1, 1)):
        for i in range(2):
            worst = max(worst, abs(sp.amplitude(k1, k2)[i] - abs(torus.amplitude(i, k1, k2))) / top)
    assert worst < 1e-6  # measured 3e-9 of the largest line


def test_hunting_reducer_with_a_period_test_reaching_67(hunting):
    system, short = hunting
    # the detection reaching 67 calls the section 67-periodic (the excitation's own repeat): the motion
    # is still the forced torus, the same one
    r = simulate(system, 0.3, transient=201, periods=134, samples_per_period=32, section_periods=128,
                 max_period_multiple=70)
    assert r.period_multiple == 67 and r.motion == "quasi-periodic" and r.torus == "forced"
    assert r.rotation_number == 19 / 67 and r.lyapunov == pytest.approx(short.lyapunov, rel=1e-6)
    assert "repeat every 67" in r.message
    assert r.spectrum.amplitude(0, 1) == pytest.approx(short.spectrum.amplitude(0, 1), rel=1e-6)


def test_a_sweep_of_the_hunting_reducer_labels_its_forced_tori():
    """The sweep records two turns of the 67 section phases and labels every step as simulate does."""
    from gear_casadi.ni.sweep import sweep

    system = load_model(Path(__file__).parents[1] / "models" / "two_stage_hunting.toml").system()
    r = sweep(system, start=0.3, stop=0.4, step=0.1, transient=400, record=64)
    assert r.rotation == Fraction(19, 67) and r.options["record"] == 134
    assert r.labels() == ["quasi-periodic", "quasi-periodic"]
