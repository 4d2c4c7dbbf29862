"""Regula falsi with the Illinois step, shared by every bracketing root search on a branch."""

from __future__ import annotations

import numpy as np

__all__ = ["falsi_point", "illinois_update", "try_point"]


def illinois_update(a: float, fa: float, b: float, fb: float, s: float, fs: float, side: int):
    """Replace the end of the bracket [a, b] whose test value has the sign of ``fs`` by ``s``.

    When the same end is replaced twice running, the other end's value is halved (the Illinois
    modification), so the bracket shrinks from both sides.  Takes the bracket, its test values,
    the new point and its value, and the side replaced last (-1: b, 1: a, 0: none).  Returns
    ``(a, fa, b, fb, side)``.
    """
    if np.sign(fs) == np.sign(fb):
        b, fb = s, fs
        if side == -1:
            fa *= 0.5
        return a, fa, b, fb, -1
    a, fa = s, fs
    if side == 1:
        fb *= 0.5
    return a, fa, b, fb, 1


def falsi_point(a: float, fa: float, b: float, fb: float) -> float:
    """The regula-falsi point of the bracket [a, b], or its midpoint where that falls outside it
    (or the two test values are equal)."""
    s = (a * fb - b * fa) / (fb - fa) if fb != fa else 0.5 * (a + b)
    return s if min(a, b) < s < max(a, b) else 0.5 * (a + b)


def try_point(at, s: float, a: float, b: float):
    """``(s, at(s))``; where ``at`` fails there (returns None) the midpoint of [a, b] instead, and
    ``(midpoint, None)`` when it fails there too."""
    r = at(s)
    if r is None:
        s = 0.5 * (a + b)
        r = at(s)
    return s, r
