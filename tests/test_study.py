"""Parameter studies: executors, storage and resume, overrides, the CLI and Figs. 22-24.

Figs. 22-24 (gear_casadi.paper.study_figures) are drawn once each, through a different entry
point each: ``gear-casadi figure 22``, ``paper.figure(23)`` and the script examples/figure_24.py.
"""

from __future__ import annotations

import dataclasses
import json
import runpy
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from gear_casadi import load_model  # noqa: E402
from gear_casadi.cli import main  # noqa: E402
from gear_casadi.periodic.continuation import ContinuationOptions  # noqa: E402
from gear_casadi.errors import ParameterError  # noqa: E402
from gear_casadi import paper  # noqa: E402
from gear_casadi.model.overrides import apply_overrides  # noqa: E402
from gear_casadi.periodic.analysis import FrequencyResponse  # noqa: E402
from gear_casadi.periodic.certify import CertifyOptions  # noqa: E402
from gear_casadi.periodic.options import HarmonicBalanceOptions, StabilityOptions  # noqa: E402
from gear_casadi.studies import executors  # noqa: E402
from gear_casadi.studies.islands import IslandSearch  # noqa: E402
from gear_casadi.studies.store import analysis_record  # noqa: E402
from gear_casadi.studies.study import load_study, run_study  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODEL = str(ROOT / "models" / "al_shyyab_2005.toml")
MODEL_DIMENSIONLESS = str(ROOT / "models" / "al_shyyab_2005_dimensionless.toml")
# Low resolution: the 1T branch over [3.5, 4.5] and the 2T branches born at its period-doublings.
SMALL = dict(parameter="load.input_torque", values=[50.0, 150.0], start=4.5, stop=3.5, harmonics=4, switch=True,
             max_period_multiple=2,
             continuation=ContinuationOptions(step=0.04, max_step=0.2, max_points=200, cross_check=False))


