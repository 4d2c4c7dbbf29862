"""The start of a torus branch at a Neimark-Sacker point of a periodic branch.

At a Neimark-Sacker point of an eta T orbit x_p(t) (frequency w1 = Lambda / (eta q)) a pair of
Floquet multipliers ``exp(+-i alpha)`` crosses the unit circle.  The variational solution of the
critical multiplier is ``y(t) = exp(i alpha t / T) u(t)`` with u T-periodic, so the torus born there
is, to first order in its amplitude eps,

    x(theta1, theta2) = x_p(theta1) + eps Re(u(theta1) exp(i theta2)),   w2 = alpha / T = alpha w1 / (2 pi),

harmonics (r, 1) of the 2-D set carrying the Fourier coefficients U_r of u.  :func:`torus_start`
computes u along the harmonic-balance orbit (the monodromy by a product of matrix exponentials
of the exact Jacobian on a fine grid), then solves the torus of a small amplitude with the mesh
frequency free (an amplitude condition ``<U, C> = eps`` beside the phase condition) and returns it
with the direction in which the amplitude grows: the branch's first point and tangent.
"""

from __future__ import annotations

import numpy as np

from ...errors import ConvergenceError, ParameterError
from ...stability.magnus import expm_batch
from .problem import TorusProblem

__all__ = ["critical_perturbation", "torus_start"]


