"""Parameter sets of the model layer: the dimensional Table 1 form, the dimensionless Eq. (5) form of
the two-mesh train, and the general dimensionless form that every model reduces to.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

__all__ = ["DimensionalParameters", "DimensionlessParameters"]


@dataclass(frozen=True)
class DimensionlessParameters:
    """Coefficients of Eq. (5a)-(6d) for the two-mesh train.

    Attributes
    ----------
    omega_squared : (2, 2) array
        ``omega_ij**2`` of Eq. (5a); row i is the equation of p_i, column j the mesh.
    zeta : (2, 2) array
        ``zeta_ij``; the damping matrix of Eq. (5a) is ``2 zeta_ij omega_ij``.
    force : (2,) array
        Mean forces f_1^(1), f_1^(2) (Eq. 6c,d).
    backlash : (2,) array
        Half backlashes b_1, b_2 (Eq. 5b).
    stiffness_harmonics : (2, K, 2) array
        ``[cos, sin]`` coefficients of kappa_i at harmonic h = 1..K of the
        mesh's own frequency (Lambda for mesh 1, n*Lambda for mesh 2, Eq. 6a,b).
    frequency_ratio : Fraction
        n = Z2/Z3.
    force_harmonics : (2, L, 2) array
        ``[cos, sin]`` coefficients of f_i at l*Lambda, l = 1..L (Eq. 6c,d: the
        paper writes both forces at multiples of Lambda).
    transmission_error_harmonics : (2, M, 2) array
        ``[cos, sin]`` coefficients of e_i at h times the mesh's own frequency;
        they enter Eq. (5c,d) as ``+ e_i''``.
    """

    omega_squared: np.ndarray
    zeta: np.ndarray
    force: np.ndarray
    backlash: np.ndarray
    stiffness_harmonics: np.ndarray
    frequency_ratio: Fraction
    force_harmonics: np.ndarray
    transmission_error_harmonics: np.ndarray

    @property
    def natural_frequencies(self) -> np.ndarray:
        """Undamped natural frequencies of the linear time-invariant system.

        With kappa = 1 and the gears in contact (g_i = p_i - b_i), Eq. (5a) has
        the stiffness matrix ``omega_squared``; its eigenvalues are the squared
        dimensionless natural frequencies.  Returns them ascending, shape (2,).
        """
        eig = np.linalg.eigvals(self.omega_squared)
        return np.sort(np.sqrt(np.real(eig)))

    def as_dict(self) -> dict[str, Any]:
        """Every coefficient as plain lists and numbers, keyed like the model file.

        The frequency ratio is an int when whole, else the string ``"p/q"``.
        """
        n = self.frequency_ratio
        return {
            "omega_squared": self.omega_squared.tolist(),
            "zeta": self.zeta.tolist(),
            "force": self.force.tolist(),
            "backlash": self.backlash.tolist(),
            "stiffness_harmonics": self.stiffness_harmonics.tolist(),
            "frequency_ratio": int(n) if n.denominator == 1 else f"{n.numerator}/{n.denominator}",
            "force_harmonics": self.force_harmonics.tolist(),
            "transmission_error_harmonics": self.transmission_error_harmonics.tolist(),
        }


@dataclass(frozen=True)
class DimensionalParameters:
    """The dimensional description (Table 1 form), in SI units."""

    base_radius: np.ndarray  # (4,) m
    inertia: np.ndarray  # (4,) kg m^2
    inertia_source: str  # "given" or "solid-disk" (I = m r^2 / 2)
    mean_stiffness: np.ndarray  # (2,) N/m
    damping: np.ndarray  # (2,) N s/m
    half_backlash: np.ndarray  # (2,) m
    stiffness_harmonics: np.ndarray  # (2, K, 2)
    frequency_ratio: Fraction
    transmission_error_harmonics: np.ndarray  # (2, M, 2) m
    input_torque: float  # N m
    output_torque: float | None  # N m; None = static equilibrium
    output_torque_sign: str  # "paper" or "equation-2"
    input_torque_harmonics: np.ndarray  # (L, 2) N m
    output_torque_harmonics: np.ndarray  # (L, 2) N m
    length_scale: float  # b_c, m
    frequency_scale: float | None  # omega_c, rad/s; None = omega_bar_11


