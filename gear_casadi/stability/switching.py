"""Switching roots: where the switching functions change sign along a Fourier-series orbit.

A(t) of the variational equation jumps where a switching function (a dead-zone edge
``p_i = +-b_i``) changes sign; :class:`SwitchingRoots` finds those times (a safeguarded Newton
on the series when the functions are affine in p, Illinois regula falsi otherwise) and
:func:`smooth_pieces` splits the period there into the smooth pieces the product integrates.
"""

from __future__ import annotations

from pathlib import Path
import functools
import math

import casadi as ca
import numpy as np

from ..model.system import MechanicalSystem
from ..errors import ParameterError

__all__ = ["SwitchingRoots", "smooth_pieces"]

@functools.lru_cache(maxsize=16)
def _root_functions(R: int) -> dict:
    """Safeguarded Newton on one trigonometric polynomial per root, as a CasADi SX Function.

    Input per root (column): [a, b, f(a), f(b), c0, a_1, b_1, ..., a_R, b_R], the grid bracket
    and the series f(x) = c0 + sum a_r cos(r x) + b_r sin(r x); output the root.  The same
    iteration as :meth:`SwitchingRoots._refine_affine_numpy` (start at the secant of the
    bracket, keep the bracket, bisect when a Newton step leaves it), run for the full
    ``_MAX_NEWTON`` iterations: after convergence a step changes x by rounding only.  cos(r x)
    and sin(r x) come from the rotation recurrence.  Mapped over chunks of 8 and 1 roots;
    small enough for the virtual machine (about 1e3 instructions a root).
    """
    nc = 2 * R + 1
    v = ca.SX.sym("v", nc + 4)
    a, b, fa, fb = v[0], v[1], v[2], v[3]
    c0 = v[4]
    ca_, cb_ = [v[4 + 2 * r - 1] for r in range(1, R + 1)], [v[4 + 2 * r] for r in range(1, R + 1)]
    x = a - fa * (b - a) / (fb - fa)
    for _ in range(SwitchingRoots._MAX_NEWTON):
        c1, s1 = ca.cos(x), ca.sin(x)
        cr, sr = c1, s1
        f, df = c0, 0.0
        for r in range(1, R + 1):
            f = f + ca_[r - 1] * cr + cb_[r - 1] * sr
            df = df + r * (cb_[r - 1] * cr - ca_[r - 1] * sr)
            cr, sr = cr * c1 - sr * s1, sr * c1 + cr * s1
        left = (f > 0.0) == (fa > 0.0)  # same sign as the left end
        a = ca.if_else(left, x, a)
        fa = ca.if_else(left, f, fa)
        b = ca.if_else(left, b, x)
        xn = x - f / df
        inside = ca.logic_and(xn >= a, xn <= b)  # false also for df = 0 (inf, nan)
        x = ca.if_else(inside, xn, 0.5 * (a + b))
    one = ca.Function("switching_root", [v], [x])
    out = {}
    for c in (8, 1):
        V = ca.SX.sym("v", nc + 4, c)
        out[c] = ca.Function(f"switching_roots_{c}", [V], ca.cse([one.map(c)(V)]))  # one flat SX algorithm
    return out


@functools.lru_cache(maxsize=16)
def _compiled_root_functions(R: int) -> dict:
    """:func:`_root_functions` compiled to C (cached library); the virtual-machine ones if that fails."""
    from ..native import CompilerError, compile_functions

    fns = _root_functions(R)
    try:
        loaded, _ = compile_functions({str(c): f for c, f in fns.items()}, stem="floquet_roots")
    except (CompilerError, RuntimeError):
        return fns
    return {c: loaded[str(c)] for c in fns}


#: C of the affine switching roots and the smooth pieces in one call: the arithmetic of
#: SwitchingRoots.phases (grid signs, the iteration of _root_functions per bracket, roots taken
#: mod 2 pi and sorted) and smooth_pieces, written out so that one call replaces about
#: twenty numpy and CasADi calls per orbit.
_PIECES_SOURCE = (Path(__file__).parent / "_c" / "switching_pieces.c").read_text()


