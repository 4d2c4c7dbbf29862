"""Model-file validation: every bad input gives one clear line naming file, field and expectation."""

from __future__ import annotations

import copy
import json
import math
import tomllib
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from gear_casadi import ModelFileError, load_model, parse_model
from gear_casadi.cli import main

MODELS = Path(__file__).resolve().parents[1] / "models"
BASE_DIMENSIONAL = tomllib.loads((MODELS / "al_shyyab_2005.toml").read_text())
BASE_DIMENSIONLESS = tomllib.loads((MODELS / "al_shyyab_2005_dimensionless.toml").read_text())
INF, NAN = math.inf, math.nan


# ---------------------------------------------------------------------------
# A minimal TOML writer, so each bad case is a real file on disk.
# ---------------------------------------------------------------------------

def _toml_value(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return repr(x)  # 'inf', '-inf', 'nan' and '3e-05' are valid TOML floats
    if isinstance(x, str):
        return json.dumps(x)
    if isinstance(x, list):
        return "[" + ", ".join(_toml_value(v) for v in x) + "]"
    if isinstance(x, dict):  # inline table
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in x.items()) + "}"
    raise TypeError(f"cannot write {x!r} as TOML")


def dump_toml(doc: dict) -> str:
    lines = [f"{k} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for table, body in doc.items():
        if isinstance(body, dict):
            lines.append(f"\n[{table}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


_DELETE = object()


def edited(base: dict, changes: dict) -> dict:
    """A copy of ``base`` with dotted paths set (or removed with _DELETE)."""
    doc = copy.deepcopy(base)
    for path, value in changes.items():
        parts = path.split(".")
        target = doc
        for p in parts[:-1]:
            target = target.setdefault(p, {})
        if value is _DELETE:
            del target[parts[-1]]
        else:
            target[parts[-1]] = value
    return doc


def write(tmp_path: Path, doc: dict, name: str = "model.toml") -> Path:
    path = tmp_path / name
    path.write_text(dump_toml(doc), encoding="utf-8")
    return path


def assert_one_line_error(capsys, path: Path, field: str | None, fragment: str) -> str:
    """Run ``gear-casadi info path`` and check the single stderr line."""
    rc = main(["info", str(path)])
    out, err = capsys.readouterr()
    assert rc == 2
    assert out == ""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith("error: ")
    assert str(path) in line
    if field is not None:
        assert f": {field}: " in line
    assert "expected" in line
    assert fragment in line, line
    return line


def assert_model_error(path: Path, field: str | None, fragment: str) -> ModelFileError:
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    exc = info.value
    assert exc.path == str(path)
    assert exc.field == field
    assert fragment in exc.detail
    assert "expected" in exc.detail
    assert str(exc) == (f"{path}: {field}: {exc.detail}" if field else f"{path}: {exc.detail}")
    return exc


# ---------------------------------------------------------------------------
# The baseline files load, and the base documents are themselves valid.
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(p.name for p in MODELS.glob("*.toml")))
def test_shipped_models_load(name):
    model = load_model(MODELS / name)
    assert model.source == str(MODELS / name)
    N = model.n_dof
    E = model.system_parameters.n_elements  # E > N for a train with closed loops (planetary stages)
    assert model.system_parameters.stiffness_matrix.shape == (N, E)
    assert model.system_parameters.gamma.shape == (E, N)
    assert len(model.natural_frequencies) == N and np.all(np.isfinite(model.natural_frequencies))
    assert model.system().n_dof == N


@pytest.mark.parametrize("base", [BASE_DIMENSIONAL, BASE_DIMENSIONLESS], ids=["dimensional", "dimensionless"])
def test_base_documents_roundtrip_through_writer(tmp_path, base):
    path = write(tmp_path, base)
    assert tomllib.loads(path.read_text()) == base
    assert main(["info", str(path)]) == 0


# ---------------------------------------------------------------------------
# Files that cannot be read as TOML text.
# ---------------------------------------------------------------------------

def test_missing_file(tmp_path, capsys):
    path = tmp_path / "nope.toml"
    assert_one_line_error(capsys, path, None, "no such file")
    assert_model_error(path, None, "no such file")


def test_directory_instead_of_file(tmp_path, capsys):
    path = tmp_path / "adir.toml"
    path.mkdir()
    assert_one_line_error(capsys, path, None, "is a directory")
    assert_model_error(path, None, "is a directory")


def test_unreadable_file(tmp_path, capsys, monkeypatch):
    # Permission bits do not stop root, so the OS refusal is simulated where it happens.
    path = write(tmp_path, BASE_DIMENSIONAL)
    import builtins

    original = builtins.open

    def refuse(file, *args, **kwargs):
        if Path(file) == path:
            raise PermissionError(13, "Permission denied", str(file))
        return original(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", refuse)
    assert_one_line_error(capsys, path, None, "cannot be read (Permission denied)")
    assert_model_error(path, None, "Permission denied")


def test_non_utf8_file(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes(dump_toml(BASE_DIMENSIONAL).replace("Table 1", "Tabelle \xb9").encode("latin-1"))
    assert_one_line_error(capsys, path, None, "UTF-8")
    assert_model_error(path, None, "undecodable byte")


@pytest.mark.parametrize("text, fragment", [
    ("[model]\nname = \n", "line 2"),
    ("[model\nname = 'x'\n", "line 1"),
    ("[model]\nname = 'a'\nname = 'b'\n", "line 3"),
    ("[gears]\nbase_radius = [0.1, 0.05,\n", "expected valid TOML"),
], ids=["no-value", "unclosed-table", "duplicate-key", "unclosed-list"])
def test_invalid_toml(tmp_path, capsys, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    line = assert_one_line_error(capsys, path, None, fragment)
    assert "expected valid TOML" in line
    assert_model_error(path, None, "expected valid TOML")


def test_invalid_toml_message_is_one_line(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text("[model]\nname = \"unterminated\n")
    assert_one_line_error(capsys, path, None, "expected valid TOML")


# ---------------------------------------------------------------------------
# One change at a time from a valid document.
# (base, {dotted path: new value or _DELETE}, expected field, fragment of the message)
# ---------------------------------------------------------------------------

D, N = BASE_DIMENSIONAL, BASE_DIMENSIONLESS
GOOD_KAPPA = [[[0.3, 0.0]], [[0.3, 0.0]]]

CASES = {
    # tables
    "missing-table-scales": (D, {"scales": _DELETE}, "scales", "missing table; expected [scales]"),
    "missing-table-model": (D, {"model": _DELETE}, "model", "missing table; expected [model]"),
    "missing-table-meshes": (D, {"meshes": _DELETE}, "meshes", "missing table"),
    "unknown-table": (D, {"extras": {"a": 1}}, "extras", "unknown table"),
    "unknown-table-typo": (D, {"scale": {"length": 3e-5}}, "scale", "did you mean 'scales'"),
    "top-level-key": (D, {"name": "x"}, "name", "unknown top-level key"),
    "table-is-a-string": (D, {"model": "x"}, "model", "expected a table [model], got 'x'"),
    "both-forms": (D, {"dimensionless": N["dimensionless"]}, "dimensionless", "got [dimensionless] together with"),
    "both-forms-one-table": (N, {"load": {"input_torque": 100.0}}, "dimensionless", "[load]"),
    # keys
    "missing-key": (D, {"meshes.damping": _DELETE}, "meshes.damping",
                    "missing required key; expected mesh damping coefficients c1, c2 in N s/m"),
    "missing-key-length": (D, {"scales.length": _DELETE}, "scales.length", "b_c in m"),
    "missing-key-name": (D, {"model.name": _DELETE}, "model.name", "missing required key"),
    "missing-key-dimensionless": (N, {"dimensionless.force": _DELETE}, "dimensionless.force", "missing required key"),
    "missing-inertia-and-mass": (D, {"gears.inertia": _DELETE, "gears.mass": _DELETE}, "gears.inertia",
                                 "or gears.mass"),
    "unknown-key": (D, {"meshes.dampign": [1.0, 2.0]}, "meshes.dampign", "did you mean 'damping'"),
    "unknown-key-far": (D, {"load.speed": 3.0}, "load.speed", "unknown key; expected one of input_torque"),
    "unknown-key-dimensionless": (N, {"dimensionless.omega": 1.0}, "dimensionless.omega", "unknown key"),
    # strings
    "name-number": (D, {"model.name": 3}, "model.name", "expected a non-empty string"),
    "name-empty": (D, {"model.name": "  "}, "model.name", "non-empty string"),
    "description-number": (D, {"model.description": 5}, "model.description", "expected a string"),
    # wrong types
    "string-for-number": (D, {"load.input_torque": "100"}, "load.input_torque", "expected a finite number"),
    "bool-for-number": (D, {"load.input_torque": True}, "load.input_torque", "got True"),
    "list-for-number": (D, {"scales.length": [3e-5]}, "scales.length", "positive finite number"),
    "huge-integer": (D, {"load.input_torque": 10**400}, "load.input_torque", "finite number"),
    "string-in-list": (D, {"gears.base_radius": [0.1, "0.05", 0.1, 0.05]}, "gears.base_radius",
                       "entry [1] is '0.05', not a number"),
    "bool-in-list": (D, {"meshes.half_backlash": [True, 30e-6]}, "meshes.half_backlash",
                     "entry [0] is True, not a number"),
    "nested-list": (D, {"gears.base_radius": [[0.1], 0.05, 0.1, 0.05]}, "gears.base_radius", "entry [0]"),
    "scalar-for-list": (D, {"gears.base_radius": 0.1}, "gears.base_radius", "expected a list of 4"),
    "table-for-list": (D, {"gears.base_radius": {"r1": 0.1}}, "gears.base_radius", "expected a list of 4"),
    # list lengths
    "short-radius": (D, {"gears.base_radius": [0.1, 0.05, 0.1]}, "gears.base_radius", "got 3 entries"),
    "long-stiffness": (D, {"meshes.mean_stiffness": [5e8, 2.5e8, 1e8]}, "meshes.mean_stiffness",
                       "expected a list of 2 positive finite numbers (mean mesh stiffnesses k1m, k2m in N/m), got 3"),
    "short-force": (N, {"dimensionless.force": [0.046]}, "dimensionless.force", "got 1 entry: [0.046]"),
    "empty-inertia": (D, {"gears.inertia": []}, "gears.inertia", "got 0 entries"),
    # damping
    "negative-damping": (D, {"meshes.damping": [-1.0, 1360.0]}, "meshes.damping",
                         "non-negative finite numbers (mesh damping coefficients c1, c2 in N s/m)"),
    "inf-damping": (D, {"meshes.damping": [2721.0, INF]}, "meshes.damping", "entry [1] is inf, not finite"),
    "nan-damping": (D, {"meshes.damping": [NAN, 1360.0]}, "meshes.damping", "entry [0] is nan, not finite"),
    # output load
    "torque-and-sign": (D, {"load.output_torque": 25.0}, "load.output_torque_sign", "got both"),
    "bad-sign": (D, {"load.output_torque_sign": "positive"}, "load.output_torque_sign",
                 "expected one of 'paper', 'equation-2', got 'positive'"),
    "sign-not-string": (D, {"load.output_torque_sign": 1}, "load.output_torque_sign", "got 1"),
    "output-torque-string": (D, {"load.output_torque_sign": _DELETE, "load.output_torque": "25"},
                             "load.output_torque", "finite number"),
    "nan-input-torque": (D, {"load.input_torque": NAN}, "load.input_torque", "got nan"),
    "torque-harmonics-flat": (D, {"load.input_torque_harmonics": [1.0, 0.0]}, "load.input_torque_harmonics",
                              "entry [0] is 1.0, not a [cos, sin] pair"),
    "torque-harmonics-triple": (D, {"load.output_torque_harmonics": [[1.0, 0.0, 2.0]]},
                                "load.output_torque_harmonics", "not a [cos, sin] pair"),
    "torque-harmonics-inf": (D, {"load.input_torque_harmonics": [[1.0, -INF]]}, "load.input_torque_harmonics",
                             "entry [0][1] is -inf, not finite"),
    # frequency ratio
    "ratio-abc": (D, {"meshes.frequency_ratio": "abc"}, "meshes.frequency_ratio", "got 'abc'"),
    "ratio-zero": (D, {"meshes.frequency_ratio": 0}, "meshes.frequency_ratio", '(n = Z2/Z3), got 0'),
    "ratio-negative": (D, {"meshes.frequency_ratio": -1}, "meshes.frequency_ratio", "got -1"),
    "ratio-negative-string": (D, {"meshes.frequency_ratio": "-3/2"}, "meshes.frequency_ratio", "got '-3/2'"),
    "ratio-divide-by-zero": (D, {"meshes.frequency_ratio": "3/0"}, "meshes.frequency_ratio", "got '3/0'"),
    "ratio-zero-string": (D, {"meshes.frequency_ratio": "0/3"}, "meshes.frequency_ratio", "got '0/3'"),
    "ratio-float": (D, {"meshes.frequency_ratio": 1.5}, "meshes.frequency_ratio",
                    "got 1.5; write a non-integer ratio as a string"),
    "ratio-decimal-string": (D, {"meshes.frequency_ratio": "1.5"}, "meshes.frequency_ratio", "got '1.5'"),
    "ratio-bool": (D, {"meshes.frequency_ratio": True}, "meshes.frequency_ratio", "got True"),
    "ratio-inf": (D, {"meshes.frequency_ratio": INF}, "meshes.frequency_ratio", "got inf"),
    "ratio-nan": (N, {"dimensionless.frequency_ratio": NAN}, "dimensionless.frequency_ratio", "got nan"),
    "ratio-list": (D, {"meshes.frequency_ratio": [3, 2]}, "meshes.frequency_ratio", "got [3, 2]"),
    "ratio-too-long": (D, {"meshes.frequency_ratio": "97/89"}, "meshes.frequency_ratio", "terms up to 64"),
    # stiffness harmonics
    "kappa-one-level-short": (D, {"meshes.stiffness_harmonics": [[0.3, 0.0], [0.3, 0.0]]},
                              "meshes.stiffness_harmonics", "entry [0][0] is 0.3, not a [cos, sin] pair"),
    "kappa-half-pair": (D, {"meshes.stiffness_harmonics": [[[0.3]], [[0.3]]]},
                        "meshes.stiffness_harmonics", "entry [0][0] is [0.3]"),
    "kappa-one-mesh": (D, {"meshes.stiffness_harmonics": [[[0.3, 0.0]]]},
                       "meshes.stiffness_harmonics", "two lists (mesh 1, mesh 2)"),
    "kappa-three-meshes": (D, {"meshes.stiffness_harmonics": GOOD_KAPPA + [[[0.3, 0.0]]]},
                           "meshes.stiffness_harmonics", "two lists (mesh 1, mesh 2)"),
    "kappa-scalar": (D, {"meshes.stiffness_harmonics": 0.3}, "meshes.stiffness_harmonics", "got 0.3"),
    "kappa-mesh-scalar": (D, {"meshes.stiffness_harmonics": [[[0.3, 0.0]], 0.3]},
                          "meshes.stiffness_harmonics", "entry [1] is not a list"),
    "kappa-string": (D, {"meshes.stiffness_harmonics": [[[0.3, "x"]], [[0.3, 0.0]]]},
                     "meshes.stiffness_harmonics", "entry [0][0][1] is 'x', not a number"),
    "kappa-inf": (N, {"dimensionless.stiffness_harmonics": [[[0.3, 0.0]], [[0.3, 0.0], [INF, 0.0]]]},
                  "dimensionless.stiffness_harmonics", "entry [1][1][0] is inf, not finite"),
    "kappa-negative-stiffness": (D, {"meshes.stiffness_harmonics": [[[0.3, 0.0]], [[0.8, 0.7]]]},
                                 "meshes.stiffness_harmonics", "kappa_2 falls to -0.06"),
    "kappa-negative-two-harmonics": (N, {"dimensionless.stiffness_harmonics": [[[0.6, 0.0], [0.0, 0.6]], [[0.3, 0.0]]]},
                                     "dimensionless.stiffness_harmonics", "kappa_1 falls to"),
    "kappa-missing": (D, {"meshes.stiffness_harmonics": _DELETE}, "meshes.stiffness_harmonics",
                      "missing required key; expected kappa_i(t) - 1 per mesh"),
    "te-flat": (D, {"meshes.transmission_error_harmonics": [1e-6, 0.0]},
                "meshes.transmission_error_harmonics", "entry [0] is not a list"),
    "force-harmonics-bad": (N, {"dimensionless.force_harmonics": [[[0.01, 0.0]], [[0.01, NAN]]]},
                            "dimensionless.force_harmonics", "entry [1][0][1] is nan"),
    # zeta matrix
    "zeta-one-row": (N, {"dimensionless.zeta": [[0.03, 0.01]]}, "dimensionless.zeta",
                     "expected a 2x2 list of non-negative finite numbers"),
    "zeta-ragged": (N, {"dimensionless.zeta": [[0.03, 0.01], [0.02]]}, "dimensionless.zeta", "or one number for all four"),
    "zeta-3x3": (N, {"dimensionless.zeta": [[0.1] * 3] * 3}, "dimensionless.zeta", "2x2"),
    "zeta-negative": (N, {"dimensionless.zeta": [[0.03, -0.01], [0.02, 0.05]]}, "dimensionless.zeta",
                      "entry [0][1] is -0.01, negative"),
    "zeta-nan": (N, {"dimensionless.zeta": [[0.03, 0.01], [NAN, 0.05]]}, "dimensionless.zeta", "entry [1][0] is nan"),
    "zeta-string": (N, {"dimensionless.zeta": "0.05"}, "dimensionless.zeta", "got '0.05'"),
    "zeta-bool": (N, {"dimensionless.zeta": True}, "dimensionless.zeta", "got True"),
    "zeta-negative-scalar": (N, {"dimensionless.zeta": -0.05}, "dimensionless.zeta", "non-negative finite number"),
    "zeta-inf-scalar": (N, {"dimensionless.zeta": INF}, "dimensionless.zeta", "got inf"),
    # omega^2 matrix
    "omega-indefinite": (N, {"dimensionless.omega_squared": [[1.0, 2.0], [2.0, 1.0]]},
                         "dimensionless.omega_squared", "determinant -3"),
    "omega-zero-entry": (N, {"dimensionless.omega_squared": [[1.0, 0.0], [0.6, 3.4]]},
                         "dimensionless.omega_squared", "entry [0][1] is 0.0, not positive"),
    "omega-vector": (N, {"dimensionless.omega_squared": [1.0, 3.4]}, "dimensionless.omega_squared", "2x2"),
    "backlash-zero": (N, {"dimensionless.backlash": [1.0, 0.0]}, "dimensionless.backlash", "not positive"),
    "force-nan": (N, {"dimensionless.force": [NAN, 0.18]}, "dimensionless.force", "not finite"),
}

# zero, negative and non-finite values of every quantity that must be positive
POSITIVE_FIELDS = {
    "gears.inertia": (D, [0.074, 0.0046, 0.0375, 0.0023], 1),
    "gears.base_radius": (D, [0.10, 0.05, 0.10, 0.05], 2),
    "gears.mass": (D, [14.81, 3.7, 7.4, 1.85], 3),
    "meshes.mean_stiffness": (D, [5e8, 2.5e8], 0),
    "meshes.half_backlash": (D, [30e-6, 30e-6], 1),
    "dimensionless.backlash": (N, [1.0, 1.0], 0),
}
for _field, (_base, _good, _at) in POSITIVE_FIELDS.items():
    for _label, _bad, _why in [("zero", 0.0, "not positive"), ("negative", -1.0, "not positive"),
                               ("inf", INF, "not finite"), ("nan", NAN, "not finite"),
                               ("minus-inf", -INF, "not finite")]:
        _value = list(_good)
        _value[_at] = _bad
        CASES[f"{_field}-{_label}"] = (_base, {_field: _value}, _field, f"entry [{_at}] is {_bad!r}, {_why}")
for _field in ("scales.length", "scales.frequency"):
    for _label, _bad in [("zero", 0.0), ("negative", -30e-6), ("inf", INF), ("nan", NAN)]:
        CASES[f"{_field}-{_label}"] = (D, {_field: _bad}, _field, "expected a positive finite number")
CASES["disk-mass-zero"] = (D, {"gears.inertia": _DELETE, "gears.mass": [14.81, 0, 7.4, 1.85]},
                           "gears.mass", "entry [1] is 0, not positive")


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_bad_document(tmp_path, capsys, case):
    base, changes, field, fragment = CASES[case]
    path = write(tmp_path, edited(base, changes))
    line = assert_one_line_error(capsys, path, field, fragment)
    exc = assert_model_error(path, field, fragment)
    assert line == f"error: {exc}"


def test_neither_form(tmp_path, capsys):
    path = write(tmp_path, {"model": {"name": "empty"}})
    assert_one_line_error(capsys, path, None, "found none")
    assert_model_error(path, None, "[dimensionless] (dimensionless form)")


def test_scale_messages_name_the_quantity(tmp_path):
    path = write(tmp_path, edited(D, {"scales.frequency": -1.0}))
    exc = assert_model_error(path, "scales.frequency", "characteristic frequency omega_c in rad/s")
    assert exc.detail.endswith("got -1.0")


# ---------------------------------------------------------------------------
# Accepted variants and what they mean.
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("value, expected", [
    (1, Fraction(1)), (2, Fraction(2)), (2.0, Fraction(2)), ("3/2", Fraction(3, 2)),
    (" 3 / 2 ", Fraction(3, 2)), ("6/4", Fraction(3, 2)), ("5", Fraction(5)), ("64/63", Fraction(64, 63)),
])
def test_frequency_ratio_forms(value, expected):
    model = parse_model(edited(D, {"meshes.frequency_ratio": value}))
    assert model.parameters.frequency_ratio == expected


def test_scalar_zeta_fills_matrix():
    model = parse_model(edited(N, {"dimensionless.zeta": 0.05}))
    np.testing.assert_array_equal(model.parameters.zeta, np.full((2, 2), 0.05))


def test_zero_damping_is_allowed():
    model = parse_model(edited(D, {"meshes.damping": [0, 0.0]}))
    np.testing.assert_array_equal(model.parameters.zeta, np.zeros((2, 2)))


def test_integers_are_numbers():
    model = parse_model(edited(D, {"load.input_torque": 100, "meshes.mean_stiffness": [500000000, 250000000]}))
    ref = parse_model(D)
    np.testing.assert_allclose(model.parameters.omega_squared, ref.parameters.omega_squared, rtol=1e-15)
    np.testing.assert_allclose(model.parameters.force, ref.parameters.force, rtol=1e-15)


def test_mass_only_gives_solid_disks():
    model = parse_model(edited(D, {"gears.inertia": _DELETE}))
    assert model.dimensional.inertia_source == "solid-disk"
    np.testing.assert_allclose(model.dimensional.inertia,
                               0.5 * np.array([14.81, 3.7, 7.4, 1.85]) * np.array([0.1, 0.05, 0.1, 0.05]) ** 2)


def test_harmonics_are_zero_padded_per_mesh():
    kappa = [[[0.3, 0.0], [0.05, 0.02]], [[0.2, 0.1]]]
    model = parse_model(edited(D, {"meshes.stiffness_harmonics": kappa}))
    np.testing.assert_array_equal(model.parameters.stiffness_harmonics,
                                  [[[0.3, 0.0], [0.05, 0.02]], [[0.2, 0.1], [0.0, 0.0]]])


def test_stiffness_close_to_zero_but_positive_is_allowed():
    model = parse_model(edited(D, {"meshes.stiffness_harmonics": [[[0.6, 0.79]], [[0.0, 0.0]]]}))
    assert math.hypot(*model.parameters.stiffness_harmonics[0, 0]) < 1


def test_optional_harmonics_default_to_none():
    p = parse_model(D).parameters
    assert p.force_harmonics.shape == (2, 0, 2)
    assert p.transmission_error_harmonics.shape == (2, 0, 2)


def test_explicit_output_torque_is_used():
    model = parse_model(edited(D, {"load.output_torque_sign": _DELETE, "load.output_torque": -25.0}))
    assert model.reduction.output_torque == -25.0
    assert model.parameters.force[1] < 0


def test_parse_model_rejects_non_mapping():
    with pytest.raises(ModelFileError, match=r"^<model>: expected a table at the top level, got list$"):
        parse_model([1, 2])


def test_parse_model_names_source():
    with pytest.raises(ModelFileError) as info:
        parse_model(edited(D, {"scales.length": 0}), source="inline")
    assert str(info.value).startswith("inline: scales.length: expected a positive finite number")


def test_model_file_error_is_a_value_error():
    assert issubclass(ModelFileError, ValueError)


def test_document_is_a_private_copy():
    doc = copy.deepcopy(D)
    model = parse_model(doc)
    doc["load"]["input_torque"] = 1.0
    assert model.document["load"]["input_torque"] == 100.0


def test_debug_flag_shows_traceback(tmp_path, capsys):
    path = write(tmp_path, edited(D, {"scales.length": 0}))
    assert main(["--debug", "info", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err
    assert err.splitlines()[-1].startswith("error: ")
