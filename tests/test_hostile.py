"""Property-based hostile inputs: generated model files and command lines, valid and broken.

Whatever comes in, the CLI ends in one of three ways: exit 0 with finite results, exit 2 with
one line naming the file (and the field) and what was expected, or exit 1 with a numerical-
failure message.  Never a traceback, never an "internal error", never inf or NaN in a result.
The examples are derandomised (a fixed seed) and bounded, so the default run is repeatable.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import tomllib
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from gear_casadi.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = int(os.environ.get("GEAR_CASADI_HYPOTHESIS_EXAMPLES", "40"))
SETTINGS = settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def finite(x) -> bool:
    """Every number in a JSON document is finite (null stands for 'not defined')."""
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return True
    if isinstance(x, (int, float)):
        return math.isfinite(x)
    if isinstance(x, dict):
        return all(finite(v) for v in x.values())
    if isinstance(x, list):
        return all(finite(v) for v in x)
    return True


def check_outcome(code: int, out: str, err: str, path: str | None = None, json_out: bool = False) -> None:
    hypothesis.event(f"exit {code}")
    assert "Traceback" not in err and "internal error" not in err, err
    assert code in (0, 1, 2), (code, err)
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), err
        if path is not None:
            assert path in lines[0], lines[0]
        # what was expected, in one of the forms the messages use (an example set drawn by another
        # Hypothesis version reaches other messages: "--period-multiple 3: ... give --start-state")
        said = ("expected", "must be", "usage", "invalid", "give ")
        assert any(w in lines[0] for w in said), lines[0]
    elif code == 1 and json_out and out.strip():
        # --json: the failure is said in the document (success false, with its message)
        doc = json.loads(out)
        assert doc["success"] is False and doc["message"], out
        assert finite(doc), out
    elif code == 1:
        assert "numerical failure" in err or "did not" in err or "failed" in err, err
    elif json_out:
        assert finite(json.loads(out)), out


# ---------------------------------------------------------------------------
# Model files
# ---------------------------------------------------------------------------

HOSTILE_NUMBERS = st.sampled_from([0, -1, -1e-300, 5e-324, 1e-300, 1e308, 1.7e308, 2, 0.5, 1e6, 1e-6, 3, 100])
HOSTILE_VALUES = st.one_of(
    HOSTILE_NUMBERS, st.booleans(), st.text(max_size=8), st.just([]), st.just([[1e308, 0.0]]),
    st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), max_size=3), st.just({"x": 1}),
)


@st.composite
def chain_trains(draw):
    """A valid topology document: a chain of 2-4 shafts, meshes (and sometimes a coupling), loaded."""
    n = draw(st.integers(2, 4))
    module = draw(st.sampled_from([0.001, 0.002, 0.003]))
    shafts = [{"name": f"s{i}", "inertia": draw(st.sampled_from([0.0, 0.001, 0.01]))} for i in range(n)]
    shafts[0]["torque"] = draw(st.sampled_from([10.0, 100.0, 500.0]))
    gears, meshes = [], []
    for i in range(n - 1):
        # mostly round tooth counts (short common periods), sometimes hunting-tooth ones
        za = draw(st.one_of(st.sampled_from([20, 24, 30, 40]), st.integers(12, 60)))
        zb = draw(st.one_of(st.sampled_from([20, 30, 40, 60, 80]), st.integers(12, 90)))
        gears += [{"name": f"a{i}", "shaft": f"s{i}", "teeth": za, "base_radius": module * za,
                   "inertia": draw(st.sampled_from([0.001, 0.005, 0.02]))},
                  {"name": f"b{i}", "shaft": f"s{i + 1}", "teeth": zb, "base_radius": module * zb,
                   "inertia": draw(st.sampled_from([0.002, 0.01, 0.05]))}]
        mesh = {"name": f"m{i}", "gears": [f"a{i}", f"b{i}"], "mean_stiffness": draw(st.sampled_from([2e8, 5e8])),
                "half_backlash": draw(st.sampled_from([0.0, 20e-6, 30e-6])),
                "stiffness_harmonics": [[draw(st.sampled_from([0.0, 0.1, 0.3])), 0.0]]}
        mesh["damping_ratio" if draw(st.booleans()) else "damping"] = draw(st.sampled_from([0.02, 0.05, 2000.0]))
        meshes.append(mesh)
    doc = {"model": {"name": "generated"}, "shaft": shafts, "gear": gears, "mesh": meshes,
           "load": {"balance": f"s{n - 1}"}, "scales": {"length": 30e-6}}
    return doc


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if not (isinstance(v, float) and math.isinf(v)) else ("inf" if v > 0 else "-inf")
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(doc: dict) -> str:
    out = []
    for table, body in doc.items():
        if isinstance(body, list) and all(isinstance(r, dict) for r in body):
            for row in body:
                out.append(f"[[{table}]]")
                out += [f"{k} = {toml_value(v)}" for k, v in row.items()]
                out.append("")
        elif isinstance(body, dict):
            out.append(f"[{table}]")
            out += [f"{k} = {toml_value(v)}" for k, v in body.items()]
            out.append("")
        else:
            out.insert(0, f"{table} = {toml_value(body)}")
    return "\n".join(out) + "\n"


@st.composite
def broken(draw, base):
    """``base`` with one field replaced, removed or added: the mutations a user could make."""
    doc = json.loads(json.dumps(base))
    tables = [t for t in doc if t != "model"]
    table = draw(st.sampled_from(tables))
    body = doc[table]
    row = draw(st.sampled_from(body)) if isinstance(body, list) else body
    action = draw(st.sampled_from(["replace", "remove", "add"]))
    key = draw(st.sampled_from(sorted(row))) if row else "x"
    if action == "replace":
        row[key] = draw(HOSTILE_VALUES)
    elif action == "remove":
        row.pop(key, None)
    else:
        row[draw(st.sampled_from(["stifness", "inertia", "teeth", "name", "fixed", "phase"]))] = draw(HOSTILE_VALUES)
    return doc


@SETTINGS
@given(chain_trains())
def test_generated_trains_load_and_report_finite_numbers(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("m") / "train.toml"
    path.write_text(to_toml(doc))
    code, out, err = run(["info", str(path), "--json"])
    check_outcome(code, out, err, str(path), json_out=True)
    if code == 2:  # a valid train, unless its tooth counts make the common period too long
        assert "expected terms up to 64" in err or "common period" in err, err
        return
    assert code == 0, err
    data = json.loads(out)
    assert data["dof"] == len(doc["mesh"]) and all(w > 0 for w in data["natural_frequencies"])


BASE_TRAIN = tomllib.loads((ROOT / "models" / "three_mesh_chain.toml").read_text())
BASE_TABLE1 = tomllib.loads((ROOT / "models" / "al_shyyab_2005.toml").read_text())


@SETTINGS
@given(st.one_of(broken(BASE_TRAIN), broken(BASE_TABLE1)))
def test_broken_model_files_give_one_clear_line(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("m") / "broken.toml"
    try:
        path.write_text(to_toml(doc))
    except TypeError:
        return
    code, out, err = run(["info", str(path), "--json"])
    check_outcome(code, out, err, str(path), json_out=True)


BASE_STAGE = tomllib.loads((ROOT / "models" / "planetary_3p.toml").read_text())


@st.composite
def broken_stage(draw):
    """planetary_3p with one key of the stage or of one of its inline tables replaced, removed or added."""
    doc = json.loads(json.dumps(BASE_STAGE))
    stage = doc["planetary"][0]
    key = draw(st.sampled_from(sorted(stage)))
    target = stage[key] if isinstance(stage[key], dict) and draw(st.booleans()) else stage
    action = draw(st.sampled_from(["replace", "remove", "add"]))
    name = draw(st.sampled_from(sorted(target))) if target is stage[key] or target is stage else "x"
    name = key if target is stage else name
    if action == "replace":
        target[name] = draw(st.one_of(HOSTILE_VALUES, st.just([0.0, 90.0, 180.0]), st.just({"shaft": "input"})))
    elif action == "remove":
        target.pop(name, None)
    else:
        target[draw(st.sampled_from(["angles", "count", "teeth", "mass", "phase", "sun_ring_phase", "shaft"]))] = \
            draw(st.one_of(HOSTILE_VALUES, st.just([0.0, 120.0, 240.0])))
    return doc


@SETTINGS
@given(broken_stage())
def test_broken_planetary_stages_give_one_clear_line(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("m") / "stage.toml"
    try:
        path.write_text(to_toml(doc))
    except TypeError:
        return
    code, out, err = run(["info", str(path), "--json"])
    check_outcome(code, out, err, str(path), json_out=True)


# ---------------------------------------------------------------------------
# Command lines
# ---------------------------------------------------------------------------

HOSTILE_TEXT = st.sampled_from(["0", "-1", "1e308", "nan", "inf", "1e-30", "abc", "", "2000000000", "1/2"])


def option(*valid: str):
    """Half the time a sensible value, half the time a hostile one."""
    return st.one_of(st.sampled_from(valid), HOSTILE_TEXT)


@st.composite
def simulate_lines(draw):
    argv = ["simulate", "gear_pair", "--json", "--mesh-frequency", draw(st.sampled_from(["0.3", "1.2", "2.5"]))]
    options = {"--periods": option("8", "16", "24"), "--transient": option("0", "16", "40"),
               "--rtol": option("1e-6", "1e-8", "1e-10"), "--atol": option("1e-8", "1e-10"),
               "--samples-per-period": option("8", "32", "64"), "--max-period": option("1", "4", "16"),
               "--mesh-frequency": option("0.5", "0.9", "1.8", "3.6"),
               "--initial": st.sampled_from(["0,0", "1,0", "2,-1", "x,y", "1e308,0", "nan,0", "1,2,3"])}
    for flag in draw(st.lists(st.sampled_from(sorted(options)), max_size=2, unique=True)):
        argv += [flag, draw(options[flag])]
    if "--periods" not in argv:  # keep the valid runs short
        argv += ["--periods", "8"]
    if "--transient" not in argv:
        argv += ["--transient", "40"]
    return argv


@st.composite
def hbm_lines(draw):
    argv = ["hbm", "gear_pair", "--json", "--harmonics", draw(st.sampled_from(["4", "6"])), "--from", "2.0",
            "--to", "1.6"]
    options = {"--harmonics": option("3", "5", "8"), "--from": option("2.2", "1.8", "0.6"),
               "--to": option("1.5", "2.4", "0.9"),
               "--period-multiple": st.sampled_from(["1", "2", "3", "1024", "0", "-2"]),
               "--max-period-multiple": option("1", "2", "4"), "--step": option("0.01", "0.05"),
               "--max-points": option("5", "20", "200")}
    for flag in draw(st.lists(st.sampled_from(sorted(options)), max_size=2, unique=True)):
        argv += [flag, draw(options[flag])]
    return argv


@SETTINGS
@given(simulate_lines())
def test_simulate_command_lines(argv):
    code, out, err = run(argv)
    check_outcome(code, out, err, json_out=True)


@settings(SETTINGS, max_examples=max(10, EXAMPLES // 2))
@given(hbm_lines())
def test_hbm_command_lines(argv):
    code, out, err = run(argv)
    check_outcome(code, out, err, json_out=True)
