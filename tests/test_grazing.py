"""Continuation through contact loss (grazing orbits) and branches that end short saying so."""

import json
from pathlib import Path

import numpy as np
import pytest

from gear_casadi.cli import main
from gear_casadi.model.modelfile import load_model
from gear_casadi.periodic.analysis import frequency_response
from gear_casadi.periodic.continuation import ContinuationOptions, continue_branch
from gear_casadi.periodic.harmonic_balance import hb_functions, residual_norm
from gear_casadi.results import BranchEnd

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"


def test_three_mesh_chain_continues_through_the_grazing_at_0_374():
    """From 2.5 down, the 1T branch of three_mesh_chain reaches a grazing orbit near 0.374 where the
    corrector used to fail at every step down to min_step; the rescue continues on a finer time grid."""
    system = load_model(MODELS / "three_mesh_chain.toml").system()
    br = frequency_response(system, start=2.5, stop=0.36, stability=None).branches[0]
    assert br.success and br.end == BranchEnd.REACHED, br.message
    assert br.mesh_frequency[-1] == pytest.approx(0.36, abs=1e-9)
    assert np.all(br.residual_norm <= 1e-10)
    # the points after the rescue are harmonic-balance solutions on the grid the branch records
    assert br.samples > 128 and "time samples raised" in br.message
    fns = hb_functions(system, harmonics=br.harmonics, samples=br.samples)
    for c, lam in zip(br.coefficients[-5:], br.mesh_frequency[-5:]):
        r, _, _ = fns.evaluate(c.ravel(), lam, system.theta)
        assert residual_norm(r, system.forcing_scale) <= 1e-10


def _folded_start(system):
    """An orbit on the stretch between the two folds of gear_pair's softening resonance (the branch
    runs towards lower Lambda there, from the upper fold to the lower one), a quarter of the way
    down, and the Lambda of the two folds."""
    br = frequency_response(system, start=0.5, stop=1.25, stability=None).branches[0]
    assert br.success, br.message
    lam = br.mesh_frequency
    back = np.flatnonzero(np.diff(lam) < 0)
    assert back.size > 4, "no backward stretch on the resonance"
    up, low = float(lam[back[0]]), float(lam[back[-1] + 1])
    i = int(back[np.argmin(np.abs(lam[back] - (up - 0.25 * (up - low))))])
    return br.orbit(i), up, low


def test_a_branch_that_folds_back_through_its_start_bound_is_not_reached():
    """Started on the backward stretch heading up, the branch turns at the upper fold and leaves
    through its start bound; it is followed beyond it for one range width, which does not reach the
    lower fold, so it ends returned-to-start, cut back to the start bound."""
    system = load_model(MODELS / "gear_pair.toml").system()
    orbit, up, low = _folded_start(system)
    lam0, width = orbit.mesh_frequency, up - low
    assert up - 0.4 * width < lam0 < up - 0.1 * width
    opts = ContinuationOptions(cross_check=False)
    hi = up + 0.1 * width  # the lower fold lies beyond lam0 - (hi - lam0)
    br = continue_branch(system, orbit, bounds=(lam0, hi), direction=1, stability=None, options=opts)
    assert br.end == BranchEnd.RETURNED_TO_START and not br.success
    assert br.mesh_frequency[-1] == pytest.approx(lam0, abs=1e-9)  # ends on the start bound
    assert br.mesh_frequency.min() >= lam0 - 1e-9 and br.mesh_frequency.max() < hi
    assert br.message.startswith("returned to the start bound") and f"[{lam0:.6g}," in br.message
    assert BranchEnd.RETURNED_TO_START.worse(BranchEnd.MAX_POINTS) == BranchEnd.RETURNED_TO_START


def test_hbm_exits_1_for_a_branch_that_ends_short(capsys):
    """max_points stops a branch short of --to: exit 1, and the message says where and why."""
    code = main(["hbm", "gear_pair", "--from", "0.5", "--to", "1.25", "--stability", "none",
                 "--max-points", "5", "--json"])
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert code == 1 and out["success"] is False
    assert out["branches"][0]["end"] == "max-points"
    assert "branch 0 ended short (max-points)" in out["message"]


REDUCER = """
[model]
name = "reducer-23-68-17-71"
[[shaft]]
name = "input"
inertia = 0.01
torque = 80.0
[[shaft]]
name = "mid"
[[shaft]]
name = "output"
inertia = 1.0
[[gear]]
name = "p1"
shaft = "input"
teeth = 23
base_radius = 0.0345
inertia = 0.0006
[[gear]]
name = "w1"
shaft = "mid"
teeth = 68
base_radius = 0.102
inertia = 0.03
[[gear]]
name = "p2"
shaft = "mid"
teeth = 17
base_radius = 0.034
inertia = 0.001
[[gear]]
name = "w2"
shaft = "output"
teeth = 71
base_radius = 0.142
inertia = 0.2
[[mesh]]
name = "stage1"
gears = ["p1", "w1"]
mean_stiffness = 3e8
damping_ratio = 0.05
half_backlash = 25e-6
stiffness_harmonics = [[0.2, 0.0], [0.05, 0.0]]
[[mesh]]
name = "stage2"
gears = ["p2", "w2"]
mean_stiffness = 5e8
damping_ratio = 0.05
half_backlash = 25e-6
stiffness_harmonics = [[0.2, 0.0], [0.05, 0.0]]
[load]
balance = "output"
[scales]
length = 25e-6
"""


@pytest.mark.slow
def test_reducer_with_excitation_period_4_continues_through_grazing(tmp_path, capsys):
    """A 23/68 + 17/71 reducer (excitation period 4): from 0.3 the branch goes over its resonance,
    folds at 0.58 and grazes near 0.416 on the way back, where it used to stop at min_step."""
    path = tmp_path / "reducer.toml"
    path.write_text(REDUCER)
    code = main(["hbm", str(path), "--from", "0.3", "--to", "0.7", "--stability", "none", "--json"])
    out = json.loads(capsys.readouterr().out)
    br = out["branches"][0]
    assert code == 0 and br["end"] == "reached", br["message"]
    assert min(br["mesh_frequency"]) == pytest.approx(0.3) and max(br["mesh_frequency"]) == pytest.approx(0.7)
    # over the resonance to its fold near 0.58, back down into the grazing near 0.42 (where the
    # branch used to stop; the turning point itself moves with the time grid), then on to 0.7
    lam = np.asarray(br["mesh_frequency"])
    k = int(np.argmax(np.diff(lam) < 0))  # the first fold
    assert lam[k] > 0.55 and lam[k:].min() < 0.45


@pytest.mark.slow
def test_start_sweep_never_exits_0_short_of_the_range():
    """The sweep of examples/start_sweep.py on one model: a run exits 0 exactly when it covered [A, B]."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("start_sweep", ROOT / "examples" / "start_sweep.py")
    sweep = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sweep)
    records = list(sweep.sweep(["gear_pair"], spacing=0.25, stability="none", timeout=300))
    assert len(records) >= 3
    for rec in records:
        assert rec["exit"] in (0, 1)
        assert (rec["exit"] == 0) == rec["complete"], rec
        if rec["exit"] != 0:
            assert rec["why"]
