"""C code generation: names, files, compilation, and values against the in-memory functions."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from gear_casadi import codegen, load_model, native, parse_model
from gear_casadi.periodic.compiled import compiled_hb_functions
from gear_casadi.cli import main
from gear_casadi.errors import GearCasadiError, ParameterError
from gear_casadi.periodic.harmonic_balance import HarmonicBalanceFunctions, hb_functions
from gear_casadi.periodic.orbit import solve_orbit

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"
R = 2  # small, to keep compilation fast
AWKWARD = "3-mesh train/\u20ac (v2) */ #include <stdio.h>"

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not available")
needs_make = pytest.mark.skipif(shutil.which("make") is None or shutil.which("gcc") is None,
                                reason="make or gcc not available")


def _close(got, ref, rtol=1e-12):
    """Relative agreement, with the tolerance scaled by the output's magnitude for entries near zero."""
    got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
    scale = max(float(np.max(np.abs(ref))), 1e-300)
    np.testing.assert_allclose(got, ref, rtol=rtol, atol=rtol * scale)


@pytest.fixture(scope="module")
def model():
    return load_model(MODEL)


@pytest.fixture(scope="module")
def system(model):
    return model.system()


@pytest.fixture(scope="module")
def generated(model, tmp_path_factory):
    out = tmp_path_factory.mktemp("codegen")
    return codegen.generate_code(model, out, harmonics=R, mesh_frequency=1.1)


@pytest.fixture(scope="module")
def built(generated):
    if shutil.which("gcc") is None:
        pytest.skip("gcc not available")
    codegen.build(generated, driver=True)
    return generated


def _in_memory(plan, system, mesh_frequency=None):
    """role -> list of dense outputs of the in-memory functions at the example point."""
    ex = plan.example
    lam = ex.mesh_frequency if mesh_frequency is None else mesh_frequency
    hb = hb_functions(system, harmonics=plan.harmonics, period_multiple=plan.period_multiple, samples=plan.samples)
    calls = {
        "rhs": (system.rhs, (ex.x, ex.t, lam, system.theta)),
        "rhs_jacobian": (system.rhs_jacobian, (ex.x, ex.t, lam, system.theta)),
        "hb_residual": (hb.residual, (ex.coefficients, lam, system.theta)),
        "hb_jacobian": (hb.jacobian, (ex.coefficients, lam, system.theta)),
    }
    out = {}
    for role, (f, args) in calls.items():
        res = f.call([ca.DM(a) for a in args])
        out[role] = {f.name_out(i): np.array(ca.densify(r)) for i, r in enumerate(res)}
    return out


def _parse_driver(stdout: str, plan):
    shapes = {f.role: {name: shape for name, shape, _ in f.outputs} for f in plan.functions}
    out = {role: {name: np.zeros(shape) for name, shape in d.items()} for role, d in shapes.items()}
    seen = {role: {name: np.zeros(shape, dtype=bool) for name, shape in d.items()} for role, d in shapes.items()}
    for line in stdout.splitlines():
        role, name, row, col, value = line.split()
        out[role][name][int(row), int(col)] = float(value)
        seen[role][name][int(row), int(col)] = True
    return out, seen


# ---------------------------------------------------------------------------
# Names
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("text, expected", [
    ("al-shyyab-kahraman-2005", "al_shyyab_kahraman_2005"),
    (AWKWARD, "m_3_mesh_train_v2_include_stdio_h"),
    ("Zahnradgetriebe \u00e4\u00f6\u00fc", "zahnradgetriebe_aou"),
    ("__init__", "init"),
    ("\u20ac\u20ac", "model"),
    ("", "model"),
    ("int", "m_int"),
    ("casadi_f0", "m_casadi_f0"),
])
def test_c_identifier(text, expected):
    assert codegen.c_identifier(text) == expected


def test_c_identifier_long_names_stay_valid_and_distinct():
    a = codegen.c_identifier("x" * 100 + "a")
    b = codegen.c_identifier("x" * 100 + "b")
    assert a != b
    for ident in (a, b):
        assert len(ident) <= 40 and re.fullmatch(r"[a-z][a-z0-9_]*", ident)


def test_c_identifier_rejects_non_strings():
    with pytest.raises(ParameterError, match="name: expected a string"):
        codegen.c_identifier(3)


# ---------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------

def _c_array(text: str, name: str) -> np.ndarray:
    m = re.search(rf"{name}\[(\d+)\] = \{{(.*?)\}};", text, re.S)
    assert m, name
    vals = np.array([float(v) for v in m.group(2).replace("\n", " ").split(",")])
    assert vals.size == int(m.group(1))
    return vals


