"""Every CLI command on models of any size: 1 DOF (gear pair), 3 DOF (three-mesh chain, flexible shaft).

Per-coordinate JSON (``coordinates`` with ``rms`` and ``mean`` lists in that order), the
dynamic factor of every mesh (``simulate`` from the integrated record, ``hbm`` at every branch
point), one figure panel per coordinate labelled with its name, and state vectors of 2N numbers.
Kept short (small R, short ranges, few periods): the whole file runs in well under a minute.
"""

from __future__ import annotations

# gear_casadi first: it pins OpenBLAS to one thread, which only works before numpy is imported
# (threaded BLAS on small matrices made the continuation three times slower on two busy cores)
from gear_casadi.cli import main

import json  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
from pathlib import Path  # noqa: E402

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from gear_casadi.errors import ParameterError  # noqa: E402
from gear_casadi.results import load_branch  # noqa: E402
from gear_casadi.studies.islands import IslandSearch  # noqa: E402

MODELS = Path(__file__).resolve().parents[1] / "models"
CHAIN = str(MODELS / "three_mesh_chain.toml")  # 3 meshes; mesh frequencies 1, 1/2, 1/2: excitation period 2
SHAFT = str(MODELS / "al_shyyab_2005_flexible_shaft.toml")  # meshes p1, p2 and the coupling s23
PAIR = str(MODELS / "gear_pair.toml")  # 1 DOF, coordinate "mesh", omega_n = 1
BASELINE = str(MODELS / "al_shyyab_2005.toml")
DIMENSIONLESS = str(MODELS / "al_shyyab_2005_dimensionless.toml")
CHAIN_NAMES = ["stage1", "stage2", "stage3"]


def run(capsys, *args):
    """(exit status, parsed JSON on stdout or None, stderr) of one CLI call."""
    status = main([*args])
    out, err = capsys.readouterr()
    doc = json.loads(out) if out.strip().startswith(("{", "[")) else None
    return status, doc, err


def simulate_json(capsys, model, mesh_frequency, *extra):
    status, doc, err = run(capsys, "simulate", model, "-L", str(mesh_frequency), "--json", *extra)
    assert status == 0, err
    return doc


# ---------------------------------------------------------------------------
# simulate
# ---------------------------------------------------------------------------

def test_simulate_json_of_three_meshes_far_below_resonance(capsys):
    # Lambda = 0.05 is far below the lowest natural frequency (0.31): the meshes stay in
    # contact and carry their static load, dynamic factor ~ 1
    d = simulate_json(capsys, CHAIN, 0.05, "--transient", "20", "--periods", "4")
    assert d["coordinates"] == CHAIN_NAMES and d["state_names"][3:] == [f"{n}'" for n in CHAIN_NAMES]
    assert len(d["rms"]) == len(d["mean"]) == len(d["min"]) == len(d["max"]) == 3
    assert d["elements"] == CHAIN_NAMES and d["contact_loss"] == [False, False, False]
    assert set(d["dynamic_factor"]) == set(CHAIN_NAMES)
    for value in d["dynamic_factor"].values():
        assert 1 - 1e-9 <= value < 1.01


@pytest.mark.parametrize("mesh_frequency, low, high, contact_loss", [
    (0.1, 1 - 1e-9, 1.01, False),  # quasi-static: the force follows the load
    (1.0, 1.5, 5.0, True),  # at resonance (omega_n = 1) the teeth separate and re-impact
])
def test_simulate_one_dof_dynamic_factor(capsys, mesh_frequency, low, high, contact_loss):
    d = simulate_json(capsys, PAIR, mesh_frequency, "--transient", "100", "--periods", "8")
    assert d["coordinates"] == ["mesh"] and len(d["rms"]) == 1 and len(d["poincare"][0]) == 2
    assert d["period_multiple"] == 1
    assert list(d["dynamic_factor"]) == ["mesh"]
    assert low <= d["dynamic_factor"]["mesh"] <= high
    assert d["contact_loss"] == [contact_loss]


