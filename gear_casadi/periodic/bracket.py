"""The Illinois step of regula falsi, shared by every bracketing root search on a branch."""

from __future__ import annotations

import numpy as np

__all__ = ["illinois_update"]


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
