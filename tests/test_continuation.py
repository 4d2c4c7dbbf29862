"""Pseudo-arclength continuation, special points, branch switching, storage and the hbm CLI."""

import json
from pathlib import Path

import numpy as np
import pytest

from gear_casadi.periodic.analysis import branch_from_orbit, frequency_response, switch_at_period_doubling
from gear_casadi.cli import main
from gear_casadi.periodic.continuation import ContinuationOptions, continue_branch
from gear_casadi.errors import ParameterError
from gear_casadi.periodic.harmonic_balance import hb_functions
from gear_casadi.periodic.options import HarmonicBalanceOptions
from gear_casadi.periodic.orbit import solve_orbit
from gear_casadi.ni.integration import simulate
from gear_casadi.model.modelfile import load_model
from gear_casadi.results import load_branch, save_branches

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "models" / "al_shyyab_2005.toml"


@pytest.fixture(scope="module")
def system():
    return load_model(BASELINE).system()


@pytest.fixture(scope="module")
def upper_1t(system):
    """The 1T branch around the parametric resonance near 2 omega_n2, from 4.5 down to 3.3."""
    return frequency_response(system, start=4.5, stop=3.3, harmonics=8).branches[0]


def test_continuation_passes_the_softening_fold(system):
    """1T from Lambda = 0.5 through the primary resonance near omega_n1: the branch turns at a fold."""
    br = frequency_response(system, start=0.5, stop=1.0, harmonics=8, stability=None).branches[0]
    assert br.success, br.message
    assert br.mesh_frequency[-1] == pytest.approx(1.0, abs=1e-9)
    assert np.all(br.residual_norm <= 1e-10)
    lam = br.mesh_frequency
    assert np.any(np.diff(lam) < 0), "the branch never turned back"
    folds = br.folds()
    assert len(folds) >= 2
    right = max(f.mesh_frequency for f in folds)
    assert 0.80 < right < 0.87  # the jump-up fold of the softening resonance
    # at a fold J_U is singular: its smallest singular value drops by orders of magnitude
    fns = hb_functions(system, harmonics=8)
    fold = max(folds, key=lambda f: f.mesh_frequency)
    _, ju_fold, _ = fns.evaluate(fold.coefficients.ravel(), fold.mesh_frequency, system.theta)
    _, ju_start, _ = fns.evaluate(br.coefficients[0].ravel(), br.mesh_frequency[0], system.theta)
    s_fold = np.linalg.svd(ju_fold, compute_uv=False)[-1]
    s_start = np.linalg.svd(ju_start, compute_uv=False)[-1]
    assert s_fold < 2e-2 * s_start


def test_period_doublings_of_the_1t_branch_near_2_omega_n2(upper_1t):
    """Paper Sec. 4.1: 1T is unstable within (3.5, 3.92); we locate both ends to 1e-4."""
    pds = sorted(p.mesh_frequency for p in upper_1t.period_doublings())
    assert len(pds) == 2
    assert pds[0] == pytest.approx(3.5, abs=0.02)
    assert pds[1] == pytest.approx(3.92, abs=0.02)
    for p in upper_1t.period_doublings():
        assert abs(p.multiplier + 1) < 2e-3  # the critical multiplier sits at -1
        assert p.cross_check is not None and p.cross_check < 1e-5  # CVODES monodromy agrees
    inside = (upper_1t.mesh_frequency > pds[0] + 0.01) & (upper_1t.mesh_frequency < pds[1] - 0.01)
    outside = (upper_1t.mesh_frequency < pds[0] - 0.01) | (upper_1t.mesh_frequency > pds[1] + 0.01)
    assert inside.any() and not upper_1t.stable[inside].any()
    assert upper_1t.stable[outside].all()