def test_simulate_leaves_the_coupling_out_of_the_dynamic_factors(capsys):
    d = simulate_json(capsys, SHAFT, 1.1, "--transient", "300", "--periods", "8")
    assert d["coordinates"] == ["p1", "p2", "s23"] and len(d["rms"]) == 3
    assert set(d["dynamic_factor"]) == {"p1", "p2"}  # s23 is a coupling
    assert d["contact_loss"][2] is False  # a coupling without clearance never separates
    assert all(v >= 1 - 1e-9 for v in d["dynamic_factor"].values())


def test_simulate_two_dof_json_is_unchanged_and_adds_the_new_keys(capsys):
    d = simulate_json(capsys, BASELINE, 3.8, "--transient", "300", "--periods", "8")
    assert d["coordinates"] == ["p1", "p2"] and len(d["rms"]) == 2
    assert d["contact_loss"] == [False, True] and d["back_contact"] == [False, False]
    assert set(d["dynamic_factor"]) == {"mesh1", "mesh2"}
    d = simulate_json(capsys, DIMENSIONLESS, 3.8, "--transient", "300", "--periods", "8")
    assert d["dynamic_factor"] is None  # no units, no forces


def test_simulate_text_and_plot_of_a_named_coordinate(capsys, tmp_path):
    png = tmp_path / "orbit.png"
    status, _, err = run(capsys, "simulate", CHAIN, "-L", "1.0", "--transient", "100", "--periods", "16",
                         "--coordinate", "stage2", "--plot", str(png))
    assert status == 0, err
    assert png.stat().st_size > 10_000


def test_simulate_text_reports_the_dynamic_factor(capsys):
    status = main(["simulate", PAIR, "-L", "1.0", "--transient", "100", "--periods", "8"])
    out = capsys.readouterr().out
    assert status == 0 and "dynamic factor" in out and "mesh " in out


