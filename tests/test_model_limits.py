"""Hostile but plausible model files: each is refused with one line naming the file and field, never loaded."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from gear_casadi import ModelFileError, load_model, parse_model
from gear_casadi.cli import main
from gear_casadi.model.modelfile import MAX_MODEL_FILE_BYTES
from gear_casadi.model.validation import MAX_HARMONICS, stiffness_minimum

ROOT = Path(__file__).resolve().parents[1]
BASELINE = tomllib.loads((ROOT / "models" / "al_shyyab_2005.toml").read_text())
TOPOLOGY = tomllib.loads((ROOT / "models" / "al_shyyab_2005_topology.toml").read_text())


def one_line_error(capsys, argv, fragments):
    assert main(argv) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    for f in fragments:
        assert f in lines[0], lines[0]
    return lines[0]


def test_only_regular_files_are_read(capsys):
    one_line_error(capsys, ["info", "/dev/zero"], ["/dev/zero: is not a regular file", "expected"])


def test_file_size_is_limited_before_reading(tmp_path, capsys):
    path = tmp_path / "big.toml"
    path.write_bytes(b"# " + b"x" * MAX_MODEL_FILE_BYTES + b"\n")
    one_line_error(capsys, ["info", str(path)], [str(path), f"at most {MAX_MODEL_FILE_BYTES} bytes"])


@pytest.mark.parametrize("depth", [9, 100_000])
def test_nesting_depth_is_limited(tmp_path, capsys, depth):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * depth + "]" * depth + "\n")
    one_line_error(capsys, ["info", str(path)], [str(path), "nests arrays or tables", "expected"])


def test_harmonic_count_is_limited(capsys, tmp_path):
    doc = copy.deepcopy(BASELINE)
    doc["meshes"]["stiffness_harmonics"] = [[[0.0, 0.0]] * 20_000, [[0.3, 0.0]]]
    with pytest.raises(ModelFileError, match=f"at most {MAX_HARMONICS} harmonics.*got 20000") as exc:
        parse_model(doc, source="m.toml")
    assert exc.value.field == "meshes.stiffness_harmonics"
    top = copy.deepcopy(TOPOLOGY)
    top["mesh"][0]["stiffness_harmonics"] = [[0.0, 0.0]] * (MAX_HARMONICS + 1)
    with pytest.raises(ModelFileError, match="at most"):
        parse_model(top, source="t.toml")


def test_stiffness_whose_minimum_falls_between_samples_is_refused():
    # kappa = 1 + 1.00001 cos(t - phi), phi half a sample step: every sample of a 64-point grid
    # is > 0 (the nearest is 1 - 1.00001 cos(pi/64) = 0.0012), the true minimum is -1e-5.
    phi = math.pi / 64
    kappa = [[1.00001 * math.cos(phi), 1.00001 * math.sin(phi)]]
    theta = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    assert np.min(1 + kappa[0][0] * np.cos(theta) + kappa[0][1] * np.sin(theta)) > 1e-3
    assert stiffness_minimum(kappa)[1] is False
    for doc, field in ((BASELINE, "meshes.stiffness_harmonics"), (TOPOLOGY, "mesh.p1.stiffness_harmonics")):
        d = copy.deepcopy(doc)
        if "meshes" in d:
            d["meshes"]["stiffness_harmonics"] = [kappa, [[0.3, 0.0]]]
        else:
            d["mesh"][0]["stiffness_harmonics"] = kappa
        with pytest.raises(ModelFileError, match="positive") as exc:
            parse_model(d, source="m.toml")
        assert exc.value.field == field
    # and a stiffness that stays positive with sum |A_h| >= 1 is proved, not refused
    assert stiffness_minimum([[0.7, 0.0], [0.0, 0.35]]) [1] is True


@pytest.mark.parametrize("table,key,value,field", [
    ("scales", "length", 5e-324, "load.input_torque"),            # f and b overflow
    ("meshes", "transmission_error_harmonics", [[[1e308, 0.0]], []], "meshes.transmission_error_harmonics"),
    ("load", "input_torque", 1e308, "load.input_torque"),          # static forces overflow
    ("gears", "inertia", [1e-300, 0.0046, 0.0375, 0.0023], "meshes.mean_stiffness"),
    ("gears", "inertia", [1e300, 1e300, 1e300, 1e300], "meshes.damping"),
    ("gears", "base_radius", [1e-300, 0.05, 0.10, 0.05], "load.input_torque"),
    ("scales", "frequency", 1e-300, "meshes.mean_stiffness"),
    ("scales", "frequency", 1e12, "scales.frequency"),             # natural frequencies ~ 1e-8 omega_c
    ("scales", "frequency", 1e300, "meshes.damping"),               # omega_c^2 overflows a Python float
])
def test_derived_quantities_are_validated(table, key, value, field):
    doc = copy.deepcopy(BASELINE)
    doc[table][key] = value
    with pytest.raises(ModelFileError, match="expected") as exc:
        parse_model(doc, source="m.toml")
    assert exc.value.field == field
    assert "scales" in str(exc.value) or "omega_c" in str(exc.value)


@pytest.mark.parametrize("path,value", [
    (("scales", "length"), 5e-324),
    (("shaft", 0, "torque"), 1e308),
    (("gear", 0, "inertia"), 1e-300),
    (("scales", "frequency"), 1e-300),
])
def test_derived_quantities_of_a_topology_are_validated(path, value):
    doc = copy.deepcopy(TOPOLOGY)
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    with pytest.raises(ModelFileError, match="expected"):
        parse_model(doc, source="t.toml")


def test_a_valid_model_still_loads_after_every_check():
    m = load_model(ROOT / "models" / "al_shyyab_2005.toml")
    assert np.all(np.isfinite(m.system_parameters.stiffness_matrix))


@pytest.mark.parametrize("name", ["evil\nname", "red \x1b[31m", "nul\x00", "bidi\u202e"])
def test_model_names_with_control_characters_are_refused(name, capsys, tmp_path):
    doc = copy.deepcopy(BASELINE)
    doc["model"]["name"] = name
    with pytest.raises(ModelFileError, match="control character") as exc:
        parse_model(doc, source="m.toml")
    assert exc.value.field == "model.name"
    # and what the terminal shows is escaped, on one line
    path = tmp_path / "evil.toml"
    import json

    path.write_text("[model]\nname = " + json.dumps(name) + "\n" +
                    (ROOT / "models" / "gear_pair.toml").read_text().split("[[shaft]]", 1)[1].join(["[[shaft]]", ""]))
    line = one_line_error(capsys, ["info", str(path)], ["model.name", "control character"])
    assert "\x1b" not in line and "\x00" not in line


def test_a_description_may_span_lines():
    doc = copy.deepcopy(BASELINE)
    doc["model"]["description"] = "first line\nsecond line"
    assert parse_model(doc, source="m.toml").description.count("\n") == 1


@pytest.mark.slow
def test_the_hostile_run_has_no_traceback_internal_error_or_accepted_invalid():
    import subprocess
    import sys

    run = subprocess.run([sys.executable, str(ROOT / "examples" / "hostile_run.py")], capture_output=True, text=True,
                         timeout=900)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "traceback: 0" in run.stdout and "internal error: 0" in run.stdout and "accepted invalid: 0" in run.stdout
