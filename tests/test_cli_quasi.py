"""``gear-casadi hbm`` on quasi-periodic motions: the hunting-tooth reducer's tori, their files, the tori of --switch."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import textwrap
import time
import types
from pathlib import Path

import numpy as np
import pytest

from gear_casadi.cli import main

ROOT = Path(__file__).resolve().parents[1]
HUNTING = str(ROOT / "models" / "two_stage_hunting.toml")
BASELINE = str(ROOT / "models" / "al_shyyab_2005.toml")
# a short range below the first resonance (stage 2 on the first mode near 0.635), teeth in contact
FAST = ["hbm", HUNTING, "--from", "0.2", "--to", "0.23", "--harmonic-set", "box:3x3", "--torus-stability", "none"]


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """The reducer's branch of tori written by ``hbm --out`` (and its --json output)."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("tori")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(FAST + ["--out", str(out), "--json"])
    return code, out, json.loads(buf.getvalue())


def test_hbm_on_a_quasi_periodic_model_traces_its_tori_and_reports_them(stored):
    code, _, doc = stored
    assert code == 0
    assert doc["kind"] == "quasi-periodic" and doc["base_frequencies"] == ["1", "19/67"]
    assert doc["options"]["harmonic_set"] == "box:3x3" and doc["success"] is True
    (b,) = doc["branches"]
    for key in ("kind", "base_frequencies", "harmonic_set", "grid", "special_points", "end", "success", "message",
                "origin", "mesh_frequency", "rms", "mean", "stable", "dynamic_factor", "free_frequency"):
        assert key in b, key
    assert b["kind"] == "quasi-periodic" and b["end"] == "reached" and b["free_frequency"] is False
    assert b["harmonic_set"] == {"kind": "box", "orders": [3, 3], "size": 49}
    lam = np.array(b["mesh_frequency"])
    assert lam[0] == pytest.approx(0.2) and lam[-1] == pytest.approx(0.23)
    # the base frequencies per point, in the units of the mesh frequency: Lambda and 19/67 Lambda
    w = np.array(b["base_frequencies"])
    np.testing.assert_allclose(w[:, 0], lam, rtol=1e-14)
    np.testing.assert_allclose(w[:, 1], lam * 19 / 67, rtol=1e-14)
    assert b["stable"] is None  # --torus-stability none
    assert set(b["dynamic_factor"]) == {"stage1", "stage2"}
    assert all(1.0 < x < 3.0 for x in b["dynamic_factor"]["stage1"])


def test_the_stored_csv_has_the_documented_columns(stored):
    _, out, doc = stored
    manifest = json.loads((out / "branch.json").read_text())
    assert manifest["complete"] is True and manifest["kind"] == "quasi-periodic"
    (rec,) = manifest["branches"]
    assert rec["kind"] == "quasi-periodic" and rec["file"] == "branch_0.csv"
    with open(out / "branch_0.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    for col in ("mesh_frequency", "base_frequency_1", "base_frequency_2", "rms_stage1", "rms_stage2",
                "mean_stage1", "mean_stage2", "stable", "lyapunov", "lyapunov_error", "dynamic_factor_stage1",
                "dynamic_factor_stage2", "c_stage1_0", "c_stage1_a_1_-3", "c_stage2_b_3_3"):
        assert col in header, col
    assert "parameter" not in header  # continued in Lambda: the mesh frequency is the parameter
    assert len(rows) - 1 == rec["points"] == len(doc["branches"][0]["mesh_frequency"])
    rms = np.array([float(r[header.index("rms_stage1")]) for r in rows[1:]])
    np.testing.assert_allclose(rms, doc["branches"][0]["rms"][0], rtol=1e-15)


def test_load_branches_gives_back_the_torus_branch(stored):
    from gear_casadi.periodic.quasi.branch import TorusBranch
    from gear_casadi.results import load_branches, load_torus_branch

    _, out, doc = stored
    (b,) = load_branches(out)
    assert isinstance(b, TorusBranch) and b.end == "reached" and b.harmonic_set.size == 49
    rec = json.loads((out / "branch.json").read_text())["branches"][0]
    assert load_torus_branch(out / "branch_0.csv", rec) == b
    np.testing.assert_allclose(b.rms[:, 1], doc["branches"][0]["rms"][1], rtol=1e-15)


