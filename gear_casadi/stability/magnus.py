"""The "product" monodromy in numpy: sixth-order Magnus steps, batched exponentials, node Jacobians.

On each smooth piece of an orbit the variational equation is integrated with the sixth-order
Magnus method on three Gauss-Legendre nodes per step (:func:`magnus6`, :func:`magnus6_t` on
transposed stacks); the step propagators are batched Taylor exponentials with scaling and
squaring (:func:`expm_batch`) and the monodromy is their ordered product as a balanced tree
(:func:`ordered_product`).  :class:`JacobianBatch` evaluates ``rhs_jacobian`` at every node
through CasADi buffers; the step rule (:func:`steps_needed`, :func:`bucket_steps`,
:func:`allocate_steps`) decides how many steps and where.
"""

from __future__ import annotations

import functools
import math
import threading

import casadi as ca
import numpy as np

from ..model.system import MechanicalSystem

__all__ = [
    "CHUNKS", "GAUSS_NODES", "JacobianBatch", "MAX_PRODUCT_STEPS", "MIN_STEPS", "ProductFailure", "SQRT15_3",
    "STEP_RATE", "TAYLOR", "allocate_steps", "bucket_steps", "expm_batch", "expm_work", "magnus6", "magnus6_t",
    "max_inf_norm_t", "node_jacobian_functions", "ordered_product", "step_layout", "steps_needed", "too_many_steps",
]

# Step rule of the automatic "product" step count: h * max(rho, Lambda) <= 0.3,
# where rho = sqrt(max ||A(t)^2||_inf) bounds the fastest local rate of the
# variational equation and Lambda that of the excitation.  Measured on the
# baseline model in contact (1T to 8T, Lambda 0.3-4, against DOP853 at rtol
# 1e-13): relative error of M below 4e-8, of the multipliers below 3e-8.
STEP_RATE = 0.3
MIN_STEPS = 16
# At most this many Magnus steps over one period (~2 GB of work arrays for 2N = 4): an orbit whose
# period asks for more (a mesh frequency near 0) fails with a message instead of exhausting memory.
MAX_PRODUCT_STEPS = 1 << 20
GAUSS_NODES = np.array([0.5 - math.sqrt(15.0) / 10.0, 0.5, 0.5 + math.sqrt(15.0) / 10.0])


