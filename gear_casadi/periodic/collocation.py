"""The CasADi graphs of the harmonic-balance equations (AFT collocation at Q time samples).

:func:`build_graphs` gives the reference MX Functions of the residual, its exact Jacobian and
dS/dtheta (the Galerkin blocks gathered from spectral sums, :func:`galerkin_dm`);
:func:`sample_function` the model and its derivatives at the Q samples, all the solvers'
evaluators (:mod:`gear_casadi.periodic.evaluators`) run in CasADi; :func:`expanded_samples` the
latter as one flat SX algorithm for the virtual machine.  The mathematics is in
:mod:`gear_casadi.periodic.harmonic_balance`.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from .. import fourier

__all__ = ["build_graphs", "expanded_samples", "galerkin_dm", "sample_function"]


@functools.lru_cache(maxsize=16)
def expanded_samples(fn: ca.Function) -> ca.Function:
    """The mapped sample Function as one flat SX algorithm, common subexpressions shared.

    For the virtual machine: evaluating Q copies of the model in one SX instruction list
    (subexpressions of the parameters shared between samples) runs about twice as fast as
    the Map of a per-sample Function.  Same operations, same results.
    """
    ex = fn.expand()
    ins = ex.sx_in()
    outs = ca.cse(ex.call(ins))
    return ca.Function(fn.name(), ins, outs, fn.name_in(), fn.name_out())


def sample_function(acceleration: ca.Function, N: int, n_theta: int, b: int, eta: int, Q: int):
    """The model at the Q samples of one orbit, for :class:`~gear_casadi.periodic.evaluators.AFTEvaluator`.

    ``(X, mesh_frequency, theta) -> (Z, U)``.  X (N x 3Q) holds, for every sample q, the
    columns [p, p'/w, p''/w^2] (coefficients synthesised with unit fundamental); Z
    ((2N + m) x Q) holds per sample the residual samples ``p'' - a``, the samples of
    dS/dLambda before analysis, ``2 p''/Lambda - (da/dv p')/Lambda + t (da/dt)/Lambda - da/dLambda``
    (Lambda enters through w = Lambda/(eta b) in p', p'' and t_q = phi_q/w, and directly),
    and the m entries of da/dp, da/dv that vary over the orbit; U the entries that do not
    (no dependence on p, p', t: linear springs and dampers), at sample 0.  Structural zeros
    are left out.  Returns (Function, layout) with layout
    ``(("varying", ((kind, i, j), ...)), ("uniform", (...)))``, kind "p" or "v".
    """
    p1, v1, t1 = ca.SX.sym("p", N), ca.SX.sym("v", N), ca.SX.sym("t")
    l1, th1 = ca.SX.sym("mesh_frequency"), ca.SX.sym("theta", n_theta)
    a1 = acceleration(p1, v1, t1, l1, th1)
    Jp, Jv = ca.jacobian(a1, p1), ca.jacobian(a1, v1)
    moving = ca.vertcat(p1, v1, t1)
    var, uni = [], []
    for kind, Jx in (("p", Jp), ("v", Jv)):
        for j in range(N):
            for i in range(N):
                if not Jx.sparsity().has_nz(i, j):
                    continue
                e = Jx[i, j]
                if e.is_zero():
                    continue
                (var if ca.depends_on(e, moving) else uni).append((kind, i, j))
    # Lambda moves the samples' times t_q = phi_q / w (w = Lambda / (eta b)) and enters directly:
    # the derivative at fixed phase, -t/Lambda da/dt + da/dLambda, is one forward sweep
    dphase = ca.jtimes(a1, ca.vertcat(t1, l1), ca.vertcat(-t1 / l1, 1.0))
    model = ca.Function("hb_model", [p1, v1, t1, l1, th1], [a1, Jp, Jv, dphase])
    x = ca.SX.sym("x", N, 3)  # [p, p'/w, p''/w^2] at one sample
    phi = ca.SX.sym("phi")
    w = l1 / (eta * b)
    p, v, acc = x[:, 0], w * x[:, 1], (w * w) * x[:, 2]
    t = phi / w
    a, jp, jv, dphase = model(p, v, t, l1, th1)
    res = acc - a
    # dS/dLambda: d(acc)/dLambda = 2 acc/Lambda, dv/dLambda = v/Lambda, and a at fixed phase
    jl = (2.0 * acc - ca.mtimes(jv, v)) / l1 - dphase
    pick = {"p": jp, "v": jv}
    zvar = [pick[k][i, j] for k, i, j in var]
    z = ca.vertcat(res, jl, *zvar)
    local = ca.Function("hb_sample_z", [x, phi, l1, th1], [z])
    uvals = [pick[k][i, j] for k, i, j in uni]
    ufun = ca.Function("hb_sample_u", [x, phi, l1, th1], [ca.vertcat(*uvals) if uvals else ca.SX(0, 1)])
    X = ca.MX.sym("x", N, 3 * Q)
    L = ca.MX.sym("mesh_frequency")
    TH = ca.MX.sym("theta", n_theta)
    phis = ca.DM(2 * np.pi * np.arange(Q).reshape(1, Q) / Q)
    Z = local.map(Q)(X, phis, L, TH)
    U = ufun(X[:, :3], 0.0, L, TH)
    fn = ca.Function("hb_samples", [X, L, TH], [Z, U], ["x", "mesh_frequency", "theta"], ["z", "u"])
    return fn, (("varying", tuple(var)), ("uniform", tuple(uni)))


def galerkin_dm(harmonics: int) -> ca.DM:
    """The map G of :func:`fourier.galerkin_gather` as a sparse CasADi matrix.

    Built from its triplets: G has (2R+1)^2 rows and 4R+1 columns but about two entries a
    row, and a dense copy (about 0.8 GB at R = 186, several times that while CasADi converts
    it) was the peak memory of a harmonic-balance set-up.
    """
    rows, cols, vals, (n_rows, n_cols) = fourier.galerkin_gather(harmonics)
    rows, cols, vals = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64), np.asarray(vals)
    # column-major keys: the order of a CasADi matrix's nonzeros; duplicates add up, as np.add.at
    key, inverse = np.unique(cols * n_rows + rows, return_inverse=True)
    total = np.bincount(inverse.ravel(), weights=vals, minlength=len(key))
    keep = total != 0.0
    c, r = np.divmod(key[keep], n_rows)
    return ca.DM(ca.Sparsity.triplet(int(n_rows), int(n_cols), r.tolist(), c.tolist()), total[keep].tolist())


def build_graphs(acceleration: ca.Function, N: int, n_theta: int, b: int, R: int, eta: int, Q: int):
    """The MX Functions ``(residual, jacobian, jacobian_theta)`` of one (model, N, R, eta, Q).

    ``acceleration(p, v, t, mesh_frequency, theta)`` is the model's; ``b`` its excitation period
    in mesh periods.  Inputs and outputs as documented on ``HarmonicBalanceFunctions``.
    """
    nc = 2 * R + 1
    n = N * nc
    U = ca.MX.sym("coefficients", n)
    lam = ca.MX.sym("mesh_frequency")
    theta = ca.MX.sym("theta", n_theta)
    C = ca.reshape(U, nc, N)  # column i holds coordinate i's coefficients

    E = fourier.synthesis_matrix(R, Q)  # Eq. (11)
    A = fourier.analysis_matrix(R, Q)  # Eq. (12)
    D = fourier.derivative_matrix(R, 1.0)
    ED, EDD = E @ D, E @ D @ D
    w = lam / (eta * b)  # fundamental of the eta-T motion
    P = ca.mtimes(E, C).T  # N x Q samples of p
    V = w * ca.mtimes(ED, C).T
    Acc = w**2 * ca.mtimes(EDD, C).T
    tq = (2 * np.pi * np.arange(Q) / Q)[None, :] / w  # t_q = q P / Q

    # Model acceleration and its exact per-sample derivatives in one mapped call.
    p1 = ca.SX.sym("p", N)
    v1 = ca.SX.sym("v", N)
    t1 = ca.SX.sym("t")
    l1 = ca.SX.sym("l")
    th1 = ca.SX.sym("theta", n_theta)
    a1 = acceleration(p1, v1, t1, l1, th1)
    local = ca.Function("hb_sample", [p1, v1, t1, l1, th1],
                        [a1, ca.vec(ca.jacobian(a1, p1)), ca.vec(ca.jacobian(a1, v1))])
    a, dadp, dadv = local.map(Q)(P, V, tq, lam, theta)

    S = ca.vec(ca.mtimes(Acc - a, A.T).T)  # residual coefficients, coordinate by coordinate
    # dS_i/dU_j = -A diag(da_i/dp_j) E - w A diag(da_i/dv_j) E D + delta_ij w^2 D^2, with
    # each Galerkin matrix A diag(d) E gathered from the 4R+1 discrete spectral sums of
    # d (fourier.galerkin_gather): exact, and O(R Q) instead of a dense O(R^2 Q) product.
    W = ca.DM(fourier.product_spectrum_matrix(R, Q))
    G = galerkin_dm(R)
    Dsp = ca.sparsify(ca.DM(D))
    spec_p = ca.mtimes(W, dadp.T)  # (4R+1) x N^2, one column per (i, j)
    spec_v = ca.mtimes(W, dadv.T)
    gal_p = ca.mtimes(G, spec_p)  # vec of each Galerkin matrix, column by column
    gal_v = ca.mtimes(G, spec_v)
    rows = []
    for i in range(N):
        row = []
        for j in range(N):
            k = j * N + i  # vec() is column-major: entry (i, j) of the N x N Jacobian
            Mp = ca.reshape(gal_p[:, k], nc, nc)
            Mv = ca.reshape(gal_v[:, k], nc, nc)
            blk = -Mp - w * ca.mtimes(Mv, Dsp)
            if i == j:
                blk = blk + w**2 * ca.DM(D @ D)
            row.append(blk)
        rows.append(ca.horzcat(*row))
    JU = ca.vertcat(*rows)
    JL = ca.jtimes(S, lam, ca.DM.ones(1))
    direction = ca.MX.sym("direction", n_theta)
    JT = ca.jtimes(S, theta, direction)

    names_in = ["coefficients", "mesh_frequency", "theta"]
    residual = ca.Function("hb_residual", [U, lam, theta], [S], names_in, ["residual"])
    jacobian = ca.Function("hb_jacobian", [U, lam, theta], [S, JU, JL], names_in,
                           ["residual", "jac_coefficients", "jac_mesh_frequency"])
    jacobian_theta = ca.Function("hb_jacobian_theta", [U, lam, theta, direction], [JT],
                                 names_in + ["direction"], ["jac_theta_direction"])
    return residual, jacobian, jacobian_theta
