"""Mesh and coupling forces along a motion, and the dynamic factors gear engineers read.

The dynamic force of an element is ``k_e kappa_e(t) g(delta_e) + c_e delta_e'`` (N for a
mesh, N m for a coupling).  The dynamic factor of a mesh is the largest dynamic force over
the motion divided by its static force (kappa = 1, every element in contact): 1 for a
quiet mesh, about 2 where the teeth separate and re-impact.  Defined for models with units
(the dimensional and topology forms).
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .system import MechanicalSystem

__all__ = ["dynamic_factors", "element_deflections", "element_forces"]


def element_forces(system: MechanicalSystem, times, states, mesh_frequency: float, *, theta=None) -> np.ndarray:
    """Dimensionless element forces ``kappa g + (c omega_c / k) delta'`` at each time, shape (len(times), E).

    Takes the system, the times (dimensionless), the states (len(times), 2N) and the mesh
    frequency; multiply by ``model.element_force_scale`` for N (or N m).  Raises
    ParameterError for a system without element forces or mismatched shapes.
    """
    if system.element_force is None:
        raise ParameterError(f"system {system.name!r} has no element_force function")
    t = np.atleast_1d(np.asarray(times, dtype=float))
    x = np.asarray(states, dtype=float).reshape(len(t), system.n_state)
    th = system.theta if theta is None else np.asarray(theta, dtype=float)
    N = system.n_dof
    f = system.element_force.map(len(t))
    out = f(x[:, :N].T, x[:, N:].T, t[None, :], float(mesh_frequency), th)
    return np.asarray(out).T


def dynamic_factors(model, system: MechanicalSystem, times, states, mesh_frequency: float) -> dict[str, float] | None:
    """Largest dynamic mesh force over the samples / static mesh force, per mesh (None without units).

    Takes the model (for its force scales and static forces), its system, the sample times
    and states of the motion (dense enough to catch the impacts: the HB collocation grid or
    an integrator's output grid) and the mesh frequency.  Couplings are left out; so is a
    mesh with no static force (an unloaded mesh has no dynamic factor).
    """
    scale = getattr(model, "element_force_scale", None)
    static = getattr(model, "static_element_force", None)
    kinds = getattr(model, "element_kinds", None)
    if scale is None or static is None:
        return None
    forces = element_forces(system, times, states, mesh_frequency) * scale[None, :]
    out = {}
    for j, name in enumerate(system.element_names):
        if kinds[j] != "mesh" or static[j] == 0:
            continue
        out[name] = float(np.max(np.abs(forces[:, j])) / abs(static[j]))
    return out


def element_deflections(system: MechanicalSystem, times, states, mesh_frequency: float, *, theta=None) -> np.ndarray:
    """Dimensionless element deflections delta_e at each time, shape (len(times), E).

    From the switching functions (delta_e -+ b_e), so every model form is covered: the
    coordinates themselves for a tree train, Gamma q for a train with closed loops, plus the
    transmission errors that the loops carry (``system.switching_offset``), which is why the
    times and the mesh frequency are needed.
    """
    t = np.atleast_1d(np.asarray(times, dtype=float))
    x = np.asarray(states, dtype=float).reshape(len(t), system.n_state)
    th = system.theta if theta is None else np.asarray(theta, dtype=float)
    N = system.n_dof
    s = np.asarray(system.switching.map(len(t))(x[:, :N].T, th))
    if system.switching_offset is not None:
        s = s + np.asarray(system.switching_offset.map(len(t))(t[None, :], float(mesh_frequency), th))
    return (0.5 * (s[0::2] + s[1::2])).T
