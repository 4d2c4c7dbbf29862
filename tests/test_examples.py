"""The example scripts that are not figures run, at reduced resolution (figures: test_figures.py, test_study.py)."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_hb_accuracy_table_shows_the_error_falling_with_harmonics(capsys):
    assert load("hb_accuracy_table").main(["--harmonics", "6", "12"]) in (0, None)
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.strip().startswith(("6 ", "12 "))]
    assert len(rows) >= 4  # two orbits, two R each
    for r6, r12 in zip(rows[0::2], rows[1::2]):
        assert float(r12[1]) < float(r6[1]) / 2  # |x_HB - x_shoot| shrinks with R


@pytest.mark.slow
def test_validation_numbers_fast_mode(tmp_path):
    assert load("validation_numbers").main(["--fast", "--out", str(tmp_path)]) in (0, None)
    assert (tmp_path / "validation_numbers.json").stat().st_size > 1000
    assert (tmp_path / "validation_numbers.md").stat().st_size > 500


def test_planetary_frequency_response_fast_mode(tmp_path, capsys):
    assert load("planetary_frequency_response").main(["--fast", "--out", str(tmp_path)]) in (0, None)
    assert (tmp_path / "planetary_frequency_response.png").stat().st_size > 10_000
    out = capsys.readouterr().out
    assert "fold" in out and "contact lost" in out
    line = next(x for x in out.splitlines() if x.startswith("largest relative difference HB-NI"))
    assert float(line.split("rms stage1.sun-planet1 ")[1].split(",")[0]) < 1e-2  # HB and NI agree


def test_planetary_phasing_fast_mode_suppresses_the_non_integer_orders(tmp_path, capsys):
    data = tmp_path / "phasing.json"
    assert load("planetary_phasing").main(["--fast", "--out", str(tmp_path), "--json", str(data)]) in (0, None)
    assert (tmp_path / "planetary_phasing.png").stat().st_size > 10_000
    import json

    stages = json.loads(data.read_text())["stages"]
    assert stages["planetary_3p"]["surviving_orders"] == [3, 6]
    assert stages["planetary_4p"]["surviving_orders"] == [4]
    for stage in stages.values():
        for ratios in stage["ratios"].values():
            assert ratios["suppressed"] < 1e-9
            assert all(abs(r - 1) < 1e-6 for r in ratios["surviving"])


@pytest.mark.slow
def test_hunting_reducer_fast_mode_agrees_with_integration(tmp_path, capsys):
    assert load("hunting_reducer").main(["--fast", "--out", str(tmp_path), "--max-points", "12"]) in (0, None)
    assert (tmp_path / "hunting_reducer.png").stat().st_size > 20_000
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("largest relative difference HB-NI"))
    assert float(line.split("r.m.s. ")[1].split(",")[0]) < 1e-3  # HB on the torus against CVODES


@pytest.mark.slow
def test_baseline_torus_fast_mode_finds_the_torus_of_the_integration(tmp_path, capsys):
    import json

    data = tmp_path / "torus.json"
    assert load("baseline_torus").main(["--fast", "--out", str(tmp_path), "--json", str(data)]) in (0, None)
    assert (tmp_path / "baseline_torus.png").stat().st_size > 20_000
    d = json.loads(data.read_text())
    assert abs(d["neimark_sacker"]["mesh_frequency"] - 2.4008) < 1e-3
    at_239 = d["ni"][0]
    assert at_239["motion"] == "quasi-periodic" and at_239["curves"] == 4
    assert abs(at_239["rms_p1_hb"] - at_239["rms_p1_ni"]) < 1e-3 * at_239["rms_p1_ni"]
    # measured at full resolution: 0.2410 (HB) against 0.2309 (NI); docs/quasi_periodic.md
    assert at_239["rotation_number_difference"] < 0.015
