"""The figure gallery (gear_casadi.paper.figures) in fast mode: every figure 3-21 is drawn and sane.

Computations shared between figures (HB branches, sweeps) are cached per process, so the whole
module draws 19 figures in about 25 s on 2 cores.
"""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from gear_casadi.paper import figures
from gear_casadi.cli import main
from gear_casadi.errors import ParameterError

ALL = sorted(figures.FIGURES)
ORBITS = [9, 10, 11, 13, 14, 15, 16, 18, 19, 20, 21]


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    done = {}

    def get(n):
        if n not in done:
            done[n] = figures.figure(n, fast=True, out_dir=out)
        return done[n]

    get.out = out
    return get


def test_registry_covers_figures_3_to_21():
    assert sorted(figures.FIGURES) == list(range(3, 22))
    for n, fn in figures.FIGURES.items():
        assert fn.__name__ == f"figure_{n}"
        assert fn.__doc__.startswith(f"Fig. {n}")
    assert set(figures.EXTERNAL_FIGURES) == {22, 23, 24}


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
    sweep_name, lam, paper = figures.ORBIT_FIGURES[n]
    assert s["mesh_frequency"] == lam and s["paper"] == paper and s["sweep"] == sweep_name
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


def test_figures_22_to_24_point_at_their_scripts(capsys, tmp_path):
    for n in (22, 23, 24):
        if n in figures.available_figures():
            continue  # defined by examples/figure_NN.py or gear_casadi.studies.study in this checkout
        with pytest.raises(figures.FigureNotAvailable, match=f"examples/figure_{n}.py"):
            figures.figure(n, fast=True, out_dir=tmp_path)
        assert main(["figure", str(n), "--fast", "--out", str(tmp_path)]) == 2
        assert f"examples/figure_{n}.py" in capsys.readouterr().err


def test_figure_rejects_bad_arguments(tmp_path):
    with pytest.raises(ParameterError, match="3-21"):
        figures.figure(2)
    with pytest.raises(ParameterError, match="integer"):
        figures.figure("3")
    with pytest.raises(ParameterError, match="no such file"):
        figures.figure_3(fast=True, out_dir=tmp_path, model=tmp_path / "missing.toml")
    with pytest.raises(ParameterError, match="name must be one of"):
        figures.bifurcation_sweep("fig9")


def test_distinct_branches_drops_a_retraced_branch():
    from dataclasses import replace

    from gear_casadi.periodic.analysis import frequency_response
    from gear_casadi import load_model

    system = load_model(figures.BASELINE).system()
    b = frequency_response(system, start=4.5, stop=3.0, harmonics=6, stability=None).branches[0]
    back = b.reversed()
    other = replace(b, coefficients=b.coefficients * 1.5)
    kept, dropped = figures._distinct_branches([b, back, other])
    assert len(kept) == 2 and kept[1] is other
    assert len(dropped) == 1 and "second tracing" in dropped[0]


def test_external_figures_dispatch_to_example_scripts(tmp_path, monkeypatch):
    import sys

    (tmp_path / "examples").mkdir()
    (tmp_path / "examples" / "figure_23.py").write_text(
        "def figure_23(*, fast=False, out_dir='x'):\n    return {'fast': fast, 'out_dir': str(out_dir)}\n")
    (tmp_path / "examples" / "figure_24.py").write_text(
        "import json, pathlib\n"
        "def main(argv=None):\n"
        "    out = pathlib.Path(argv[argv.index('--out') + 1]); out.mkdir(parents=True, exist_ok=True)\n"
        "    (out / 'figure_24.png').write_bytes(b'png')\n"
        "    (out / 'figure_24.json').write_text(json.dumps({'fast': '--fast' in argv}))\n"
        "    return 0\n")
    (tmp_path / "examples" / "figure_22.py").write_text("X = 1\n")
    monkeypatch.setattr(figures, "_REPO", tmp_path)
    monkeypatch.setitem(sys.modules, "gear_casadi.studies.study", None)  # as if no study module were installed
    assert figures.figure(23, fast=True, out_dir=tmp_path / "o") == {"fast": True, "out_dir": str(tmp_path / "o")}
    assert figures.available_figures()[-2:] == [23, 24]
    r = figures.figure(24, fast=True, out_dir=tmp_path / "o")  # the script's main(argv)
    assert r.number == 24 and r.path_png == tmp_path / "o" / "figure_24.png"
    assert r.summary["fast"] is True and r.summary["argv"] == ["--fast", "--out", str(tmp_path / "o")]
    assert r.data_paths == (tmp_path / "o" / "figure_24.json",)
    with pytest.raises(ParameterError, match="baseline model only"):
        figures.figure(24, model=tmp_path / "other.toml")
    with pytest.raises(figures.FigureNotAvailable, match="defines neither figure_22"):
        figures.figure(22)
    (tmp_path / "examples" / "figure_22.py").unlink()
    with pytest.raises(figures.FigureNotAvailable, match="not present in this checkout"):
        figures.figure(22)
