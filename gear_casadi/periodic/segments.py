"""One harmonic count per branch segment, chosen by error (``harmonics="auto"``).

An orbit in contact is smooth and its series converges fast: R = 12 puts the HB orbit
within 1e-9 of the exact one.  An impacting orbit converges only like R^-2, and the same
R leaves it 1e-3 off (docs/stability.md).  One R for a whole branch is then either too
small where the gears separate or wasteful where they do not.  Here the branch is cut
into segments, each traced at the R its own error asks for:

1. The branch traced at its first R (``b0``) is compared with the shot exact orbits at
   :data:`SEGMENT_POINTS` points spread in arclength
   (:func:`~gear_casadi.periodic.certify.branch_distance`).
2. Each stretch between two consecutive measured points gets the R that the R^-2
   convergence predicts for the worse of its two ends (the first R where both are within
   the target); adjacent stretches with the same R are merged into one segment.
3. A segment at the first R is ``b0``'s own points.  Any other is traced again at its R,
   from ``b0``'s point where it starts (re-solved at the new R on the hyperplane through
   that point, normal to ``b0``'s secant there) to the hyperplane through ``b0``'s point
   where it ends (:func:`~gear_casadi.periodic.continuation.continue_branch`'s
   ``stop_plane``: the last point is corrected onto the plane).  Its distance is measured
   again and, while it exceeds the target, the segment is traced again at a larger R.

Every join is therefore two branch points on one hyperplane, one per R, that differ by the
truncation error of the smaller R (within the target: joins sit at measured points whose
distance is within it).  Special points are located inside each segment with that
segment's test functions; none is looked for across a join, where a test function would
jump by the change of R.  The joins record whether the stability agrees on both sides.

A branch born at a period-doubling starts its first segment with the switch itself; if its
last segment returns onto the parent and needs more, it is traced again whole at one R
(:func:`gear_casadi.periodic.analysis._by_segments`).

The result is one :class:`~gear_casadi.results.Branch`: every series padded with zero
harmonics up to the largest R, ``point_harmonics`` the R of each point, and
``accuracy["segments"]`` and ``accuracy["joins"]`` what was measured.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable

import numpy as np

from .branch import Branch, BranchEnd
from .orbit import embed_coefficients

#: Branch points at which ``harmonics="auto"`` measures the HB-vs-shooting distance to cut
#: a branch into segments (both ends included).
SEGMENT_POINTS = 24

#: The message start of a segment that ended on its stop plane (continue_branch).
_ON_PLANE = "reached the stop plane"


def point_y(branch: Branch, i: int) -> np.ndarray:
    """y = [coefficients; parameter] of branch point i."""
    return np.concatenate([branch.coefficients[i].ravel(), [branch.parameter_values[i]]])


def resized(y: np.ndarray, n_dof: int, harmonics: int) -> np.ndarray:
    """y with its series cut or padded with zero harmonics to ``harmonics`` terms."""
    C = embed_coefficients(np.asarray(y[:-1]).reshape(n_dof, -1), harmonics)
    return np.concatenate([C.ravel(), [y[-1]]])


def secant(branch: Branch, i: int) -> np.ndarray:
    """The unit secant of the branch at point i (through its neighbours), in its own y."""
    a, b = max(i - 1, 0), min(i + 1, len(branch) - 1)
    d = point_y(branch, b) - point_y(branch, a)
    return d / float(np.linalg.norm(d))


def plane(branch: Branch, i: int, harmonics: int) -> tuple[np.ndarray, np.ndarray, float]:
    """The stop plane through branch point i, normal to the secant, in the y of ``harmonics`` terms.

    Its radius (how far from the point a crossing still counts) is twice the larger
    neighbouring step plus 0.05: generous for the truncation difference between two R,
    while the branch's other passages through the same plane lie far away.
    """
    N = branch.n_dof
    y = point_y(branch, i)
    steps = [float(np.linalg.norm(point_y(branch, j) - y)) for j in (i - 1, i + 1) if 0 <= j < len(branch)]
    normal = resized(secant(branch, i), N, harmonics)
    return resized(y, N, harmonics), normal / float(np.linalg.norm(normal)), 2.0 * max(steps, default=0.0) + 0.05


def plan(samples, first: int, target: float, raise_harmonics: Callable[[int, float], int],
         n_points: int) -> list[tuple[int, int, int]]:
    """Segments ``[(first row, last row, R), ...]`` covering rows 0 to ``n_points - 1``.

    ``samples`` are ``[[row, parameter, distance or None], ...]`` measured at ``first``
    harmonics, in branch order; the first and last segments reach the branch's ends even when
    its end points were not measured (:func:`~gear_casadi.periodic.certify.branch_distance`
    moves a point off a multiplier at +1).  A point within ``target`` needs ``first``; any other the R that
    ``raise_harmonics(first, distance)`` predicts; one whose orbit could not be shot the
    larger of its neighbours' needs.  A stretch between two measured points gets the larger
    of its ends' needs, and equal neighbours are merged.
    """
    rows = [int(s[0]) for s in samples]
    need: list[int | None] = []
    for _, _, d in samples:
        if d is None or not math.isfinite(d):
            need.append(None)
        else:
            need.append(first if d <= target else raise_harmonics(first, d))
    known = [v for v in need if v is not None]
    for k, v in enumerate(need):
        if v is None:
            around = [need[j] for j in (k - 1, k + 1) if 0 <= j < len(need) and need[j] is not None]
            need[k] = max(around) if around else max(known, default=first)
    out: list[tuple[int, int, int]] = []
    for k in range(len(rows) - 1):
        R = max(need[k], need[k + 1])
        if out and out[-1][2] == R:
            out[-1] = (out[-1][0], rows[k + 1], R)
        else:
            out.append((rows[k], rows[k + 1], R))
    if out:
        out[0] = (0,) + out[0][1:]
        out[-1] = out[-1][:1] + (n_points - 1, out[-1][2])
    return out


def rows(branch: Branch, i: int, j: int) -> Branch:
    """Branch points i..j (both included) with the special points between them.

    The piece keeps the branch's end only when j is its last point; otherwise it ends
    "stopped" at point j.
    """
    last = j == len(branch) - 1
    sl = slice(i, j + 1)
    return replace(
        branch, parameter_values=branch.parameter_values[sl], mesh_frequency=branch.mesh_frequency[sl],
        coefficients=branch.coefficients[sl], residual_norm=branch.residual_norm[sl],
        multipliers=branch.multipliers[sl], stable=None if branch.stable is None else branch.stable[sl],
        arclength=branch.arclength[sl] - branch.arclength[i],
        special_points=tuple(replace(p, index=p.index - i) for p in branch.special_points if i < p.index <= j),
        point_harmonics=None if branch.point_harmonics is None else branch.point_harmonics[sl],
        end=branch.end if last else BranchEnd.STOPPED,
        message=branch.message if last else f"{_ON_PLANE} at {branch.parameter} = {branch.parameter_values[j]:.6g}",
        success=branch.success if last else True)


def on_plane(piece: Branch) -> bool:
    """True when a retraced segment ended on its stop plane (it reached its join)."""
    return piece.end == BranchEnd.STOPPED and piece.message.startswith(_ON_PLANE)


def _padded(C: np.ndarray, harmonics: int) -> np.ndarray:
    width = 2 * harmonics + 1
    return np.pad(C, [(0, 0)] * (C.ndim - 1) + [(0, width - C.shape[-1])])


def assemble(pieces: list[Branch], accuracy: dict) -> Branch:
    """One branch of the segments in order (each one's first point on the previous one's last plane).

    Series padded to the largest R, ``point_harmonics`` per point, special-point indices
    shifted, arclength continued across each join (plus the join's own small jump).  The
    end, success and message are those of the last piece (all pieces but the last ended on
    their planes); ``accuracy`` is attached.
    """
    R = max(p.harmonics for p in pieces)
    coeffs, ph, arcs, sps = [], [], [], []
    offset, arc_end, prev_y = 0, 0.0, None
    for p in pieces:
        C = _padded(p.coefficients, R)
        y0 = np.concatenate([C[0].ravel(), [p.parameter_values[0]]])
        if prev_y is not None:
            arc_end += float(np.linalg.norm(y0 - prev_y))
        coeffs.append(C)
        ph.append(np.full(len(p), p.harmonics) if p.point_harmonics is None else p.point_harmonics)
        arcs.append(arc_end + p.arclength)
        sps += [replace(s, index=s.index + offset, coefficients=_padded(np.asarray(s.coefficients), R))
                for s in p.special_points]
        offset += len(p)
        arc_end = float(arcs[-1][-1])
        prev_y = np.concatenate([C[-1].ravel(), [p.parameter_values[-1]]])
    cat = np.concatenate
    last = pieces[-1]
    stable = None if any(p.stable is None for p in pieces) else cat([p.stable for p in pieces])
    return replace(
        pieces[0], harmonics=R, samples=max(p.samples for p in pieces),
        parameter_values=cat([p.parameter_values for p in pieces]),
        mesh_frequency=cat([p.mesh_frequency for p in pieces]), coefficients=cat(coeffs),
        residual_norm=cat([p.residual_norm for p in pieces]), multipliers=cat([p.multipliers for p in pieces]),
        stable=stable, arclength=cat(arcs), special_points=tuple(sps), point_harmonics=cat(ph),
        success=all(p.success for p in pieces), message=last.message, end=last.end,
        elapsed=sum(p.elapsed for p in pieces), accuracy=accuracy)


def joins(branch: Branch) -> list[dict]:
    """Where the R of an assembled branch changes: the two points on each join plane.

    ``{"rows": [last of one segment, first of the next], "parameter", "harmonics": [R, R'],
    "gap", "stability_agrees"}``: ``gap`` is |y - y'| between the two (series padded to the
    larger R), stability_agrees None when stability was not computed.
    """
    ph = branch.point_harmonics
    out = []
    for k in range(1, len(branch)):
        if ph[k] != ph[k - 1]:
            agrees = None if branch.stable is None else bool(branch.stable[k] == branch.stable[k - 1])
            gap = float(np.linalg.norm(point_y(branch, k) - point_y(branch, k - 1)))
            out.append({"rows": [k - 1, k], "parameter": float(branch.parameter_values[k]),
                        "harmonics": [int(ph[k - 1]), int(ph[k])], "gap": gap, "stability_agrees": agrees})
    return out
