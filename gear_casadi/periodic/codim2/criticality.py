"""The criticality of a period-doubling: the side the 2 eta-T branch born there bends to.

:func:`period_doubling_criticality` follows that branch a short way from the period-doubling.
"""

from __future__ import annotations

import numpy as np

from ...errors import ConvergenceError
from ...fourier import odd_indices
from ...model.system import MechanicalSystem
from ...stability.floquet import FloquetSolver
from ..continuation import ContinuationOptions, continue_branch
from ..harmonic_balance import HarmonicBalanceFunctions, hb_functions
from ..orbit import embed_coefficients, solve_orbit
from .testfunctions import resolved_jacobian

__all__ = ["period_doubling_criticality"]


def period_doubling_criticality(system: MechanicalSystem, coefficients, mesh_frequency: float, *,
                                fns: HarmonicBalanceFunctions, shift_tol: float = 1e-4,
                                max_arclength: float = 1.0, max_points: int = 80) -> dict:
    """Whether the 2 eta-T branch born at a period-doubling is super- or subcritical.

    The 2 eta-T branch is followed from the (embedded) eta-T orbit along the null vector of
    the odd block until its mesh frequency has moved by ``shift_tol`` (relative) from the
    period-doubling, or for an arclength ``max_arclength`` at most.  In a train with backlash
    the new orbit keeps Lambda exactly while it keeps contact (the equations are linear
    there: the branch is vertical), and bends only once its motion opens a clearance; the
    side it bends to, compared with the side where the eta-T orbit is unstable (its
    critical multiplier at Lambda +- 1e-4 ... 1e-2), decides: supercritical when the 2 eta-T
    orbits lie on the unstable side (a small stable one is born where the eta-T one loses
    stability), subcritical otherwise, "degenerate" when the branch did not bend (a linear
    system), "unknown" when the unstable side could not be told.

    Returns ``{"criticality", "shift" (Lambda - Lambda_PD at the end, > 0 towards the unstable
    side), "unstable_side" (+1 / -1 / 0), "stable_2T" (the 2 eta-T orbit there), "amplitude"
    (norm of its odd harmonics), "arclength"}``.
    """
    coeffs = np.asarray(coefficients, dtype=float)
    lam = float(mesh_frequency)
    R, eta = fns.harmonics, fns.period_multiple
    th = system.theta
    fns2 = hb_functions(system, harmonics=2 * R, period_multiple=2 * eta, samples=2 * fns.samples)
    c2 = embed_coefficients(coeffs, 2 * R, factor=2)
    sym = solve_orbit(system, lam, initial_coefficients=c2, functions=fns2)
    if not sym.success:
        raise ConvergenceError(f"no {2 * eta}T representation at mesh_frequency = {lam:.6g}: {sym.message}")
    odd = odd_indices(system.n_dof, 2 * R)
    M = np.array(resolved_jacobian(system, 2 * R, 2 * eta, 2 * fns.samples)(sym.coefficients.ravel(), lam, th))
    _, _, vt = np.linalg.svd(M[np.ix_(odd, odd)])
    phi = np.zeros(fns2.n_unknowns + 1)
    phi[odd] = vt[-1]
    # which side of lam is the eta-T orbit unstable on: its multiplier nearest -1 at lam +- d
    solver = FloquetSolver(system, period_multiple=eta, harmonics=R, method="product")
    side = 0
    for d in (1e-4, 1e-3, 1e-2):
        mods = []
        for sgn in (+1, -1):
            o = solve_orbit(system, lam + sgn * d, initial_coefficients=coeffs, functions=fns)
            if not o.success:
                mods.append(np.nan)
                continue
            m = np.asarray(solver.compute(o.coefficients, o.mesh_frequency).multipliers)
            real = m[np.abs(m.imag) < 1e-6 * np.maximum(1, np.abs(m))]
            neg = real[real.real < 0]
            mods.append(float(np.max(np.abs(neg))) if len(neg) else np.nan)
        if np.all(np.isfinite(mods)) and (mods[0] - 1.0) * (mods[1] - 1.0) < 0:
            side = 1 if mods[0] > 1.0 else -1
            break
    state = {"s": 0.0}
    tol = shift_tol * max(1.0, abs(lam))

    def bent(y, y_prev):
        state["s"] += float(np.linalg.norm(y - y_prev))
        if abs(y[-1] - lam) >= tol:
            return "bent"
        return "far enough" if state["s"] >= max_arclength else None

    opts = ContinuationOptions(step=0.01, min_step=1e-7, max_step=0.05, max_points=max_points, cross_check=False)
    br = continue_branch(system, sym, bounds=(lam - 0.5, lam + 0.5), options=opts, stability=None,
                         functions=fns2, initial_tangent=phi, stop_condition=bent)
    shift = float(br.mesh_frequency[-1] - lam)
    amp = float(np.linalg.norm(br.coefficients[-1].ravel()[odd]))
    try:
        s2 = FloquetSolver(system, period_multiple=2 * eta, harmonics=2 * R, method="product")
        m2 = s2.compute(br.coefficients[-1], float(br.mesh_frequency[-1])).multipliers
        stable2 = bool(np.max(np.abs(m2)) < 1)
    except Exception:  # noqa: BLE001 - the stability of the new orbit is information, not required
        stable2 = None
    if len(br) < 3:
        crit = "unknown"  # the 2 eta-T branch could not be followed
    elif abs(shift) < tol:
        crit = "degenerate"
    elif side == 0:
        crit = "unknown"
    else:
        crit = "supercritical" if np.sign(shift) == side else "subcritical"
    return {"criticality": crit, "shift": shift * (side if side else 1), "unstable_side": int(side),
            "stable_2T": stable2, "amplitude": amp, "arclength": float(state["s"])}