def assert_same_responses(a, b):
    assert a.values == b.values
    for ra, rb in zip(a.responses, b.responses):
        assert len(ra.branches) == len(rb.branches)
        for x, y in zip(ra.branches, rb.branches):
            assert x.period_multiple == y.period_multiple
            np.testing.assert_allclose(x.mesh_frequency, y.mesh_frequency, rtol=0, atol=1e-12)
            np.testing.assert_allclose(x.coefficients, y.coefficients, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(x.stable, y.stable)
            assert [p.kind for p in x.special_points] == [p.kind for p in y.special_points]
            np.testing.assert_allclose([p.mesh_frequency for p in x.special_points],
                                       [p.mesh_frequency for p in y.special_points], rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def serial_small():
    return run_study(MODEL, executor="serial", **SMALL)


def test_small_study_has_the_period_doublings(serial_small):
    res = serial_small
    assert res.success and res.complete and len(res) == 2
    for response in res.responses:
        one = [b for b in response.branches if b.period_multiple == 1]
        assert len(one) == 1
        # the 1T period-doublings of a single-sided system do not move with the load
        pds = [p.mesh_frequency for p in one[0].period_doublings()]
        assert len(pds) == 2
        np.testing.assert_allclose(sorted(pds), [3.5086, 3.9243], atol=5e-3)
        assert any(b.period_multiple == 2 for b in response.branches)
    # amplitudes scale with the mean load (no back contact): 150 N m gives 3x the 50 N m response at 4.5
    r50, r150 = (r.branches[0].rms[0] for r in res.responses)
    np.testing.assert_allclose(r150 / r50, 3.0, rtol=1e-3)
    assert res.labels == ("$T_1$ = 50 N m", "$T_1$ = 150 N m")


def test_process_executor_gives_the_same_curves(serial_small):
    par = run_study(MODEL, executor="process", workers=2, **SMALL)
    assert_same_responses(serial_small, par)


def test_interrupted_study_resumes_to_the_uninterrupted_result(serial_small, tmp_path):
    class StopAfterFirst:
        def __init__(self):
            self.calls = []

        def update(self, fraction, text=""):
            self.calls.append(fraction)
            raise KeyboardInterrupt

    out = tmp_path / "study"
    with pytest.raises(KeyboardInterrupt):
        run_study(MODEL, executor="serial", out_dir=out, progress=StopAfterFirst(), **SMALL)
    partial = load_study(out)
    assert partial.responses[0] is not None and partial.responses[1] is None
    assert not partial.complete and not partial.success
    meta = json.loads((out / "study.json").read_text())
    assert [r["value"] for r in meta["done"]] == [50.0]

    seen = []

    class Record:
        def update(self, fraction, text=""):
            seen.append(fraction)

    resumed = run_study(MODEL, executor="serial", out_dir=out, resume=True, progress=Record(), **SMALL)
    assert resumed.resumed == (True, False)
    assert seen[-1] == 1.0
    assert_same_responses(serial_small, resumed)
    assert_same_responses(serial_small, load_study(out))
    # a resume with other settings is refused, naming what differs
    with pytest.raises(ParameterError, match="analysis"):
        run_study(MODEL, executor="serial", out_dir=out, resume=True, **{**SMALL, "harmonics": 5})


def test_overrides_broadcast_and_convenience_names():
    model = load_model(MODEL)
    base = model.system()
    s = apply_overrides(model, {"zeta": 0.05, "backlash": 1 / 3})
    # D = 2 zeta_ij omega_ij (Eq. 5a)
    np.testing.assert_allclose(s.parameter("damping_matrix"), 0.1 * np.sqrt(s.parameter("stiffness_matrix")), rtol=1e-14)
    np.testing.assert_array_equal(s.parameter("backlash"), [1 / 3, 1 / 3])
    # the paper's zeta scales Table 1's c1, c2 (the zeta = 0.05 values), hence every zeta_ij
    s = apply_overrides(model, {"damping_ratio": 0.02})
    np.testing.assert_allclose(s.parameter("damping_matrix"), base.parameter("damping_matrix") * 0.4, rtol=1e-12)
    s = apply_overrides(model, {"stiffness_amplitude": 0.2})
    np.testing.assert_array_equal(s.parameter("stiffness_harmonics")[:, 0], [[0.2, 0.0], [0.2, 0.0]])
    s = apply_overrides(model, {"load.input_torque": 50.0})
    np.testing.assert_allclose(s.parameter("force"), base.parameter("force") / 2, rtol=1e-12)
    assert not np.allclose(s.static_guess, base.static_guess)
    # model-file fields first, then the rest: backlash survives a changed damping
    s = apply_overrides(model, [("backlash", 0.5), ("meshes.damping", [5442.0, 2720.0])])
    np.testing.assert_array_equal(s.parameter("backlash"), [0.5, 0.5])
    np.testing.assert_allclose(s.parameter("damping_matrix"), base.parameter("damping_matrix") * 2, rtol=1e-12)
    # a dimensionless model file: damping_ratio scales its zeta_ij
    nd = load_model(MODEL_DIMENSIONLESS)
    s = apply_overrides(nd, {"damping_ratio": 0.1})
    np.testing.assert_allclose(s.parameter("damping_matrix"), nd.system().parameter("damping_matrix") * 2, rtol=1e-12)


@pytest.mark.parametrize("overrides, match", [
    ({"bogus": 1.0}, "unknown parameter 'bogus'"),
    ({"zeta": [0.1, 0.2, 0.3]}, "zeta"),
    ({"stiffness_harmonics": 0.2}, "stiffness_amplitude"),
    ({"backlash": -1.0}, "backlash"),
    ({"stiffness_amplitude": 1.5}, "stiffness_amplitude"),
    ({"damping_ratio": -0.1}, "damping_ratio"),
    ({"damping_ratio": 0.1, "zeta": 0.05}, "only one"),
    ({"load.input_torque": "lots"}, "input_torque"),
    ({"force": 0.1}, "force"),
])
def test_bad_overrides_name_the_parameter(overrides, match):
    with pytest.raises(ParameterError, match=match):
        apply_overrides(load_model(MODEL), overrides)


@pytest.mark.parametrize("changes, match", [
    ({"parameter": "bogus"}, "unknown parameter 'bogus'"),
    ({"values": []}, "at least one"),
    ({"values": [50.0, 50.0]}, "distinct"),
    ({"overrides": {"load.input_torque": 10.0}}, "also in overrides"),
    ({"executor": "threads"}, "executor"),
    ({"workers": 0}, "workers"),
    ({"resume": True}, "out_dir"),
    ({"start": -1.0}, "start"),
    ({"max_rms": 0.0}, "max_rms"),
    ({"search": IslandSearch(2, (5.0,))}, "search"),
    ({"dask_address": "tcp://localhost:1"}, "dask_address"),
])
def test_run_study_validates_its_arguments(changes, match):
    with pytest.raises(ParameterError, match=match):
        run_study(MODEL, **{**SMALL, "executor": "serial", **changes})


#: The keys of study.json's analysis record before the options came apart (a stored study resumes).
OLD_ANALYSIS_KEYS = {"start", "stop", "period_multiple", "harmonics", "samples", "switch", "max_period_multiple",
                     "max_harmonics", "stability", "max_rms", "options", "search"}


def test_the_analysis_record_keeps_its_keys_and_adds_only_what_differs():
    problem = {"start": 4.5, "stop": 3.5, "period_multiple": 1, "switch": False, "max_period_multiple": 4,
               "max_rms": None, "search": []}
    opts = ContinuationOptions(max_points=3000)
    plain = analysis_record(problem, HarmonicBalanceOptions(harmonics=12), opts, StabilityOptions(), None)
    assert set(plain) == OLD_ANALYSIS_KEYS
    assert (plain["harmonics"], plain["samples"], plain["max_harmonics"], plain["stability"]) == (12, None, 48, "product")
    assert plain["options"] == dataclasses.asdict(opts)
    more = analysis_record(problem, HarmonicBalanceOptions(harmonics="auto", compiled=False, start_on="ni"), opts,
                           StabilityOptions(method=None), CertifyOptions())
    assert set(more) - OLD_ANALYSIS_KEYS == {"target_distance", "compiled", "start_on", "certify"}
    assert more["stability"] is None and more["certify"] == dataclasses.asdict(CertifyOptions())


def test_run_study_passes_the_options_whole(monkeypatch):
    seen = []

    def record(tasks, finished, *, workers, dask_address):
        seen.extend(tasks)
        for t in tasks:
            finished(t, FrequencyResponse((), True, "recorded"), 0.0)

    monkeypatch.setitem(executors.RUNNERS, "serial", record)
    hb = HarmonicBalanceOptions(harmonics="auto", compiled=False, samples=64, max_harmonics=24)
    cert = CertifyOptions(max_orbits=5)
    res = run_study(MODEL, parameter="load.input_torque", values=[50.0, 100.0], start=4.0, stop=3.9,
                    harmonic_balance=hb, stability="cvodes", certify=cert, executor="serial")
    assert [t.harmonic_balance for t in seen] == [hb, hb]
    assert all(t.certify is cert and t.stability == StabilityOptions(method="cvodes") for t in seen)
    assert all(t.continuation == ContinuationOptions(max_points=3000) for t in seen)
    assert res.analysis["harmonics"] == "auto" and res.analysis["compiled"] is False
    # the default count is resolved once, and recorded as a number
    seen.clear()
    res = run_study(MODEL, parameter="load.input_torque", values=[50.0], start=4.0, stop=3.9, executor="serial")
    assert seen[0].harmonic_balance.harmonics == 12 and res.analysis["harmonics"] == 12
    with pytest.raises(ParameterError, match="callable"):
        run_study(MODEL, parameter="load.input_torque", values=[50.0], start=4.0, stop=3.9, executor="serial",
                  stability=StabilityOptions(method=lambda c, lam, th: None))


def test_island_search_validates():
    with pytest.raises(ParameterError, match="period_multiple"):
        IslandSearch(0, (3.0,))
    with pytest.raises(ParameterError, match="mesh_frequencies"):
        IslandSearch(2, ())
    with pytest.raises(ParameterError, match="spread"):
        IslandSearch(2, (3.0,), spread=(1.0, 2.0))


def test_cli_json_and_files(capsys, tmp_path):
    png = tmp_path / "study.png"
    status = main(["study", MODEL, "--parameter", "input_torque", "--values", "50,150", "--harmonics", "4",
                   "--from", "4.5", "--to", "3.5", "--switch", "--max-period-multiple", "2", "--max-step", "0.2",
                   "--executor", "serial", "--out", str(tmp_path / "s"), "--plot", str(png), "--json"])
    out, err = capsys.readouterr()
    assert status == 0, err
    doc = json.loads(out)
    assert doc["parameter"] == "input_torque" and doc["values"] == [50.0, 150.0]
    assert [len(r["branches"]) > 1 for r in doc["responses"]] == [True, True]
    assert doc["responses"][0]["branches"][0]["period_multiple"] == 1
    assert png.stat().st_size > 10000
    assert (tmp_path / "s" / "study.json").exists() and list((tmp_path / "s").glob("value_*/branch_0.csv"))
    # resume reads both values back
    status = main(["study", MODEL, "--parameter", "input_torque", "--values", "50,150", "--harmonics", "4",
                   "--from", "4.5", "--to", "3.5", "--switch", "--max-period-multiple", "2", "--max-step", "0.2",
                   "--executor", "serial", "--out", str(tmp_path / "s"), "--resume"])
    out, err = capsys.readouterr()
    assert status == 0, err
    assert out.count("read back") == 2


@pytest.mark.parametrize("args, match", [
    (["--parameter", "bogus", "--values", "1"], "unknown parameter 'bogus'"),
    (["--parameter", "zeta", "--values", "a,b"], "comma-separated numbers"),
    (["--parameter", "zeta", "--values", "0.1", "--resume"], "--out"),
    (["--parameter", "zeta", "--values", "0.1", "--set", "backlash"], "KEY=VALUE"),
])
def test_cli_bad_usage_exits_2(capsys, args, match):
    status = main(["study", MODEL, *args])
    _, err = capsys.readouterr()
    assert status == 2
    assert match in err


def test_dask_missing_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "dask", None)
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(ParameterError, match=r"dask\[distributed\]"):
        run_study(MODEL, **{**SMALL, "executor": "dask", "workers": 1})


def test_dask_executor_gives_the_same_curves(serial_small):
    pytest.importorskip("dask.distributed")
    res = run_study(MODEL, **{**SMALL, "executor": "dask", "workers": 1})
    assert_same_responses(serial_small, res)


def test_studies_do_not_import_the_paper_figures():
    # gear_casadi.paper.study_figures imports the studies; the other way round would be a cycle
    code = ("import sys, gear_casadi.studies.study; "
            "print(sorted(k for k in sys.modules if k.startswith('gear_casadi.paper')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _common_outputs(out: Path, n: int, result=None):
    png = out / f"figure_{n}.png"
    assert png.stat().st_size > 20000
    summary = json.loads((out / f"figure_{n}.json").read_text())
    assert summary["fast"] is True and summary["success"] is True
    assert summary["figure"] == n and summary["study"] == str(out / f"figure_{n}_data")
    data = out / f"figure_{n}_data"
    assert json.loads((data / "study.json").read_text())["format"] == "gear_casadi.study/1"
    assert len(list(data.glob("value_*/branch_*.csv"))) >= 3
    if result is not None:
        assert result.number == n and result.path_png == png
        assert result.summary == summary
        written = {out / f"figure_{n}.json"} | {p for p in data.rglob("*") if p.is_file()}
        assert set(result.data_paths) == written and len(result.data_paths) == len(written)
    return summary


def test_figure_22_fast(tmp_path, capsys):
    assert main(["figure", "22", "--fast", "--out", str(tmp_path)]) == 0
    assert f"wrote {tmp_path / 'figure_22.png'}" in capsys.readouterr().err
    s = _common_outputs(tmp_path, 22)
    # the paper: the ranges where 2T motions become unstable do not move with f
    assert s["largest_shift_from_T1_100"]["period_doublings_1T"] < 1e-3
    assert s["largest_shift_from_T1_100"]["period_doublings_2T"] < 1e-3
    np.testing.assert_allclose(np.array(s["max_rms_of_first_2T_branch_relative_to_T1_100"])[:, 1],
                               [0.5, 1.0, 1.5], rtol=1e-2)


def test_figure_23_fast(tmp_path):
    r = paper.figure(23, fast=True, out_dir=tmp_path)
    s = _common_outputs(tmp_path, 23, r)
    by = {v["damping_ratio"]: v for v in s["per_damping_ratio"]}
    # zeta = 0.075: 1T stays stable near 2 omega_n2; the 2T motions form an island near (3.0, 3.72)
    isl = [b for b in by[0.075]["branches"] if b["period_multiple"] == 2]
    assert len(isl) == 1 and isl[0]["message"].startswith("closed loop")
    np.testing.assert_allclose(isl[0]["mesh_frequency_range"], [3.0, 3.72], atol=0.03)
    # zeta = 0.05: one 2T branch (the orbit integrated at 3.4 lies on it: not traced twice), (2.2, 3.92)
    two = [b for b in by[0.05]["branches"] if b["period_multiple"] == 2]
    assert len(two) == 1
    np.testing.assert_allclose(two[0]["mesh_frequency_range"], [2.2, 3.92], atol=0.01)
    # 3T islands at zeta = 0.02 and 0.03, single-sided where stable, double-sided parts unstable
    for z in (0.02, 0.03):
        three = [b for b in by[z]["branches"] if b["period_multiple"] == 3]
        assert len(three) == 1 and three[0]["message"].startswith("closed loop")
        assert "double-sided" in three[0]["contact_on_unstable_part"]
    assert [c["period_multiple"] for c in s["ni_checks_zeta_0.05"]] == [2, 4]


def test_figure_24_fast(tmp_path, monkeypatch, capsys):
    # the thin script examples/figure_24.py, run as a program
    monkeypatch.setattr(sys, "argv", ["figure_24.py", "--fast", "--out", str(tmp_path)])
    with pytest.raises(SystemExit) as exit_:
        runpy.run_path(str(ROOT / "examples" / "figure_24.py"), run_name="__main__")
    assert exit_.value.code == 0
    printed = capsys.readouterr().out
    s = _common_outputs(tmp_path, 24)
    assert json.loads(printed.split("\n", 1)[1]) == s  # the script prints the summary it wrote
    by = {v["stiffness_amplitude"]: v for v in s["per_stiffness_amplitude"]}
    assert all(b["linked_to_1T"] for k in (0.42, 0.3) for b in by[k]["branches_2T"])
    loop = by[0.2]["branches_2T"]
    assert len(loop) == 1 and not loop[0]["linked_to_1T"] and loop[0]["message"].startswith("closed loop")
    assert not any(x > 2.5 for x in by[0.2]["period_doublings_1T"])
    first = by[0.42]["branches_2T"][0]["first_period_doubling"]
    assert first["mesh_frequency"] == pytest.approx(3.770, abs=0.01)
    assert s["ni_checks_kappa_0.42"][0]["period_multiple"] == 2
    assert s["ni_checks_kappa_0.42"][1]["period_multiple"] != 2