def test_generated_files_document_layout_and_defaults(generated, system):
    plan = generated.plan
    p = generated.prefix
    assert p == "al_shyyab_kahraman_2005"
    for path in generated.files:
        path.read_text(encoding="ascii")  # every file is plain ASCII
    assert {path.name for path in generated.files} == {
        f"{p}.c", f"{p}.h", f"{p}_defaults.h", "driver.c", "Makefile", "README.md", "manifest.json"}

    defaults = generated.defaults_header.read_text()
    np.testing.assert_array_equal(_c_array(defaults, f"{p}_theta_default"), system.theta)  # exact round trip
    np.testing.assert_array_equal(_c_array(defaults, f"{p}_example_x"), plan.example.x)
    np.testing.assert_array_equal(_c_array(defaults, f"{p}_example_coefficients"), plan.example.coefficients)
    for name, _ in system.layout.entries:
        sl = system.layout.slice(name)
        assert f"#define {p.upper()}_THETA_{name.upper()}_OFFSET {sl.start} " in defaults
        assert f"#define {p.upper()}_THETA_{name.upper()}_SIZE {sl.stop - sl.start}\n" in defaults
    assert f"#define {p.upper()}_HARMONICS {R}\n" in defaults

    header = generated.header.read_text()
    readme = generated.readme.read_text()
    for role in codegen.FUNCTION_ROLES:
        assert f"int {p}_{role}(const casadi_real** arg" in header
        assert f"`{p}_{role}`" in readme
    assert f"| in 0 | `coefficients` | {2 * (2 * R + 1)} |" in readme
    assert f"| out 1 | `jac_coefficients` | {2 * (2 * R + 1)}x{2 * (2 * R + 1)} |" in readme

    manifest = json.loads(generated.manifest.read_text())
    assert manifest["prefix"] == p and manifest["harmonics"] == R
    assert manifest["theta_default"] == system.theta.tolist()
    assert [f["role"] for f in manifest["functions"]] == list(codegen.FUNCTION_ROLES)


def test_generation_is_deterministic(model, generated, tmp_path):
    again = codegen.generate_code(model, tmp_path, harmonics=R, mesh_frequency=1.1)
    assert again.source_sha256 == generated.source_sha256
    assert again.source.read_text() == generated.source.read_text()


def test_awkward_model_name_never_reaches_c_source(model, tmp_path):
    doc = dict(model.document)
    doc["model"] = dict(doc["model"], name=AWKWARD)
    awkward = parse_model(doc)
    result = codegen.generate_code(awkward, tmp_path, harmonics=1)
    assert result.prefix == "m_3_mesh_train_v2_include_stdio_h"
    for path in (result.source, result.header, result.defaults_header, result.driver, result.makefile):
        text = path.read_text(encoding="ascii")
        assert "3-mesh" not in text and "#include <stdio.h> *" not in text and "(v2)" not in text
    assert json.loads(result.manifest.read_text())["model_name"] == AWKWARD
    readme = result.readme.read_text(encoding="ascii")
    assert '`"3-mesh train/\\u20ac (v2) */ #include <stdio.h>"`' in readme
    if shutil.which("gcc"):
        library = codegen.build(result, driver=True)
        assert library.name == f"lib{result.prefix}.so"
        run = subprocess.run([str(tmp_path / "driver")], capture_output=True, text=True, check=True)
        assert run.stdout.startswith("rhs xdot 0 0 ")


# ---------------------------------------------------------------------------
# Compilation and values
# ---------------------------------------------------------------------------

