"""Reduction of the dimensional gear train to the dimensionless Eq. (5).

Follows Eq. (4a-m) and (5c,d) of Al-shyyab & Kahraman (2005) literally.  Three
points where the paper disagrees with itself are left visible rather than
patched (see docs/model.md):

* Table 1's printed inertias give ``omega_bar_11 = sqrt(k1m/m1) ~ 9862 rad/s``,
  while Sec. 4.1 quotes 9874 rad/s.  The characteristic frequency is whatever
  the model file says (``scales.frequency``); omitted, it is omega_bar_11.
* The damping ratios of Eq. (4j-m) computed from Table 1's c1, c2 are about
  0.027, 0.015, 0.021, 0.049 -- not the "zeta = 0.05" of Sec. 4.1, which is
  defined with the single-pair masses m12, m34 (reported here as
  ``zeta_single_pair``).
* Static equilibrium in the sign convention of Eq. (2) needs T4 < 0 (f2 < 0,
  mesh forces +1000 N and -500 N at T1 = 100 N m); the paper's results use
  f2 > 0.  ``load.output_torque_sign`` chooses ("paper" by default).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .parameters import DimensionalParameters, DimensionlessParameters

__all__ = ["Reduction", "reduce_dimensional"]


@dataclass(frozen=True)
class Reduction:
    """Every intermediate quantity of Eq. (4)-(5), for reporting and checks."""

    parameters: DimensionlessParameters
    equivalent_masses: np.ndarray  # m1, m2, m3 of Eq. (4a-c), kg
    omega_bar: np.ndarray  # (2, 2) omega_bar_ij of Eq. (4f-i), rad/s
    characteristic_frequency: float  # omega_c, rad/s
    characteristic_frequency_source: str  # "model file" or "omega_bar_11"
    characteristic_length: float  # b_c, m
    output_torque: float  # T4 used, N m
    zeta_single_pair: np.ndarray  # c_i / (2 sqrt(k_im m_ij)), Sec. 4.1 definition
    # Mean mesh forces k_im g_i b_c of the static solution of Eq. (5a) with
    # kappa = 1 and both meshes in contact, N.  Signed in the convention of
    # Eq. (1): negative means contact on the p_i < -b_i flank.
    static_mesh_force: np.ndarray

    @property
    def natural_frequencies_rad_s(self) -> np.ndarray:
        """The natural frequencies omega_n1, omega_n2 times omega_c, rad/s."""
        return self.parameters.natural_frequencies * self.characteristic_frequency


def reduce_dimensional(d: DimensionalParameters) -> Reduction:
    """Apply Eq. (4)-(5) to a dimensional model.

    Takes validated dimensional parameters (see :mod:`gear_casadi.model.modelfile`;
    every quantity positive where Eq. (4) divides by it) and returns the
    :class:`Reduction` with the dimensionless coefficients and every
    intermediate quantity.  Raises nothing for validated input.
    """
    r1, r2, r3, r4 = d.base_radius
    I1, I2, I3, I4 = d.inertia
    I23 = I2 + I3  # rigid middle shaft: theta_2 = theta_3
    k1m, k2m = d.mean_stiffness
    c1, c2 = d.damping

    m1 = I1 * I23 / (r1**2 * I23 + I1 * r2**2)  # Eq. (4a)
    m2 = I23 / (r2 * r3)  # Eq. (4b)
    m3 = I4 * I23 / (r4**2 * I23 + I4 * r3**2)  # Eq. (4c)

    # Eq. (4f-i): row = equation of p_i, column = mesh j.
    wbar = np.sqrt(np.array([[k1m / m1, k2m / m2], [k1m / m2, k2m / m3]]))
    # Eq. (4j-m)
    zeta = np.array([
        [c1 / (2 * m1 * wbar[0, 0]), c2 / (2 * m2 * wbar[0, 1])],
        [c1 / (2 * m2 * wbar[1, 0]), c2 / (2 * m3 * wbar[1, 1])],
    ])
    # numpy scalars: an overflowing scale gives inf (reported by field by the model-file
    # checks) instead of Python's OverflowError
    if d.frequency_scale is None:
        wc, wc_src = np.float64(wbar[0, 0]), "omega_bar_11"
    else:
        wc, wc_src = np.float64(d.frequency_scale), "model file"
    bc = np.float64(d.length_scale)

    if d.output_torque is not None:
        t4 = d.output_torque
    else:
        # Static torque balance of the rigid middle shaft, r2 F1 + r3 F2 = 0 with
        # F1 = T1/r1 and T4 = r4 F2, gives T4 = -r2 r4 T1 / (r1 r3) in the sign
        # convention of Eq. (2).  The paper's results use the opposite sign
        # (f2 = +4 f1 ~ 0.185, Sec. 4.1), which is the default "paper" reading.
        magnitude = r2 * r4 * d.input_torque / (r1 * r3)
        t4 = magnitude if d.output_torque_sign == "paper" else -magnitude

    scale1 = r1 / (I1 * wc**2 * bc)  # Eq. (5c)
    scale2 = r4 / (I4 * wc**2 * bc)  # Eq. (5d)
    force = np.array([scale1 * d.input_torque, scale2 * t4])
    nl = max(len(d.input_torque_harmonics), len(d.output_torque_harmonics))
    fh = np.zeros((2, nl, 2))
    fh[0, : len(d.input_torque_harmonics)] = scale1 * d.input_torque_harmonics
    fh[1, : len(d.output_torque_harmonics)] = scale2 * d.output_torque_harmonics

    params = DimensionlessParameters(
        omega_squared=(wbar / wc) ** 2,
        zeta=zeta,
        force=force,
        backlash=d.half_backlash / bc,
        stiffness_harmonics=d.stiffness_harmonics.copy(),
        frequency_ratio=d.frequency_ratio,
        force_harmonics=fh,
        transmission_error_harmonics=d.transmission_error_harmonics / bc,
    )
    m12 = I1 * I2 / (r1**2 * I2 + r2**2 * I1)
    m34 = I3 * I4 / (r3**2 * I4 + r4**2 * I3)
    zeta_sp = np.array([c1 / (2 * np.sqrt(k1m * m12)), c2 / (2 * np.sqrt(k2m * m34))])
    # Static solution of Eq. (5a) with kappa = 1: omega^2 g = f.  The linear
    # problem does not care which flank is in contact, so g < 0 is a valid
    # answer (the p_i < -b_i flank) and the force keeps its sign.
    try:
        g_static = np.linalg.solve(params.omega_squared, force)
    except np.linalg.LinAlgError:  # a singular reduction: reported by the model-file checks
        g_static = np.full(2, np.nan)
    static_force = d.mean_stiffness * g_static * bc
    return Reduction(
        parameters=params,
        equivalent_masses=np.array([m1, m2, m3]),
        omega_bar=wbar,
        characteristic_frequency=float(wc),
        characteristic_frequency_source=wc_src,
        characteristic_length=bc,
        output_torque=float(t4),
        zeta_single_pair=zeta_sp,
        static_mesh_force=static_force,
    )
