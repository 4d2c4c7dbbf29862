"""``gear-casadi models [--json]``: the shipped model files, as text and as JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gear_casadi.cli import main
from gear_casadi.model import catalogue
from gear_casadi.model.catalogue import ShippedModel

ROOT = Path(__file__).resolve().parents[1]


def test_text_lists_every_shipped_model_on_one_line(capsys):
    assert main(["models"]) == 0
    out, err = capsys.readouterr()
    shipped = catalogue.shipped_models()
    lines = out.splitlines()
    assert len(shipped) >= 3 and len(lines) == len(shipped)
    for line, m in zip(lines, shipped):
        assert line.startswith(m.name + " ")
        assert f"  {m.model_name}  " in line
        assert " ".join(m.description.split()) in line
        assert line.endswith("  " + str(m.path.resolve()))
    assert err == ""


def test_text_columns_are_aligned(capsys):
    assert main(["models"]) == 0
    lines = capsys.readouterr().out.splitlines()
    shipped = catalogue.shipped_models()
    # the model names start in the same column on every line, and so do the paths
    assert len({line.index(f"  {m.model_name}  ") for line, m in zip(lines, shipped)}) == 1
    assert len({line.index("  " + str(m.path.resolve())) for line, m in zip(lines, shipped)}) == 1


def test_json_matches_the_catalogue(capsys):
    assert main(["models", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    shipped = catalogue.shipped_models()
    assert [d["name"] for d in data] == [m.name for m in shipped]
    for d, m in zip(data, shipped):
        assert set(d) == {"name", "model_name", "description", "path"}
        assert d["model_name"] == m.model_name and d["model_name"]
        assert Path(d["path"]).is_absolute() and Path(d["path"]).is_file()
        assert Path(d["path"]) == m.path.resolve()
    baseline = next(d for d in data if d["name"] == "al_shyyab_2005")
    assert baseline["model_name"] == "al-shyyab-kahraman-2005"
    # the source checkout's models/ folder is what is installed as gear_casadi.models
    assert Path(baseline["path"]).parent == (ROOT / "models").resolve()


def test_multi_line_and_missing_fields(monkeypatch, capsys, tmp_path):
    fake = (
        ShippedModel("a_model", tmp_path / "a_model.toml", "model-a", "first line\n   second line"),
        ShippedModel("broken", tmp_path / "broken.toml", "", ""),  # a file that did not parse
    )
    monkeypatch.setattr(catalogue, "shipped_models", lambda: fake)
    assert main(["models"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2
    assert lines[0].split() == ["a_model", "model-a", "first", "line", "second", "line",
                                str((tmp_path / "a_model.toml").resolve())]
    assert lines[1].split() == ["broken", "-", "-", str((tmp_path / "broken.toml").resolve())]
    assert main(["models", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data[0]["description"] == "first line second line"
    assert data[1] == {"name": "broken", "model_name": "", "description": "",
                       "path": str((tmp_path / "broken.toml").resolve())}


def test_no_models_found_exits_1(monkeypatch, capsys):
    monkeypatch.setattr(catalogue, "shipped_models", lambda: ())
    assert main(["models"]) == 1
    out, err = capsys.readouterr()
    assert out == "" and "no *.toml model files" in err


@pytest.mark.parametrize("args", [["models", "--bogus"], ["models", "al_shyyab_2005"]])
def test_bad_usage_exits_2(args, capsys):
    assert main(args) == 2
    assert "unrecognized arguments" in capsys.readouterr().err
