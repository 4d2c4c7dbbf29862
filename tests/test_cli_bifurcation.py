"""``gear-casadi bifurcation``: JSON, figure, storage and exit statuses."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402

from gear_casadi.cli import main  # noqa: E402

MODEL = str(Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml")
BASE = [MODEL, "--from", "3.85", "--to", "3.75", "--step", "-0.05", "--transient", "300", "--record", "16",
        "--start", "1,1,0,0"]


def run(capsys, *args):
    status = main(["bifurcation", *args])
    out, err = capsys.readouterr()
    return status, out, err


def test_json_has_every_array(capsys, tmp_path):
    status, out, err = run(capsys, *BASE, "--json", "--plot", str(tmp_path / "bif.png"))
    assert status == 0, err
    doc = json.loads(out)
    assert doc["mesh_frequency"] == [3.85, 3.8, 3.75]
    assert doc["period_multiple"] == [2, 2, 2]
    assert all(x < 0 for x in doc["lyapunov"])
    assert len(doc["poincare"]) == 3 and len(doc["poincare"][0]) == 16 and len(doc["poincare"][0][0]) == 4
    assert (tmp_path / "bif.png").stat().st_size > 5000


def test_aperiodic_steps_are_null_in_json(capsys):
    # Too short a transient to settle: no period is found and JSON says null.
    status, out, _ = run(capsys, MODEL, "--from", "3.8", "--to", "3.8", "--step", "-0.1", "--transient", "0",
                         "--record", "16", "--start", "0,0,0,0", "--json")
    assert status == 0
    assert json.loads(out)["period_multiple"] == [None]


def test_out_and_resume(capsys, tmp_path):
    out_dir = str(tmp_path / "sweep")
    status, first, _ = run(capsys, *BASE, "--json", "--out", out_dir)
    assert status == 0 and (tmp_path / "sweep" / "sweep.json").is_file()
    assert len(list((tmp_path / "sweep" / "records").glob("*.npz"))) == 3
    status, _, err = run(capsys, *BASE, "--json", "--out", out_dir)
    assert status == 2 and "resume" in err
    status, again, _ = run(capsys, *BASE, "--json", "--out", out_dir, "--resume")
    assert status == 0
    a, b = json.loads(first), json.loads(again)
    assert a["poincare"] == b["poincare"] and a["lyapunov"] == b["lyapunov"]


def test_text_table_and_progress(capsys):
    status, out, err = run(capsys, *BASE, "--progress", "--no-lyapunov")
    assert status == 0
    assert "2T" in out and out.count("\n") == 4
    assert "Lambda = 3.8" in err


@pytest.mark.parametrize("args, message", [
    ([MODEL, "--from", "2.0", "--to", "4.0", "--step", "0"], "non-zero step"),
    ([MODEL, "--from", "4.0", "--to", "2.0", "--step", "-0.5", "--start", "1,2,3"], "--start"),
    ([MODEL, "--from", "4.0", "--to", "2.0", "--step", "-0.5", "--start", "1,x,3,4"], "--start"),
    ([MODEL, "--from", "4.0", "--to", "2.0", "--step", "-0.5", "--resume"], "--resume needs --out"),
    ([MODEL, "--from", "-1", "--to", "2.0", "--step", "0.5"], "--from"),
    ([MODEL, "--to", "2.0", "--step", "0.5"], "--from"),
    (["missing.toml", "--from", "4.0", "--to", "2.0", "--step", "-0.5"], "missing.toml"),
])
def test_bad_arguments_exit_2(capsys, args, message):
    status, _, err = run(capsys, *args)
    assert status == 2
    assert message in err


def test_step_sign_follows_the_sweep_direction(capsys):
    """--step 0.005 with --from 4.0 --to 2.0 (as a user writes it) sweeps down."""
    status, out, _ = run(capsys, MODEL, "--from", "3.85", "--to", "3.75", "--step", "0.05", "--transient", "20",
                         "--record", "8", "--no-lyapunov", "--json")
    assert status == 0
    import json
    lam = json.loads(out)["mesh_frequency"]
    assert lam[0] > lam[-1]


def test_start_on_a_saved_harmonic_balance_branch(tmp_path, capsys):
    """hbm --out writes branches; bifurcation --start-on-branch starts the sweep on a stable 2T orbit."""
    import json

    out = tmp_path / "hb"
    assert main(["hbm", MODEL, "--from", "4.2", "--to", "3.6", "--harmonics", "6", "--switch",
                 "--max-period-multiple", "2", "--stability", "product", "--out", str(out)]) == 0
    capsys.readouterr()
    meta = json.loads((out / "branch.json").read_text())
    two = next(r["file"] for r in meta["branches"] if r["period_multiple"] == 2)
    status, stdout, err = run(capsys, MODEL, "--from", "3.8", "--to", "3.75", "--step", "0.05",
                              "--transient", "150", "--record", "16", "--no-lyapunov", "--json",
                              "--start-on-branch", str(out / two))
    assert status == 0, err
    assert "2T orbit" in err
    assert json.loads(stdout)["period_multiple"][0] == 2  # on the 2T branch from the first step
    status, _, err = run(capsys, MODEL, "--from", "3.8", "--to", "3.75", "--step", "0.05",
                         "--start-on-branch", str(tmp_path / "missing.csv"))
    assert status == 2 and "--start-on-branch" in err
