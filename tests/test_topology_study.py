"""Study parameters of topology models: named fields, the paper's convenience names, clear refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gear_casadi import ParameterError, load_model
from gear_casadi.model.overrides import apply_overrides

ROOT = Path(__file__).resolve().parents[1]
CHAIN = ROOT / "models" / "three_mesh_chain.toml"
FLEXIBLE = ROOT / "models" / "al_shyyab_2005_flexible_shaft.toml"


def test_named_fields_change_the_equations_they_name():
    model = load_model(CHAIN)
    base = model.system()
    stiffer = apply_overrides(model, {"mesh.stage1.mean_stiffness": 6e8})
    # W = S^-1 R J^-1 R^T K S / omega_c^2: doubling k_1 doubles column 1 of W; omega_c is that of
    # the reference mesh (stage1), so it grows by sqrt(2) and every entry is divided by 2 ...
    ratio = stiffer.parameter("stiffness_matrix") / np.where(base.parameter("stiffness_matrix") == 0, np.nan,
                                                            base.parameter("stiffness_matrix"))
    np.testing.assert_allclose(ratio[:, 0][~np.isnan(ratio[:, 0])], 1.0, rtol=1e-12)
    np.testing.assert_allclose(ratio[:, 1:][~np.isnan(ratio[:, 1:])], 0.5, rtol=1e-12)
    torque = apply_overrides(model, {"shaft.input.torque": 100.0})
    np.testing.assert_allclose(torque.parameter("force"), 2 * base.parameter("force"), rtol=1e-12)
    flex = load_model(FLEXIBLE)
    soft, hard = (apply_overrides(flex, {"coupling.s23.stiffness": k}) for k in (1e5, 1e7))
    assert soft.parameter("stiffness_matrix")[2, 2] < hard.parameter("stiffness_matrix")[2, 2]


def test_convenience_names_set_every_mesh():
    model = load_model(CHAIN)
    s = apply_overrides(model, {"damping_ratio": 0.1, "stiffness_amplitude": 0.15})
    base = model.system()
    # Table ratios 0.05 -> 0.1 doubles every mesh damping, hence D
    np.testing.assert_allclose(s.parameter("damping_matrix"), 2 * base.parameter("damping_matrix"), rtol=1e-12)
    np.testing.assert_array_equal(s.parameter("stiffness_harmonics")[:, 0], [[0.15, 0.0]] * 3)


def test_two_mesh_coefficients_are_refused_with_the_names_to_use():
    model = load_model(CHAIN)
    with pytest.raises(ParameterError, match="varied through its named fields, e.g. shaft.input"):
        apply_overrides(model, {"zeta": 0.05})
    with pytest.raises(ParameterError, match="did you mean 'mesh.stage1.mean_stiffness'"):
        apply_overrides(model, {"mesh.stag1.mean_stiffness": 3e8})
    with pytest.raises(ParameterError, match="mesh.stage1.mean_stiffness.*positive"):
        apply_overrides(model, {"mesh.stage1.mean_stiffness": -1.0})