@needs_gcc
@pytest.mark.parametrize("flags", [
    ["-Wall"],
    ["-Wall", "-Wextra", "-Wno-unused-parameter"],
])
def test_generated_code_compiles_without_warnings(generated, tmp_path, flags):
    cmd = ["gcc", "-std=c99", "-O1", *flags, "-Werror", "-fPIC", "-shared", "-o", str(tmp_path / "lib.so"),
           str(generated.source), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""


@needs_gcc
def test_driver_compiles_without_warnings_at_wextra_pedantic(generated, tmp_path):
    cmd = ["gcc", "-std=c99", "-O1", "-Wall", "-Wextra", "-pedantic", "-Werror", "-c", "-I", str(generated.out_dir),
           "-o", str(tmp_path / "driver.o"), str(generated.driver)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""


@needs_gcc
@pytest.mark.parametrize("mesh_frequency", [None, 1.7])
def test_driver_values_match_in_memory_functions(built, system, mesh_frequency):
    cmd = [str(built.out_dir / "driver")] + ([] if mesh_frequency is None else [repr(mesh_frequency)])
    run = subprocess.run(cmd, capture_output=True, text=True, check=True)
    got, seen = _parse_driver(run.stdout, built.plan)
    ref = _in_memory(built.plan, system, mesh_frequency)
    assert set(got) == set(codegen.FUNCTION_ROLES)
    for role, outputs in ref.items():
        for name, value in outputs.items():
            _close(got[role][name], value)
            assert not np.any(value[~seen[role][name]])  # what the driver skips is structurally zero
    # The example point has to exercise the motion, not sit at a trivial zero.
    assert np.max(np.abs(got["hb_residual"]["residual"])) > 1e-3


@needs_gcc
def test_driver_rejects_a_bad_mesh_frequency(built):
    run = subprocess.run([str(built.out_dir / "driver"), "fast"], capture_output=True, text=True)
    assert run.returncode == 2
    assert "MESH_FREQUENCY: expected a finite number, got 'fast'" in run.stderr


@needs_gcc
def test_loaded_functions_match_in_memory_functions(built, system):
    loaded = codegen.load(built)
    plan = built.plan
    assert set(loaded) == set(codegen.FUNCTION_ROLES)
    hb = hb_functions(system, harmonics=R, period_multiple=1)
    memory = {"rhs": system.rhs, "rhs_jacobian": system.rhs_jacobian,
              "hb_residual": hb.residual, "hb_jacobian": hb.jacobian}
    rng = np.random.default_rng(7)
    for role, f in loaded.items():
        g = memory[role]
        assert f.name() == plan.function(role).symbol
        assert f.name_in() == g.name_in() and f.name_out() == g.name_out()
        for i in range(g.n_out()):
            assert f.sparsity_out(i) == g.sparsity_out(i)
        for _ in range(3):
            n0 = g.nnz_in(0)
            args = [rng.normal(0.0, 1.5, n0)] + [rng.uniform(0.2, 3.0)] * (g.n_in() - 2) + [system.theta]
            for a, b in zip(f.call(args), g.call(args)):
                _close(np.array(ca.densify(a)), np.array(ca.densify(b)))


@needs_make
def test_makefile_builds_and_runs_the_same_driver(built, tmp_path):
    for path in built.files:
        shutil.copy(path, tmp_path / path.name)
    proc = subprocess.run(["make", "-s", "run"], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    direct = subprocess.run([str(built.out_dir / "driver")], capture_output=True, text=True, check=True)
    assert proc.stdout.splitlines()[-len(direct.stdout.splitlines()):] == direct.stdout.splitlines()
    assert (tmp_path / f"lib{built.prefix}.so").is_file()


@needs_gcc
def test_load_refuses_a_library_rebuilt_in_place(model, tmp_path):
    first = codegen.generate_code(model, tmp_path, harmonics=1)
    codegen.build(first)
    codegen.load(first)
    second = codegen.generate_code(model, tmp_path, harmonics=2)
    codegen.build(second)
    with pytest.raises(GearCasadiError, match="rebuilt after this process loaded it"):
        codegen.load(second)


# ---------------------------------------------------------------------------
# Compiled functions for the solvers
# ---------------------------------------------------------------------------

@needs_gcc
def test_compiled_hb_functions_are_cached_and_drive_the_solvers(system, tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    fns = compiled_hb_functions(system, harmonics=R, period_multiple=2, cache_dir=cache)
    assert isinstance(fns, HarmonicBalanceFunctions)
    assert (fns.harmonics, fns.period_multiple) == (R, 2)
    assert "External" in str(fns.residual) and "External" in str(fns.jacobian)
    entries = sorted(p.name for p in cache.iterdir())
    assert len(entries) == 1 and entries[0].startswith("hb_") and entries[0].endswith(".so")

    ref = hb_functions(system, harmonics=R, period_multiple=2)
    u = np.linspace(-0.5, 1.5, ref.n_unknowns)
    for a, b in zip(fns.evaluate(u, 0.9, system.theta), ref.evaluate(u, 0.9, system.theta)):
        _close(a, b)

    # Same structure, other parameter values: the same library, no compiler run.
    def no_build(*args, **kwargs):
        raise AssertionError("cache miss: build() was called")

    monkeypatch.setattr(native.subprocess, "run", no_build)
    other = system.with_parameters(force=[0.05, 0.2])
    again = compiled_hb_functions(other, harmonics=R, period_multiple=2, cache_dir=cache)
    assert sorted(p.name for p in cache.iterdir()) == entries

    orbit_c = solve_orbit(other, 1.2, harmonics=R, period_multiple=2, functions=again)
    orbit_m = solve_orbit(other, 1.2, harmonics=R, period_multiple=2)
    assert orbit_c.success and orbit_m.success
    _close(orbit_c.coefficients, orbit_m.coefficients, rtol=1e-10)


def test_cache_directory_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.delenv("GEAR_CASADI_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert native.cache_directory() == tmp_path / "gear_casadi"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert native.cache_directory() == Path.home() / ".cache" / "gear_casadi"
    monkeypatch.setenv("GEAR_CASADI_CACHE", str(tmp_path / "own"))
    assert native.cache_directory() == tmp_path / "own"


# ---------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, match", [
    ({"harmonics": 0}, "harmonics: expected a positive integer, got 0"),
    ({"harmonics": 2.0}, "harmonics: expected a positive integer"),
    ({"harmonics": True}, "harmonics: expected a positive integer"),
    ({"period_multiple": -1}, "period_multiple: expected a positive integer"),
    ({"samples": 4}, r"samples: expected more than 2\*harmonics = 4, got 4"),
    ({"name": ""}, "name: expected a non-empty string"),
    ({"mesh_frequency": float("nan")}, "mesh_frequency: expected a positive finite number"),
    ({"functions": ["rhs", "jacobian"]}, "functions: expected distinct entries"),
])
def test_describe_rejects_bad_arguments(system, kwargs, match):
    args = {"harmonics": R, **kwargs}
    with pytest.raises(ParameterError, match=match):
        codegen.describe(system, **args)


def test_bad_targets_are_rejected(system, tmp_path):
    with pytest.raises(ParameterError, match="model_or_system: expected a GearTrainModel or a MechanicalSystem"):
        codegen.describe("models/al_shyyab_2005.toml")
    a_file = tmp_path / "file"
    a_file.write_text("")
    plan = codegen.describe(system, functions=["rhs"])
    assert plan.roles == ("rhs",) and plan.harmonics is None
    with pytest.raises(ParameterError, match="out_dir: expected a directory, got the file"):
        codegen.generate(plan, a_file)
    with pytest.raises(ParameterError, match="has no manifest.json"):
        codegen.build(tmp_path)
    with pytest.raises(ParameterError, match="out_dir: expected an existing directory"):
        codegen.load(tmp_path / "missing")
    codegen.generate(plan, tmp_path / "gen")
    with pytest.raises(ParameterError, match="does not exist; run build"):
        codegen.load(tmp_path / "gen")


def test_missing_compiler_is_reported(system, tmp_path):
    codegen.generate(codegen.describe(system, functions=["rhs"]), tmp_path)
    with pytest.raises(codegen.CompilerError, match="compiler: 'no-such-cc' not found on PATH"):
        codegen.build(tmp_path, compiler="no-such-cc")


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------

def test_cli_codegen_writes_the_files(tmp_path, capsys):
    out = tmp_path / "c"
    # 2 harmonics of Lambda/2: the least that reaches the mesh frequency (1 is refused)
    assert main(["codegen", str(MODEL), "--out", str(out), "--harmonics", "2", "--period-multiple", "2"]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == "al_shyyab_kahraman_2005"
    assert f"wrote {out / 'al_shyyab_kahraman_2005.c'}" in captured.err
    manifest = json.loads((out / "manifest.json").read_text())
    assert (manifest["harmonics"], manifest["period_multiple"]) == (2, 2)


def test_cli_codegen_bad_input_exits_2(tmp_path, capsys):
    assert main(["codegen", str(MODEL), "--out", str(tmp_path), "--harmonics", "3", "--samples", "5"]) == 2
    assert "samples: expected more than 2*harmonics = 6, got 5" in capsys.readouterr().err
    assert main(["codegen", str(MODEL), "--out", str(tmp_path), "--harmonics", "0"]) == 2
    assert "expected a positive integer" in capsys.readouterr().err
    assert main(["codegen", str(MODEL)]) == 2
    assert "--out" in capsys.readouterr().err


@needs_gcc
def test_cli_codegen_build(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["codegen", str(MODEL), "--out", str(out), "--harmonics", "1", "--name", "demo", "--build"]) == 0
    assert "built" in capsys.readouterr().err
    run = subprocess.run([str(out / "driver")], capture_output=True, text=True, check=True)
    assert "hb_jacobian jac_mesh_frequency" in run.stdout
    assert (out / "libdemo.so").is_file()
