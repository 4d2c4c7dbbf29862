"""Shaft rotations from the coordinates: what an encoder or a torque meter on a shaft sees.

The coordinates are element deflections; the rotations of the bodies (shafts, planets) follow
from them up to the running motion.  With the deflection matrix R of the coordinates' elements
(delta_c = R theta + e_c, each rotation in its body's running direction) and the inertias J::

    theta = P (delta_c - e_c),   P = (I - u u^T J / (u^T J u)) R^+

where u is the running motion (R u = 0): the vibration about the rigid-body motion that carries
no angular momentum (the rigid-body part is the mean speed itself).  A fixed shaft does not
turn.  Defined for the forms with units: the topology form (every shaft and planet) and the
paper's dimensional form (shafts "input" (gear 1), "intermediate" (gears 2 and 3), "output"
(gear 4)); a dimensionless model has no radii.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .system import MechanicalSystem

__all__ = ["Modes", "ShaftRotations", "natural_modes", "shaft_rotations"]


@dataclass(frozen=True)
class ShaftRotations:
    """The map from a model's coordinates to the rotations of its turning bodies (rad)."""

    names: tuple[str, ...]  # the bodies that turn
    matrix: np.ndarray  # (bodies, coordinates): rad per m of deflection, P above
    scale: np.ndarray  # (coordinates,): m per dimensionless unit
    error_elements: tuple[int, ...]  # the element whose transmission error each coordinate carries

    def rotations(self, system: MechanicalSystem, times, states, mesh_frequency: float, *, theta=None) -> np.ndarray:
        """theta (len(times), bodies) in rad from states (len(times), 2N) at dimensionless times."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        x = np.asarray(states, dtype=float).reshape(len(t), system.n_state)
        pars = system.layout.unpack(system.theta if theta is None else theta)
        te = pars["transmission_error_harmonics"]  # (E, M, 2), dimensionless, at each element's frequency
        ratio = pars["frequency_ratio"]
        delta = x[:, : system.n_dof] * self.scale[None, :]
        if te.shape[1]:
            h = np.arange(1, te.shape[1] + 1)
            for i, e in enumerate(self.error_elements):
                ph = np.outer(t, h) * ratio[e] * mesh_frequency
                delta[:, i] -= self.scale[i] * (np.cos(ph) @ te[e, :, 0] + np.sin(ph) @ te[e, :, 1])
        return delta @ self.matrix.T


def _map(R: np.ndarray, J: np.ndarray) -> np.ndarray:
    Rp = np.linalg.pinv(R)
    if R.shape[1] > R.shape[0]:
        u = np.linalg.svd(R)[2][-1]
        Ju = J * u
        return (np.eye(len(J)) - np.outer(u, Ju) / float(u @ Ju)) @ Rp
    return Rp


def shaft_rotations(model) -> ShaftRotations | None:
    """The rotation map of a model (module docstring); None for the dimensionless form."""
    if model.form == "topology":
        red = model.reduction
        ce = red.coordinate_elements or tuple(range(model.n_dof))
        return ShaftRotations(names=tuple(red.free_shafts), matrix=np.asarray(red.rotation_map),
                              scale=np.asarray(red.element_scale)[list(ce)], error_elements=tuple(ce))
    if model.form == "dimensional":
        d = model.dimensional
        r1, r2, r3, r4 = d.base_radius
        I1, I2, I3, I4 = d.inertia
        # p1 b_c = r1 theta1 - r2 theta23 + e1, p2 b_c = r3 theta23 - r4 theta4 + e2 (Eq. 3, rigid middle shaft)
        R = np.array([[r1, -r2, 0.0], [0.0, r3, -r4]])
        J = np.array([I1, I2 + I3, I4])
        bc = model.reduction.characteristic_length
        return ShaftRotations(names=("input", "intermediate", "output"), matrix=_map(R, J),
                              scale=np.full(2, bc), error_elements=(0, 1))
    return None


@dataclass(frozen=True)
class Modes:
    """Natural frequencies and mode shapes of the linear time-invariant train (kappa = 1, in contact)."""

    frequencies: np.ndarray  # dimensionless, ascending
    shapes: np.ndarray  # (bodies, modes): rotations, each mode scaled to unit largest |theta|
    body_names: tuple[str, ...]
    types: tuple[str, ...]  # per mode: "rotational" or "planet" (sun, ring and carriers at rest)


#: A mode whose sun, ring and carrier (every body but the planets) hold less than this fraction
#: of its kinetic energy is a planet mode.
PLANET_MODE_ENERGY = 1e-10


def natural_modes(model) -> Modes | None:
    """The modes in body rotations, with their type (Lin & Parker 1999); None without radii.

    The eigenvectors y of W Gamma (q'' + W Gamma q = 0) are deflections; the rotations are
    P (S y) (module docstring).  A mode is a "planet" mode when the bodies that are not planets
    carry (almost) none of its kinetic energy sum J theta^2; otherwise "rotational".
    """
    rot = shaft_rotations(model)
    if rot is None:
        return None
    sp = model.system_parameters
    lam, vec = np.linalg.eig(sp.linear_stiffness)
    order = np.argsort(lam.real)
    w = np.sqrt(lam.real[order])
    theta = rot.matrix @ (rot.scale[:, None] * vec.real[:, order])
    theta = theta / np.max(np.abs(theta), axis=0, keepdims=True)
    planets = set(getattr(model.reduction, "planet_names", ()) or ())
    if model.form == "topology":
        J = np.asarray(model.reduction.shaft_inertia)
    else:
        J = np.ones(len(rot.names))
    energy = J[:, None] * theta**2
    central = np.array([n not in planets for n in rot.names])
    frac = energy[central].sum(axis=0) / energy.sum(axis=0)
    types = tuple("planet" if planets and f < PLANET_MODE_ENERGY else "rotational" for f in frac)
    return Modes(frequencies=w, shapes=theta, body_names=rot.names, types=types)
