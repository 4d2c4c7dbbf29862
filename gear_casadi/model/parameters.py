"""Parameter sets of the model layer: the dimensional Table 1 form, the dimensionless Eq. (5) form of
the two-mesh train, and the general dimensionless form that every model reduces to.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from .excitation import ExcitationBases, excitation_bases

__all__ = ["DimensionalParameters", "DimensionlessParameters", "SystemParameters"]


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

    def system_parameters(self) -> "SystemParameters":
        """The same train in the general form: W = omega_ij^2, D = 2 zeta_ij omega_ij (Eq. 5a).

        Coordinates p1, p2, elements mesh1, mesh2 with frequencies Lambda and n Lambda.
        ``element_damping`` is diag(W^-1 D), which is c_j omega_c / k_jm for coefficients that
        come from Eq. (4); for arbitrary dimensionless coefficients it is that diagonal's
        reading.
        """
        w = np.asarray(self.omega_squared, dtype=float)
        d = 2.0 * np.asarray(self.zeta, dtype=float) * np.sqrt(w)
        return SystemParameters(
            coordinate_names=("p1", "p2"), element_names=("mesh1", "mesh2"),
            stiffness_matrix=w.copy(), damping_matrix=d, force=np.asarray(self.force, dtype=float).copy(),
            backlash=np.asarray(self.backlash, dtype=float).copy(),
            frequency_ratios=(Fraction(1), Fraction(self.frequency_ratio)),
            stiffness_harmonics=np.asarray(self.stiffness_harmonics, dtype=float).copy(),
            force_harmonics=np.asarray(self.force_harmonics, dtype=float).copy(),
            transmission_error_harmonics=np.asarray(self.transmission_error_harmonics, dtype=float).copy(),
            element_damping=_diag_solve(w, d),
        )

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


def _diag_solve(w: np.ndarray, d: np.ndarray) -> np.ndarray:
    """diag(W^-1 D), NaN for a singular W (which the model-file checks then report by field)."""
    try:
        return np.diag(np.linalg.solve(w, d)).copy()
    except np.linalg.LinAlgError:
        return np.full(w.shape[1], np.nan)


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




@dataclass(frozen=True)
class SystemParameters:
    """The general dimensionless form that every model reduces to.

    With coordinates q (N of them: the deflections of the meshes and couplings of a tree
    train, p1, p2 of Eq. 5a for the paper's train) and elements (E of them: meshes and
    couplings, each with a stiffness, a damping and a dead zone) whose deflections are
    ``delta = Gamma q``::

        q'' + D Gamma q' + W diag(kappa(t)) g(Gamma q) = f(t)

    Attributes
    ----------
    coordinate_names, element_names : the N coordinates and the E elements.
    stiffness_matrix : (N, E) W.  For the paper's train W = omega_ij^2 of Eq. (5a).
    damping_matrix : (N, E) D.  For the paper's train D = 2 zeta_ij omega_ij.
    force : (N,) mean f.
    backlash : (E,) half clearances b of the dead zones g (Eq. 5b); 0 = no clearance.
    frequency_ratios : (E,) each element's excitation frequency over the reference mesh
        frequency Lambda, as Fractions (0 for an element without parametric excitation).
    stiffness_harmonics : (E, K, 2) ``[cos, sin]`` of kappa_e - 1 at h times the
        element's own frequency.
    force_harmonics : (N, L, 2) ``[cos, sin]`` of f at l Lambda.
    transmission_error_harmonics : (E, M, 2) ``[cos, sin]`` of e_e at h times the
        element's own frequency; in a tree train e is part of the coordinate (the mesh
        deflection includes it) and enters f as ``+ e''``.
    element_damping : (E,) c_e omega_c / k_e, the damping of each element relative to its
        stiffness, for element forces (``kappa g + element_damping * delta'``).
    element_map : (E, N) Gamma, or None for the identity (every coordinate is an element).
    coordinate_elements : with an element map, the element each coordinate is the deflection
        of (a spanning tree of a train with closed loops), or None.  Then the transmission
        errors e_c of those elements are part of the coordinates (f gets ``+ e_c''``) and
        every element's deflection is ``(Gamma q)_e + e_e - (Gamma e_c)_e``.
    """

    coordinate_names: tuple[str, ...]
    element_names: tuple[str, ...]
    stiffness_matrix: np.ndarray
    damping_matrix: np.ndarray
    force: np.ndarray
    backlash: np.ndarray
    frequency_ratios: tuple[Fraction, ...]
    stiffness_harmonics: np.ndarray
    force_harmonics: np.ndarray
    transmission_error_harmonics: np.ndarray
    element_damping: np.ndarray
    element_map: np.ndarray | None = None
    coordinate_elements: tuple[int, ...] | None = None

    @property
    def n_dof(self) -> int:
        return len(self.coordinate_names)

    @property
    def n_elements(self) -> int:
        return len(self.element_names)

    @property
    def gamma(self) -> np.ndarray:
        """Gamma as a matrix (the identity when ``element_map`` is None)."""
        return np.eye(self.n_dof) if self.element_map is None else np.asarray(self.element_map, dtype=float)

    @property
    def linear_stiffness(self) -> np.ndarray:
        """The (N, N) stiffness W Gamma of the linear time-invariant system (kappa = 1, all in contact)."""
        return self.stiffness_matrix @ self.gamma

    @property
    def natural_frequencies(self) -> np.ndarray:
        """Undamped natural frequencies of the linear time-invariant system, ascending, shape (N,).

        With kappa = 1 and every element in contact, g(q) = q - b sign(q) and the stiffness
        matrix is W Gamma; its eigenvalues are the squared dimensionless natural frequencies
        (real and positive for every model that reduction validates: W Gamma is similar to a
        symmetric positive-definite matrix).
        """
        eig = np.linalg.eigvals(self.linear_stiffness)
        return np.sort(np.sqrt(np.real(eig)))

    @property
    def excitation(self) -> ExcitationBases:
        """The base frequencies of the excitation and each element's multiple of one (:mod:`.excitation`)."""
        return excitation_bases(tuple(Fraction(r) for r in self.frequency_ratios))

    @property
    def excitation_period(self) -> int:
        """The common period of every excitation, in reference mesh periods 2 pi / Lambda.

        For a quasi-periodic train (several base frequencies) the period of the reference mesh's
        group: the excitation of the other groups does not repeat with it.
        """
        return self.excitation.reference_multiple

    def static_deflection(self) -> np.ndarray:
        """The dead-zone outputs g (E,) of the static solution with kappa = 1 and every element in contact.

        In contact g(Gamma q) = Gamma q - (a constant), so W Gamma y = f gives y and g = Gamma y;
        signed (g < 0: contact on the back flank).  The linear problem does not care which
        flank is in contact, so the force keeps its sign.
        """
        return self.gamma @ np.linalg.solve(self.linear_stiffness, self.force)
