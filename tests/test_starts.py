"""The start ladder of the first harmonic-balance orbit (gear_casadi.periodic.starts).

Every start here failed with plain Newton from the static configuration; the orbit each start
finds is checked against the independent exact orbit (Newton shooting on the CVODES flow map)
or against the r.m.s. of numerical integration.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gear_casadi.cli import main
from gear_casadi.errors import ConvergenceError, ParameterError
from gear_casadi.model.modelfile import load_model
from gear_casadi.ni.integration import simulate
from gear_casadi.periodic import starts
from gear_casadi.periodic.analysis import frequency_response
from gear_casadi.periodic.harmonic_balance import hb_functions, residual_norm
from gear_casadi.newton import newton_solve
from gear_casadi.periodic.orbit import solve_orbit
from gear_casadi.periodic.options import HarmonicBalanceOptions
from gear_casadi.results import load_branch, save_branches
from gear_casadi.stability.shooting import shoot

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"


def _system(name):
    return load_model(MODELS / f"{name}.toml").system()


def _fun(system, fns, lam):
    def f(u):
        r, ju, _ = fns.evaluate(u, lam, system.theta)
        return r, ju, residual_norm(r, system.forcing_scale)
    return f


def _shooting_distance(system, orbit) -> float:
    """max_t |x_HB(t) - x_exact(t)| relative to the orbit's size, the exact orbit shot from the HB state."""
    x0 = orbit.state(0.0)
    sh = shoot(system, x0, orbit.mesh_frequency, period_multiple=orbit.period_multiple, multipliers=False)
    # a periodicity residual of 1e-6 fixes x0 far below the 1e-3 compared (shooting may stall just above its
    # own 1e-9 on the kinks of an impacting orbit)
    assert sh.residual < 1e-6, sh.message
    return float(np.max(np.abs(sh.x0 - x0)) / (1.0 + np.max(np.abs(x0))))


def test_damped_newton_decreases_the_norm_monotonically():
    system = _system("gear_pair")
    fns = hb_functions(system, harmonics=12)
    f = _fun(system, fns, 0.85)
    u0 = starts._Problem(system, fns, 0.85, system.theta, 1e-10, 30).static()
    history: list[float] = []
    _, nrm, it, ok, _ = starts.damped_newton_solve(f, u0, tol=1e-10, history=history)
    assert len(history) == it + 1 and it >= 1
    # every accepted step passes the Armijo test: a strict decrease of the norm
    assert all(b <= (1 - 1e-4 * 2.0 ** -12) * a for a, b in zip(history, history[1:]))
    # plain Newton from the same start does not converge here (the start the ladder exists for)
    assert not newton_solve(f, u0, tol=1e-10, max_iter=30)[3]


def test_damped_newton_converges_where_newton_does():
    """Away from resonance both reach the same orbit; solve_orbit's default stays plain Newton."""
    system = _system("gear_pair")
    fns = hb_functions(system, harmonics=12)
    plain = solve_orbit(system, 0.5, functions=fns)
    assert plain.success and plain.start_method == "newton"
    u, nrm, _, ok, _ = starts.damped_newton_solve(_fun(system, fns, 0.5), plain.coefficients.ravel() * 0.9,
                                                  tol=1e-10)
    assert ok and np.max(np.abs(u - plain.coefficients.ravel())) < 1e-8
    auto = solve_orbit(system, 0.5, functions=fns, start_strategy=starts.StartLadder("auto"))
    assert auto.start_method == "newton"
    np.testing.assert_array_equal(auto.coefficients, plain.coefficients)


@pytest.mark.parametrize("name, lam", [("gear_pair", 0.85), ("idler_train", 0.5)])
def test_formerly_failing_start_is_found_and_exact(name, lam):
    system = _system(name)
    fns = hb_functions(system, harmonics=12)
    assert not solve_orbit(system, lam, functions=fns).success  # plain Newton from the static configuration
    orbit = solve_orbit(system, lam, functions=fns, start_strategy=starts.StartLadder("auto"))
    assert orbit.success and orbit.residual_norm <= 1e-10
    assert orbit.start_method in starts.START_METHODS and orbit.start_method != "newton"
    # R = 12 harmonics: the HB orbit lies within 1e-3 of the exact one (contact loss: R^-2 convergence)
    assert _shooting_distance(system, orbit) < 1e-3


