"""The figure gallery (gear_casadi.paper) in fast mode: every figure 3-21 is drawn and sane.

Computations shared between figures (HB branches, sweeps) are cached per process, so the whole
module draws 19 figures in about 25 s on 2 cores.  Figs. 22-24 (parameter studies) are drawn in
test_study.py; here only their registration and the dispatch of the entry points are checked.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from gear_casadi import paper
from gear_casadi.cli.figure import example_main
from gear_casadi.paper import computations, registry, study_figures
from gear_casadi.paper.base import FigureResult
from gear_casadi.cli import main
from gear_casadi.errors import ParameterError

ALL = sorted(set(paper.FIGURES) - set(paper.STUDY_FIGURES))
ORBITS = [9, 10, 11, 13, 14, 15, 16, 18, 19, 20, 21]


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    done = {}

    def get(n):
        if n not in done:
            done[n] = paper.figure(n, fast=True, out_dir=out)
        return done[n]

    get.out = out
    return get


def test_registry_covers_figures_3_to_24():
    assert sorted(paper.FIGURES) == list(range(3, 25))
    assert ALL == list(range(3, 22))
    assert paper.available_figures() == list(range(3, 25))
    for n, fn in paper.FIGURES.items():
        assert fn.__name__ == f"figure_{n}"
        assert fn.__doc__.startswith(f"Fig. {n}")
        assert getattr(registry, f"figure_{n}") is fn


def test_figures_22_to_24_are_the_package_study_figures():
    assert sorted(paper.STUDY_FIGURES) == [22, 23, 24]
    for n in (22, 23, 24):
        fn = paper.FIGURES[n]
        assert fn is getattr(study_figures, f"figure_{n}")
        assert fn.__module__ == "gear_casadi.paper.study_figures"
    # nothing is looked up in a source checkout any more
    for gone in ("_REPO", "_external", "_script_figure", "FigureNotAvailable", "EXTERNAL_FIGURES"):
        assert not hasattr(paper, gone) and not hasattr(registry, gone), gone
    assert paper.FigureResult is FigureResult is study_figures.FigureResult


@pytest.mark.parametrize("n", ALL)
def test_figure_writes_png_and_data(drawn, n):
    r = drawn(n)
    assert r.number == n
    assert r.path_png.name == f"figure_{n:02d}.png" and r.path_png.is_file()
    assert 20_000 < r.path_png.stat().st_size < 300_000
    img = matplotlib.image.imread(r.path_png)
    assert img.shape[0] > 500 and img.shape[1] > 700
    # not blank: a real figure has many distinct grey levels
    assert np.std(img[..., :3]) > 0.05
    assert r.data_paths, "no data written"
    for p in r.data_paths:
        assert p.is_file() and p.stat().st_size > 0, p
        assert p.suffix in {".csv", ".npz", ".json", ".png"}
    summary = json.loads((r.path_png.parent / f"figure_{n:02d}" / "summary.json").read_text())
    assert summary["figure"] == n
    assert summary["resolution"]["name"] == "fast"
    assert summary["model"]["name"] == "al-shyyab-kahraman-2005"
    assert summary["summary"] == r.summary


def test_fig3_branches_and_ni_agree(drawn):
    s = drawn(3).summary
    periods = [b["period_multiple"] for b in s["branches"]]
    assert periods.count(1) == 1 and periods.count(2) == 2 and periods.count(3) == 1, periods
    one = s["branches"][0]
    pds = sorted(p["mesh_frequency"] for p in one["special_points"] if p["type"] == "period-doubling")
    # the four 1T period-doublings bounding the paper's instability intervals (1.76, 2.05), (3.5, 3.92)
    assert np.allclose(pds, [1.734, 2.052, 3.509, 3.924], atol=0.01), pds
    three = next(b for b in s["branches"] if b["period_multiple"] == 3)
    assert "closed loop" in three["message"]  # the 3T island is not connected to the 1T branch
    ni = s["ni"]
    assert ni["matched"] >= 10
    assert max(ni["max_abs_rms_difference"]) < 0.01  # HB and NI agree on the drawn branches
    assert all("second tracing" in m for m in s["messages"]), s["messages"]


def test_fig4_means_near_static_deflection(drawn):
    s = drawn(4).summary
    assert s["quantity"] == "mean"
    csv_path = drawn(4).path_png.parent / "figure_04" / "ni_points.csv"
    rows = np.genfromtxt(csv_path, delimiter=",", names=True, dtype=None, encoding=None)
    high = rows[(rows["mesh_frequency"] > 4.0) & (rows["source"] == "branch")]
    assert len(high) and np.allclose(high["mean_p1"], 1.03, atol=0.01)  # teeth in contact: p1 ~ b1 + static load


def test_fig5_is_the_zoom(drawn):
    assert drawn(5).summary["mesh_frequency_range"] == [0.8, 2.4]


def test_fig6_and_7_peaks(drawn):
    for n in (6, 7):
        peaks = drawn(n).summary["peak_amplitudes"]
        assert peaks["1/3 3T"]["amplitude"] > 0.01
        assert peaks["1/2 2T"]["amplitude"] > 0.01
        assert "1/1 1T" in peaks


def test_fig8_finds_2t_near_3_8_and_4t_below_the_doubling(drawn):
    s = drawn(8).summary
    assert s["at"]["3.8"]["type"] == "2T"
    assert s["at"]["3.8"]["lyapunov"] < 0
    runs = s["runs"]
    assert any(r["type"] == "1T" and r["to"] > 3.92 and r["steps"] >= 2 for r in runs)  # 1T above the jump
    longest = max(runs, key=lambda r: r["steps"])
    assert longest["type"] == "2T" and longest["to"] < 2.7 < 3.8 < longest["from"] < 3.92
    assert any(r["type"] == "4T" and r["from"] < 2.6 and r["steps"] >= 5 for r in runs)


def test_fig12_starts_on_2t_and_fig17_on_3t(drawn):
    s12, s17 = drawn(12).summary, drawn(17).summary
    assert s12["runs"][0]["type"] == "2T" and s12["runs"][0]["from"] == 2.05
    assert "2.05" in s12["start"]
    assert s17["runs"][0]["type"] == "3T" and abs(s17["runs"][0]["from"] - 2.2605) < 1e-9


@pytest.mark.parametrize("n", ORBITS)
def test_orbit_summary_consistent(drawn, n):
    s = drawn(n).summary
    sweep_name, lam, named = paper.ORBIT_FIGURES[n]
    assert s["mesh_frequency"] == lam and s["paper"] == named and s["sweep"] == sweep_name
    assert s["simulation_success"]
    assert abs(s["started_from_sweep_step"] - lam) <= 0.01
    if s["period_multiple"]:
        assert s["type"] == f"{s['period_multiple']}T"
        assert s["lyapunov"] < 0.005  # a periodic attractor cannot have a clearly positive exponent
    else:
        assert s["type"] in ("chaotic", "aperiodic")
        assert (s["lyapunov"] > 0) == (s["type"] == "chaotic")


@pytest.mark.parametrize("n, kind", [(9, "2T"), (13, "2T"), (18, "3T"), (16, "chaotic"), (21, "chaotic")])
def test_orbit_types_the_paper_names(drawn, n, kind):
    assert drawn(n).summary["type"] == kind


def test_fig11_has_the_disk_inertia_companion(drawn):
    r = drawn(11)
    d = r.summary["disk_inertia"]
    assert d["mesh_frequency"] == 2.35
    companion = r.path_png.with_name("figure_11_disk_inertia.png")
    assert companion in r.data_paths and companion.is_file()


def test_cli_draws_one_figure(drawn, capsys):
    drawn(9)  # the sweep is cached: the command only draws
    assert main(["figure", "9", "--fast", "--out", str(drawn.out)]) == 0
    captured = capsys.readouterr()
    assert "Fig. 9:" in captured.out and "2T" in captured.out
    assert "figure_09.png" in captured.err


def test_cli_json(drawn, capsys):
    drawn(10)
    assert main(["figure", "10", "--fast", "--json", "--out", str(drawn.out)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data[0]["figure"] == 10 and data[0]["png"].endswith("figure_10.png")


@pytest.mark.parametrize("arg", ["2", "25", "x"])
def test_cli_rejects_bad_numbers(arg, capsys):
    assert main(["figure", arg]) == 2
    assert "figure number" in capsys.readouterr().err


def _fake_study_figure(calls, success=True):
    """A stand-in for a Fig. 22-24 function that records its arguments and writes a PNG."""

    def fake(*, fast=False, out_dir=paper.DEFAULT_OUT, model=paper.BASELINE, executor="process", workers=2):
        calls.append({"fast": fast, "out_dir": str(out_dir), "model": str(model), "executor": executor,
                      "workers": workers})
        png = Path(out_dir) / "figure_23.png"
        png.parent.mkdir(parents=True, exist_ok=True)
        png.write_bytes(b"png")
        return FigureResult(23, png, (), {"figure": 23, "success": success, "message": "zeta = 0.02: failed"}, 0.1)

    fake.__doc__ = "Fig. 23: a stand-in."
    return fake


def test_figure_dispatches_22_to_24_with_their_arguments(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setitem(paper.FIGURES, 23, _fake_study_figure(calls))
    r = paper.figure(23, fast=True, out_dir=tmp_path)
    assert r.number == 23 and calls == [{"fast": True, "out_dir": str(tmp_path), "model": str(paper.BASELINE),
                                         "executor": "process", "workers": 2}]


def test_example_main_passes_the_study_options(tmp_path, monkeypatch, capsys):
    calls = []
    monkeypatch.setitem(paper.FIGURES, 23, _fake_study_figure(calls))
    argv = ["--fast", "--out", str(tmp_path), "--executor", "serial", "--workers", "3"]
    assert example_main(23, argv) == 0
    assert calls[-1]["executor"] == "serial" and calls[-1]["workers"] == 3 and calls[-1]["fast"] is True
    assert json.loads(capsys.readouterr().out.split("\n", 1)[1])["figure"] == 23
    with pytest.raises(SystemExit):  # argparse: not an executor
        example_main(23, ["--executor", "threads"])
    with pytest.raises(SystemExit):  # only the study figures take the study's options
        example_main(9, ["--executor", "serial"])
    with pytest.raises(ParameterError, match="3-24"):
        example_main(25, [])


def test_an_incomplete_study_exits_1(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(paper.FIGURES, 23, _fake_study_figure([], success=False))
    assert example_main(23, ["--out", str(tmp_path)]) == 1
    capsys.readouterr()
    assert main(["figure", "23", "--out", str(tmp_path)]) == 1
    assert "did not complete: zeta = 0.02: failed" in capsys.readouterr().err


def test_study_figures_check_their_arguments_before_writing(tmp_path):
    out = tmp_path / "never"
    with pytest.raises(ParameterError, match="fast must be True or False"):
        study_figures.figure_22(fast="yes", out_dir=out)
    with pytest.raises(ParameterError, match="no such file"):
        study_figures.figure_23(fast=True, out_dir=out, model=tmp_path / "missing.toml")
    with pytest.raises(ParameterError, match="model file path or a GearTrainModel, got int"):
        study_figures.figure_24(fast=True, out_dir=out, model=3)
    assert not out.exists()


def test_figure_rejects_bad_arguments(tmp_path):
    with pytest.raises(ParameterError, match="3-24"):
        paper.figure(2)
    with pytest.raises(ParameterError, match="3-24"):
        paper.figure(25)
    with pytest.raises(ParameterError, match="integer"):
        paper.figure("3")
    with pytest.raises(ParameterError, match="no such file"):
        registry.figure_3(fast=True, out_dir=tmp_path, model=tmp_path / "missing.toml")
    with pytest.raises(ParameterError, match="name must be one of"):
        paper.bifurcation_sweep("fig9")


def test_distinct_branches_drops_a_retraced_branch():
    from dataclasses import replace

    from gear_casadi.periodic.analysis import frequency_response
    from gear_casadi import load_model

    system = load_model(paper.BASELINE).system()
    b = frequency_response(system, start=4.5, stop=3.0, harmonics=6, stability=None).branches[0]
    back = b.reversed()
    other = replace(b, coefficients=b.coefficients * 1.5)
    kept, dropped = computations._distinct_branches([b, back, other])
    assert len(kept) == 2 and kept[1] is other
    assert len(dropped) == 1 and "second tracing" in dropped[0]


def test_hb_study_of_period_takes_period_multiple_and_the_old_eta_with_a_warning():
    from types import SimpleNamespace

    branches = tuple(SimpleNamespace(period_multiple=m) for m in (1, 2, 2, 3))
    hb = computations.HBStudy(branches, None, 6, 0.0, ())
    assert hb.of_period(2) == hb.of_period(period_multiple=2) == branches[1:3]
    with pytest.warns(DeprecationWarning, match="'eta' is deprecated, use 'period_multiple'"):
        assert hb.of_period(eta=3) == branches[3:]
