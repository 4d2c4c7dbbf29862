"""Base frequencies of a train's excitation: the grouping, the torus equations, who refuses them.

A train with hunting-tooth counts (stage 1 23/67, stage 2 19/71) has mesh frequencies 1 and 19/67
of the reference one: no common period up to 64 mesh periods, so its meshes run on two base
frequencies and its steady motions are quasi-periodic.  Every train with a short common period
keeps its one base 1/excitation_period.
"""

from __future__ import annotations

import json
from dataclasses import replace
from fractions import Fraction
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gear_casadi import ParameterError, frequency_response, load_model, simulate, solve_orbit, stability_chart
from gear_casadi.cli import main
from gear_casadi.model.excitation import ExcitationBases, excitation_bases
from gear_casadi.model.system import two_mesh_system
from gear_casadi.ni.fixed_step import fixed_step_integrator
from gear_casadi.ni.lyapunov import largest_lyapunov_exponent
from gear_casadi.periodic.codim2.tracker import continue_special_point
from gear_casadi.periodic.continuation import continue_branch
from gear_casadi.periodic.harmonic_balance import hb_functions
from gear_casadi.stability.floquet import FloquetSolver, floquet_multipliers, monodromy_from_state
from gear_casadi.stability.shooting import shoot

ROOT = Path(__file__).resolve().parents[1]
HUNTING = ROOT / "models" / "two_stage_hunting.toml"
REDUCER = ROOT / "tests" / "data" / "reducer_23_62_19_71.toml"  # excitation period 62
BASELINE = ROOT / "models" / "al_shyyab_2005.toml"
PLANETARY = ROOT / "models" / "planetary_3p.toml"

F = Fraction


# ---------------------------------------------------------------------------------------------
# the grouping, on its own


def test_hunting_stages_give_two_bases():
    b = excitation_bases([F(1), F(19, 67)])
    assert b == ExcitationBases(frequencies=(F(1), F(19, 67)), element_bases=((0, 1), (1, 1)), reference_multiple=1)
    assert b.is_quasi_periodic and b.count == 2 and b.labels == ("1", "19/67")
    assert all(type(f) is Fraction for f in b.frequencies)


def test_a_ratio_with_a_small_denominator_shares_the_reference_base():
    b = excitation_bases([F(1), F(3, 2)])
    assert b.frequencies == (F(1, 2),) and b.element_bases == ((0, 2), (0, 3)) and b.reference_multiple == 2
    assert not b.is_quasi_periodic and b.labels == ("1/2",)
    # the 62-period reducer stays one base, Lambda/62, with its meshes at harmonics 62 and 19
    r = excitation_bases([F(1), F(19, 62)])
    assert r.frequencies == (F(1, 62),) and r.element_bases == ((0, 62), (0, 19)) and r.reference_multiple == 62


def test_three_hunting_stages_give_three_bases_and_every_element_is_a_multiple_of_one():
    ratios = [F(1), F(19, 67), F(19, 67) * F(17, 71)]
    b = excitation_bases(ratios)
    assert b.frequencies == (F(1), F(19, 67), F(323, 4757))
    assert [b.element_frequency(i) for i in range(3)] == ratios
    # a later mesh joins the group whose leading ratio it has a small ratio to; couplings have none
    c = excitation_bases([F(1), F(19, 67), F(0), F(19, 134), F(1, 2)])
    assert c.frequencies == (F(1, 2), F(19, 134))
    assert c.element_bases == ((0, 2), (1, 2), (0, 0), (1, 1), (0, 1)) and c.reference_multiple == 2


def test_the_reference_group_comes_first_even_when_lambda_itself_is_no_mesh():
    b = excitation_bases([F(19, 67), F(1, 3)])
    assert b.frequencies == (F(1, 3), F(19, 67)) and b.element_bases == ((1, 1), (0, 1))
    assert b.reference_multiple == 3  # Lambda = 3 x (1/3): the torque harmonics run on base 0


def test_floats_and_negative_ratios_are_refused():
    with pytest.raises(ParameterError, match="exact Fraction"):
        excitation_bases([F(1), 0.5])
    with pytest.raises(ParameterError, match=">= 0"):
        excitation_bases([F(1), F(-1, 2)])


# ---------------------------------------------------------------------------------------------
# the systems


def test_hunting_model_loads_quasi_periodic_and_periodic_trains_keep_their_period():
    s = load_model(HUNTING).system()
    assert s.base_frequencies == (F(1), F(19, 67)) and s.is_quasi_periodic and s.excitation_period == 1
    r = load_model(REDUCER).system()
    assert r.base_frequencies == (F(1, 62),) and not r.is_quasi_periodic and r.excitation_period == 62
    p = load_model(BASELINE).system()
    assert p.base_frequencies == (F(1),) and not p.is_quasi_periodic and p.excitation_period == 1


