"""``gear-casadi simulate``: exit codes, text and JSON output, the figure."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gear_casadi.cli import main

BASELINE = "models/al_shyyab_2005.toml"


def run_json(capsys, *args):
    code = main(["simulate", BASELINE, *args, "--json"])
    out = capsys.readouterr()
    return code, (json.loads(out.out) if out.out.strip() else None), out.err


def test_json_reports_the_2t_motion_at_3_8(capsys):
    code, d, _ = run_json(capsys, "--mesh-frequency", "3.8")
    assert code == 0
    assert d["mesh_frequency"] == 3.8 and d["period_multiple"] == 2
    assert len(d["rms"]) == 2 and len(d["mean"]) == 2
    assert len(d["poincare"]) == 65 and all(len(pt) == 4 for pt in d["poincare"])
    # The two Poincaré points alternate.
    pts = np.array(d["poincare"])
    assert np.max(np.abs(pts[2:] - pts[:-2])) < 1e-5 and np.linalg.norm(pts[-1] - pts[-2]) > 0.1
    assert d["contact_loss"] == [False, True] and d["back_contact"] == [False, False]
    assert max(d["orders"]) <= 4.0 and d["orders"][0] == 0.5
    assert d["success"] is True and d["model"] == "al-shyyab-kahraman-2005"


def test_initial_state_and_record_length_are_used(capsys):
    code, d, _ = run_json(capsys, "-L", "1.0", "--transient", "200", "--periods", "8",
                          "--initial", "1.02,1.05,0,0", "--samples-per-period", "32")
    assert code == 0
    assert d["initial"] == [1.02, 1.05, 0.0, 0.0]
    assert d["periods"] == 8 and d["transient"] == 200 and d["samples_per_period"] == 32
    assert d["period_multiple"] == 1 and len(d["poincare"]) == 9


def test_text_output_and_plot(capsys, tmp_path):
    png = tmp_path / "fig" / "orbit.png"
    code = main(["simulate", BASELINE, "--mesh-frequency", "3.8", "--plot", str(png)])
    out = capsys.readouterr()
    assert code == 0
    assert "motion: 2T" in out.out and "Eq. 14a" in out.out and "order 1/2" in out.out
    assert png.exists() and png.stat().st_size > 10_000
    assert f"wrote {png}" in out.err


def test_aperiodic_text_output(capsys):
    code = main(["simulate", BASELINE, "-L", "3.8", "--periods", "8", "--max-period", "1",
                 "--section-periods", "64"])
    out = capsys.readouterr().out
    assert code == 0 and "no period <= 1" in out
    # the 2T motion seen with periods up to 1 only: its section is two points (no closed curve) and
    # its exponent negative, so it is neither quasi-periodic nor chaotic: still "aperiodic"
    assert "motion: aperiodic" in out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--mesh-frequency", "3.8", "--initial", "0,0,0"], "--initial: expected 4"),
        (["--mesh-frequency", "3.8", "--initial", "0,0,x,0"], "--initial"),
        (["--mesh-frequency", "3.8", "--periods", "-5"], "--periods"),
        (["--mesh-frequency", "3.8", "--periods", "0"], "--periods"),
        (["--mesh-frequency", "3.8", "--transient", "-1"], "--transient"),
        (["--mesh-frequency", "0"], "--mesh-frequency"),
        (["--mesh-frequency", "3.8", "--coordinate", "p3"], "--coordinate: expected one of p1, p2"),
        ([], "--mesh-frequency"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, args, message):
    code = main(["simulate", BASELINE, *args])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1


def test_missing_model_file_exits_2(capsys, tmp_path):
    code = main(["simulate", str(tmp_path / "none.toml"), "-L", "3.8"])
    assert code == 2 and "no such file" in capsys.readouterr().err


def test_integration_failure_exits_1(capsys, failing_cvodes):
    code, d, err = run_json(capsys, "-L", "3.8", "--transient", "10", "--periods", "2")
    assert code == 1
    assert d["success"] is False and "CVODES failed" in d["message"]
    assert "numerical failure" in err


@pytest.mark.parametrize("flag, value", [("--rtol", "1e-30"), ("--rtol", "10"), ("--atol", "1")])
def test_meaningless_tolerances_are_bad_input(capsys, flag, value):
    code = main(["simulate", str(BASELINE), "-L", "3.8", flag, value])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert f"{flag.lstrip('-')} must be in [1e-14, 0.001]" in err[0]