def test_switch_at_period_doubling_gives_a_2t_orbit_that_integration_confirms(system, upper_1t):
    pd = max(upper_1t.period_doublings(), key=lambda p: p.mesh_frequency)
    two = switch_at_period_doubling(system, upper_1t, pd, start=3.6, stop=4.5)
    assert two.period_multiple == 2
    assert two.harmonics == 2 * upper_1t.harmonics
    assert len(two) > 3
    # a stable 2T point with contact loss, then NI started on it must stay 2T
    lam = two.mesh_frequency
    k = int(np.argmin(np.abs(lam - 3.8) + 10 * (~two.stable)))
    assert two.stable[k] and abs(lam[k] - 3.8) < 0.1
    orbit = two.orbit(k)
    sim = simulate(system, lam[k], initial_state=orbit.state(0.0), transient=40, periods=16)
    assert sim.period_multiple == 2
    np.testing.assert_allclose(sim.rms, orbit.rms, rtol=0.01)  # Eq. (14a) from HB and NI within 1 %
    np.testing.assert_allclose(sim.mean, orbit.mean, rtol=1e-3)


@pytest.mark.parametrize("lam", [3.0, 4.2])
def test_rms_of_stable_1t_points_agrees_with_integration(system, lam):
    orbit = solve_orbit(system, lam, harmonics=12)
    sim = simulate(system, lam, initial_state=orbit.state(0.0), transient=40, periods=8)
    assert sim.period_multiple == 1
    np.testing.assert_allclose(sim.rms, orbit.rms, rtol=0.01)


def test_continuation_in_a_model_parameter_matches_direct_solves(system):
    f0 = system.parameter("force").copy()
    start = solve_orbit(system, 3.0, harmonics=6)
    br = continue_branch(system, start, parameter="force[0]", bounds=(f0[0], 3 * f0[0]),
                         stability=None, options=ContinuationOptions(step=0.01))
    assert br.success and br.parameter == "force[0]"
    assert br.parameter_values[-1] == pytest.approx(3 * f0[0])
    assert np.all(br.mesh_frequency == 3.0)
    direct = solve_orbit(system.with_parameters(force=[3 * f0[0], f0[1]]), 3.0, harmonics=6)
    np.testing.assert_allclose(br.coefficients[-1], direct.coefficients, atol=1e-9)


def test_callback_stops_and_interrupt_keeps_the_points(system):
    start = solve_orbit(system, 3.0, harmonics=6)
    seen = []
    br = continue_branch(system, start, bounds=(3.0, 4.0), stability=None,
                         callback=lambda pt: seen.append(pt.mesh_frequency) or len(seen) >= 3)
    assert len(br) == 4 and br.message == "stopped by callback"

    def interrupt(pt):
        if pt.index == 5:
            raise KeyboardInterrupt

    br = continue_branch(system, start, bounds=(3.0, 4.0), stability=None, callback=interrupt)
    assert not br.success and "interrupted" in br.message and len(br) == 6


def test_options_are_validated():
    with pytest.raises(ParameterError, match="min_step <= step <= max_step"):
        ContinuationOptions(step=1.0, max_step=0.1)
    with pytest.raises(ParameterError, match="tol"):
        ContinuationOptions(tol=-1)


def test_branch_from_integrated_orbit(system):
    """Start a branch from the Fourier series of an integrated steady state (the way to islands)."""
    sim = simulate(system, 3.8, transient=400, periods=8)
    assert sim.period_multiple == 2
    br = branch_from_orbit(system, sim.coefficients[:, : 2 * 16 + 1], 3.8, period_multiple=2,
                           start=3.6, stop=4.0, continuation=ContinuationOptions(step=0.02))
    assert br.period_multiple == 2 and len(br) > 5
    assert br.mesh_frequency.min() < 3.61 or br.mesh_frequency.max() > 3.99


def test_save_and_load_round_trip(tmp_path, upper_1t):
    paths = save_branches([upper_1t], tmp_path, metadata={"model": "baseline"})
    meta = json.loads((tmp_path / "branch.json").read_text())
    assert meta["model"] == "baseline" and "casadi" in meta["versions"]
    back = load_branch(paths[0], meta["branches"][0])
    np.testing.assert_array_equal(back.coefficients, upper_1t.coefficients)
    np.testing.assert_array_equal(back.multipliers, upper_1t.multipliers)
    np.testing.assert_array_equal(back.stable, upper_1t.stable)
    assert [p.kind for p in back.special_points] == [p.kind for p in upper_1t.special_points]