@pytest.mark.parametrize("args, message", [
    (["--initial", "0,0,0,0"], "--initial: expected 6 comma-separated numbers, 3 coordinates then 3 velocities"),
    (["--coordinate", "stage4"], "--coordinate: expected one of stage1, stage2, stage3"),
])
def test_simulate_bad_state_or_coordinate_exits_2(capsys, args, message):
    status, _, err = run(capsys, "simulate", CHAIN, "-L", "1.0", *args)
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------------------
# hbm
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def chain_hbm(tmp_path_factory):
    """hbm --switch on the three-mesh chain, 1.2 -> 0.9: a period-doubling of the 1T branch and its 2T branch."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("chain_hbm")
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(io.StringIO()):
        # --no-tori: the 2T branch's Neimark-Sacker points start no torus (a failed start is exit 1)
        status = main(["hbm", CHAIN, "--from", "1.2", "--to", "0.9", "--harmonics", "8", "--switch", "--no-tori",
                       "--max-period-multiple", "2", "--json", "--out", str(out / "branches"),
                       "--plot", str(out / "fr.png")])
    return status, json.loads(stdout.getvalue()), out


def test_hbm_switch_on_three_dof_json(chain_hbm):
    status, d, _ = chain_hbm
    assert status == 0
    first, *children = d["branches"]
    assert [p["type"] for p in first["special_points"]].count("period-doubling") >= 1
    pd = [p["mesh_frequency"] for p in first["special_points"] if p["type"] == "period-doubling"]
    assert all(0.9 < x < 1.2 for x in pd)
    assert children and {b["period_multiple"] for b in children} == {2}
    for b in d["branches"]:
        n = b["points"]
        assert n >= 5 and b["coordinates"] == CHAIN_NAMES
        assert len(b["rms"]) == len(b["mean"]) == 3 and all(len(col) == n for col in b["rms"] + b["mean"])
        assert b["rms_stage2"] == b["rms"][1] and b["mean_stage3"] == b["mean"][2]
        assert set(b["dynamic_factor"]) == set(CHAIN_NAMES)
        for values in b["dynamic_factor"].values():
            assert len(values) == n and min(values) >= 1 - 1e-9
    # near the resonance the teeth separate: the factor well above 1 somewhere on the 2T branch
    assert max(max(v) for v in children[0]["dynamic_factor"].values()) > 1.5


def test_hbm_out_writes_coordinates_and_dynamic_factors(chain_hbm):
    _, d, out = chain_hbm
    meta = json.loads((out / "branches" / "branch.json").read_text())
    assert len(meta["branches"]) == len(d["branches"])
    for record, printed in zip(meta["branches"], d["branches"]):
        assert record["coordinates"] == CHAIN_NAMES
        np.testing.assert_allclose(record["rms"], printed["rms"])
        assert record["dynamic_factor"] == printed["dynamic_factor"]
    # read back, the branch knows its coordinate names and the figure labels use them
    record = meta["branches"][0]
    branch = load_branch(out / "branches" / record["file"], record)
    assert branch.coordinate_names == tuple(CHAIN_NAMES)
    from matplotlib.figure import Figure

    from gear_casadi.plotting.branches import plot_frequency_response

    ax = Figure().add_subplot()
    plot_frequency_response([branch], ax=ax, coordinate=1)
    assert ax.get_ylabel().startswith("stage2 r.m.s.")
    with pytest.raises(ParameterError, match="coordinate"):
        plot_frequency_response([branch], ax=ax, coordinate=3)
    assert (out / "fr.png").stat().st_size > 20_000


def test_hbm_dynamic_factor_agrees_with_integration(capsys):
    status, d, err = run(capsys, "hbm", SHAFT, "--from", "1.1", "--to", "1.15", "--harmonics", "8", "--json")
    assert status == 0, err
    hb = {k: v[0] for k, v in d["branches"][0]["dynamic_factor"].items()}  # the first point: Lambda = 1.1
    ni = simulate_json(capsys, SHAFT, 1.1, "--transient", "300", "--periods", "8")["dynamic_factor"]
    assert set(hb) == set(ni) == {"p1", "p2"}
    for k in hb:
        assert hb[k] == pytest.approx(ni[k], rel=0.01)


def test_hbm_one_dof_with_plot(capsys, tmp_path):
    png = tmp_path / "fr.png"
    status, d, err = run(capsys, "hbm", PAIR, "--from", "0.5", "--to", "1.5", "--harmonics", "8", "--json",
                         "--plot", str(png))
    assert status == 0, err
    b = d["branches"][0]
    assert b["coordinates"] == ["mesh"] and len(b["rms"]) == 1 and len(b["rms"][0]) == b["points"]
    assert any(p["type"] == "fold" for p in b["special_points"])  # the softening resonance bends over
    assert max(b["dynamic_factor"]["mesh"]) > 2.0
    assert png.stat().st_size > 10_000


def test_hbm_start_state_of_2n_numbers(capsys):
    args = ["hbm", SHAFT, "--from", "1.0", "--to", "1.2", "--at", "1.1", "--harmonics", "8", "--json"]
    status, d, err = run(capsys, *args, "--start-state", "1.03,1.05,0.05,0,0,0")
    assert status == 0, err
    b = d["branches"][0]
    assert b["period_multiple"] == 1 and b["coordinates"] == ["p1", "p2", "s23"]
    assert min(b["mesh_frequency"]) == pytest.approx(1.0) and max(b["mesh_frequency"]) == pytest.approx(1.2)
    status, _, err = run(capsys, *args, "--start-state", "1.03,1.05,0,0")
    assert status == 2 and len(err.strip().splitlines()) == 1
    assert "--start-state: expected 6 comma-separated numbers, 3 coordinates then 3 velocities" in err


def test_hbm_two_dof_keeps_the_per_name_keys(capsys):
    status, d, err = run(capsys, "hbm", BASELINE, "--from", "4.2", "--to", "4.0", "--harmonics", "6", "--json")
    assert status == 0, err
    b = d["branches"][0]
    for key in ("rms_p1", "rms_p2", "mean_p1", "mean_p2"):
        assert key in b
    assert b["coordinates"] == ["p1", "p2"] and b["rms"] == [b["rms_p1"], b["rms_p2"]]
    assert set(b["dynamic_factor"]) == {"mesh1", "mesh2"}


# ---------------------------------------------------------------------------
# bifurcation, study, codegen
# ---------------------------------------------------------------------------

def test_bifurcation_on_three_dof_with_plot(capsys, tmp_path):
    png = tmp_path / "bif.png"
    status, d, err = run(capsys, "bifurcation", CHAIN, "--from", "0.5", "--to", "0.7", "--step", "0.1",
                         "--transient", "50", "--record", "8", "--coordinate", "stage3", "--json",
                         "--plot", str(png))
    assert status == 0, err
    assert d["state_names"][:3] == CHAIN_NAMES and np.shape(d["poincare"]) == (3, 8, 6)
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("args, message", [
    (["--start", "0,0,0,0"], "--start: expected 6 comma-separated numbers"),
    (["--coordinate", "stage9"], "--coordinate: expected one of stage1"),
])
def test_bifurcation_bad_state_or_coordinate_exits_2(capsys, args, message):
    status, _, err = run(capsys, "bifurcation", CHAIN, "--from", "0.5", "--to", "0.6", "--step", "0.1", *args)
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1


def test_study_of_a_topology_parameter(capsys, tmp_path):
    png = tmp_path / "study.png"
    status, d, err = run(capsys, "study", CHAIN, "--parameter", "mesh.stage1.mean_stiffness",
                         "--values", "3e8,3.3e8", "--from", "2.5", "--to", "2.1", "--harmonics", "8",
                         "--executor", "serial", "--json", "--plot", str(png))
    assert status == 0, err
    assert d["parameter"] == "mesh.stage1.mean_stiffness" and len(d["responses"]) == 2
    branches = [r["branches"][0] for r in d["responses"]]
    assert all(b["coordinates"] == CHAIN_NAMES and len(b["rms"]) == 3 for b in branches)
    # a stiffer first stage moves its resonance: the folds are not where they were
    folds = [[p["mesh_frequency"] for p in b["special_points"] if p["type"] == "fold"] for b in branches]
    assert folds[0] and folds[1] and abs(max(folds[0]) - max(folds[1])) > 0.02
    assert png.stat().st_size > 20_000


def test_codegen_three_dof(capsys, tmp_path):
    out = tmp_path / "c"
    build = shutil.which("gcc") is not None
    status, _, err = run(capsys, "codegen", CHAIN, "--out", str(out), "--harmonics", "4",
                         *(["--build"] if build else []))
    assert status == 0, err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["n_dof"] == 3 and manifest["n_state"] == 6 and manifest["excitation_period"] == 2
    if build:
        driver = subprocess.run([str(out / "driver")], cwd=out, capture_output=True, text=True, timeout=30)
        assert driver.returncode == 0, driver.stderr
        assert "rhs xdot 5 0" in driver.stdout  # the sixth state: stage3'


# ---------------------------------------------------------------------------
# island searches of any size
# ---------------------------------------------------------------------------

def test_island_search_spread_of_any_size():
    s = IslandSearch(1, (1.0,), spread=(2.0, 3.0, 1.0, 4.0))
    np.testing.assert_array_equal(s.state_spread(2), [2, 3, 1, 4])  # the paper's (p1, p2, p1', p2')
    np.testing.assert_array_equal(s.state_spread(3), [2, 3, 3, 1, 4, 4])
    np.testing.assert_array_equal(s.state_spread(1), [2, 1])
    six = IslandSearch(1, (1.0,), spread=(1, 2, 3, 4, 5, 6))
    np.testing.assert_array_equal(six.state_spread(3), [1, 2, 3, 4, 5, 6])
    with pytest.raises(ParameterError, match="expected 4 or 8 numbers"):
        six.state_spread(4)
    with pytest.raises(ParameterError, match="IslandSearch.spread: expected 4"):
        IslandSearch(1, (1.0,), spread=(1, 2, 3, 4, 5))
