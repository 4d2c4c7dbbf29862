"""Eq. (4)-(5): the reduction of Table 1 to the dimensionless coefficients, checked independently."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from gear_casadi import ModelFileError, load_model

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "models" / "al_shyyab_2005.toml"
DIMENSIONLESS = ROOT / "models" / "al_shyyab_2005_dimensionless.toml"
DISK = ROOT / "models" / "al_shyyab_2005_disk_inertia.toml"
EQUATION2 = ROOT / "tests" / "data" / "al_shyyab_2005_equation2.toml"

# Table 1 and Sec. 4.1, typed in again rather than read from the model file.
R = np.array([0.10, 0.05, 0.10, 0.05])  # base radii, m
I = np.array([0.074, 0.0046, 0.0375, 0.0023])  # inertias as printed, kg m^2
MASS = np.array([14.81, 3.7, 7.4, 1.85])  # kg
K1, K2 = 5e8, 2.5e8  # N/m
C1, C2 = 2721.0, 1360.0  # N s/m
T1 = 100.0  # N m
BC = 30e-6  # m
WC = 9874.0  # rad/s


@pytest.fixture(scope="module")
def baseline():
    return load_model(BASELINE)


def physical_matrices(inertia):
    """The 3-DOF rigid-shaft train (theta1, theta23, theta4) before any reduction.

    Mesh deflections are delta1 = r1 theta1 + r2 theta23 and
    delta2 = r3 theta23 + r4 theta4 (Eq. 1 without errors); returns the inertia
    matrix, the stiffness matrix and the two mesh vectors a_j (delta_j = a_j . theta).
    """
    a1 = np.array([R[0], R[1], 0.0])
    a2 = np.array([0.0, R[2], R[3]])
    M = np.diag([inertia[0], inertia[1] + inertia[2], inertia[3]])
    K = K1 * np.outer(a1, a1) + K2 * np.outer(a2, a2)
    return M, K, a1, a2


def quasi_static_mesh_forces(inertia, t4):
    """Constant mesh forces of the train under constant T1, T4.

    If the torques do not balance, the whole train accelerates uniformly along
    its rigid-body mode n while the meshes carry constant forces: theta =
    theta_s + alpha t^2 n / 2 with K theta_s = T - alpha M n and n . (T - alpha M n) = 0.
    """
    M, K, a1, a2 = physical_matrices(inertia)
    n = np.array([-R[1] / R[0], 1.0, -R[2] / R[3]])  # a1 . n = a2 . n = 0
    T = np.array([T1, 0.0, t4])
    alpha = n @ T / (n @ M @ n)
    rhs = T - alpha * M @ n
    theta_s = np.linalg.lstsq(K, rhs, rcond=None)[0]
    return np.array([K1 * a1 @ theta_s, K2 * a2 @ theta_s]), n @ T


# ---------------------------------------------------------------------------
# Eq. (4a-m) from Table 1 by hand
# ---------------------------------------------------------------------------

def test_equivalent_masses_and_frequencies_by_hand(baseline):
    r1, r2, r3, r4 = R
    i23 = I[1] + I[2]
    m1 = 1.0 / (r1**2 / I[0] + r2**2 / i23)  # = I1 I23 / (r1^2 I23 + I1 r2^2)
    m2 = i23 / (r2 * r3)
    m3 = 1.0 / (r4**2 / I[3] + r3**2 / i23)
    red = baseline.reduction
    np.testing.assert_allclose(red.equivalent_masses, [m1, m2, m3], rtol=1e-13)
    wbar = np.sqrt([[K1 / m1, K2 / m2], [K1 / m2, K2 / m3]])
    np.testing.assert_allclose(red.omega_bar, wbar, rtol=1e-13)
    # Table 1's printed inertias give 9862 rad/s, not the 9874 rad/s quoted in Sec. 4.1.
    assert red.omega_bar[0, 0] == pytest.approx(9862.0, abs=0.5)
    assert red.characteristic_frequency == WC
    assert red.characteristic_frequency_source == "model file"
    np.testing.assert_allclose(baseline.parameters.omega_squared, (wbar / WC) ** 2, rtol=1e-13)


def test_damping_ratios_eq_4jm(baseline):
    zeta = baseline.parameters.zeta
    np.testing.assert_allclose(zeta, [[0.027, 0.015], [0.021, 0.049]], atol=6e-4)
    # c_j / (2 m_i wbar_ij) written as c_j / (2 sqrt(k_j m_i)): the same number by another route
    m = baseline.reduction.equivalent_masses
    by_hand = [[C1 / (2 * np.sqrt(K1 * m[0])), C2 / (2 * np.sqrt(K2 * m[1]))],
               [C1 / (2 * np.sqrt(K1 * m[1])), C2 / (2 * np.sqrt(K2 * m[2]))]]
    np.testing.assert_allclose(zeta, by_hand, rtol=1e-13)


def test_single_pair_damping_ratio_is_the_papers_005(baseline):
    m12 = I[0] * I[1] / (R[0] ** 2 * I[1] + R[1] ** 2 * I[0])
    m34 = I[2] * I[3] / (R[2] ** 2 * I[3] + R[3] ** 2 * I[2])
    expected = [C1 / (2 * np.sqrt(K1 * m12)), C2 / (2 * np.sqrt(K2 * m34))]
    np.testing.assert_allclose(baseline.reduction.zeta_single_pair, expected, rtol=1e-13)
    np.testing.assert_allclose(expected, 0.05, atol=2e-4)


def test_mean_forces_eq_5cd(baseline):
    f = baseline.parameters.force
    t4 = R[1] * R[3] * T1 / (R[0] * R[2])  # 25 N m, the paper's sign
    np.testing.assert_allclose(f, [R[0] * T1 / (I[0] * WC**2 * BC), R[3] * t4 / (I[3] * WC**2 * BC)], rtol=1e-13)
    assert f[1] == pytest.approx(4 * f[0], rel=0.01)  # "f_1^(2) = 4 f_1^(1)"
    assert f[1] == pytest.approx(0.185, rel=0.01)
    assert baseline.reduction.output_torque == pytest.approx(25.0, rel=1e-14)
    np.testing.assert_array_equal(baseline.parameters.backlash, [1.0, 1.0])


def test_natural_frequencies_match_the_physical_train(baseline):
    """omega_n1 ~ 0.96, omega_n2 ~ 1.86 (Sec. 4.1), and the same from the 3-DOF eigenproblem."""
    wn = baseline.natural_frequencies
    assert wn[0] == pytest.approx(0.96, abs=0.005)
    assert wn[1] == pytest.approx(1.86, abs=0.005)
    M, K, _, _ = physical_matrices(I)
    lam = scipy.linalg.eigh(K, M, eigvals_only=True)
    assert abs(lam[0]) < 1e-6 * lam[2]  # the rigid-body mode
    np.testing.assert_allclose(wn * WC, np.sqrt(lam[1:]), rtol=1e-10)
    np.testing.assert_allclose(baseline.reduction.natural_frequencies_rad_s, np.sqrt(lam[1:]), rtol=1e-10)


# ---------------------------------------------------------------------------
# The other readings of Table 1
# ---------------------------------------------------------------------------

def test_disk_inertia_model_gives_the_papers_quoted_values():
    model = load_model(DISK)
    red = model.reduction
    np.testing.assert_allclose(model.dimensional.inertia, 0.5 * MASS * R**2, rtol=1e-15)
    assert red.omega_bar[0, 0] == pytest.approx(9877.0, abs=0.5)
    assert red.characteristic_frequency == red.omega_bar[0, 0]
    assert red.characteristic_frequency_source == "omega_bar_11"
    assert model.parameters.omega_squared[0, 0] == pytest.approx(1.0, rel=1e-14)
    assert model.parameters.force[1] == pytest.approx(0.1847, abs=5e-5)
    assert model.natural_frequencies == pytest.approx([0.96, 1.86], abs=0.005)


def test_dimensionless_file_is_the_rounded_reduction(baseline):
    nd = load_model(DIMENSIONLESS).parameters
    p = baseline.parameters
    # The file carries 6 significant digits (relative rounding up to 1e-5 for
    # leading digits of 1..9).
    for name in ("omega_squared", "zeta", "force", "backlash", "stiffness_harmonics"):
        np.testing.assert_allclose(getattr(nd, name), getattr(p, name), rtol=1e-5, err_msg=name)
    assert nd.frequency_ratio == p.frequency_ratio == Fraction(1)
    np.testing.assert_allclose(load_model(DIMENSIONLESS).natural_frequencies, baseline.natural_frequencies, rtol=1e-5)


def test_equation2_sign_is_static_equilibrium():
    """By hand: F1 = T1/r1 = 1000 N; the middle shaft balances r2 F1 + r3 F2 = 0, so F2 = -500 N."""
    model = load_model(EQUATION2)
    red = model.reduction
    t4 = -R[1] * R[3] * T1 / (R[0] * R[2])
    assert t4 == pytest.approx(-25.0, rel=1e-14)
    assert red.output_torque == pytest.approx(t4, rel=1e-14)
    assert model.parameters.force[1] < 0
    assert model.parameters.force[1] == pytest.approx(-4 * model.parameters.force[0], rel=0.01)
    np.testing.assert_allclose(red.static_mesh_force, [T1 / R[0], -R[1] * T1 / (R[0] * R[2])], rtol=1e-10)
    np.testing.assert_allclose(red.static_mesh_force, [1000.0, -500.0], rtol=1e-10)
    forces, unbalance = quasi_static_mesh_forces(I, t4)
    assert abs(unbalance) < 1e-12  # no rigid-body acceleration: a true equilibrium
    np.testing.assert_allclose(forces, [1000.0, -500.0], rtol=1e-10)


def test_paper_sign_gives_470_and_370_newton(baseline):
    red = baseline.reduction
    np.testing.assert_allclose(red.static_mesh_force, [470.0, 370.0], rtol=0.01)
    # The same numbers from the physical train: the torques do not balance, so it
    # accelerates as a rigid body while the meshes carry these constant forces.
    forces, unbalance = quasi_static_mesh_forces(I, +25.0)
    assert abs(unbalance) > 1.0
    np.testing.assert_allclose(red.static_mesh_force, forces, rtol=1e-10)


def test_static_forces_do_not_depend_on_the_scales(baseline):
    other = baseline.with_overrides({"scales.frequency": 5000.0, "scales.length": 1e-5})
    np.testing.assert_allclose(other.reduction.static_mesh_force, baseline.reduction.static_mesh_force, rtol=1e-12)


def test_torque_and_error_harmonics_scale_like_eq_5cd(baseline):
    model = baseline.with_overrides({
        "load.input_torque_harmonics": [[10.0, 0.0], [0.0, 5.0]],
        "load.output_torque_harmonics": [[2.0, 1.0]],
        "meshes.transmission_error_harmonics": [[[3e-6, 0.0]], [[0.0, 1.5e-6], [6e-6, 0.0]]],
    })
    p = model.parameters
    s1 = R[0] / (I[0] * WC**2 * BC)
    s4 = R[3] / (I[3] * WC**2 * BC)
    np.testing.assert_allclose(p.force_harmonics, [[[10 * s1, 0], [0, 5 * s1]], [[2 * s4, s4], [0, 0]]], rtol=1e-13)
    np.testing.assert_allclose(p.transmission_error_harmonics, [[[0.1, 0.0], [0.0, 0.0]], [[0.0, 0.05], [0.2, 0.0]]],
                               rtol=1e-12)
    np.testing.assert_array_equal(p.force, baseline.parameters.force)


# ---------------------------------------------------------------------------
# with_overrides
# ---------------------------------------------------------------------------

def test_override_input_torque_halves_forces(baseline):
    half = baseline.with_overrides({"load.input_torque": 50})
    np.testing.assert_allclose(half.parameters.force, baseline.parameters.force / 2, rtol=1e-14)
    np.testing.assert_allclose(half.reduction.static_mesh_force, baseline.reduction.static_mesh_force / 2, rtol=1e-12)
    np.testing.assert_array_equal(half.parameters.omega_squared, baseline.parameters.omega_squared)
    assert baseline.document["load"]["input_torque"] == 100.0  # the original is untouched
    assert baseline.parameters.force[0] == pytest.approx(0.04620, abs=1e-5)


def test_bare_key_equals_dotted_key(baseline):
    a = baseline.with_overrides({"input_torque": 150.0})
    b = baseline.with_overrides({"load.input_torque": 150.0})
    np.testing.assert_array_equal(a.parameters.force, b.parameters.force)
    np.testing.assert_allclose(a.parameters.force, 1.5 * baseline.parameters.force, rtol=1e-14)


def test_override_damping_scales_zeta(baseline):
    """Fig. 23's zeta = 0.075 read as c1, c2 scaled by 0.075/0.05."""
    z = baseline.with_overrides({"meshes.damping": np.array([C1, C2]) * 1.5})
    np.testing.assert_allclose(z.parameters.zeta, 1.5 * baseline.parameters.zeta, rtol=1e-14)
    np.testing.assert_allclose(z.reduction.zeta_single_pair, [0.075, 0.075], atol=3e-4)