def _synthetic_branch(free: bool, parameter: str = "mesh_frequency"):
    """A TorusBranch with every optional field set (stability, a neutral point, special points)."""
    from gear_casadi.periodic.branch import BranchEnd
    from gear_casadi.periodic.quasi.branch import TorusBranch, TorusSpecialPoint
    from gear_casadi.periodic.quasi.harmonics import HarmonicSet

    rng = np.random.default_rng(3)
    hs = HarmonicSet.diamond(2)
    P = 4
    lam = np.linspace(2.3, 2.4, P)
    w = np.column_stack([lam / 4, 0.05 + 0.01 * rng.random(P)]) if free else np.column_stack([lam, lam * 19 / 67])
    exps = rng.normal(size=(P, 2))
    exps[1, 1] = np.nan
    return TorusBranch(
        parameter=parameter, parameter_values=lam * 3 if parameter != "mesh_frequency" else lam.copy(),
        mesh_frequency=lam if parameter == "mesh_frequency" else np.full(P, 1.1), base_frequencies=w,
        harmonic_set=hs, coefficients=rng.normal(size=(P, 2, hs.size)), residual_norm=rng.random(P) * 1e-10,
        arclength=np.cumsum(rng.random(P)), special_points=(TorusSpecialPoint("fold", 2, 2.35, 2.35),
                                                            TorusSpecialPoint("stability-change", 3, 2.37, 2.37)),
        success=False, message="the corrector failed", end=BranchEnd.MIN_STEP, free_frequency=free,
        period_multiple=4 if free else 1, grid=(20, 12), lyapunov_exponents=exps, lyapunov_error=rng.random(P),
        stable=np.array([True, None, False, True], dtype=object), coordinate_names=("mesh1", "mesh2"),
        elapsed=1.5, origin="neimark-sacker of the 4T branch" if free else "")


@pytest.mark.parametrize("free, parameter", [(True, "mesh_frequency"), (False, "mesh_frequency"),
                                             (False, "backlash")])