def test_frequency_response_records_the_start_and_the_file_keeps_it(tmp_path):
    system = _system("gear_pair")
    fr = frequency_response(system, start=0.85, stop=0.95, stability=None)
    (br,) = fr.branches
    assert fr.success and br.start_method == "continuation"
    assert br.mesh_frequency[0] == pytest.approx(0.85, abs=1e-12)
    save_branches([br], tmp_path)
    record = json.loads((tmp_path / "branch.json").read_text())["branches"][0]
    assert record["start_method"] == "continuation"
    assert load_branch(tmp_path / record["file"], record).start_method == "continuation"
    # a record written before the start was recorded reads back with none
    del record["start_method"]
    assert load_branch(tmp_path / record["file"], record).start_method == ""
    assert br.summary()["start_method"] == "continuation"


def test_start_on_choices_pick_and_validate():
    system = _system("three_mesh_chain")
    fns = hb_functions(system, harmonics=12)
    ni = solve_orbit(system, 0.575, functions=fns, start_strategy=starts.StartLadder("ni"))
    # integration from rest settles on a 1T motion here: its fitted samples start Newton
    assert ni.success and ni.start_method == "integration"
    sim = simulate(system, 0.575, transient=400, periods=16)
    assert np.max(np.abs(ni.rms - sim.rms)) < 1e-3 * np.max(sim.rms)
    state = ni.state(0.0)
    from_state = solve_orbit(system, 0.575, functions=fns, start_strategy=starts.StartLadder(state))
    assert from_state.start_method == "integration"
    assert np.max(np.abs(from_state.coefficients - ni.coefficients)) < 1e-7
    with pytest.raises(ParameterError, match="start_on"):
        solve_orbit(system, 0.575, functions=fns, start_strategy=starts.StartLadder("middle"))
    with pytest.raises(ParameterError, match="start_on"):
        solve_orbit(system, 0.575, functions=fns, start_strategy=starts.StartLadder([0.0, 1.0]))
    with pytest.raises(ParameterError, match="initial_coefficients or start_strategy"):
        solve_orbit(system, 0.575, functions=fns, start_strategy=starts.StartLadder("ni"), initial_coefficients=ni)


def test_hbm_start_on_cli(capsys):
    base = ["hbm", str(MODELS / "gear_pair.toml"), "--from", "0.85", "--to", "0.9", "--stability", "none",
            "--json"]
    for choice, method in (("auto", "continuation"), ("ni", "integration"), ("lowest", None)):
        assert main(base + ["--start-on", choice]) == 0
        data = json.loads(capsys.readouterr().out)
        assert data["options"]["start_on"] == choice
        got = data["branches"][0]["start_method"]
        assert got == method if method else got in starts.START_METHODS
        assert data["branches"][0]["rms"][0][0] == pytest.approx(0.2924, abs=2e-4)  # the one 1T orbit there
    assert main(base + ["--start-on", "0,0"]) == 0  # a state: rest
    assert json.loads(capsys.readouterr().out)["branches"][0]["start_method"] == "integration"
    assert main(base + ["--start-on", "0,0,0"]) == 2
    assert "--start-on" in capsys.readouterr().err
    assert main(base + ["--start-on", "sideways"]) == 2
    assert "--start-on" in capsys.readouterr().err
    assert main(base + ["--start-on", "ni", "--start-state", "0,0", "--at", "0.85"]) == 2
    assert "--start-state" in capsys.readouterr().err


def test_an_orbit_integration_does_not_reach_is_found_and_said_so():
    """The rattle pair at Lambda = 0.4: integration from rest settles on 3T; the 1T that coexists
    (symmetric, impacting both flanks) is reached by continuation from a nearby mesh frequency,
    and the orbit says that integration went elsewhere."""
    system = _system("gear_rattle")
    fns = hb_functions(system, harmonics=24)
    o = solve_orbit(system, 0.4, functions=fns, start_strategy=starts.StartLadder("ni"))
    assert o.success and o.start_method == "continuation"
    assert "3T" in o.message
    assert np.max(np.abs(o.state(np.linspace(0.0, o.period, 256))[0])) > 1.0  # impacts
    exact = shoot(system, o.state(0.0), 0.4, period_multiple=1)
    assert exact.success and np.max(np.abs(exact.x0 - o.state(0.0))) < 1e-3