def _orbit_samples(coefficients: np.ndarray, w: float, t: np.ndarray):
    r = np.arange(1, (coefficients.shape[1] - 1) // 2 + 1)
    arg = np.outer(r, w * t)
    a, b = coefficients[:, 1::2], coefficients[:, 2::2]
    p = coefficients[:, :1] + a @ np.cos(arg) + b @ np.sin(arg)
    v = (b * r * w) @ np.cos(arg) - (a * r * w) @ np.sin(arg)
    return p, v


def critical_perturbation(problem: TorusProblem, orbit_coefficients, mesh_frequency: float, multiplier: complex, *,
                          steps: int = 4096):
    """(U, w2, mu): the Fourier coefficients U (n_dof, 2R+1, complex) of u(t) (see the module docstring),
    the torus's second frequency w2 = alpha w1 / (2 pi) with alpha in (0, pi), and the multiplier found.

    ``orbit_coefficients`` (n_dof, 2R+1) is the periodic HB orbit (period_multiple as the
    problem's), ``multiplier`` the located critical multiplier (the one of this product nearest it
    is used).
    """
    system = problem.system
    C = np.asarray(orbit_coefficients, dtype=float)
    n, lam = system.n_dof, float(mesh_frequency)
    w1 = problem.multiples[0] * lam
    T = 2 * np.pi / w1
    h = T / steps
    tm = (np.arange(steps) + 0.5) * h
    p, v = _orbit_samples(C, w1, tm)
    A = np.asarray(system.rhs_jacobian.map(steps)(np.vstack([p, v]), tm[None, :], lam,
                                                  np.repeat(problem.theta[:, None], steps, axis=1)))
    A = A.reshape(2 * n, steps, 2 * n).transpose(1, 0, 2)       # (steps, 2n, 2n)
    E = expm_batch(A * h)
    Phi = np.empty((steps + 1, 2 * n, 2 * n))
    Phi[0] = np.eye(2 * n)
    for k in range(steps):
        Phi[k + 1] = E[k] @ Phi[k]
    mus, vecs = np.linalg.eig(Phi[-1])
    j = int(np.argmin(np.abs(mus - multiplier)))
    mu = complex(mus[j])
    if abs(mu.imag) < 1e-6:
        raise ParameterError(f"the multiplier nearest {multiplier:.4g} is real ({mu:.4g}): not a Neimark-Sacker point")
    if mu.imag < 0:  # the conjugate pair: alpha in (0, pi)
        mu, vec = mu.conjugate(), np.conj(vecs[:, j])
    else:
        vec = vecs[:, j]
    alpha = float(np.angle(mu))
    tq = np.arange(steps) * h
    y = Phi[:-1] @ vec                                           # (steps, 2n)
    u = y[:, :n].T * np.exp(-1j * alpha * tq / T)[None, :]      # position part of u, (n, steps)
    R = (C.shape[1] - 1) // 2
    spec = np.fft.fft(u, axis=1) / steps                         # u = sum_r spec_r exp(i r w1 t)
    U = np.zeros((n, 2 * R + 1), dtype=complex)                 # r = -R..R at index r + R
    for r in range(-R, R + 1):
        U[:, r + R] = spec[:, r % steps]
    return U, alpha * w1 / (2 * np.pi), mu


def _embed(problem: TorusProblem, orbit: np.ndarray, U: np.ndarray | None, eps: float) -> np.ndarray:
    hset = problem.harmonic_set
    n = problem.system.n_dof
    C = np.zeros((n, hset.size))
    R = (orbit.shape[1] - 1) // 2
    C[:, 0] = orbit[:, 0]
    H1 = hset.max_orders[0]
    for r in range(1, min(R, H1) + 1):
        i = hset.index(r, 0)
        C[:, i], C[:, i + 1] = orbit[:, 2 * r - 1], orbit[:, 2 * r]
    if U is not None:
        for r in range(-min(R, H1), min(R, H1) + 1):
            try:
                i = hset.index(r, 1)
            except ParameterError:
                continue
            X = eps * U[:, r + R]
            # x = Re(X exp(i (r theta1 + theta2))); the stored pair is (r, 1) or its mirror (-r, -1)
            C[:, i] += X.real
            C[:, i + 1] += -X.imag if r >= 0 else X.imag
    return C


def _amplitude_torus(problem: TorusProblem, base, direction, eps, mesh_frequency, w2, tol, max_iter):
    """The torus whose perturbation along ``direction`` has amplitude eps, the mesh frequency free.

    Newton damped so that one step changes the second frequency by at most 20 % and the mesh
    frequency by at most 0.005 (near a Neimark-Sacker point of small angle both are sensitive).
    """
    C0 = base + eps * direction
    y = problem.pack(C0, mesh_frequency, w2)
    row = np.zeros(problem.size)
    row[:problem.n_coefficients] = direction
    target = float(direction @ base) + eps
    norm = np.inf
    for _ in range(max_iter):
        G, J = problem.evaluate(y, C0)
        norm = problem.residual_norm(G)
        gap = float(row @ y) - target
        if norm < tol and abs(gap) < 1e-12:
            return y
        try:
            dy = np.linalg.solve(np.vstack([J, row[None, :]]), np.concatenate([G, [gap]]))
        except np.linalg.LinAlgError:
            break
        k = problem.n_coefficients
        factor = min(1.0, 0.2 * abs(y[k]) / max(abs(dy[k]), 1e-300), 0.005 / max(abs(dy[-1]), 1e-300))
        y = y - factor * dy
        if not np.all(np.isfinite(y)) or y[k] <= 0:
            break
    raise ConvergenceError(f"the torus of amplitude {eps:.3g}: residual {norm:.3g} after {max_iter} Newton iterations")


def torus_start(problem: TorusProblem, orbit_coefficients, mesh_frequency: float, multiplier: complex, *,
                amplitude: float = 0.01, tol: float = 1e-9, max_iter: int = 80):
    """(y0, tangent, info): the first torus of the branch born at this Neimark-Sacker point.

    The torus is solved with its perturbation's amplitude held at ``amplitude`` times the
    orbit's r.m.s. (the mesh frequency free), and again at 1.5 times that; the tangent is their
    secant (towards growing amplitude).  Where Newton fails the amplitude is tried at a third and
    three times that.  Raises ConvergenceError naming every failure.
    """
    if not problem.free:
        raise ParameterError("a torus born at a Neimark-Sacker point has a free second frequency: the problem's "
                             "system must be periodic (one base frequency)")
    if problem.index is not None:
        raise ParameterError("a torus branch from a Neimark-Sacker point is traced in the mesh frequency")
    orbit = np.asarray(orbit_coefficients, dtype=float)
    U, w2, mu = critical_perturbation(problem, orbit, mesh_frequency, multiplier)
    base = _embed(problem, orbit, None, 0.0)
    direction = (_embed(problem, orbit, U, 1.0) - base).ravel()
    direction /= np.linalg.norm(direction)
    scale = float(np.sqrt(np.sum(orbit[:, 1:] ** 2)))
    failures = []
    for amp in (amplitude, amplitude / 3, 3 * amplitude):
        try:
            solved = [_amplitude_torus(problem, base.ravel(), direction, amp * f * scale, mesh_frequency, w2, tol,
                                       max_iter) for f in (1.0, 1.5)]
            break
        except ConvergenceError as exc:
            failures.append(f"amplitude {amp:g}: {exc}")
    else:
        raise ConvergenceError(f"no torus found near the Neimark-Sacker point at mesh frequency {mesh_frequency:.6g} "
                               f"(second frequency {w2:.4g}) on the {problem.harmonic_set.kind} set of orders "
                               f"{problem.harmonic_set.orders}: " + "; ".join(failures))
    amplitude = amp
    tangent = solved[1] - solved[0]
    tangent /= np.linalg.norm(tangent)
    info = {"multiplier": mu, "second_frequency": w2, "amplitude": amplitude * scale,
            "mesh_frequency": float(solved[0][-1])}
    return solved[0], tangent, info
