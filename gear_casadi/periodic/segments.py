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
(:func:`trace_by_segments`; :func:`trace_adapted` traces a whole branch at one R raised
until it is within the target).

The result is one :class:`~gear_casadi.results.Branch`: every series padded with zero
harmonics up to the largest R, ``point_harmonics`` the R of each point, and
``accuracy["segments"]`` and ``accuracy["joins"]`` what was measured.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Callable

import numpy as np

from .branch import Branch, BranchEnd
from .continuation import ContinuationOptions, continue_branch
from .problem import ContinuationProblem
from .orbit import PeriodicOrbit, embed_coefficients
from .certify import branch_distance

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


# ---------------------------------------------------------------------------
# Tracing by segments
# ---------------------------------------------------------------------------

#: The harmonic counts ``harmonics="auto"`` chooses from.
HARMONICS_LADDER = (6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)
#: The first R of ``harmonics="auto"`` (1T; a branch born at a period-doubling starts at twice its parent's).
AUTO_START = 12
#: Branch points at which ``harmonics="auto"`` measures the HB-vs-shooting distance.
AUTO_POINTS = 8


def _next_harmonics(R: int, distance: float, target: float, max_harmonics: int) -> int:
    """The R expected to bring ``distance`` (measured at R) below ``target``.

    With contact loss the HB orbit converges about like R^-2 (docs/stability.md, "HB accuracy
    against R"); the estimate carries a 15 % margin and is rounded up to the ladder.
    """
    need = R * math.sqrt(distance / target) * 1.15
    for r in HARMONICS_LADDER:
        if r > R and r >= need:
            return min(r, max_harmonics)
    return max_harmonics


def trace_adapted(trace, system, R: int, *, target: float, max_harmonics: int, points: int = AUTO_POINTS,
             tried=None):
    """Trace with ``trace(R)``, raising R until the HB orbits are within ``target`` of the shot ones.

    Returns the last branch with its ``accuracy`` record.  Stops when the target is reached,
    when R reaches ``max_harmonics``, when no orbit could be shot, or when a branch was
    interrupted (Ctrl-C).  ``tried``: the [[R, distance], ...] measured before (kept first).
    """

    tried = list(tried or [])
    while True:
        br = trace(R)
        if br.end == BranchEnd.INTERRUPTED:
            return br
        acc = _distance_or_none(system, br, points)
        if acc is None:
            return _interrupted_measure(br, target, tried)
        d = acc["distance"]
        tried.append([R, d])
        reached = bool(math.isfinite(d) and d <= target)
        if reached or not math.isfinite(d) or R >= max_harmonics:
            break
        R = _next_harmonics(R, d, target, max_harmonics)
    return replace(br, accuracy={"target": target, "distance": d, "reached": reached, "harmonics": br.harmonics,
                                 "tried": tried, "samples": acc["samples"], "measure": acc["measure"]})


def trace_from_point(system, fns, b0: Branch, row: int, stop_plane, *, options, **kw) -> Branch | None:
    """Trace at the R of ``fns`` from point ``row`` of ``b0`` (re-solved on the plane through it
    normal to ``b0``'s secant) along ``b0``'s direction, until ``stop_plane`` or what
    ``continue_branch`` ends on; None when the orbit at the new R does not converge."""
    opts = options or ContinuationOptions()
    N, R = system.n_dof, fns.harmonics
    y0 = resized(point_y(b0, row), N, R)
    t0 = resized(secant(b0, row), N, R)
    t0 = t0 / float(np.linalg.norm(t0))
    prob = ContinuationProblem(system, fns, "mesh_frequency", system.theta, None)
    y, nrm, it, ok, _ = prob.correct(y0, t0, tol=opts.tol, max_iter=opts.max_iter + 4)
    if not ok:
        return None
    orbit = PeriodicOrbit(float(y[-1]), fns.period_multiple, fns.excitation_period, y[:-1].reshape(N, -1),
                          float(nrm), int(it), True, "", fns.samples)
    return continue_branch(system, orbit, options=opts, functions=fns, initial_tangent=t0,
                           stop_plane=stop_plane, **kw)