def test_no_orbit_of_that_period_is_a_clear_failure(capsys):
    """The rattle pair at Lambda = 1.2, above its grazing fold: the motion floats inside the backlash
    (no impacts, its mean undetermined), so no isolated 1T orbit exists and every start fails."""
    system = _system("gear_rattle")
    fns = hb_functions(system, harmonics=12)
    with pytest.raises(ConvergenceError) as err:
        solve_orbit(system, 1.2, functions=fns, start_strategy=starts.StartLadder("ni"))
    text = str(err.value)
    assert "no 1T orbit" in text and "floats inside the backlash" in text
    for what in ("Newton", "damped Newton", "continuation", "integration", "homotopy"):
        assert what in text
    assert main(["hbm", str(MODELS / "gear_rattle.toml"), "--from", "1.2", "--to", "1.25", "--stability",
                 "none"]) == 1
    err_text = capsys.readouterr().err
    assert "no 1T orbit" in err_text and "Traceback" not in err_text


@pytest.mark.slow
@pytest.mark.parametrize("name, lam", [
    ("al_shyyab_2005", 1.55), ("al_shyyab_2005", 1.6), ("al_shyyab_2005", 1.65),
    ("al_shyyab_2005_topology", 1.6), ("al_shyyab_2005_disk_inertia", 1.6),
    ("al_shyyab_2005_dimensionless", 1.6), ("al_shyyab_2005_balanced", 1.7),
    ("al_shyyab_2005_flexible_shaft", 1.6),
    ("gear_pair", 0.85), ("idler_train", 0.5), ("three_mesh_chain", 0.575),
])
def test_every_formerly_failing_start(name, lam, capsys):
    assert main(["hbm", str(MODELS / f"{name}.toml"), "--period-multiple", "1", "--from", str(lam),
                 "--to", str(lam + 0.1), "--stability", "none", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    (br,) = data["branches"]
    assert br["start_method"] in starts.START_METHODS
    assert br["mesh_frequency"][0] == pytest.approx(lam, abs=1e-12)
    assert max(br["mesh_frequency"]) == pytest.approx(lam + 0.1, abs=1e-9)
    system = _system(name)
    orbit = solve_orbit(system, lam, start_strategy=starts.StartLadder("auto"))
    assert _shooting_distance(system, orbit) < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("eta, lam, harmonics", [(1, 0.5, 24), (1, 0.7, 24), (2, 0.35, 48), (2, 0.31, 48)])
def test_rattle_motions_by_harmonic_balance_match_integration(eta, lam, harmonics):
    """Zero mean load: the orbits impact both flanks; HB seeded by integration, r.m.s. against NI."""
    system = _system("gear_rattle")
    fns = hb_functions(system, harmonics=harmonics, period_multiple=eta)
    orbit = solve_orbit(system, lam, functions=fns, start_strategy=starts.StartLadder("ni"))
    assert orbit.success and orbit.start_method == "integration"
    sim = simulate(system, lam, transient=1500, periods=64, period_atol=1e-4)
    assert sim.period_multiple == eta
    assert abs(orbit.rms[0] - sim.rms[0]) < 1e-3 * sim.rms[0]
    p = orbit.state(np.linspace(0.0, orbit.period, 512, endpoint=False))[0]
    assert p.min() < -1.0 and p.max() > 1.0  # double-sided impacts (half backlash 1)


@pytest.mark.slow
def test_rattle_branches_from_the_cli(capsys):
    """1T and 2T branches of the rattle pair by hbm, both seeded by integration from rest."""
    model = str(MODELS / "gear_rattle.toml")
    assert main(["hbm", model, "--from", "0.5", "--to", "0.6", "--harmonics", "24", "--stability", "none",
                 "--json"]) == 0
    one = json.loads(capsys.readouterr().out)["branches"][0]
    assert one["start_method"] == "integration" and max(one["mesh_frequency"]) == pytest.approx(0.6)
    assert main(["hbm", model, "--period-multiple", "2", "--start-on", "ni", "--from", "0.35", "--to", "0.34",
                 "--harmonics", "48", "--stability", "none", "--json"]) == 0
    two = json.loads(capsys.readouterr().out)["branches"][0]
    assert two["period_multiple"] == 2 and two["start_method"] == "integration"
    # traced both ways from the integrated 2T motion: an isolated loop of 2T motions around 0.31-0.35
    assert main(["hbm", model, "--period-multiple", "2", "--start-state", "0,0", "--at", "0.35", "--from", "0.3",
                 "--to", "0.36", "--harmonics", "48", "--stability", "none", "--json"]) == 0
    loop = json.loads(capsys.readouterr().out)["branches"][0]
    assert loop["start_method"] == "integration" and loop["end"] == "closed-loop"
    assert min(loop["mesh_frequency"]) < 0.31 and max(loop["mesh_frequency"]) > 0.35


def test_homotopy_passes_folds_in_the_amplitude():
    """gear_pair at 0.85: the orbit grows through a fold in s; the arclength homotopy reaches the orbit the
    continuation from a nearby mesh frequency finds (two independent starts, one orbit)."""
    system = _system("gear_pair")
    fns = hb_functions(system, harmonics=12)
    problem = starts._Problem(system, fns, 0.85, system.theta, 1e-10, 30)
    hom = starts.AmplitudeHomotopy()(problem)
    cont = starts.NearbyContinuation()(problem)
    assert hom.success and cont.success and hom.orbit.start_method == "homotopy"
    assert np.max(np.abs(hom.orbit.coefficients - cont.orbit.coefficients)) < 1e-9
    # a rattle pair has no static orbit to start from: said so, not attempted
    rattle = _system("gear_rattle")
    fr = hb_functions(rattle, harmonics=12)
    miss = starts.AmplitudeHomotopy()(starts._Problem(rattle, fr, 0.5, rattle.theta, 1e-10, 30))
    assert not miss.success and "s = 0" in miss.detail


def test_coexisting_orbits_lowest_highest_and_ni():
    """Baseline at 1.4: the contact-keeping orbit and the impacting one of the softening resonance coexist."""
    system = _system("al_shyyab_2005")
    fns = hb_functions(system, harmonics=12)
    low = solve_orbit(system, 1.4, functions=fns, start_strategy=starts.StartLadder("lowest"))
    high = solve_orbit(system, 1.4, functions=fns, start_strategy=starts.StartLadder("highest"))
    ni = solve_orbit(system, 1.4, functions=fns, start_strategy=starts.StartLadder("ni"))
    assert "2 distinct" in high.message and high.start_method == "continuation"
    assert np.linalg.norm(high.rms) > 2 * np.linalg.norm(low.rms)
    # integration from rest settles on no 1T motion here (an aperiodic one): said so, and the orbit plain
    # Newton finds serves, bit for bit
    assert ni.start_method == "newton" and "integration from rest settled on" in ni.message
    np.testing.assert_array_equal(ni.coefficients, solve_orbit(system, 1.4, functions=fns).coefficients)
    np.testing.assert_allclose(low.coefficients, ni.coefficients, atol=1e-9)
    for orbit in (low, high):
        assert _shooting_distance(system, orbit) < 1e-3


def test_ni_picks_the_motion_integration_reaches():
    """gear_pair at 0.8: Newton from the static configuration finds the contact-keeping orbit, integration
    from rest settles on the impacting one; 'ni' (the hbm default) takes that one, 'auto' the first."""
    system = _system("gear_pair")
    fns = hb_functions(system, harmonics=12)
    auto = solve_orbit(system, 0.8, functions=fns, start_strategy=starts.StartLadder("auto"))
    ni = solve_orbit(system, 0.8, functions=fns, start_strategy=starts.StartLadder("ni"))
    high = solve_orbit(system, 0.8, functions=fns, start_strategy=starts.StartLadder("highest"))
    assert auto.start_method == "newton" and ni.start_method == "integration"
    assert ni.rms[0] > 2 * auto.rms[0]
    np.testing.assert_allclose(high.coefficients, ni.coefficients, atol=1e-9)
    sim = simulate(system, 0.8, transient=400, periods=16)
    assert sim.period_multiple == 1 and abs(ni.rms[0] - sim.rms[0]) < 1e-3 * sim.rms[0]
    fr = frequency_response(system, start=0.8, stop=0.85, stability=None,
                            harmonic_balance=HarmonicBalanceOptions(start_on="ni"))
    assert fr.branches[0].start_method == "integration"
    np.testing.assert_allclose(fr.branches[0].coefficients[0], ni.coefficients, atol=1e-9)