def test_a_torus_branch_with_stability_round_trips_beside_a_periodic_one(tmp_path, free, parameter):
    from gear_casadi.periodic.branch import Branch
    from gear_casadi.results import load_branches, save_branches
    from gear_casadi.results.torus_store import deciding_exponents

    import gear_casadi as gc

    tb = _synthetic_branch(free, parameter)
    periodic = gc.frequency_response(gc.load_model(BASELINE).system(), start=3.0, stop=3.2, harmonics=4,
                                     stability=None).branches[0]
    save_branches([periodic, tb], tmp_path, extra=[{}, {"dynamic_factor": {"mesh1": [1.0, 1.1, None, 1.3]}}])
    manifest = json.loads((tmp_path / "branch.json").read_text())
    assert [r["kind"] for r in manifest["branches"]] == ["periodic", "quasi-periodic"]
    assert "period_multiple" in manifest["branches"][0] and "harmonics" in manifest["branches"][0]
    a, b = load_branches(tmp_path)
    assert isinstance(a, Branch) and a == periodic
    assert b == tb
    header = (tmp_path / "branch_1.csv").read_text().splitlines()[0].split(",")
    assert ("parameter" in header) == (parameter != "mesh_frequency")
    # the deciding exponent: the largest, the tangent's (the first) excluded on a free torus
    d = deciding_exponents(tb)
    L = tb.lyapunov_exponents
    np.testing.assert_array_equal(d, L[:, 1] if free else np.nanmax(L, axis=1))
    with open(tmp_path / "branch_1.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["stable"] for r in rows] == ["1.0", "", "0.0", "1.0"]
    assert [r["dynamic_factor_mesh1"] for r in rows] == ["1.0", "1.1", "", "1.3"]
    np.testing.assert_array_equal([float(r["lyapunov"]) if r["lyapunov"] else np.nan for r in rows], d)


def test_a_damaged_torus_csv_is_refused(stored, tmp_path):
    import shutil

    from gear_casadi.results import load_branches
    from gear_casadi.storage import DamagedFileError

    _, out, _ = stored
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    text = (copy / "branch_0.csv").read_text().splitlines()
    (copy / "branch_0.csv").write_text("\n".join(text[:-1]) + "\n")
    with pytest.raises(DamagedFileError, match="bytes"):
        load_branches(copy)


def test_the_dynamic_factor_over_the_torus_is_the_largest_mesh_force_over_time():
    """Against the element forces of the periodic equations (``element_force`` at time t) along the motion."""
    import gear_casadi as gc
    from gear_casadi.model.forces import dynamic_factors

    model = gc.load_model(HUNTING)
    system = model.system()
    b = gc.torus_branch(system, start=0.21, stop=0.215, harmonic_set=gc.HarmonicSet.box(3, 3), stability=None)
    factors = b.dynamic_factors(model, system)
    k = len(b) - 1
    w1, w2 = b.base_frequencies[k]
    t = np.linspace(0.0, 3000.0, 100001)  # ~100 mesh periods; the motion fills the torus
    p, v = b.torus(k).state_at(w1 * t, w2 * t)
    along = dynamic_factors(model, system, t, np.vstack([p, v]).T, b.mesh_frequency[k])
    for mesh in ("stage1", "stage2"):
        assert factors[mesh][k] == pytest.approx(along[mesh], rel=2e-3)


@pytest.mark.parametrize("spelling", ["circle:3", "box:0x3", "diamond:3x3", "box3x3", "box:3x", "diamond:"])
def test_a_bad_harmonic_set_is_refused_with_the_spellings(spelling, capsys):
    assert main(["hbm", HUNTING, "--harmonic-set", spelling]) == 2
    err = capsys.readouterr().err
    assert "--harmonic-set" in err and "box:H1xH2" in err and "diamond:H" in err and repr(spelling) in err


@pytest.mark.parametrize("spelling, kind, orders", [("box:4x2", "box", (4, 2)), ("box:3", "box", (3, 3)),
                                                    ("Diamond:5", "diamond", (5, 5))])
def test_the_harmonic_set_spellings(spelling, kind, orders):
    from gear_casadi.cli._common import harmonic_set, harmonic_set_label

    hs = harmonic_set(spelling)
    assert (hs.kind, hs.orders) == (kind, orders)
    assert harmonic_set(harmonic_set_label(hs)) == hs


@pytest.mark.parametrize("flag", [["--harmonics", "12"], ["--period-multiple", "2"], ["--switch"],
                                  ["--stability", "product"], ["--start-on", "ni"],
                                  ["--samples", "64"], ["--no-tori"]])
def test_periodic_only_options_are_refused_on_a_quasi_periodic_model(flag, capsys):
    assert main(["hbm", HUNTING, *flag]) == 2
    err = capsys.readouterr().err
    assert f"error: {flag[0]}" in err and "quasi-periodic" in err


def test_harmonic_set_on_a_periodic_model_without_switch_is_refused(capsys):
    assert main(["hbm", BASELINE, "--harmonic-set", "box:4x4"]) == 2
    assert "--harmonic-set" in capsys.readouterr().err


def test_a_branch_that_ends_short_exits_1_and_says_why(tmp_path, capsys):
    code = main(FAST + ["--max-points", "3", "--out", str(tmp_path)])
    captured = capsys.readouterr()
    assert code == 1
    assert "numerical failure" in captured.err and "ended short (max-points)" in captured.err
    manifest = json.loads((tmp_path / "branch.json").read_text())
    assert manifest["complete"] is True and manifest["success"] is False


def test_text_output_names_the_base_frequencies_and_the_harmonic_set(capsys):
    assert main(FAST) == 0
    out = capsys.readouterr().out
    assert "branch 0: quasi-periodic" in out
    assert "w2 = 0.283582 Lambda" in out  # 19/67
    assert "box of orders 3x3 (49 coefficients per coordinate)" in out


def test_a_torus_that_fails_to_start_is_a_record_and_a_warning(capsys):
    """torus_switches keeps going past a point it cannot start from, and says why."""
    import gear_casadi as gc
    from gear_casadi.cli.tori import torus_switches

    system = gc.load_model(BASELINE).system()
    bad = types.SimpleNamespace(kind="fold", mesh_frequency=2.4, period_multiple=4, multiplier=complex(0.1, 0.99),
                                coefficients=np.zeros((2, 9)))
    outside = types.SimpleNamespace(kind="neimark-sacker", mesh_frequency=9.0, period_multiple=4,
                                    multiplier=complex(0.1, 0.99), coefficients=np.zeros((2, 9)))
    parent = types.SimpleNamespace(neimark_sackers=lambda: (bad, outside))
    args = types.SimpleNamespace(start=2.3, stop=2.5, step=0.02, max_step=0.15, max_points=10, harmonic_set=None,
                                 torus_stability="none")
    tori, switches = torus_switches(system, [parent], args)
    assert tori == []
    assert len(switches) == 1  # the point outside the range is not followed
    (s,) = switches
    assert s["started"] is False and s["branch"] is None and "neimark-sacker" in s["error"]
    assert "warning: no torus started" in capsys.readouterr().err


def test_ctrl_c_keeps_what_was_traced_and_exits_130(tmp_path, child_processes):
    out = tmp_path / "tori"
    argv = ["hbm", HUNTING, "--from", "0.2", "--to", "0.3", "--harmonic-set", "box:3x3", "--out", str(out)]
    code = f"""
        import sys
        from gear_casadi.cli import main
        print("started", flush=True)
        sys.exit(main({argv!r}))
    """
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
    proc = child_processes.start([sys.executable, "-c", textwrap.dedent(code)], stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    assert proc.stdout.readline().strip() == "started"
    time.sleep(5.0)  # the graphs are built and the tori traced; the exponents take seconds per point
    proc.send_signal(signal_int())
    stdout, stderr = child_processes.communicate(proc, timeout=120)
    assert proc.returncode == 130, (proc.returncode, stdout, stderr)
    assert "Traceback" not in stderr and "interrupted" in stderr
    if (out / "branch.json").exists():  # the signal landed after the first torus: it is kept
        from gear_casadi.results import load_branch

        manifest = json.loads((out / "branch.json").read_text())
        assert manifest["complete"] is False
        (rec,) = manifest["branches"]
        b = load_branch(out / rec["file"], rec)
        # interrupted while tracing, or after it while --certify (the default with --out) integrated
        assert len(b) >= 1 and (b.end == "interrupted" or (b.accuracy or {}).get("interrupted"))


def signal_int():
    import signal

    return signal.SIGINT


@pytest.mark.slow
def test_switch_follows_the_torus_born_at_the_baseline_neimark_sacker_point(tmp_path, capsys):
    """The 4T branch's Neimark-Sacker point at Lambda = 2.4008 starts a torus whose rotation number w2/w1 falls
    from the critical multiplier's angle / 2 pi as Lambda decreases."""
    from gear_casadi.periodic.quasi.branch import TorusBranch
    from gear_casadi.results import load_branches

    code = main(["hbm", BASELINE, "--from", "2.15", "--to", "4.0", "--switch", "--torus-stability", "none",
                 "--no-certify", "--json", "--out", str(tmp_path)])
    doc = json.loads(capsys.readouterr().out)
    switches = doc["torus_switches"]
    started = [s for s in switches if s["started"]]
    assert started and all(s["period_multiple"] == 4 for s in switches)
    s = min(started, key=lambda s: abs(s["mesh_frequency"] - 2.4008))
    assert s["mesh_frequency"] == pytest.approx(2.4008, abs=2e-3)
    tb = doc["branches"][s["branch"]]
    assert tb["kind"] == "quasi-periodic" and tb["free_frequency"] is True
    w = np.array(tb["base_frequencies"])
    lam = np.array(tb["mesh_frequency"])
    np.testing.assert_allclose(w[:, 0], lam / 4, rtol=1e-12)
    angle = np.angle(complex(*s["multiplier"]))
    assert w[0, 1] / w[0, 0] == pytest.approx(abs(angle) / (2 * np.pi), abs=0.02)
    assert lam.min() < 2.39  # it runs down from the bifurcation, where integration finds the torus
    assert code == (0 if all(x["success"] for x in switches) else 1)
    loaded = load_branches(tmp_path)
    assert isinstance(loaded[s["branch"]], TorusBranch) and loaded[s["branch"]].free_frequency


def test_models_lists_the_reducer_and_info_gives_its_base_frequencies(capsys):
    assert main(["models", "--json"]) == 0
    names = [m["name"] for m in json.loads(capsys.readouterr().out)]
    assert "two_stage_hunting" in names
    assert main(["info", "two_stage_hunting", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["base_frequencies"] == ["1", "19/67"]
    assert main(["info", BASELINE, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["base_frequencies"] == ["1"]


@pytest.mark.slow
def test_certify_checks_the_tori_against_integration(tmp_path, capsys):
    """--certify on a quasi-periodic model integrates three branch points and stores the differences."""
    from gear_casadi.results import load_branches

    code = main(["hbm", HUNTING, "--from", "0.3", "--to", "0.31", "--harmonic-set", "box:4x4", "--torus-stability",
                 "none", "--certify", "--json", "--out", str(tmp_path)])
    assert code == 0
    acc = json.loads(capsys.readouterr().out)["branches"][0]["accuracy"]
    assert len(acc["points"]) == 3 and acc["periods"] == 2000
    assert acc["rms_error"] < 1e-3 and acc["mean_error"] < 1e-5
    assert load_branches(tmp_path)[0].accuracy["rms_error"] == acc["rms_error"]