def trace_by_segments(trace, retrace, system, R: int, *, target: float, max_harmonics: int) -> Branch:
    """``harmonics="auto"``: one R per branch segment (the algorithm of the module docstring).

    ``trace(R)`` traces the whole branch at R; ``retrace(R, row, b0, stop_plane, last)``
    traces from point ``row`` of the first branch ``b0`` at R up to ``stop_plane`` (None:
    to where the branch ends), or returns None when it cannot (then the whole branch is
    traced again at one R, :func:`trace_adapted`).
    """
    t0 = time.perf_counter()
    b0 = trace(R)
    if b0.end == BranchEnd.INTERRUPTED:
        return b0
    acc0 = _distance_or_none(system, b0, SEGMENT_POINTS)
    if acc0 is None:
        return _interrupted_measure(b0, target, [])
    d0 = acc0["distance"]
    tried = [[R, d0]]
    reached = bool(math.isfinite(d0) and d0 <= target)
    if reached or not math.isfinite(d0) or R >= max_harmonics:
        return replace(b0, accuracy={"target": target, "distance": d0, "reached": reached, "harmonics": R,
                                     "tried": tried, "samples": acc0["samples"], "measure": acc0["measure"]})
    raise_R = lambda r, d: _next_harmonics(r, d, target, max_harmonics)  # noqa: E731
    cuts = plan(acc0["samples"], R, target, raise_R, len(b0))
    whole = lambda: trace_adapted(trace, system, max(r for _, _, r in cuts), target=target,  # noqa: E731
                                  max_harmonics=max_harmonics, tried=tried)
    if len(cuts) <= 1:
        if not cuts:  # a branch of one point
            cuts = [(0, 0, raise_R(R, d0))]
        return whole()
    pieces, records, interrupted = [], [], False
    for k, (i, j, Rk) in enumerate(cuts):
        last = k == len(cuts) - 1
        inside = [s for s in acc0["samples"] if i <= s[0] <= j]
        if Rk == R:
            piece = rows(b0, i, j)
            ds = [s[2] for s in inside if s[2] is not None]
            d = max(ds) if ds else math.nan
            rec = {"harmonics": R, "distance": d, "reached": bool(math.isfinite(d) and d <= target),
                   "tried": [[R, d]], "samples": [[s[0] - i, s[1], s[2]] for s in inside]}
        else:
            stop = None if last else plane(b0, j, Rk)
            seg_tried = []
            while True:
                piece = retrace(Rk, i, b0, stop, last)
                if piece is None:
                    return whole()
                if piece.end == BranchEnd.INTERRUPTED:
                    interrupted = True
                    m = {"distance": None, "samples": []}
                    break
                try:
                    m = branch_distance(system, piece, points=max(3, len(inside)))
                except KeyboardInterrupt:
                    interrupted = True
                    m = {"distance": None, "samples": []}
                    break
                d = m["distance"]
                seg_tried.append([Rk, d])
                done = math.isfinite(d) and d <= target
                if done or not math.isfinite(d) or Rk >= max_harmonics or not (last or on_plane(piece)):
                    break
                Rk = raise_R(Rk, d)
            d = m["distance"]
            rec = {"harmonics": Rk, "distance": d, "reached": bool(d is not None and math.isfinite(d) and d <= target),
                   "tried": seg_tried, "samples": m["samples"]}
        pieces.append(piece)
        records.append(rec)
        if interrupted or not (last or on_plane(piece)):
            # a segment that ended before its join (a bound, a failed step, Ctrl-C) ends the branch
            break
    br = assemble(pieces, {})
    offset, samples = 0, []
    for p, rec in zip(pieces, records):
        rec["rows"] = [offset, offset + len(p) - 1]
        rec["parameter"] = [float(p.parameter_values[0]), float(p.parameter_values[-1])]
        samples += [[offset + s[0], s[1], s[2]] for s in rec.pop("samples")]
        offset += len(p)
    ds = [r["distance"] for r in records if r["distance"] is not None and math.isfinite(r["distance"])]
    accuracy = {"target": target, "distance": max(ds) if ds else math.nan,
                "reached": all(r["reached"] for r in records) and not interrupted, "harmonics": br.harmonics,
                "tried": tried, "samples": samples, "measure": acc0["measure"], "segments": records,
                "joins": joins(br)}
    if interrupted:
        accuracy["interrupted"] = True
        br = replace(br, end=BranchEnd.INTERRUPTED, success=False,
                     message=f"interrupted after {len(br)} points (segment {len(pieces)} of {len(cuts)})")
    # the time of the whole: every trace and every distance measured
    return replace(br, accuracy=accuracy, elapsed=time.perf_counter() - t0)


def _distance_or_none(system, branch: Branch, points: int):
    """:func:`~gear_casadi.periodic.certify.branch_distance` of a branch, or None when Ctrl-C stopped it."""
    try:
        return branch_distance(system, branch, points=points)
    except KeyboardInterrupt:
        return None


def _interrupted_measure(branch: Branch, target: float, tried) -> Branch:
    """The branch kept at the R traced last, its accuracy unknown (the measurement was interrupted)."""
    return replace(branch, accuracy={"target": target, "distance": None, "reached": False,
                                     "harmonics": branch.harmonics, "tried": list(tried), "interrupted": True})