def test_override_characteristic_frequency(baseline):
    own = baseline.with_overrides({"scales.frequency": None})
    red = own.reduction
    assert red.characteristic_frequency_source == "omega_bar_11"
    assert own.parameters.omega_squared[0, 0] == pytest.approx(1.0, rel=1e-14)
    ratio = (WC / red.characteristic_frequency) ** 2
    np.testing.assert_allclose(own.parameters.omega_squared, baseline.parameters.omega_squared * ratio, rtol=1e-13)
    np.testing.assert_allclose(own.parameters.force, baseline.parameters.force * ratio, rtol=1e-13)
    # Only time is rescaled: the natural frequencies in rad/s stay put.
    np.testing.assert_allclose(red.natural_frequencies_rad_s, baseline.reduction.natural_frequencies_rad_s, rtol=1e-12)


def test_override_none_removes_a_key(baseline):
    given = baseline.with_overrides({"load.output_torque_sign": None, "load.output_torque": -25.0})
    eq2 = load_model(EQUATION2)
    np.testing.assert_allclose(given.parameters.force, eq2.parameters.force, rtol=1e-14)
    assert "output_torque_sign" not in given.document["load"]


def test_override_dimensionless_with_numpy_and_fraction():
    model = load_model(DIMENSIONLESS)
    other = model.with_overrides({"zeta": np.float64(0.05), "dimensionless.frequency_ratio": Fraction(3, 2),
                                  "backlash": np.array([1 / 3, 1 / 3])})
    np.testing.assert_array_equal(other.parameters.zeta, np.full((2, 2), 0.05))
    assert other.parameters.frequency_ratio == Fraction(3, 2)
    np.testing.assert_allclose(other.parameters.backlash, [1 / 3, 1 / 3])


