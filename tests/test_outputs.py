"""Nothing lost: output paths checked up front, writes atomic, kill -9 and damaged files survived.

For each writer -- ``bifurcation`` (sweep.json + NPZ records), ``study`` (study.json +
value_NNN/branch_K.csv + branch.json) and ``hbm`` (branch_K.csv + branch.json) -- a real
SIGKILL in the middle of a run, truncated and random-bytes records, a half-written manifest,
and the ``--out``/``--plot`` checks that must fail at once with exit status 2 and one line.
The jobs are tiny (few harmonics, short ranges, few periods); see docs/reliability.md.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from gear_casadi.cli import main  # noqa: E402
from gear_casadi.results import load_branch  # noqa: E402
from gear_casadi.storage import DamagedFileError, atomic_path, atomic_write_bytes  # noqa: E402
from gear_casadi.studies.study import load_study  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODEL = str(ROOT / "models" / "al_shyyab_2005.toml")

SWEEP = ["bifurcation", MODEL, "--from", "3.85", "--to", "3.65", "--step", "-0.05", "--transient", "300",
         "--record", "16", "--start", "1,1,0,0", "--json"]
STUDY = ["study", MODEL, "--parameter", "input_torque", "--values", "50,150", "--harmonics", "4", "--from", "4.5",
         "--to", "3.5", "--switch", "--max-period-multiple", "2", "--max-step", "0.2", "--executor", "serial",
         "--json"]
HBM = ["hbm", MODEL, "--from", "4.2", "--to", "3.6", "--harmonics", "4", "--switch", "--max-period-multiple", "2"]


def cli(capsys, argv):
    """Run the CLI in this process: (status, stdout, stderr)."""
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def warnings_in(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("warning:")]


def truncate(path: Path, keep: int) -> None:
    path.write_bytes(path.read_bytes()[:keep])


def random_bytes(path: Path, seed: int = 0) -> None:
    path.write_bytes(np.random.default_rng(seed).bytes(max(64, path.stat().st_size)))


# ---------------------------------------------------------------------------
# killing a real process

def start(children, argv) -> subprocess.Popen:
    env = {**os.environ, "MPLBACKEND": "Agg", "OPENBLAS_NUM_THREADS": "1"}
    return children.start([sys.executable, "-m", "gear_casadi", *map(str, argv)], cwd=ROOT, env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def kill_when(children, proc: subprocess.Popen, ready, timeout: float = 60.0) -> None:
    """SIGKILL ``proc`` as soon as ``ready()`` holds; fail if it ended first (the job is too small)."""
    t0 = time.monotonic()
    while not ready():
        if proc.poll() is not None:
            pytest.fail(f"the job ended (status {proc.returncode}) before the kill: {proc.stderr.read().decode()}")
        if time.monotonic() - t0 > timeout:
            children.kill(proc)
            pytest.fail("the first record never appeared")
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    children.communicate(proc, timeout=30)
    assert proc.returncode == -signal.SIGKILL, f"not killed in the middle of the run (status {proc.returncode})"


def same_sweep(a: dict, b: dict) -> None:
    for key in ("mesh_frequency", "period_multiple", "lyapunov", "mismatch", "poincare", "final_state"):
        assert a[key] == b[key], key
    assert a["complete"] and b["complete"]


def same_study(a: dict, b: dict) -> None:
    assert a["values"] == b["values"] and a["success"] == b["success"]
    for ra, rb in zip(a["responses"], b["responses"]):
        strip = lambda r: {k: v for k, v in r.items() if k not in ("elapsed_seconds", "resumed")}  # noqa: E731
        assert strip(ra) == strip(rb)


# ---------------------------------------------------------------------------
# 1. output paths are checked before any computing

TRIPWIRES = {  # what each subcommand computes: replaced so that reaching it fails the test
    "hbm": ("gear_casadi.periodic.analysis", "frequency_response"),
    "bifurcation": ("gear_casadi.cli.bifurcation", "sweep"),
    "study": ("gear_casadi.studies.study", "run_study"),
    "simulate": ("gear_casadi.cli.simulate", "simulate"),
    "figure": ("gear_casadi.paper", "figure"),
    "codegen": ("gear_casadi.codegen", "generate_code"),
}
COMMANDS = {
    "hbm": ["hbm", MODEL],
    "bifurcation": ["bifurcation", MODEL, "--from", "3", "--to", "2", "--step", "0.1"],
    "study": ["study", MODEL, "--parameter", "zeta", "--values", "0.1"],
    "simulate": ["simulate", MODEL, "--mesh-frequency", "3.8"],
    "figure": ["figure", "3"],
    "codegen": ["codegen", MODEL],
}


@pytest.fixture
def tripwire(monkeypatch):
    import importlib

    def arm(command):
        module, name = TRIPWIRES[command]

        def computed(*args, **kwargs):
            raise AssertionError(f"{command} started computing before checking its output paths")

        monkeypatch.setattr(importlib.import_module(module), name, computed)

    return arm


def check_refused(capsys, argv, option, path, expected_words):
    t0 = time.perf_counter()
    status, out, err = cli(capsys, argv)
    seconds = time.perf_counter() - t0
    lines = err.strip().splitlines()
    assert status == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {option}: "), lines[0]
    assert str(path) in lines[0] and "expected" in lines[0]
    for word in expected_words:
        assert word in lines[0], lines[0]
    assert seconds < 5.0  # it never got to the computation (the tripwire would have fired anyway)
    assert out == ""


@pytest.mark.parametrize("command", ["hbm", "bifurcation", "study", "figure", "codegen"])
def test_out_naming_an_existing_file_fails_at_once(command, tmp_path, capsys, tripwire):
    tripwire(command)
    existing = tmp_path / "results.txt"
    existing.write_text("keep me")
    check_refused(capsys, [*COMMANDS[command], "--out", existing], "--out", existing, ["existing file"])
    assert existing.read_text() == "keep me" and sorted(os.listdir(tmp_path)) == ["results.txt"]


@pytest.mark.parametrize("command", ["hbm", "bifurcation", "study", "figure", "codegen"])
def test_out_that_cannot_be_created_fails_at_once(command, tmp_path, capsys, tripwire):
    tripwire(command)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    check_refused(capsys, [*COMMANDS[command], "--out", blocker / "sub"], "--out", blocker / "sub",
                  ["is a file", "can be created"])
    # /proc admits no new files even for root (tests run as root: permission bits prove nothing)
    check_refused(capsys, [*COMMANDS[command], "--out", "/proc/gear_casadi_out"], "--out", "/proc",
                  ["no file can be created"])
    assert sorted(os.listdir(tmp_path)) == ["a_file"]


def test_out_in_a_read_only_folder_fails_at_once(tmp_path, capsys, tripwire, monkeypatch):
    import gear_casadi.cli._common as common

    def read_only(*args, **kwargs):  # what mkstemp raises in a read-only folder
        raise PermissionError(13, "Permission denied")

    tripwire("hbm")
    monkeypatch.setattr(common.tempfile, "mkstemp", read_only)
    check_refused(capsys, [*COMMANDS["hbm"], "--out", tmp_path / "new"], "--out", tmp_path / "new",
                  ["Permission denied"])
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("command", ["hbm", "bifurcation", "study", "simulate"])
def test_plot_that_cannot_be_written_fails_at_once(command, tmp_path, capsys, tripwire):
    tripwire(command)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    check_refused(capsys, [*COMMANDS[command], "--plot", blocker / "fig.png"], "--plot", blocker / "fig.png",
                  ["is a file"])
    check_refused(capsys, [*COMMANDS[command], "--plot", tmp_path], "--plot", tmp_path, ["is a directory"])
    check_refused(capsys, [*COMMANDS[command], "--plot", "/proc/fig.png"], "--plot", "/proc/fig.png",
                  ["no file can be created"])
    assert sorted(os.listdir(tmp_path)) == ["a_file"]


@pytest.mark.parametrize("command, manifest", [("bifurcation", "sweep.json"), ("study", "study.json")])
def test_a_used_folder_is_refused_without_resume(command, manifest, tmp_path, capsys, tripwire):
    tripwire(command)
    (tmp_path / manifest).write_text('{"format": "half-wri')  # even a damaged one: the folder is in use
    check_refused(capsys, [*COMMANDS[command], "--out", tmp_path], "--out", tmp_path, [manifest, "--resume"])


def test_good_output_paths_leave_no_probe_behind(tmp_path, capsys, tripwire):
    tripwire("hbm")
    status, _, err = cli(capsys, [*COMMANDS["hbm"], "--out", tmp_path / "a" / "b", "--plot", tmp_path / "f.png"])
    assert status == 1 and "started computing" in err  # passed the checks, reached the computation
    assert os.listdir(tmp_path) == []  # nothing created by the checks, no probe file left


def test_atomic_writes_leave_the_old_file_or_the_new_one(tmp_path):
    target = tmp_path / "f.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("killed mid-write")
    assert target.read_bytes() == b"old" and os.listdir(tmp_path) == ["f.bin"]
    digest = atomic_write_bytes(target, b"new contents")
    assert target.read_bytes() == b"new contents" and os.listdir(tmp_path) == ["f.bin"]
    assert digest["bytes"] == 12 and len(digest["sha256"]) == 64


# ---------------------------------------------------------------------------
# 2, 3. bifurcation: sweep.json + records/NNNNNN.npz

@pytest.fixture(scope="module")
def sweep_reference(tmp_path_factory):
    """An undamaged sweep: its directory and its JSON output."""
    out = tmp_path_factory.mktemp("sweep") / "ref"
    assert main([*SWEEP, "--out", str(out)]) == 0
    return out


def resume_damaged_sweep(capsys, sweep_reference, tmp_path, damage):
    out = tmp_path / "sweep"
    shutil.copytree(sweep_reference, out)
    capsys.readouterr()
    status, reference, _ = cli(capsys, [*SWEEP, "--out", out, "--resume"])
    assert status == 0
    damage(out)
    # what a kill in the middle of a write leaves: hidden temporaries, removed by the next run
    leftovers = [out / ".sweep.json.4242.0123abcd.tmp", out / "records" / ".000004.npz.4242.0123abcd.tmp"]
    for p in leftovers:
        p.write_bytes(b"half a file")
    status, resumed, err = cli(capsys, [*SWEEP, "--out", out, "--resume"])
    assert status == 0, err
    assert "pickle" not in err and "internal error" not in err
    same_sweep(json.loads(reference), json.loads(resumed))
    assert not any(p.exists() for p in leftovers)
    return err


@pytest.mark.parametrize("damage", ["truncated", "random bytes", "random bytes, no index", "emptied"])
def test_sweep_resume_recomputes_a_damaged_record(damage, sweep_reference, tmp_path, capsys):
    def spoil(out):
        record = out / "records" / "000002.npz"
        if damage == "truncated":
            truncate(record, record.stat().st_size // 2)
        elif damage == "emptied":
            truncate(record, 0)
        else:
            random_bytes(record)
        if damage.endswith("no index"):  # as a sweep written before the index: checked by its contents
            (out / "records" / "index.jsonl").unlink()

    err = resume_damaged_sweep(capsys, sweep_reference, tmp_path, spoil)
    lines = warnings_in(err)
    assert len(lines) == 1, err
    assert "000002.npz" in lines[0] and "recomputing" in lines[0]


def test_sweep_resume_after_a_half_written_sweep_json_starts_afresh(sweep_reference, tmp_path, capsys):
    err = resume_damaged_sweep(capsys, sweep_reference, tmp_path,
                               lambda out: truncate(out / "sweep.json", (out / "sweep.json").stat().st_size // 2))
    lines = warnings_in(err)
    assert len(lines) == 1 and "sweep.json" in lines[0] and "afresh" in lines[0], err


def test_sweep_killed_mid_run_resumes_to_the_uninterrupted_result(tmp_path, capsys, child_processes):
    job = [*SWEEP[:2], "--from", "3.85", "--to", "3.6", "--step", "-0.05", "--transient", "4000",
           "--record", "16", "--start", "1,1,0,0", "--json"]
    out = tmp_path / "killed"
    proc = start(child_processes, [*job, "--out", out])
    kill_when(child_processes, proc, lambda: (out / "records" / "000000.npz").exists())
    records = sorted((out / "records").glob("[0-9]*.npz"))
    assert 1 <= len(records) < 6
    from gear_casadi.ni.sweep import load_sweep

    partial = load_sweep(out)  # every finished step readable, checksums and all
    assert not partial.complete and len(partial.mesh_frequency) == len(records)
    assert warnings_in(capsys.readouterr().err) == []
    status, resumed, err = cli(capsys, [*job, "--out", out, "--resume"])
    assert status == 0 and warnings_in(err) == [], err
    status, whole, _ = cli(capsys, [*job, "--out", tmp_path / "whole"])
    assert status == 0
    same_sweep(json.loads(whole), json.loads(resumed))


# ---------------------------------------------------------------------------
# 2, 3. study: study.json + value_NNN/branch_K.csv + value_NNN/branch.json

@pytest.fixture(scope="module")
def study_reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "ref"
    assert main([*STUDY, "--out", str(out)]) == 0
    return out


def resume_damaged_study(capsys, study_reference, tmp_path, damage, expected_warnings=1):
    out = tmp_path / "study"
    shutil.copytree(study_reference, out)
    capsys.readouterr()
    status, reference, _ = cli(capsys, [*STUDY, "--out", out, "--resume"])
    assert status == 0 and json.loads(reference)["responses"][0]["resumed"]
    damage(out)
    leftover = out / ".study.json.4242.0123abcd.tmp"
    leftover.write_bytes(b"half a file")
    status, resumed, err = cli(capsys, [*STUDY, "--out", out, "--resume"])
    assert status == 0, err
    assert "internal error" not in err and not leftover.exists()
    lines = warnings_in(err)
    assert len(lines) == expected_warnings, err
    same_study(json.loads(reference), json.loads(resumed))
    # what was recomputed is on disk again, and reads back whole
    back = load_study(out)
    assert back.complete and warnings_in(capsys.readouterr().err) == []
    return lines


def cut_to_rows(path: Path, rows: int) -> None:
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[:1 + rows]))


@pytest.mark.parametrize("damage", ["csv cut to 3 rows", "csv random bytes", "branch.json truncated",
                                    "branch.json random bytes", "branch.json deleted"])
def test_study_resume_recomputes_a_damaged_value(damage, study_reference, tmp_path, capsys):
    def spoil(out):
        d = out / "value_000"
        if damage == "csv cut to 3 rows":
            cut_to_rows(d / "branch_1.csv", 3)
        elif damage == "csv random bytes":
            random_bytes(d / "branch_0.csv")
        elif damage == "branch.json truncated":
            truncate(d / "branch.json", 300)
        elif damage == "branch.json random bytes":
            random_bytes(d / "branch.json")
        else:
            (d / "branch.json").unlink()

    lines = resume_damaged_study(capsys, study_reference, tmp_path, spoil)
    assert "value_000" in lines[0] and "recomputing" in lines[0] and "T1 = 50" in lines[0]


def test_study_written_before_checksums_is_still_checked(study_reference, tmp_path, capsys):
    def old_format_then_cut(out):
        # strip what this release adds (checksums, sizes, point counts), as in an older study
        study = json.loads((out / "study.json").read_text())
        for r in study["done"]:
            r.pop("branch_json")
        (out / "study.json").write_text(json.dumps(study))
        for d in ("value_000", "value_001"):
            meta = json.loads((out / d / "branch.json").read_text())
            for r in meta["branches"]:
                for k in ("bytes", "sha256", "points"):
                    r.pop(k)
            (out / d / "branch.json").write_text(json.dumps(meta))
        cut_to_rows(out / "value_001" / "branch_0.csv", 3)  # a 3-point branch must not pass as finished

    lines = resume_damaged_study(capsys, study_reference, tmp_path, old_format_then_cut)
    assert "value_001/branch_0.csv" in lines[0] and "3 rows" in lines[0]


def test_study_resume_after_a_half_written_study_json_starts_afresh(study_reference, tmp_path, capsys):
    lines = resume_damaged_study(
        capsys, study_reference, tmp_path,
        lambda out: truncate(out / "study.json", (out / "study.json").stat().st_size // 2))
    assert "study.json" in lines[0] and "afresh" in lines[0]


def test_study_killed_mid_run_resumes_to_the_uninterrupted_result(tmp_path, capsys, child_processes):
    job = [*STUDY[:5], "50,100,150,200", *STUDY[6:]]
    out = tmp_path / "killed"

    def first_value_done():
        try:
            return len(json.loads((out / "study.json").read_text())["done"]) >= 1
        except (OSError, ValueError):  # not written yet (never half-written: it is renamed into place)
            return False

    proc = start(child_processes, [*job, "--out", out])
    kill_when(child_processes, proc, first_value_done)
    partial = load_study(out)  # what is on disk reads back, every listed value verified
    assert 1 <= sum(r is not None for r in partial.responses) < 4
    assert warnings_in(capsys.readouterr().err) == []
    status, resumed, err = cli(capsys, [*job, "--out", out, "--resume"])
    assert status == 0 and warnings_in(err) == [], err
    status, whole, _ = cli(capsys, [*job, "--out", tmp_path / "whole"])
    assert status == 0
    same_study(json.loads(whole), json.loads(resumed))


# ---------------------------------------------------------------------------
# 2, 3. hbm: branch_K.csv + branch.json

def listed(out: Path) -> list[tuple[str, str, int]]:
    meta = json.loads((out / "branch.json").read_text())
    return [(r["file"], r["sha256"], r["points"]) for r in meta["branches"]]


def test_hbm_rerun_with_fewer_branches_leaves_no_stale_file(tmp_path, capsys):
    out = tmp_path / "hb"
    assert cli(capsys, [*HBM, "--out", out])[0] == 0
    assert len(listed(out)) >= 2
    (out / "notes.txt").write_text("mine")  # not an hbm file: left alone
    (out / ".branch_1.csv.4242.0123abcd.tmp").write_text("half")  # a kill mid-write left it
    status, _, err = cli(capsys, [*HBM[:-3], "--out", out])  # without --switch: one branch
    assert status == 0, err
    assert [f for f, _, _ in listed(out)] == ["branch_0.csv"]
    assert sorted(os.listdir(out)) == ["branch.json", "branch_0.csv", "notes.txt"]
    assert json.loads((out / "branch.json").read_text())["complete"] is True


def test_hbm_killed_mid_run_keeps_every_finished_branch(tmp_path, capsys, child_processes):
    job = ["hbm", MODEL, "--from", "4.5", "--to", "2.0", "--harmonics", "6", "--switch", "--max-period-multiple", "4"]
    out = tmp_path / "killed"
    proc = start(child_processes, [*job, "--out", out])
    kill_when(child_processes, proc, lambda: (out / "branch.json").exists())
    meta = json.loads((out / "branch.json").read_text())
    assert meta["complete"] is False and len(meta["branches"]) >= 1
    for rec in meta["branches"]:
        branch = load_branch(out / rec["file"], rec)  # checked: size, SHA-256, rows
        assert len(branch) == rec["points"] >= 2
    # at most the branch being listed when the kill came lies there unlisted
    on_disk = sorted(p.name for p in out.glob("branch_*.csv"))
    assert on_disk[:len(meta["branches"])] == [r["file"] for r in meta["branches"]]
    assert len(on_disk) <= len(meta["branches"]) + 1
    status, _, err = cli(capsys, [*job, "--out", out])  # a rerun into the same folder
    assert status == 0, err
    status, _, err = cli(capsys, [*job, "--out", tmp_path / "whole"])
    assert status == 0, err
    assert listed(out) == listed(tmp_path / "whole") and len(listed(out)) > len(meta["branches"])
    assert sorted(os.listdir(out)) == sorted(os.listdir(tmp_path / "whole"))


@pytest.fixture(scope="module")
def hbm_reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("hbm") / "ref"
    assert main([*HBM, "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("damage", ["truncated", "random bytes", "cut to 3 rows"])
def test_a_damaged_hbm_branch_is_named_not_read(damage, hbm_reference, tmp_path, capsys):
    out = tmp_path / "hb"
    shutil.copytree(hbm_reference, out)
    meta = json.loads((out / "branch.json").read_text())
    two = next(r for r in meta["branches"] if r["period_multiple"] == 2)
    csv = out / two["file"]
    {"truncated": lambda: truncate(csv, csv.stat().st_size - 100), "random bytes": lambda: random_bytes(csv),
     "cut to 3 rows": lambda: cut_to_rows(csv, 3)}[damage]()
    with pytest.raises(DamagedFileError, match=two["file"]):
        load_branch(csv, two)
    status, _, err = cli(capsys, ["bifurcation", MODEL, "--from", "3.8", "--to", "3.75", "--step", "0.05",
                                  "--start-on-branch", csv])
    assert status == 2 and len(err.strip().splitlines()) == 1 and two["file"] in err, err


def test_a_half_written_hbm_manifest_is_an_error_or_replaced(hbm_reference, tmp_path, capsys):
    out = tmp_path / "hb"
    shutil.copytree(hbm_reference, out)
    truncate(out / "branch.json", 500)
    status, _, err = cli(capsys, ["bifurcation", MODEL, "--from", "3.8", "--to", "3.75", "--step", "0.05",
                                  "--start-on-branch", out / "branch_1.csv"])
    assert status == 2 and len(err.strip().splitlines()) == 1 and "branch.json" in err, err
    status, _, err = cli(capsys, [*HBM, "--out", out])  # a rerun writes a whole new manifest
    assert status == 0, err
    assert listed(out) == listed(hbm_reference)
