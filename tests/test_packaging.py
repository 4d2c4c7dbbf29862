"""Packaging: pyproject's package list, the shipped model files, and an installed (non-editable) copy.

The slow test installs the package into a fresh virtual environment (pip fetches casadi, numpy and
matplotlib: a minute or two) and runs the command line from a folder outside the checkout, so
nothing can be found through the source tree: run it with ``pytest -m slow tests/test_packaging.py``.
"""

from __future__ import annotations

import fnmatch
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import gear_casadi
from gear_casadi.model import catalogue

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]


def _source_packages() -> set[str]:
    """Dotted names of the folders under gear_casadi/ (itself included) that hold an __init__.py."""
    return {".".join(init.parent.relative_to(ROOT).parts) for init in (ROOT / "gear_casadi").rglob("__init__.py")}


def test_package_list_is_every_subpackage_plus_the_models():
    listed = SETUPTOOLS["packages"]
    assert len(listed) == len(set(listed)), f"listed twice: {sorted({p for p in listed if listed.count(p) > 1})}"
    expected = _source_packages() | {"gear_casadi.models"}
    assert set(listed) == expected, (f"missing from pyproject: {sorted(expected - set(listed))}; "
                                     f"listed but not a package: {sorted(set(listed) - expected)}")


def test_models_folder_is_installed_as_gear_casadi_models():
    assert SETUPTOOLS["package-dir"] == {"gear_casadi.models": "models"}
    assert (ROOT / "models" / "__init__.py").is_file()
    # every data file of models/ matches a package-data pattern, so the wheel holds it
    patterns = SETUPTOOLS["package-data"]["gear_casadi.models"]
    data = [p.name for p in (ROOT / "models").iterdir() if p.is_file() and p.suffix not in (".py", ".pyc")]
    assert any(name.endswith(".toml") for name in data)
    left_out = [n for n in data if not any(fnmatch.fnmatch(n, pat) for pat in patterns)]
    assert not left_out, f"models/ files no package-data pattern ships: {left_out}"


def test_every_data_file_of_the_package_is_package_data():
    # the C templates and loops read with importlib.resources must reach a non-editable install
    data = [p for p in (ROOT / "gear_casadi").rglob("*") if p.is_file() and p.suffix not in (".py", ".pyc")
            and "__pycache__" not in p.parts]
    assert data, "expected the C files of gear_casadi/codegen/_c and gear_casadi/ni/_c"
    patterns = SETUPTOOLS["package-data"]
    left_out = []
    for path in data:
        owner = next(d for d in path.parents if (d / "__init__.py").is_file())
        package = ".".join(owner.relative_to(ROOT).parts)
        relative = path.relative_to(owner).as_posix()
        if not any(fnmatch.fnmatch(relative, pat) for pat in patterns.get(package, ())):
            left_out.append(f"{package}: {relative}")
    assert not left_out, f"files no package-data pattern ships: {left_out}"


def test_catalogue_lists_the_models_folder():
    shipped = catalogue.shipped_models()
    assert [m.name for m in shipped] == sorted(p.stem for p in (ROOT / "models").glob("*.toml"))
    assert catalogue.shipped_model_path("al_shyyab_2005") == shipped[[m.name for m in shipped].index("al_shyyab_2005")].path


@pytest.mark.parametrize("shipped", catalogue.shipped_models(), ids=lambda m: m.name)
def test_every_shipped_model_loads(shipped):
    model = gear_casadi.load_model(shipped.path)
    assert model.name == shipped.model_name
    assert len(model.natural_frequencies) >= 1
    assert all(w > 0 for w in model.natural_frequencies)


def _run(args, *, cwd, env, timeout=600) -> subprocess.CompletedProcess:
    r = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, (f"{' '.join(map(str, args))} exited with {r.returncode}\n"
                               f"stdout:\n{r.stdout[-3000:]}\nstderr:\n{r.stderr[-3000:]}")
    return r


@pytest.mark.slow
def test_installed_copy_runs_outside_the_checkout(tmp_path):
    # What a source distribution holds.  Installing from a copy: pip builds in the source tree,
    # and would leave build/ and *.egg-info in the checkout.
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for name in ("gear_casadi", "models"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["MPLBACKEND"] = "Agg"
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", venv], cwd=tmp_path, env=env)
    _run([venv / "bin" / "pip", "install", "-q", src], cwd=tmp_path, env=env, timeout=1800)
    work = tmp_path / "work"  # neither the checkout nor the copy
    work.mkdir()

    # the installed copy is what runs, not the checkout nor the copy it was built from
    code = "import gear_casadi, gear_casadi.models; print(gear_casadi.__file__); print(gear_casadi.models.__file__)"
    for line in _run([venv / "bin" / "python", "-c", code], cwd=work, env=env).stdout.splitlines():
        assert Path(line).resolve().is_relative_to(venv.resolve()), line

    gear = venv / "bin" / "gear-casadi"
    models = json.loads(_run([gear, "models", "--json"], cwd=work, env=env).stdout)
    assert sorted(m["name"] for m in models) == sorted(p.stem for p in (ROOT / "models").glob("*.toml"))
    for m in models:
        assert Path(m["path"]).is_file() and Path(m["path"]).resolve().is_relative_to(venv.resolve()), m
    text = _run([gear, "models"], cwd=work, env=env).stdout.splitlines()
    assert [line.split()[0] for line in text] == [m["name"] for m in models]

    baseline = next(m["path"] for m in models if m["name"] == "al_shyyab_2005")
    info = _run([gear, "info", baseline], cwd=work, env=env)
    assert "al-shyyab-kahraman-2005" in info.stdout + info.stderr

    # the C export renders its driver and Makefile from the shipped templates
    c_dir = work / "c"
    _run([gear, "codegen", baseline, "--out", c_dir, "--harmonics", "3"], cwd=work, env=env)
    assert "int main(" in (c_dir / "driver.c").read_text() and "all:" in (c_dir / "Makefile").read_text()

    out = work / "fig"
    _run([gear, "figure", "9", "--fast", "--out", out], cwd=work, env=env)
    assert (out / "figure_09.png").stat().st_size > 20_000
    assert json.loads((out / "figure_09" / "summary.json").read_text())["figure"] == 9
    # a parameter-study figure: drawn by the installed package (its worker processes too), no examples/
    _run([gear, "figure", "22", "--fast", "--out", out], cwd=work, env=env)
    assert (out / "figure_22.png").stat().st_size > 20_000
    summary = json.loads((out / "figure_22.json").read_text())
    assert summary["success"] is True and summary["study"] == str(out / "figure_22_data")
    assert json.loads((out / "figure_22_data" / "study.json").read_text())["format"] == "gear_casadi.study/1"
