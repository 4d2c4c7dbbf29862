"""``gear-casadi info``: JSON and text reports of a model's reduction."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gear_casadi import load_model
from gear_casadi.cli import main

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "models" / "al_shyyab_2005.toml"
DIMENSIONLESS = ROOT / "models" / "al_shyyab_2005_dimensionless.toml"
DISK = ROOT / "models" / "al_shyyab_2005_disk_inertia.toml"

COMMON_KEYS = {"name", "form", "source", "omega_squared", "zeta", "force", "backlash", "stiffness_harmonics",
               "frequency_ratio", "force_harmonics", "transmission_error_harmonics", "natural_frequencies",
               "dof", "coordinates", "elements", "stiffness_matrix", "damping_matrix", "mesh_frequency_ratios",
               "base_frequencies", "mesh_bases"}
DIMENSIONAL_KEYS = {"characteristic_frequency", "characteristic_frequency_source", "characteristic_length",
                    "equivalent_masses", "omega_bar", "output_torque", "zeta_single_pair", "static_mesh_force",
                    "natural_frequencies_rad_s", "inertia", "inertia_source", "mode_types"}


def info_json(capsys, path) -> dict:
    assert main(["info", str(path), "--json"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    return json.loads(out)


def test_json_dimensional(capsys):
    data = info_json(capsys, BASELINE)
    assert set(data) == COMMON_KEYS | DIMENSIONAL_KEYS
    assert data["form"] == "dimensional"
    assert data["source"] == str(BASELINE)
    assert data["frequency_ratio"] == 1
    assert np.shape(data["omega_squared"]) == (2, 2)
    assert np.shape(data["zeta"]) == (2, 2)
    assert data["natural_frequencies"] == pytest.approx([0.96, 1.86], abs=0.005)
    assert data["characteristic_frequency"] == 9874.0
    assert data["omega_bar"][0][0] == pytest.approx(9862.0, abs=0.5)
    assert data["force"][1] == pytest.approx(0.185, rel=0.01)
    assert data["backlash"] == [1.0, 1.0]
    assert data["inertia_source"] == "given"
    # the report is the model, not a second computation of it
    p = load_model(BASELINE).parameters
    np.testing.assert_array_equal(data["omega_squared"], p.omega_squared)
    np.testing.assert_array_equal(data["zeta"], p.zeta)
    np.testing.assert_array_equal(data["force"], p.force)


def test_json_dimensionless_has_no_dimensional_keys(capsys):
    data = info_json(capsys, DIMENSIONLESS)
    assert set(data) == COMMON_KEYS
    assert data["form"] == "dimensionless"
    assert "characteristic_frequency" not in data
    assert data["natural_frequencies"] == pytest.approx([0.96, 1.86], abs=0.005)


def test_json_disk_inertia(capsys):
    data = info_json(capsys, DISK)
    assert data["characteristic_frequency_source"] == "omega_bar_11"
    assert data["characteristic_frequency"] == pytest.approx(9877.0, abs=0.5)
    assert data["inertia_source"] == "solid-disk"


def test_json_fractional_ratio(tmp_path, capsys):
    text = DIMENSIONLESS.read_text().replace("frequency_ratio = 1", 'frequency_ratio = "3/2"')
    path = tmp_path / "n32.toml"
    path.write_text(text)
    assert info_json(capsys, path)["frequency_ratio"] == "3/2"


@pytest.mark.parametrize("path", [BASELINE, DIMENSIONLESS, DISK], ids=lambda p: p.stem)
def test_text_mode(capsys, path):
    assert main(["info", str(path)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert out.startswith(f"model: {load_model(path).name} (")
    assert "natural frequencies omega_n" in out
    assert "omega_ij^2 (Eq. 5a)" in out
    assert ("characteristic frequency omega_c" in out) == (path != DIMENSIONLESS)


def test_text_mode_reports_numbers(capsys):
    main(["info", str(BASELINE)])
    out = capsys.readouterr().out
    assert "9874 (model file; omega_bar_11 = 9861.99)" in out
    assert "[469.91" in out  # static mesh forces, paper sign


def test_usage_errors_exit_2(capsys):
    assert main(["info"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ")
    assert "Traceback" not in err
    assert main(["info", str(BASELINE), "--bogus"]) == 2
    assert "unrecognized arguments" in capsys.readouterr().err


def test_python_dash_m(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "gear_casadi", "info", str(BASELINE), "--json"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["name"] == "al-shyyab-kahraman-2005"
    assert data["natural_frequencies"] == pytest.approx([0.96, 1.86], abs=0.005)


def test_python_dash_m_bad_file_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(BASELINE.read_text().replace("length = 30e-6", "length = -30e-6"))
    proc = subprocess.run([sys.executable, "-m", "gear_casadi", "info", str(bad)],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.splitlines() == [
        f"error: {bad}: scales.length: expected a positive finite number (characteristic length b_c in m), got -3e-05"
    ]


# ---------------------------------------------------------------------------
# Topology models and shipped-model names
# ---------------------------------------------------------------------------

TOPOLOGY_KEYS = {"name", "form", "source", "dof", "coordinates", "elements", "stiffness_matrix", "damping_matrix",
                 "force", "backlash", "stiffness_harmonics", "force_harmonics", "transmission_error_harmonics",
                 "natural_frequencies", "mesh_frequency_ratios", "base_frequencies", "mesh_bases", "characteristic_frequency",
                 "characteristic_frequency_source", "characteristic_length", "coupling_twist_scale", "shafts",
                 "balance", "balanced", "net_power_per_unit_speed", "element_stiffness", "element_damping",
                 "static_mesh_force", "natural_frequencies_rad_s", "mesh_phases", "mesh_orders", "mode_types"}


def test_json_topology_three_mesh_chain(capsys):
    path = ROOT / "models" / "three_mesh_chain.toml"
    data = info_json(capsys, path)
    assert set(data) == TOPOLOGY_KEYS
    assert data["form"] == "topology" and data["dof"] == 3
    assert data["coordinates"] == ["stage1", "stage2", "stage3"]
    assert np.shape(data["stiffness_matrix"]) == (3, 3) and np.shape(data["damping_matrix"]) == (3, 3)
    assert data["mesh_frequency_ratios"] == {"stage1": 1, "stage2": "1/2", "stage3": "1/2"}
    # the torque chain 50 N m / r1 = 1250 N, x r2 / r3 = 2000 N, x r4 / r5 = 2500 N; load 400 N m
    np.testing.assert_allclose(data["static_mesh_force"], [1250.0, 2000.0, 2500.0], rtol=1e-12)
    assert data["balanced"] is True and data["balance"] == "output"
    out = {s["name"]: s for s in data["shafts"]}
    assert out["output"]["torque"] == pytest.approx(-400.0, rel=1e-12)
    assert [s["speed_ratio"] for s in data["shafts"]] == [1, "1/2", "1/4", "1/8"]
    np.testing.assert_allclose(np.asarray(data["natural_frequencies_rad_s"]) / data["characteristic_frequency"],
                               data["natural_frequencies"], rtol=1e-14)


def test_topology_text_report_names_every_element(capsys):
    assert main(["info", str(ROOT / "models" / "al_shyyab_2005_flexible_shaft.toml")]) == 0
    out = capsys.readouterr().out
    for word in ("shaft middle-a", "shaft middle-b", "mesh p1", "mesh p2", "coupling s23", "not balanced",
                 "degrees of freedom: 3 (p1, p2, s23)"):
        assert word in out


def test_model_argument_takes_a_shipped_model_name(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no models/ folder here: the name is looked up among the shipped models
    assert main(["info", "gear_pair", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["dof"] == 1 and data["natural_frequencies"] == pytest.approx([1.0], rel=1e-12)
    assert main(["info", "gear_pair.toml", "--json"]) == 0
    capsys.readouterr()
    assert main(["info", "no_such_model"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: no_such_model: no such file")