def _torus_mismatch(s, lam=0.73, seed=0, points=6) -> float:
    """max relative |torus_acceleration - acceleration| (and of element forces) at phases_b = base_b Lambda t."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    for t in rng.uniform(0.0, 800.0, points):
        p, v = rng.normal(size=s.n_dof) * 2, rng.normal(size=s.n_dof)
        ph = np.array([float(b) * lam * t for b in s.base_frequencies])
        a = np.array(s.acceleration(p, v, t, lam, s.theta)).ravel()
        b = np.array(s.torus_acceleration(p, v, ph, lam, s.theta)).ravel()
        fa = np.array(s.element_force(p, v, t, lam, s.theta)).ravel()
        fb = np.array(s.torus_element_force(p, v, ph, lam, s.theta)).ravel()
        worst = max(worst, np.max(np.abs(a - b)) / np.max(np.abs(a)), np.max(np.abs(fa - fb)) / np.max(np.abs(fa)))
    return worst


def test_torus_acceleration_equals_the_time_form_on_the_hunting_reducer():
    s = load_model(HUNTING).system()
    assert np.any(s.parameter("transmission_error_harmonics"))  # errors too: e'' at its true frequency
    assert s.torus_acceleration.size1_in(2) == 2
    assert _torus_mismatch(s) < 1e-12


def test_torus_acceleration_equals_the_time_form_on_a_planetary_stage_with_errors(tmp_path):
    text = PLANETARY.read_text().replace(
        "stiffness_harmonics = [[0.2, 0.0], [0.08, 0.0], [0.04, 0.0]] }",
        "stiffness_harmonics = [[0.2, 0.0], [0.08, 0.0], [0.04, 0.0]], "
        "transmission_error_harmonics = [[3e-6, 1e-6], [1e-6, 0.0]] }")
    path = tmp_path / "planetary_errors.toml"
    path.write_text(text)
    s = load_model(path).system()
    assert s.switching_offset is not None  # closed loops with errors: the offset path of the equations
    assert s.base_frequencies == (F(1),)
    assert _torus_mismatch(s) < 1e-12


def test_periodic_systems_have_one_base_and_the_torque_harmonics_run_at_its_multiple():
    r = load_model(REDUCER).system()
    assert r.torus_acceleration.size1_in(2) == 1 and _torus_mismatch(r) < 1e-12
    base = load_model(BASELINE).parameters
    L = 2
    params = replace(base, frequency_ratio=F(3, 2),
                     force_harmonics=np.array([[[0.1, 0.05], [0.02, 0.0]], [[0.03, 0.0], [0.0, 0.01]]])[:, :L],
                     transmission_error_harmonics=np.array([[[0.2, 0.1]], [[0.1, -0.3]]]))
    s = two_mesh_system(params)
    assert s.base_frequencies == (F(1, 2),) and s.excitation.reference_multiple == 2
    assert _torus_mismatch(s, lam=1.3) < 1e-12


def test_with_parameters_regroups_periodic_systems_and_refuses_to_change_quasi_periodic_bases():
    s = load_model(BASELINE).system()
    t = s.with_parameters(frequency_ratio=[1.0, 1.5])
    assert t.base_frequencies == (F(1, 2),) and t.excitation_period == 2
    assert _torus_mismatch(t) < 1e-12
    h = load_model(HUNTING).system()
    same = h.with_parameters(frequency_ratio=[1.0, 19 / 67], force=h.parameter("force") * 1.1)
    assert same.base_frequencies == (F(1), F(19, 67)) and _torus_mismatch(same) < 1e-12
    with pytest.raises(ParameterError) as exc:
        h.with_parameters(frequency_ratio=[1.0, 0.5])
    text = str(exc.value)
    assert "frequency_ratio" in text and "(1, 19/67)" in text and "(1/2)" in text and "two-stage-hunting" in text
    with pytest.raises(ParameterError, match="ratios of integers up to 64"):
        s.with_parameters(frequency_ratio=[1.0, 19 / 67])  # a periodic system's graphs cannot become a torus's

def test_integration_runs_on_the_quasi_periodic_reducer_and_matches_an_independent_integrator():
    # 52 mesh periods: past the first 50-period chunk, whose restart must continue the stage-2 phase
    s = load_model(HUNTING).system()
    r = simulate(s, 0.65, periods=52, transient=0, rtol=1e-10, atol=1e-12)
    assert r.success and r.excitation_period == 1
    f = s.rhs

    def rhs(t, x):
        return np.array(f(x, t, 0.65, s.theta)).ravel()

    T = 2 * np.pi / 0.65
    ref = solve_ivp(rhs, (0.0, 52 * T), np.zeros(4), method="DOP853", rtol=1e-9, atol=1e-11,
                    t_eval=np.arange(53) * T)
    assert np.max(np.abs(ref.y.T - np.asarray(r.poincare))) < 1e-5 * max(1.0, np.max(np.abs(ref.y)))


def test_cvodes_lyapunov_runs_on_the_true_excitation():
    s = load_model(HUNTING).system()
    lyap = largest_lyapunov_exponent(s, 0.65, initial_state=np.zeros(4), transient=0, periods=56, method="cvodes")
    sim = simulate(s, 0.65, periods=56, transient=0, rtol=1e-10, atol=1e-12)
    assert lyap.success
    assert np.max(np.abs(lyap.poincare - np.asarray(sim.poincare)[1:])) < 1e-6


def test_the_fixed_step_integrator_tabulates_every_period_of_a_quasi_periodic_excitation():
    # RK4 against CVODES over 120 mesh periods in contact: fourth order in the step, so each
    # period's table holds the excitation at that period's own times
    s = load_model(HUNTING).system()
    x0 = np.array([1.5, 2.2, 0.0, 0.0])
    ref = np.asarray(simulate(s, 0.3, periods=120, transient=0, rtol=1e-11, atol=1e-13, initial_state=x0).poincare)
    errors = {}
    for steps in (128, 256):
        integ = fixed_step_integrator(s, steps_per_period=steps)
        assert integ.quasi_periodic
        X = integ.advance(x0, 0.3, 120)
        errors[steps] = np.max(np.abs(X - ref[1:]))
        run = integ.advance_tangent(x0, np.ones(4), 0.3, 120)
        assert np.array_equal(run.states, X)
    assert errors[256] < 3e-7 and errors[128] / errors[256] > 10, errors
    # a dense run continues the run's times from ``start``
    integ = fixed_step_integrator(s, steps_per_period=128)
    X = integ.advance(x0, 0.3, 63)
    _, dense = integ.dense(X[59], 0.3, 3, start=60)
    assert np.array_equal(dense[-1], X[62])
    assert not fixed_step_integrator(load_model(BASELINE).system()).quasi_periodic


# ---------------------------------------------------------------------------------------------
# the periodic solvers refuse it, each with one clear message


def _refusals(s):
    x0 = np.zeros(s.n_state)
    C = np.zeros((s.n_dof, 25))
    fold = SimpleNamespace(kind="fold", coefficients=C, period_multiple=1, mesh_frequency=0.6)  # a stand-in seed
    return {
        "stability_chart": lambda: stability_chart(s, "force[0]", start_value=0.04, stop_value=0.05),
        "continue_special_point": lambda: continue_special_point(s, fold, "force[0]", value=0.045,
                                                                 value_range=(0.04, 0.05)),
        "solve_orbit": lambda: solve_orbit(s, 0.65),
        "frequency_response": lambda: frequency_response(s, start=0.5, stop=0.7, stability=None),
        "hb_functions": lambda: hb_functions(s, harmonics=12),
        "continue_branch": lambda: continue_branch(s, None, bounds=(0.5, 0.7)),
        "shoot": lambda: shoot(s, x0, 0.65),
        "monodromy_from_state": lambda: monodromy_from_state(s, x0, 0.65),
        "floquet_multipliers": lambda: floquet_multipliers(s, C, 0.65, 1),
        "FloquetSolver": lambda: FloquetSolver(s, period_multiple=1, harmonics=12),
    }


@pytest.mark.parametrize("entry", sorted(_refusals(load_model(HUNTING).system())))
def test_every_periodic_entry_point_refuses_a_quasi_periodic_system(entry):
    s = load_model(HUNTING).system()
    with pytest.raises(ParameterError) as exc:
        _refusals(s)[entry]()
    text = str(exc.value)
    for fragment in ("'two-stage-hunting'", "base frequencies 1, 19/67", "quasi-periodic", "periodic motions"):
        assert fragment in text, (entry, text)


# ---------------------------------------------------------------------------------------------
# the command line


@pytest.mark.parametrize("path, expected", [(HUNTING, ["1", "19/67"]), (REDUCER, ["1/62"]), (BASELINE, ["1"])])
def test_info_json_reports_the_base_frequencies(capsys, path, expected):
    assert main(["info", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["base_frequencies"] == expected
    assert "mesh_frequency_ratios" in data and "natural_frequencies" in data  # the existing keys stay


def test_info_text_says_which_mesh_runs_on_which_base(capsys):
    assert main(["info", str(HUNTING)]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("base frequenc"))
    assert "quasi-periodic" in line and "1: stage1; 19/67: stage2" in line
    assert main(["info", str(REDUCER)]) == 0
    out = capsys.readouterr().out
    assert "1/62: stage1 x62, stage2 x19" in out and "periodic excitation" in out


def test_simulate_command_runs_on_the_quasi_periodic_reducer(capsys):
    assert main(["simulate", str(HUNTING), "-L", "0.65", "--periods", "8", "--transient", "8", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["excitation_period"] == 1 and data["model"] == "two-stage-hunting"


def test_the_hunting_reducer_loses_contact_at_its_stage2_resonance_and_not_below_it():
    s = load_model(HUNTING).system()
    b = s.parameter("backlash")
    at = {lam: simulate(s, lam, periods=200, transient=600) for lam in (0.3, 0.6)}
    assert all(r.success for r in at.values())
    low = np.min(np.asarray(at[0.3].x)[:, :2], axis=0)
    res = np.min(np.asarray(at[0.6].x)[:, :2], axis=0)
    assert np.all(low > b)  # in contact throughout, below the resonance
    assert np.all(res < b)  # both meshes separate (stage 1 to -0.69 b_c, inside its clearance)
