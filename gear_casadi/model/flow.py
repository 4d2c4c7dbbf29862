"""The CVODES integrator of a system's flow in scaled time: the one builder every CVODES user calls.

The right-hand side ``x' = rhs(x, t, Lambda, theta)`` is integrated in scaled time
``tau = t / T``, ``dx/dtau = T rhs(x, T tau, Lambda, theta)``, so that one integrator serves
every mesh frequency and parameter set of a structure.  The time unit T is one of

* ``"mesh"``: the mesh period ``T = 2 pi / Lambda``, parameters ``p = [Lambda; theta]``;
* ``"period"``: a period given as a parameter, ``p = [Lambda; theta; P]``, T = P;
* ``"period_multiple"``: the period of an eta-T motion, ``p = [Lambda; theta; eta b]``,
  ``T = 2 pi eta b / Lambda``.

With ``time_offset`` the parameters end with the scaled start time tau0 (units of T) and the
right-hand side is evaluated at ``T (tau0 + tau)``: an integration that restarts its clock at
every chunk (at tau = 0) then continues the excitation where the last chunk left it.  A periodic
excitation does not need it when chunks are whole excitation periods; a quasi-periodic one
(several base frequencies, ``MechanicalSystem.is_quasi_periodic``) never repeats and does.

The state may carry a variational equation: ``"tangent"`` adds one tangent vector w,
``w' = (df/dx) w`` (a directional derivative, ``casadi.jtimes``); ``"matrix"`` adds the
n x (n + 1) matrix ``X' = [df/dx X_x, df/dx X_q + df/dq]`` whose last column is the derivative
with respect to one parameter q (Lambda, or one entry of theta).  :func:`flow_integrator`
returns the CasADi CVODES integrator of such a DAE with the given options.
"""

from __future__ import annotations

import math

import casadi as ca

__all__ = ["TIME_UNITS", "VARIATIONAL", "cvodes_options", "flow_integrator", "scaled_flow"]

TIME_UNITS = ("mesh", "period", "period_multiple")
VARIATIONAL = (None, "tangent", "matrix")


def scaled_flow(rhs: ca.Function, n_state: int, n_theta: int, *, time: str = "mesh", variational: str | None = None,
                parameter_index: int | None = None, symbolic=None, time_offset: bool = False) -> dict:
    """The DAE dict ``{"x", "t", "p", "ode"}`` of ``rhs`` in scaled time (see the module docstring).

    ``symbolic`` is ``casadi.SX`` or ``casadi.MX``; by default SX for an SX right-hand side
    (inlined: no function call per evaluation) and MX otherwise.  ``parameter_index`` (with
    ``variational="matrix"``): None for the derivative in Lambda (the period included), else
    the flat index into theta.  ``time_offset``: a last parameter tau0, the scaled time the
    integration starts at (see the module docstring).
    """
    if time not in TIME_UNITS:
        raise ValueError(f"time must be one of {TIME_UNITS}, got {time!r}")
    if variational not in VARIATIONAL:
        raise ValueError(f"variational must be one of {VARIATIONAL}, got {variational!r}")
    sym = symbolic if symbolic is not None else (ca.SX if rhs.is_a("SXFunction") else ca.MX)
    x = sym.sym("x", n_state)
    tau = sym.sym("tau")
    lam = sym.sym("mesh_frequency")
    theta = sym.sym("theta", n_theta)
    if time == "mesh":
        T = 2 * math.pi / lam
        p = ca.vertcat(lam, theta)
    elif time == "period":
        T = sym.sym("period")
        p = ca.vertcat(lam, theta, T)
    else:
        eta_b = sym.sym("eta_b")
        T = 2.0 * math.pi * eta_b / lam
        p = ca.vertcat(lam, theta, eta_b)
    if time_offset:
        tau0 = sym.sym("tau0")
        p = ca.vertcat(p, tau0)
        f = T * rhs(x, T * (tau0 + tau), lam, theta)
    else:
        f = T * rhs(x, T * tau, lam, theta)
    if variational is None:
        return {"x": x, "t": tau, "p": p, "ode": f}
    if variational == "tangent":
        w = sym.sym("w", n_state)
        return {"x": ca.vertcat(x, w), "t": tau, "p": p, "ode": ca.vertcat(f, ca.jtimes(f, x, w))}
    X = sym.sym("X", n_state, n_state + 1)
    fx = ca.jacobian(f, x)
    fq = ca.jacobian(f, lam if parameter_index is None else theta[parameter_index])
    dX = ca.horzcat(fx @ X[:, :n_state], fx @ X[:, n_state] + fq)
    return {"x": ca.vertcat(x, ca.vec(X)), "t": tau, "p": p, "ode": ca.vertcat(f, ca.vec(dX))}


def cvodes_options(*, rtol: float, atol: float, method: str, max_num_steps: int) -> dict:
    """CVODES's options: tolerances, linear multistep method (``"adams"``/``"bdf"``), step limit per output."""
    return {"abstol": atol, "reltol": rtol, "linear_multistep_method": method, "max_num_steps": max_num_steps}


def flow_integrator(name: str, dae: dict, grid, *, rtol: float, atol: float, method: str,
                    max_num_steps: int) -> ca.Function:
    """``casadi.integrator(name, "cvodes", dae, 0, grid, options)``: outputs at the scaled times ``grid``."""
    return ca.integrator(name, "cvodes", dae, 0.0, grid,
                         cvodes_options(rtol=rtol, atol=atol, method=method, max_num_steps=max_num_steps))