def test_hbm_cli_json_and_files(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["hbm", str(BASELINE), "--from", "4.2", "--to", "3.6", "--harmonics", "6", "--switch",
                 "--max-period-multiple", "2", "--json", "--out", str(out), "--plot", str(tmp_path / "f.png")])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    kinds = {b["period_multiple"] for b in data["branches"]}
    assert kinds == {1, 2}
    one = data["branches"][0]
    for key in ("mesh_frequency", "rms_p1", "rms_p2", "mean_p1", "mean_p2", "stable", "special_points"):
        assert key in one
    assert any(p["type"] == "period-doubling" for p in one["special_points"])
    assert (tmp_path / "f.png").stat().st_size > 10000
    assert (out / "branch.json").exists() and (out / "branch_0.csv").exists()


def test_hbm_cli_bad_arguments(capsys):
    assert main(["hbm", str(BASELINE), "--harmonics", "0"]) == 2
    assert "harmonics" in capsys.readouterr().err
    assert main(["hbm", str(BASELINE), "--from", "-1"]) == 2
    assert main(["hbm", "no/such/model.toml"]) == 2
    err = capsys.readouterr().err
    assert "no/such/model.toml" in err and "Traceback" not in err


def test_compiled_equations_trace_the_same_branch(system, tmp_path, monkeypatch):
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("gcc not available")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    vm = frequency_response(system, start=4.2, stop=3.6, harmonics=6,
                            harmonic_balance=HarmonicBalanceOptions(compiled=False)).branches[0]
    c = frequency_response(system, start=4.2, stop=3.6, harmonics=6,
                           harmonic_balance=HarmonicBalanceOptions(compiled=True)).branches[0]
    assert len(c) == len(vm)
    np.testing.assert_allclose(c.coefficients, vm.coefficients, atol=1e-10)
    assert [p.kind for p in c.special_points] == [p.kind for p in vm.special_points]


def test_hbm_cli_reaches_the_3t_island_from_an_integrated_state(capsys):
    """The 3T island of Fig. 3 is not connected to 1T: reach it by integration, then continue it."""
    code = main(["hbm", str(BASELINE), "--period-multiple", "3", "--harmonics", "18", "--from", "2.0",
                 "--to", "2.6", "--at", "2.2605", "--start-state=-2,0,1,0", "--json"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    (three,) = data["branches"]
    assert three["period_multiple"] == 3
    lam = np.array(three["mesh_frequency"])
    assert lam.min() < 2.1 and lam.max() > 2.4
    folds = [p["mesh_frequency"] for p in three["special_points"] if p["type"] == "fold"]
    assert any(2.4 < f < 2.55 for f in folds)  # the island's turning point
    assert any(three["stable"])


def test_hbm_cli_period_multiple_routes(capsys):
    # 2T from the static start goes through the 1T period-doublings
    assert main(["hbm", str(BASELINE), "--period-multiple", "2", "--harmonics", "6", "--from", "4.2",
                 "--to", "3.6", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {b["period_multiple"] for b in data["branches"]} == {2}
    # 3T has no such route: a clear error
    assert main(["hbm", str(BASELINE), "--period-multiple", "3"]) == 2
    assert "--start-state" in capsys.readouterr().err
    # a start state that settles on another period is a numerical failure, said in one line
    assert main(["hbm", str(BASELINE), "--period-multiple", "3", "--from", "2.0", "--to", "2.6",
                 "--at", "2.2605", "--start-state", "0,0,0,0"]) == 1
    err = capsys.readouterr().err
    assert "settled on" in err and "Traceback" not in err


def test_interrupted_analysis_keeps_finished_branches(system):
    """Ctrl-C during the branch switching returns every branch finished so far."""
    def interrupt_in_second_branch(pt):
        if pt.coefficients.shape[1] > 2 * 6 + 1 and pt.index == 3:  # a 2T point (twice the harmonics)
            raise KeyboardInterrupt

    fr = frequency_response(system, start=4.2, stop=3.4, harmonics=6, switch=True, max_period_multiple=2,
                            callback=interrupt_in_second_branch)
    assert not fr.success and "interrupted" in fr.message
    assert fr.branches[0].period_multiple == 1 and fr.branches[0].success
    assert len(fr.branches) == 2 and not fr.branches[1].success  # the 2T branch, cut short
