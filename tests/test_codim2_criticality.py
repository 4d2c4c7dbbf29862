"""The criticality of a period-doubling (codim2.period_doubling_criticality) against numerical integration.

The baseline's 1T motion at kappa = 0.3 loses stability in the 2 omega_n2 tongue between the
period-doublings at Lambda = 3.5087 (low boundary) and 3.9243 (high boundary); the orbit keeps
contact at both.  The harmonic balance calls the high one supercritical and the low one
subcritical.  Integrated with CVODES (gear_casadi.ni) from the 1T orbit just past each flip, on the
side where the 1T motion is unstable:

* supercritical: the motion settles on a stable 2T orbit, the one of the 2T branch born there
  (its odd harmonics as the harmonic balance's to 2e-3), whose amplitude grows continuously from
  the flip.  Not like sqrt(distance): while the 2T orbit keeps contact the equations are linear
  and its branch is vertical (any amplitude at the flip's Lambda), so the 2T motion is born with
  the amplitude a0 at which it first touches the backlash; beyond it the penetration depth e of
  the dead zone sets the bend, and the force impulse of a penetration e lasting a time ~ sqrt(e)
  scales like e^(3/2): a - a0 ~ distance^(2/3);
* subcritical: the motion jumps to a distant 2T attractor (about twice the amplitude of the
  unstable 2T born at the flip, and not shrinking towards it), which also survives on the stable
  side of the flip next to the stable 1T motion (hysteresis).
"""

from __future__ import annotations

import numpy as np
import pytest

import gear_casadi as gc
from gear_casadi.ni.integration import simulate
from gear_casadi.periodic import codim2
from gear_casadi.periodic.analysis import switch_at_period_doubling
from gear_casadi.periodic.harmonic_balance import hb_functions
from gear_casadi.periodic.orbit import solve_orbit

DISTANCES = (0.005, 0.01, 0.02, 0.04, 0.08)  # doubling, for the exponent from successive increments


def odd_amplitude(coefficients) -> float:
    """Norm of the odd harmonics of a 2T series (the part that a 1T orbit does not have)."""
    c = np.asarray(coefficients)
    order = np.r_[0, np.repeat(np.arange(1, c.shape[1] // 2 + 1), 2)]
    return float(np.linalg.norm(c[:, order % 2 == 1]))


@pytest.fixture(scope="module")
def tongue():
    model = gc.load_model("models/al_shyyab_2005.toml")
    system = codim2.ParameterMap(model, "stiffness_amplitude").system(0.3)
    fr = gc.frequency_response(system, start=3.0, stop=4.5, harmonics=12)
    main = fr.branches[0]
    low, high = sorted((p for p in main.special_points if p.kind == "period-doubling"),
                       key=lambda p: p.mesh_frequency)
    assert low.mesh_frequency == pytest.approx(3.5087, abs=2e-4)
    assert high.mesh_frequency == pytest.approx(3.9243, abs=2e-4)
    return system, main, low, high, hb_functions(system, harmonics=12)


def integrate(system, fns, point, lam, *, initial=None):
    """CVODES from the 1T orbit at lam (solved from the flip's), slightly perturbed, or from ``initial``."""
    if initial is None:
        o = solve_orbit(system, lam, initial_coefficients=point.coefficients, functions=fns)
        assert o.success
        initial = o.state(0.0)
        initial[:system.n_dof] += 1e-3 * np.max(np.abs(initial[:system.n_dof]))
    return simulate(system, lam, periods=64, transient=4000, initial_state=initial)


def hb_amplitudes_at(branch, lam):
    """(odd amplitude, stable) of every crossing of lam by a 2T branch (interpolated between its points)."""
    f = branch.mesh_frequency
    amps = [odd_amplitude(c) for c in branch.coefficients]
    out = []
    for i in range(len(f) - 1):
        if (f[i] - lam) * (f[i + 1] - lam) <= 0 and f[i] != f[i + 1]:
            t = (lam - f[i]) / (f[i + 1] - f[i])
            out.append(((1 - t) * amps[i] + t * amps[i + 1], bool(branch.stable[i] and branch.stable[i + 1])))
    return out


def test_supercritical_flip_gives_a_stable_2T_growing_from_the_flip(tongue):
    system, main, _, high, fns = tongue
    crit = codim2.period_doubling_criticality(system, high.coefficients, high.mesh_frequency, fns=fns)
    assert crit["criticality"] == "supercritical" and crit["unstable_side"] == -1 and crit["stable_2T"]
    branch = switch_at_period_doubling(system, main, high, start=3.0, stop=4.5)
    amps = []
    for d in DISTANCES:
        outside = integrate(system, fns, high, high.mesh_frequency + d)
        assert outside.period_multiple == 1  # the stable side: the 1T motion
        r = integrate(system, fns, high, high.mesh_frequency - d)
        assert r.period_multiple == 2
        a = odd_amplitude(r.coefficients)
        (hb, stable), = hb_amplitudes_at(branch, high.mesh_frequency - d)
        assert stable and a == pytest.approx(hb, rel=2e-3)
        amps.append(a)
    amps = np.array(amps)
    inc = np.diff(amps)
    assert np.all(inc > 0)
    # a = a0 + c d^p with d doubling: successive increments grow by 2^p
    p = np.log2(inc[1:] / inc[:-1])
    exponent = float(np.mean(p))
    assert np.ptp(p) < 0.1 and exponent == pytest.approx(2 / 3, abs=0.08)
    c = inc[0] / (DISTANCES[1] ** exponent - DISTANCES[0] ** exponent)
    a0 = amps[0] - c * DISTANCES[0] ** exponent
    # the onset amplitude: where the harmonic balance's 2T branch leaves the vertical (its first bend)
    assert a0 == pytest.approx(crit["amplitude"], rel=0.03)
    assert a0 > 0.95 * amps[0] and amps[-1] < 1.25 * a0  # born at a0, not at zero


def test_subcritical_flip_jumps_to_a_distant_2T_with_hysteresis(tongue):
    system, main, low, _, fns = tongue
    crit = codim2.period_doubling_criticality(system, low.coefficients, low.mesh_frequency, fns=fns)
    assert crit["criticality"] == "subcritical" and crit["unstable_side"] == +1 and crit["stable_2T"] is False
    branch = switch_at_period_doubling(system, main, low, start=3.0, stop=4.5)
    # the 2T branch born here lies on the stable side of the 1T (below the flip) and is unstable
    assert branch.mesh_frequency.max() <= low.mesh_frequency + 1e-6
    near = [a for d in (0.005, 0.02) for a in hb_amplitudes_at(branch, low.mesh_frequency - d)]
    assert near and not any(st for _, st in near)
    reached = []
    for d in (0.005, 0.02):
        r = integrate(system, fns, low, low.mesh_frequency + d)
        assert r.period_multiple == 2
        reached.append((odd_amplitude(r.coefficients), r))
    (a_near, r_near), (a_far, _) = reached
    assert a_near > 1.5 * crit["amplitude"]  # a jump, not a small 2T
    assert a_near >= a_far  # does not shrink towards the flip
    # hysteresis: below the flip the distant 2T motion and the 1T motion are both stable
    lam = low.mesh_frequency - 0.02
    stays = integrate(system, fns, low, lam, initial=r_near.x[-1])
    assert stays.period_multiple == 2 and odd_amplitude(stays.coefficients) > 1.5 * max(a for a, _ in near)
    assert integrate(system, fns, low, lam).period_multiple == 1
