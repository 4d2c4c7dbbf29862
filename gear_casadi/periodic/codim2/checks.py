"""Checks of a curve point on the exact orbit: contact margin, shooting, and certification of the multiplier.

:func:`contact_margin` tells whether the orbit of a point opens a clearance;
:func:`shooting_check` shoots the exact orbit (:func:`gear_casadi.stability.shooting.shoot`)
and measures how far its critical multiplier is from +1, -1 or the unit circle; with
``certify`` a point farther than :data:`CERTIFY_ABOVE` is relocated on the exact orbit
(:func:`gear_casadi.periodic.certify.certify_special_point`).
"""

from __future__ import annotations

import contextlib
import io

import numpy as np

from ... import fourier
from ...model.system import MechanicalSystem
from ...stability.floquet import monodromy_from_state
from ...stability.shooting import shoot
from ..branch import Branch, BranchEnd, SpecialPoint
from ..certify import CertifyOptions, certify_special_point
from ..orbit import PeriodicOrbit

__all__ = ["CERTIFY_ABOVE", "contact_margin", "shooting_check"]


def contact_margin(system: MechanicalSystem, coefficients, lam, theta, fns) -> float:
    """How far an eta-T orbit stays from opening a clearance (< 0: it opens one somewhere).

    Per element with backlash b > 0 the larger of ``min_t (delta - b)`` and ``min_t (-delta - b)``
    (the distance to the edge of the flank it stays on), the smallest over the elements, on
    512 samples per period; +inf for a train without backlash.
    """
    omega = fns.fundamental(lam)
    t = np.linspace(0.0, 2 * np.pi / omega, 512, endpoint=False)
    p = fourier.evaluate(np.asarray(coefficients), t, omega)
    s = np.array(system.switching.map(len(t))(p, theta))  # rows (delta_e - b_e, delta_e + b_e)
    if system.switching_offset is not None:  # errors carried by closed loops
        s = s + np.array(system.switching_offset.map(len(t))(t[None, :], lam, theta))
    b = system.layout.unpack(theta)["backlash"]
    margin = float("inf")
    for e, be in enumerate(b):
        if be <= 0:
            continue
        hi, lo = s[2 * e], s[2 * e + 1]
        margin = min(margin, max(float(np.min(hi)), float(np.min(-lo))))
    return margin


def _contact_loss(system: MechanicalSystem, coefficients, lam, theta, fns) -> bool:
    """Whether an eta-T orbit opens a clearance somewhere (an element with b > 0 leaves its flank)."""
    return contact_margin(system, coefficients, lam, theta, fns) < 0


def shooting_check(kind, system, coefficients, lam, theta, fns, beta_T=None, certify=False) -> dict:
    """Shoot the exact orbit near a curve point and measure its critical multiplier.

    Returns ``{"distance", "multiplier", "target", "contact_loss", "success", "method",
    "distance_plus_one", "distance_minus_one"}``: the distance of the nearest multiplier from +1
    (fold), -1 (period-doubling) or, for a Neimark-Sacker point, ``| |mu| - 1 |`` of the pair
    nearest ``exp(i beta T)``; the last two are the distances of the nearest multipliers from
    +1 and -1 whatever the curve (both matter at a fold-flip point).
    """
    orbit = PeriodicOrbit(lam, fns.period_multiple, fns.excitation_period, np.asarray(coefficients), 0.0, 0, True,
                          "", fns.samples)
    loss = _contact_loss(system, coefficients, lam, theta, fns)
    with contextlib.redirect_stderr(io.StringIO()):
        sh = shoot(system, orbit.state(0.0), lam, period_multiple=fns.period_multiple, theta=theta, tol=1e-9)
    out = {"success": bool(sh.success), "contact_loss": bool(loss), "mesh_frequency": float(lam),
           "method": "shooting"}
    if sh.success:
        mu = np.asarray(sh.multipliers, dtype=complex)
    else:
        # at a fold the shooting Jacobian is singular and, where the series is not exact, the
        # exact orbit may not exist at the series' Lambda: fall back on the CVODES monodromy
        # along the series' own x(0) (not a periodic orbit of the flow; marked as such)
        with contextlib.redirect_stderr(io.StringIO()):
            fr = monodromy_from_state(system, orbit.state(0.0), lam, fns.period_multiple, theta=theta)
        if not fr.success:
            out.update(distance=float("inf"), multiplier=None)
            return out
        mu = np.asarray(fr.multipliers, dtype=complex)
        out["method"] = "monodromy along the series (shooting failed)"
    if kind == "fold":
        target = 1.0
        j = int(np.argmin(np.abs(mu - target)))
        dist = abs(mu[j] - target)
    elif kind == "period-doubling":
        target = -1.0
        j = int(np.argmin(np.abs(mu - target)))
        dist = abs(mu[j] - target)
    else:
        target = complex(np.exp(1j * (beta_T or 0.0)))
        j = int(np.argmin(np.abs(np.abs(mu) - 1.0) + np.abs(mu - target)))
        dist = abs(abs(mu[j]) - 1.0)
    out.update(distance=float(dist), multiplier=[float(mu[j].real), float(mu[j].imag)],
               distance_plus_one=float(np.min(np.abs(mu - 1.0))), distance_minus_one=float(np.min(np.abs(mu + 1.0))),
               target=[float(np.real(target)), float(np.imag(target))],
               orbit_shift=float(np.max(np.abs(sh.x0 - orbit.state(0.0)))) if sh.success else None)
    if certify and dist > CERTIFY_ABOVE:
        out.update(_certify_point(kind, system, orbit, mu, j, theta, fns))
    return out