def magnus6(A: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Sixth-order Magnus exponent on three Gauss-Legendre nodes per step.

    ``A`` is (K, 3, n, n) at t_k + c_i h_k; returns Omega (K, n, n) with
    X(t_k + h_k) = exp(Omega_k) X(t_k) + O(h^7):

        a1 = h A2,  a2 = sqrt(15)/3 h (A3 - A1),  a3 = 10/3 h (A3 - 2 A2 + A1),
        C1 = [a1, a2],  C2 = -1/60 [a1, 2 a3 + C1],
        Omega = a1 + a3/12 + 1/240 [-20 a1 - a3 + C1, a2 + C2]

    (Blanes, Casas & Ros 2000; Blanes, Casas, Oteo & Ros, Phys. Rep. 470 (2009)).
    Each commutator's two products run as one batched matmul.
    """
    hh = h[:, None, None]
    a1 = hh * A[:, 1]
    a2 = (math.sqrt(15.0) / 3.0 * hh) * (A[:, 2] - A[:, 0])
    a3 = (10.0 / 3.0 * hh) * (A[:, 2] + A[:, 0]) - (20.0 / 3.0) * a1
    K = len(h)

    def comm(x, y):
        xy = np.matmul(np.concatenate([x, y]), np.concatenate([y, x]))
        return xy[:K] - xy[K:]

    c1 = comm(a1, a2)
    c2 = comm(a1, 2.0 * a3 + c1)
    return a1 + a3 / 12.0 + comm(-20.0 * a1 - a3 + c1, a2 - c2 / 60.0) / 240.0


SQRT15_3 = math.sqrt(15.0) / 3.0
# the combinations of :func:`magnus6_t`, each one BLAS product over the stacked work slots
# [u, a1, a2, a3, c1, c2, y x, x y] (transposes): a_i from the nodes, u = 2 a3 + c1,
# [x; y] = [c1 - 20 a1 - a3; a2 - c2 / 60], Omega = a1 + a3 / 12 + (y x - x y) / 240
_MAGNUS_NODES = np.array([[0.0, 1.0, 0.0], [-SQRT15_3, 0.0, SQRT15_3], [10.0 / 3.0, -20.0 / 3.0, 10.0 / 3.0]])
_MAGNUS_U = np.array([[2.0, 1.0]])  # over [a3, c1]
_MAGNUS_XY = np.array([[-20.0, 0.0, -1.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0, -1.0 / 60.0]])  # over [a1 .. c2]
_MAGNUS_OMEGA = np.array([[1.0, 0.0, 1.0 / 12.0, 0.0, 0.0, 1.0 / 240.0, -1.0 / 240.0]])  # over [a1 .. x y]


def magnus6_t(At: np.ndarray, h: np.ndarray, work: np.ndarray | None = None,
               out: np.ndarray | None = None) -> np.ndarray:
    """:func:`magnus6` on transposed matrices: ``At[i, k] = A_k(c_i)^T`` (3, K, n, n); returns Omega_k^T.

    The same formulas with [x, y]^T = -[x^T, y^T], on contiguous stacks: the linear
    combinations are BLAS products over stacked slots (``work``, (10, K, n, n)), and each
    commutator's two products are one batched matmul of a stacked pair (a view of ``work``).
    ``out`` (K, n, n) receives Omega^T; both are allocated when not given.
    """
    K, n = At.shape[1], At.shape[-1]
    if work is None:
        work = np.empty((10, K, n, n))
    S = work[:8]  # [u, a1, a2, a3, c1, c2, y x, x y]
    XY = work[8:10]
    flat = S.reshape(8, -1)
    np.matmul(_MAGNUS_NODES, At.reshape(3, -1), out=flat[1:4])
    S[1:4] *= h[:, None, None]
    np.matmul(S[2:0:-1], S[1:3], out=S[6:8])  # (a2 a1, a1 a2)
    np.subtract(S[6], S[7], out=S[4])  # c1^T = -[a1^T, a2^T]
    np.matmul(_MAGNUS_U, flat[3:5], out=flat[0:1])  # u^T = 2 a3^T + c1^T
    np.matmul(S[0:2], S[1::-1], out=S[6:8])  # (u a1, a1 u)
    np.subtract(S[6], S[7], out=S[5])  # c2^T
    np.matmul(_MAGNUS_XY, flat[1:6], out=XY.reshape(2, -1))
    np.matmul(XY[::-1], XY, out=S[6:8])  # (y x, x y)
    if out is None:
        out = np.empty((K, n, n))
    np.matmul(_MAGNUS_OMEGA, flat[1:8], out=out.reshape(1, -1))
    return out


@functools.lru_cache(maxsize=8)
def _column_sums(n: int) -> np.ndarray:
    """(n^2, n) 0/1 matrix: vec_row(X) @ it = the column sums of an n x n X (row-major)."""
    S = np.zeros((n * n, n))
    S[np.arange(n * n), np.tile(np.arange(n), n)] = 1.0
    return S


def max_inf_norm_t(Xt: np.ndarray) -> float:
    """max_k ||X_k||_inf from the transposes (the largest column sum of |X_k^T|)."""
    if Xt.size == 0:
        return 0.0
    n = Xt.shape[-1]
    return float((np.abs(Xt).reshape(-1, n * n) @ _column_sums(n)).max())


# Taylor coefficients 1/k!, k = 0..12
TAYLOR = np.array([1.0 / math.factorial(k) for k in range(13)])
# B_j = sum_i c_{4j+i} W^i, i = 0..3 (and c_12 W^4 in B_2): rows over the stacked [I, W, W^2, W^3, W^4]
_TAYLOR_ROWS = np.zeros((3, 5))
_TAYLOR_ROWS[:, :4] = TAYLOR[:12].reshape(3, 4)
_TAYLOR_ROWS[2, 4] = TAYLOR[12]


def expm_work(K: int, n: int) -> np.ndarray:
    """Work stack of :func:`expm_batch`, (9, K, n, n), slot 0 the identities."""
    work = np.empty((9, K, n, n))
    work[0] = np.eye(n)
    return work


def expm_batch(W: np.ndarray, transposed: bool = False, work: np.ndarray | None = None) -> np.ndarray:
    """exp of a stack of small matrices: degree-12 Taylor, Paterson-Stockmeyer, scaling and squaring.

    After scaling to ||W||_inf <= 1/2 the truncation error is below
    0.5^13/13! ~ 2e-14 per step; five batched products evaluate the polynomial (W^3 and
    W^4 as one product W^2 [W, W^2], the blocks B_j as one BLAS product over the stacked
    powers).  ``transposed``: W holds transposes (exp(W^T) = exp(W)^T), so the scaling is
    decided on the largest column sum instead.  ``work`` (:func:`expm_work`) holds the
    powers and the result (a view of it is returned); allocated when not given.
    """
    K, n = W.shape[0], W.shape[-1]
    if work is None:
        work = expm_work(K, n)
    if W.size == 0:
        norm = 0.0
    elif transposed:
        norm = max_inf_norm_t(W)
    else:
        norm = float(np.max(np.sum(np.abs(W), axis=-1)))
    s = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    P = work  # I, W, W^2, W^3, W^4 of every step, then B_0, B_1, B_2 and the result
    if s:
        np.multiply(W, 0.5 ** s, out=P[1])
    else:
        P[1] = W
    np.matmul(P[1], P[1], out=P[2])
    np.matmul(P[2], P[1:3], out=P[3:5])  # W^3, W^4
    B = P[5:8]
    np.matmul(_TAYLOR_ROWS, P[:5].reshape(5, -1), out=B.reshape(3, -1))
    E = P[8]
    np.matmul(P[4], B[2], out=E)
    E += B[1]
    np.matmul(P[4], E, out=B[2])
    np.add(B[2], B[0], out=E)
    spare = B[0]
    for _ in range(s):  # squarings, between two slots of the stack
        np.matmul(E, E, out=spare)
        E, spare = spare, E
    return E


def ordered_product(E: np.ndarray, transposed: bool = False) -> np.ndarray:
    """E[K-1] @ ... @ E[1] @ E[0] as a balanced tree of batched products.

    ``transposed``: E holds the transposes and the transpose of that product,
    Et[0] @ Et[1] @ ... @ Et[K-1], is returned (the same tree, the factors swapped).
    """
    n = E.shape[-1]
    while E.shape[0] > 1:
        if E.shape[0] % 2:
            E = np.concatenate([E, np.eye(n)[None]], axis=0)
        E = E[0::2] @ E[1::2] if transposed else E[1::2] @ E[0::2]
    return E[0]


def bucket_steps(k: int) -> int:
    """Round a step count up to 2^j or 1.5 * 2^j (few distinct mapped Functions)."""
    k = max(MIN_STEPS, int(k))
    j = int(math.floor(math.log2(k)))
    for cand in (2 ** j, 3 * 2 ** (j - 1), 2 ** (j + 1)):
        if cand >= k:
            return int(cand)
    return int(2 ** (j + 1))


def allocate_steps(lengths: np.ndarray, total: int) -> np.ndarray:
    """Steps per interval, at least one each, summing to ``total``, roughly proportional to length."""
    if len(lengths) < 8:  # the usual case in plain Python: the same arithmetic (numpy sums < 8 terms in order)
        ls = lengths.tolist()
        tot = sum(ls)
        ks = [max(1, round(total * v / tot)) for v in ls]  # round() is half-to-even like np.rint
        i = max(range(len(ls)), key=ls.__getitem__)  # the first maximum, like np.argmax
        ks[i] += total - sum(ks)
        if ks[i] >= 1:
            return np.array(ks)
    ideal = total * lengths / lengths.sum()
    ks = np.maximum(1, np.rint(ideal)).astype(int)
    i = int(np.argmax(lengths))
    ks[i] += total - int(ks.sum())  # the longest interval absorbs the rounding
    if ks[i] >= 1:
        return ks
    # many short intervals each took their one step: largest remainders instead
    ks = np.maximum(1, np.floor(ideal)).astype(int)
    diff = total - int(ks.sum())
    if diff > 0:
        ks[np.argsort(-(ideal - ks), kind="stable")[:diff]] += 1
    while diff < 0:
        j = int(np.argmax(np.where(ks > 1, ks - ideal, -np.inf)))
        ks[j] -= 1
        diff += 1
    return ks


def step_layout(layouts: dict, lengths: np.ndarray, K: int):
    """``(piece of every step, its position inside the piece, steps per piece)`` of :func:`allocate_steps`.

    The first two depend on the allocation only and are cached in ``layouts`` (cleared past 256).
    """
    ks = allocate_steps(lengths, K)
    key = ks.tobytes()
    idx = layouts.get(key)
    if idx is None:
        seg = np.repeat(np.arange(len(ks)), ks)
        idx = seg, (np.arange(K) - np.repeat(np.cumsum(ks) - ks, ks)).astype(float)
        if len(layouts) > 256:
            layouts.clear()
        layouts[key] = idx
    return idx[0], idx[1], ks


CHUNKS = (64, 8, 1)  # steps per call of the node Jacobians (3 nodes a step); any K is a sum of these
# the virtual machine's chunks: the same per-node work, fewer calls for the usual K (2^j, 1.5 2^j)
_VM_CHUNKS = (64, 32, 16, 8, 1)


def _expand_cse(fn: ca.Function) -> ca.Function:
    """One flat SX algorithm for a mapped Function, common subexpressions shared (same values).

    The virtual machine runs this about twice as fast as the Map of a per-node Function.
    """
    ex = fn.expand()
    ins = ex.sx_in()
    return ca.Function(fn.name(), ins, ca.cse(ex.call(ins)), fn.name_in(), fn.name_out())


_NODE_FUNCTIONS: dict = {}
_NODE_LOCK = threading.Lock()


def node_jacobian_functions(system: MechanicalSystem, compiled: bool) -> tuple[dict, bool]:
    """``rhs_jacobian`` mapped over 3c nodes for each chunk c, compiled to C or flattened for the VM.

    Returns ({c: Function (x[n x 3c], t[1 x 3c], Lambda, theta) -> A[n x 3c n]}, compiled), c in
    :data:`CHUNKS` (compiled) or :data:`_VM_CHUNKS` (virtual machine: fewer calls per orbit).
    Cached per structure; a failed compilation falls back to the virtual machine (and says so).
    """
    jac, n, nth = system.rhs_jacobian, system.n_state, system.layout.size
    key = (id(jac), n, nth, compiled)
    with _NODE_LOCK:
        hit = _NODE_FUNCTIONS.get(key)
        if hit is not None and hit[0] is jac:
            return hit[1], hit[2]
    dense = _dense_jacobian(jac, n, nth)
    funcs = {}
    for c in (CHUNKS if compiled else _VM_CHUNKS):
        mapped = dense.map(3 * c, [False, False, True, True], [False])
        X, T = ca.MX.sym("x", n, 3 * c), ca.MX.sym("t", 1, 3 * c)
        L, TH = ca.MX.sym("mesh_frequency"), ca.MX.sym("theta", nth)
        funcs[c] = ca.Function(f"floquet_jacobian_{c}", [X, T, L, TH], [mapped(X, T, L, TH)],
                               ["x", "t", "mesh_frequency", "theta"], ["A"])
    used = False
    if compiled:
        from ..native import CompilerError, compile_functions

        try:
            loaded, _ = compile_functions({str(c): f for c, f in funcs.items()}, stem="floquet")
            funcs = {c: loaded[str(c)] for c in funcs}
            used = True
        except (CompilerError, RuntimeError) as exc:
            import sys

            print(f"gear_casadi: compiling the Floquet node Jacobians failed ({exc}); using the CasADi VM",
                  file=sys.stderr)
    if not used:
        funcs = {c: _expand_cse(f) for c, f in funcs.items()}
    with _NODE_LOCK:
        _NODE_FUNCTIONS[key] = (jac, funcs, used)
    return funcs, used


class JacobianBatch:
    """``rhs_jacobian`` at 3K nodes (K Magnus steps), evaluated through CasADi buffers.

    The nodes are split into chunks of 64, 8 and 1 steps (compiled) or 64, 32, 16, 8 and 1
    (a flat SX algorithm each for the virtual machine), one Function each; arguments and results
    are bound to slices of numpy arrays, so an evaluation converts nothing.  The batch also holds
    the work stacks of :func:`magnus6_t` and :func:`expm_batch` for its K, and the powers
    z^r at its nodes (those of the unswitched layout, which never change, computed once).
    """

    def __init__(self, functions: dict, K: int, n_state: int, n_theta: int):
        n_nodes = 3 * K
        self.n_nodes = n_nodes
        self.n = n_state
        self.x = np.zeros((n_nodes, n_state))  # C order (nodes, n) == CasADi's column-major n x nodes
        self.t = np.zeros(n_nodes)
        self.lam = np.zeros(1)
        self.theta = np.zeros(max(n_theta, 1))
        self.out = np.zeros((n_nodes * n_state, n_state))
        self.calls = []
        done = 0
        for c in sorted(functions, reverse=True):  # CHUNKS, or _VM_CHUNKS: any K is a sum of these
            q, K = divmod(K, c)
            for _ in range(q):
                fn = functions[c]
                a, b = 3 * done, 3 * (done + c)
                buf, trigger = fn.buffer()
                for i, arr in enumerate((self.x[a:b], self.t[a:b], self.lam, self.theta)):
                    if fn.nnz_in(i):
                        buf.set_arg(i, memoryview(arr.reshape(-1)))
                buf.set_res(0, memoryview(self.out[a * n_state:b * n_state].reshape(-1)))
                self.calls.append((buf, trigger))
                done += c

        self.K = self.n_nodes // 3
        self.nodes = np.zeros(n_nodes)  # phases omega t of the nodes
        self._placed = None
        self._layouts: dict = {}
        self.fixed = False  # nodes of the last place(): the unswitched layout (the same every time)
        self.powers = None  # z^r at the nodes (FloquetSolver._powers), and those of the unswitched layout
        self.fixed_powers = None
        K, n = self.K, n_state
        self.magnus_work = np.empty((10, K, n, n))
        self.omega = np.empty((K, n, n))
        self.expm_work = expm_work(K, n)
        self.square = np.empty((K, n, n))

    def place(self, edges: np.ndarray, lengths: np.ndarray) -> np.ndarray:
        """Gauss nodes of K steps spread over the smooth pieces into ``nodes``; returns the step lengths in phase."""
        K = self.K
        self.fixed = len(lengths) == 1
        if self.fixed:  # no switching: the same nodes every time
            if self._placed is None:
                hph = np.full(K, lengths[0] / K)
                start = np.arange(K) * hph
                self._placed = hph, (start + GAUSS_NODES[:, None] * hph).ravel()  # node i of step k at [i K + k]
            hph, nodes = self._placed
            self.nodes[:] = nodes
            return hph
        seg, local, ks = step_layout(self._layouts, lengths, K)
        hph = (lengths / ks)[seg]  # step lengths in phase
        start = edges[seg] + local * hph
        np.add(start, GAUSS_NODES[:, None] * hph, out=self.nodes.reshape(3, K))
        return hph

    def __call__(self) -> np.ndarray:
        """The transposed Jacobians, (3, K, n, n) contiguous: ``[i, k]`` is A^T at node i of step k."""
        for buf, trigger in self.calls:
            trigger()
            if buf.ret() != 0:
                raise RuntimeError("evaluation of rhs_jacobian failed")
        # out[m*n + j, i] = A_m[i, j] at node m = i K + k
        return self.out.reshape(3, self.K, self.n, self.n)


@functools.lru_cache(maxsize=32)
def _dense_jacobian(jac: ca.Function, n_state: int, n_theta: int) -> ca.Function:
    sym = ca.SX if jac.is_a("SXFunction") else ca.MX
    x = sym.sym("x", n_state)
    t = sym.sym("t")
    lam = sym.sym("mesh_frequency")
    th = sym.sym("theta", n_theta)
    return ca.Function("rhs_jacobian_dense", [x, t, lam, th], [ca.densify(jac(x, t, lam, th))])


class ProductFailure(Exception):
    """The product method could not form the monodromy (``message``; ``steps`` tried)."""

    def __init__(self, message: str, steps: int):
        super().__init__(message)
        self.message, self.steps = message, steps


def too_many_steps(K: float, P: float) -> str:
    """The message of an orbit whose period asks for more than MAX_PRODUCT_STEPS Magnus steps."""
    return (f"the product method needs {K:.3g} Magnus steps over the period P = {P:.6g}, more than "
            f"{MAX_PRODUCT_STEPS}; use the 'cvodes' method for so long a period")


def steps_needed(P: float, rho: float, lam: float, m: int) -> int:
    """The step rule ``h max(rho, Lambda) <= STEP_RATE`` as a bucketed count; raises ProductFailure."""
    rate = max(rho, lam) if math.isfinite(rho) else math.nan
    if not math.isfinite(rate):
        raise ProductFailure("the variational equation is not finite along the orbit", 0)
    need = P * rate / STEP_RATE
    if need > MAX_PRODUCT_STEPS:
        raise ProductFailure(too_many_steps(need, P), 0)
    return bucket_steps(max(2 * m, math.ceil(need)))