@functools.lru_cache(maxsize=1)
def _pieces_kernel():
    """The ctypes function of :data:`_PIECES_SOURCE` (compiled once), or None without a compiler."""
    import ctypes

    from ..native import CompilerError, c_function, compile_functions

    try:
        _, library = compile_functions({}, stem="floquet_pieces", extra_source=_PIECES_SOURCE)
        return c_function(library, "gear_casadi_switching_pieces", ctypes.c_longlong,
                          [ctypes.c_longlong] * 5 + [ctypes.c_void_p] * 6)
    except (CompilerError, OSError, AttributeError, RuntimeError):
        return None


class SwitchingRoots:
    """Times where a switching function changes sign along a Fourier-series orbit.

    Affine switching functions s = S(theta) p + s0(theta) (the dead zone's
    p_i -+ b_i) give trigonometric polynomials whose roots are found in numpy;
    any other switching function is evaluated through CasADi with
    Illinois-regula-falsi refinement.  A system with ``switching_offset`` (the
    transmission errors that closed loops carry) switches where
    ``switching(p) + switching_offset(t)`` changes sign: the offset along the orbit,
    t = phase / omega, enters as its Fourier series in the phase (R harmonics, from
    its values on the grid), added to the series of the switching functions.
    """

    _MAX_NEWTON = 12

    def __init__(self, system: MechanicalSystem, harmonics: int, grid: int, compiled: bool = False):
        N = system.n_dof
        self.R = harmonics
        self.grid = grid
        self.compiled = compiled
        sw = system.switching
        self.fn = sw
        self._time_offset = getattr(system, "switching_offset", None)
        self.n_switch = int(sw.size1_out(0) * sw.size2_out(0))
        ph = 2.0 * math.pi * np.arange(grid) / grid
        r = np.arange(1, harmonics + 1)
        E = np.empty((grid, 2 * harmonics + 1))
        E[:, 0] = 1.0
        E[:, 1::2] = np.cos(np.outer(ph, r))
        E[:, 2::2] = np.sin(np.outer(ph, r))
        self.E_T = np.ascontiguousarray(E.T)
        self.r = r.astype(float)
        self._next = (np.arange(grid) + 1) % grid
        # the discrete analysis on the grid: coefficients = values @ analysis (R < grid / 2)
        self._analysis = E * np.where(np.arange(2 * harmonics + 1) == 0, 1.0, 2.0) / grid
        self._grid_phases = ph
        self._offset_map = self._time_offset.map(grid) if self._time_offset is not None else None
        self._offset_key = None
        self._change = None  # sign changes between grid neighbours (_brackets)
        self.affine = None
        if self.n_switch == 0:
            return
        sym = ca.SX if sw.is_a("SXFunction") else ca.MX
        p = sym.sym("p", N)
        th = sym.sym("theta", system.layout.size)
        s = sw(p, th)
        J = ca.jacobian(s, p)
        if not ca.depends_on(J, p):
            s0 = ca.substitute(s, p, ca.DM.zeros(N)) if sym is ca.SX else ca.substitute(s, p, ca.MX.zeros(N))
            self.affine = ca.Function("switching_affine", [th], [ca.densify(J), ca.densify(s0)])
        self._theta_key = None
        self._S = None
        self._s0 = None
        self._cap = 0

    def _affine_parts(self, theta: np.ndarray):
        key = theta.tobytes()
        if key != self._theta_key:
            S, s0 = self.affine(theta)
            self._S, self._s0 = np.array(S, dtype=float), np.array(s0, dtype=float).ravel()
            self._theta_key = key
        return self._S, self._s0

    def _offset_series(self, theta: np.ndarray, mesh_frequency, omega) -> np.ndarray | None:
        """(n_switch, 2R+1) series in the phase of ``switching_offset`` along t = phase / omega, or None."""
        if self._offset_map is None:
            return None
        if mesh_frequency is None or omega is None:
            raise ParameterError("a system with switching offsets needs the mesh frequency and omega for its roots")
        key = (theta.tobytes(), float(mesh_frequency), float(omega))
        if key != self._offset_key:
            t = (self._grid_phases / float(omega))[None, :]
            values = np.array(self._offset_map(t, float(mesh_frequency), theta), dtype=float)
            self._offset_coefficients = values.reshape(self.n_switch, self.grid) @ self._analysis
            self._offset_key = key
        return self._offset_coefficients

    def pieces(self, C: np.ndarray, theta: np.ndarray, mesh_frequency=None, omega=None):
        """``(edges, lengths, phases)``: the smooth pieces of [0, 2 pi] and the sorted switching phases.

        :meth:`phases` and :func:`smooth_pieces` in one C call (:data:`_PIECES_SOURCE`) for
        compiled solvers with affine switching functions; the numpy path otherwise.
        """
        kernel = self._kernel() if self.compiled and self.affine is not None and self.n_switch else None
        if kernel is None:
            ph = self.phases(C, theta, mesh_frequency, omega)
            return smooth_pieces(ph) + (ph,)
        S, s0 = self._affine_parts(theta)
        D = self._D
        np.matmul(S, C, out=D)
        D[:, 0] += s0
        offset = self._offset_series(theta, mesh_frequency, omega)
        if offset is not None:
            D += offset
        np.matmul(D, self.E_T, out=self._G)
        while True:
            m = kernel(self.n_switch, D.shape[1], self.grid, self._MAX_NEWTON, self._roots_out.size,
                       *self._kernel_args)
            if m >= 0:
                break
            self._kernel_buffers(2 * self._roots_out.size)
        count = int(self._n_roots[0])
        return self._edges[: m + 1].copy(), self._lengths[:m].copy(), self._roots_out[:count].copy()

    def _kernel(self):
        if getattr(self, "_kernel_fn", False) is False:
            self._kernel_fn = _pieces_kernel()
            if self._kernel_fn is not None:
                self._D = np.zeros((self.n_switch, self.E_T.shape[0]))  # n_switch x (2R + 1)
                self._kernel_buffers(64)
        return self._kernel_fn

    def _kernel_buffers(self, cap: int) -> None:
        self._G = np.zeros((self.n_switch, self.grid))
        self._roots_out = np.zeros(cap)
        self._edges = np.zeros(cap + 2)
        self._lengths = np.zeros(cap + 1)
        self._n_roots = np.zeros(1, np.int64)
        self._kernel_args = (self._D.ctypes.data, self._G.ctypes.data,
                             self._roots_out.ctypes.data, self._edges.ctypes.data, self._lengths.ctypes.data,
                             self._n_roots.ctypes.data)

    def phases(self, C: np.ndarray, theta: np.ndarray, mesh_frequency=None, omega=None) -> np.ndarray:
        """Sorted phases omega*t in (0, 2 pi) of the sign changes (Lambda and omega: for switching offsets)."""
        if self.n_switch == 0:
            return np.zeros(0)
        offset = self._offset_series(theta, mesh_frequency, omega)
        if self.affine is not None:
            S, s0 = self._affine_parts(theta)
            D = S @ C
            D[:, 0] += s0
            if offset is not None:
                D += offset
            G = D @ self.E_T
            return self._refine_affine(D, G)
        P = C @ self.E_T
        G = np.array(self.fn(P, theta), dtype=float).reshape(self.n_switch, self.grid)
        if offset is not None:
            G = G + offset @ self.E_T
        return self._refine_general(C, G, theta, offset)

    def _sign_changes(self, G: np.ndarray) -> np.ndarray:
        """Flat indices, in the (n_switch, grid) array, of the cells where a function changes sign.

        Cell (i, q) runs from grid point q to q + 1 of function i; the last one wraps around
        the period.
        """
        pos = G >= 0.0
        change = self._change
        if change is None or change.shape != pos.shape:
            change = self._change = np.empty(pos.shape, bool)
        np.not_equal(pos[:, :-1], pos[:, 1:], out=change[:, :-1])
        np.not_equal(pos[:, -1], pos[:, 0], out=change[:, -1])  # the period wraps around
        return change.reshape(-1).nonzero()[0]

    def _brackets(self, G: np.ndarray):
        """(function, left end, right end, f(left), f(right)) of every grid cell where a sign changes.

        Positions in the flattened (n_switch, grid) array: one 1-D nonzero and plain takes
        instead of 2-D fancy indexing (the same cells, the same values).
        """
        grid = self.grid
        k = self._sign_changes(G)
        i, q = np.divmod(k, grid)
        h = 2.0 * math.pi / grid
        a = q * h
        flat = G.reshape(-1)
        k_next = k + 1
        k_next[q == grid - 1] -= grid
        return i, a, a + h, flat[k], flat[k_next]

    def _refine_affine(self, D: np.ndarray, G: np.ndarray) -> np.ndarray:
        """The roots of the affine switching functions by :func:`_root_functions` (CasADi).

        The brackets of :meth:`_brackets`, laid into the CasADi input root by root in plain
        Python when there are a few (the usual case: the same numbers, fewer numpy calls).
        """
        grid = self.grid
        cells = self._sign_changes(G)
        k = cells.size
        if k == 0:
            return np.zeros(0)
        if k > self._cap:
            self._grow(k)
        V = self._V  # per root [a, b, f(a), f(b), row of D]: CasADi's (nc + 4) x k, column-major
        if k <= 16:
            h = 2.0 * math.pi / grid
            flat = G.reshape(-1)
            for j, cell in enumerate(cells.tolist()):
                i, q = divmod(cell, grid)
                a = q * h
                V[j, :4] = (a, a + h, flat[cell], flat[cell + 1 if q != grid - 1 else cell + 1 - grid])
                V[j, 4:] = D[i]
        else:
            i, a, b, fa, fb = self._brackets(G)
            V[:k, 0], V[:k, 1], V[:k, 2], V[:k, 3] = a, b, fa, fb
            V[:k, 4:] = D[i]
        done = 0
        for chunk in (8, 1):
            for _ in range((k - done) // chunk):
                buf, trigger = self._calls[(chunk, done)]
                trigger()
                done += chunk
        if k <= 16:
            x = self._x[:k].tolist()
            if all(map(math.isfinite, x)):  # Python's float % is numpy's mod (fmod, then the sign of 2 pi)
                two_pi = 2.0 * math.pi
                return np.array(sorted(v % two_pi for v in x))
        return np.sort(np.mod(self._x[:k], 2.0 * math.pi))

    def _grow(self, k: int) -> None:
        """Buffers for up to k roots (CasADi buffers bound to slices of _V and _x)."""
        cap = max(8, 1 << (k - 1).bit_length())
        self._cap = cap
        self._V = np.zeros((cap, 2 * self.R + 5))
        self._x = np.zeros(cap)
        fns = _compiled_root_functions(self.R) if self.compiled else _root_functions(self.R)
        self._calls = {}
        for chunk in (8, 1):
            for off in range(0, cap - chunk + 1):
                buf, trigger = fns[chunk].buffer()
                buf.set_arg(0, memoryview(self._V[off:off + chunk].reshape(-1)))
                buf.set_res(0, memoryview(self._x[off:off + chunk]))
                self._calls[(chunk, off)] = (buf, trigger)

    def _refine_affine_numpy(self, D: np.ndarray, G: np.ndarray) -> np.ndarray:
        """The iteration of :func:`_root_functions` in numpy (the reference the tests compare)."""
        i, a, b, fa, fb = self._brackets(G)
        if i.size == 0:
            return np.zeros(0)
        Di = D[i]
        c0 = Di[:, 0]
        d = Di[:, 1::2] - 1j * Di[:, 2::2]  # a cos + b sin = Re[(a - i b) e^{i r x}]
        dr = (1j * self.r) * d
        x = a - fa * (b - a) / (fb - fa)
        with np.errstate(divide="ignore", invalid="ignore"):
            for _ in range(self._MAX_NEWTON):
                Z = np.exp(1j * np.multiply.outer(x, self.r))
                f = c0 + np.einsum("kr,kr->k", Z, d).real
                df = np.einsum("kr,kr->k", Z, dr).real
                left = (f > 0.0) == (fa > 0.0)  # same sign as the left end
                a = np.where(left, x, a)
                fa = np.where(left, f, fa)
                b = np.where(left, b, x)
                step = f / df
                xn = x - step
                bad = ~((xn >= a) & (xn <= b))  # also catches df = 0 (inf, nan)
                if bad.any():  # safeguard: bisect the bracket
                    xn = np.where(bad, 0.5 * (a + b), xn)
                # Newton converges quadratically: after a step below 1e-7 the
                # error is ~ |f''/2f'| * 1e-14, so no further evaluation is needed.
                done = not bad.any() and np.max(np.abs(step)) < 1e-7
                x = xn
                if done:
                    break
        return np.sort(np.mod(x, 2.0 * math.pi))

    def _refine_general(self, C: np.ndarray, G: np.ndarray, theta: np.ndarray, offset=None) -> np.ndarray:
        i, a, b, fa, fb = self._brackets(G)
        if i.size == 0:
            return np.zeros(0)
        r = self.r
        cols = np.arange(i.size)
        x = b
        for _ in range(60):  # Illinois: superlinear, bracket kept
            x_old = x
            x = b - fb * (b - a) / (fb - fa)
            ph = x[:, None] * r
            p = C[:, :1] + C[:, 1::2] @ np.cos(ph).T + C[:, 2::2] @ np.sin(ph).T
            f = np.array(self.fn(p, theta), dtype=float).reshape(self.n_switch, i.size)[i, cols]
            if offset is not None:  # the offset's series of switching function i at x
                f = f + offset[i, 0] + np.einsum("kr,kr->k", offset[i, 1::2], np.cos(ph)) \
                    + np.einsum("kr,kr->k", offset[i, 2::2], np.sin(ph))
            same = np.sign(f) == np.sign(fb)
            fa = np.where(same, 0.5 * fa, fb)
            a = np.where(same, a, b)
            b, fb = x, f
            if np.max(np.abs(x - x_old)) < 1e-14 or np.all(f == 0.0):
                break
        return np.sort(np.mod(x, 2.0 * math.pi))


_WHOLE_PERIOD = (np.array([0.0, 2.0 * math.pi]), np.array([2.0 * math.pi]))


def smooth_pieces(ph_roots):
    """Edges and lengths (in phase) of the smooth pieces of [0, 2 pi]."""
    if ph_roots.size == 0:
        return _WHOLE_PERIOD
    if ph_roots.size <= 16:  # the usual few roots: the same differences in plain Python
        edges = [0.0] + ph_roots.tolist() + [2.0 * math.pi]
        lengths = [b - a for a, b in zip(edges, edges[1:])]
        if min(lengths) > 1e-12:
            return np.array(edges), np.array(lengths)
    edges = np.concatenate([[0.0], ph_roots, [2.0 * math.pi]])
    lengths = np.diff(edges)
    keep = lengths > 1e-12
    if not np.all(keep):  # a root at phase 0 or 2 pi, or two coincident roots
        edges = np.concatenate([edges[:-1][keep], [2.0 * math.pi]])
        edges[0] = 0.0
        lengths = np.diff(edges)
    return edges, lengths