#: A checked curve point whose exact multiplier is farther than this from its critical value is
#: relocated on the exact orbit (``CurveOptions.certify``).
CERTIFY_ABOVE = 1e-6


def _certify_point(kind, system, orbit, mu, j, theta, fns) -> dict:
    """Relocate a curve point on the exact orbit at its p (the mesh frequency moves).

    The point is posed as a special point of a two-point branch in the mesh frequency at the
    same orbit, whose multipliers straddle the critical value (so that the crossing multiplier
    is the one at position ``rank``), and certified by shooting
    (:func:`gear_casadi.periodic.certify.certify_special_point`: Newton on the CVODES flow map,
    the exact test function, +1, -1 or the unit circle).
    """
    lam = orbit.mesh_frequency
    mu = np.asarray(mu, dtype=complex)
    crit = mu[j]
    before, after = mu.copy(), mu.copy()
    before[mu == crit] *= 0.999 / max(abs(crit), 1e-300)
    after[mu == crit] *= 1.001 / max(abs(crit), 1e-300)
    C = np.asarray(orbit.coefficients, dtype=float)
    sp_kind = {"fold": "fold", "period-doubling": "period-doubling"}.get(kind, "neimark-sacker")
    point = SpecialPoint(kind=sp_kind, index=1, value=lam, mesh_frequency=lam, coefficients=C,
                         state=orbit.state(0.0), multiplier=complex(crit), eigenvector=None, cross_check=None,
                         period_multiple=fns.period_multiple)
    branch = Branch(period_multiple=fns.period_multiple, harmonics=fns.harmonics, samples=fns.samples,
                    excitation_period=fns.excitation_period, parameter="mesh_frequency",
                    parameter_values=np.array([lam, lam]), mesh_frequency=np.array([lam, lam]),
                    coefficients=np.stack([C, C]), residual_norm=np.zeros(2), multipliers=np.stack([before, after]),
                    stable=None, arclength=np.zeros(2), special_points=(point,), success=True, message="",
                    end=BranchEnd.REACHED)
    with contextlib.redirect_stderr(io.StringIO()):
        cert = certify_special_point(system, branch, point, theta=theta, options=CertifyOptions(harmonics=False))
    if not cert.success:
        return {"certification": "failed", "certification_message": cert.message}
    ex = complex(cert.multiplier)
    return {"certification": cert.method, "certified_mesh_frequency": float(cert.mesh_frequency),
            "certified_distance": abs(float(cert.mesh_frequency) - lam),
            "exact_multiplier": [ex.real, ex.imag], "certified_kind": cert.kind,
            "exact_distance": float(_certify_target(cert.kind, ex)),
            "certification_message": cert.message}


def _certify_target(kind: str, mu: complex) -> float:
    if kind in ("fold", "branch-point"):
        return abs(mu - 1.0)
    if kind == "period-doubling":
        return abs(mu + 1.0)
    return abs(abs(mu) - 1.0)