@pytest.mark.parametrize("key, fragment", [
    ("load.torque", "not a field of this dimensional model"),
    ("input_torqe", "did you mean 'input_torque'"),
    ("dimensionless.zeta", "not a field of this dimensional model"),
    ("gear.inertia", "did you mean 'gears.inertia'"),
    ("", "not a field"),
])
def test_bad_override_key(baseline, key, fragment):
    with pytest.raises(ModelFileError) as info:
        baseline.with_overrides({key: 1.0})
    assert info.value.field == key
    assert info.value.path == str(BASELINE)
    assert fragment in info.value.detail
    assert "load.input_torque" in info.value.detail


def test_bad_override_value_says_so(baseline):
    with pytest.raises(ModelFileError) as info:
        baseline.with_overrides({"scales.length": -1.0})
    assert info.value.field == "scales.length"
    assert info.value.detail.endswith("got -1.0 (set by an override)")


def test_override_conflict_is_reported(baseline):
    with pytest.raises(ModelFileError, match=r"load\.output_torque_sign: expected either load\.output_torque"):
        baseline.with_overrides({"load.output_torque": 25.0})


def test_overrides_must_be_a_mapping(baseline):
    with pytest.raises(ModelFileError, match="expected a mapping"):
        baseline.with_overrides([("load.input_torque", 50.0)])
