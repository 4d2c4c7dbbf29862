"""Multi-term harmonic balance with the alternating frequency-time scheme.

Section 3 of the paper, Eqs. (7)-(13), generic in the number of degrees of
freedom.  An eta-T motion of a train whose excitation repeats every
``b = system.excitation_period`` mesh periods is written as a Fourier series
with fundamental ``omega = Lambda / (eta b)`` and R harmonics (Eq. 7; for
n = 1, harmonic r is the paper's order r/eta).  The residual is formed in the
time domain at Q samples (Eq. 11): p, p' and p'' are synthesised from the
coefficients, the model's acceleration ``a(p, p', t)`` -- dead zone and
stiffness-backlash product included, exactly, with no smoothing -- is evaluated
at every sample, and ``p'' - a`` is transformed back (Eq. 12).  This replaces
the index gymnastics of Eq. (10) and the Jacobian of Appendix A: both typeset
with index typos (``r/m`` for ``r/n``, stray i/j) that are not transcribed.

The Jacobian is exact: CasADi differentiates the model's acceleration at each
sample (automatic differentiation of the SX graph) and the chain rule through
the linear DFT maps is assembled in the MX graph, ``dS/dU = A (w^2 D^2 - da/dv w D
- da/dp) E`` block by block, each Galerkin matrix ``A diag(d) E`` gathered from
the discrete spectrum of d by product-to-sum identities (exact; O(RQ) instead
of O(R^2 Q)).  The derivative with respect to Lambda (or any entry of theta) is
one forward AD sweep.  Differentiating the whole mapped graph with
``casadi.jacobian`` gives the same matrix (checked to 1e-12 in the tests) but
costs about 10x more per evaluation at R = 12.

The solvers evaluate the same mathematics through :meth:`HarmonicBalanceFunctions.evaluate`
(:class:`~gear_casadi.periodic.evaluators.AFTEvaluator`): only the model at the Q samples runs in CasADi (one call of
``sample_function``: compiled C or the virtual machine), the linear maps around it --
synthesis, analysis, the spectral sums and the gathers of the Galerkin blocks -- are BLAS
products and precomputed index arrays in numpy, written straight into a preallocated bordered
matrix (:meth:`HarmonicBalanceFunctions.bordered`).  dS/dLambda comes from the per-sample
derivative at fixed phase (one forward sweep), and entries of da/dp, da/dv that do not vary
over the orbit (linear springs and dampers) give ``d I`` and ``d D`` directly.  The MX
Functions stay the reference (the tests compare both to 1e-13) and serve every other caller;
at R = 12 an evaluation costs about 0.4x the generated C of the MX graph (compiled) and 0.25x
its virtual-machine run.  In the virtual machine the maps run as a closure over the evaluator's
buffers (``AFTEvaluator._numpy_into``; the residual and dS/dLambda written by their products
straight into the bordered system): about 55 us an evaluation at R = 12, 31 us of which the
model at the 128 samples.  With compiled functions
(:func:`~gear_casadi.periodic.compiled.compiled_hb_functions`) the same plan runs as one C
kernel around the generated model (``periodic/_c/bordered.c``, :mod:`gear_casadi.periodic.kernel`:
the products as vectorised loops, the Galerkin gathers by one block pattern): 15-18 us instead of
35-45 us at R = 12, and the continuation's whole Newton corrector (``AFTEvaluator.correct``: evaluations, LAPACK
solves through scipy's exported dgesv, the tests of ``problem.ContinuationProblem.correct``) is one
call of the same library.

Samples: Q must exceed 2R for the DFT to invert; the dead zone makes g(p) a
non-band-limited signal, so Q is chosen well above that (default: the next
power of two of ``8 (R + K_max)``, at least 128) so that the aliasing of
g's high harmonics into the retained ones stays below the truncation error.

This module holds the frozen set of Functions of one (structure, R, eta, Q) and its cached
builder :func:`hb_functions`; the graphs are built in :mod:`gear_casadi.periodic.collocation`,
evaluated by :mod:`gear_casadi.periodic.evaluators`, compiled by
:mod:`gear_casadi.periodic.compiled`; one orbit is solved in :mod:`gear_casadi.periodic.orbit`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.system import MechanicalSystem
from ..errors import ParameterError
from ..limits import check_hb_memory, check_period_multiple, resolve_harmonics
from .collocation import build_graphs, sample_function
from .evaluators import AFTEvaluator, BorderedFallback, BufferedJacobian
from ..deprecation import moved_names

__all__ = [
    "HarmonicBalanceFunctions",
    "default_samples",
    "hb_functions",
    "residual_norm",
]


def default_samples(harmonics: int, period_multiple: int = 1, stiffness_order: int = 1) -> int:
    """Default number Q of time samples per motion period."""
    need = 8 * (harmonics + stiffness_order * period_multiple)
    return int(max(128, 2 ** int(np.ceil(np.log2(need)))))


@dataclass(frozen=True)
class HarmonicBalanceFunctions:
    """The harmonic-balance system of one (system structure, R, eta, Q), frozen into Functions.

    * ``residual``: ``(coefficients[n], mesh_frequency, theta) -> (residual[n])``
    * ``jacobian``: same inputs ``-> (residual, jac_coefficients[n x n], jac_mesh_frequency[n])``
    * ``jacobian_theta``: same inputs plus ``direction[theta]`` -> directional derivative
      ``dS/dtheta . direction`` (continuation in a model parameter).

    ``n = N (2R + 1)``; coefficients are ordered coordinate by coordinate,
    each as ``[c0, a1, b1, ..., aR, bR]`` (see :mod:`gear_casadi.fourier`).
    """

    harmonics: int
    period_multiple: int
    samples: int
    n_dof: int
    excitation_period: int
    residual: ca.Function
    jacobian: ca.Function
    jacobian_theta: ca.Function
    #: the model at every sample, ``(X[N x 3Q], mesh_frequency, theta) -> (Z, U)`` (see
    #: :func:`~gear_casadi.periodic.collocation.sample_function`); :meth:`evaluate` does the linear
    #: maps around it in numpy
    sample_function: ca.Function | None = None
    sample_layout: tuple = ()
    #: True for :func:`~gear_casadi.periodic.compiled.compiled_hb_functions` (solvers built
    #: alongside, e.g. the Floquet multipliers of the continuation, then compile theirs too)
    compiled: bool = False
    #: the shared library whose C kernel does the whole :meth:`evaluate` (synthesis, the model at
    #: the samples, analysis and Galerkin gathers) in one call (compiled functions only)
    native_library: str | None = None

    @property
    def n_coefficients(self) -> int:
        return 2 * self.harmonics + 1

    @property
    def n_unknowns(self) -> int:
        return self.n_dof * self.n_coefficients

    def fundamental(self, mesh_frequency: float) -> float:
        """omega = Lambda / (eta b), the fundamental of the motion."""
        return mesh_frequency / (self.period_multiple * self.excitation_period)

    def evaluate(self, coefficients, mesh_frequency, theta):
        """numpy (residual, J_U, J_Lambda) at one point (fresh arrays)."""
        return self._evaluator(coefficients, mesh_frequency, theta)

    @functools.cached_property
    def _evaluator(self):
        if self.sample_function is not None:
            return AFTEvaluator(self)
        return BufferedJacobian(self.jacobian)

    def bordered(self):
        """An evaluator that writes [J_U, J_Lambda] into a preallocated bordered matrix.

        ``ev = fns.bordered(); r = ev.into(u, Lambda, theta)`` fills ``ev.matrix[:n, :n]``
        with J_U and ``ev.matrix[:n, n]`` with J_Lambda (row n is the caller's) and
        returns the residual (a view of ``ev.rhs[:n]``).  Each call of ``bordered()`` has
        its own buffers; values are those of :meth:`evaluate`.
        """
        if self.sample_function is not None:
            return AFTEvaluator(self)
        return BorderedFallback(self)

    @functools.cached_property
    def rootfinder(self) -> ca.Function:
        """``casadi.rootfinder('newton')`` on the residual, ``(x0, p = [Lambda; theta]) -> x``.

        The residual Function carries the exact Jacobian as its custom Jacobian,
        so CasADi's Newton uses the same matrix as :func:`gear_casadi.newton.newton_solve`.
        """
        n, n_theta = self.n_unknowns, self.jacobian.sparsity_in(2).numel()
        U = ca.MX.sym("coefficients", n)
        P = ca.MX.sym("p", 1 + n_theta)
        S = self.residual(U, P[0], P[1:])
        _, JU, _ = self.jacobian(U, P[0], P[1:])
        nominal = ca.MX.sym("nominal", n)
        jac = ca.Function("jac_hb_root", [U, P, nominal], [JU, ca.MX(n, 1 + n_theta)])
        fun = ca.Function("hb_root", [U, P], [S], {"custom_jacobian": jac, "jac_penalty": 0})
        return ca.rootfinder("hb_newton", "newton", fun,
                             {"abstol": 1e-13, "abstolStep": 1e-14, "max_iter": 30, "error_on_fail": False})


def hb_functions(
    system: MechanicalSystem, *, harmonics: int | None, period_multiple: int = 1, samples: int | None = None
) -> HarmonicBalanceFunctions:
    """Build (or fetch from cache) the harmonic-balance Functions for a system.

    ``harmonics=None``: :func:`gear_casadi.limits.default_harmonics` (12, or more on a train whose
    excitation sits higher in the series).

    Raises
    ------
    ParameterError
        If harmonics < 1 or below an excitation frequency of the system
        (:func:`gear_casadi.limits.check_harmonics`), period_multiple not in [1, 64],
        samples <= 2*harmonics, or the system would need more memory than
        gear_casadi.limits.MAX_MEMORY_BYTES.
    """
    check_period_multiple(period_multiple)
    harmonics, _ = resolve_harmonics(system, harmonics, period_multiple)
    if samples is None:
        samples = default_samples(int(harmonics), int(period_multiple))
        # meshes delayed by 1/m of a period (sequentially phased planets): a grid that the
        # delays map onto itself, so that the sampled dead zone keeps the motions' symmetry
        unit = int(getattr(system, "sample_multiple", 1)) * int(period_multiple) * int(system.excitation_period)
        if unit > 1 and samples % unit:
            samples = unit * 2 ** max(0, int(np.ceil(np.log2(samples / unit))))
    if not isinstance(samples, (int, np.integer)) or samples <= 2 * harmonics:
        raise ParameterError(f"samples must be an integer > 2*harmonics = {2 * harmonics}, got {samples!r}")
    check_hb_memory(system.n_dof, int(harmonics), int(samples),
                    model_instructions=system.acceleration.n_instructions())
    return _build(system.acceleration, system.n_dof, system.layout.size, system.excitation_period,
                  int(harmonics), int(period_multiple), int(samples))



@functools.lru_cache(maxsize=64)
def _build(acceleration: ca.Function, N: int, n_theta: int, b: int, R: int, eta: int, Q: int):
    residual, jacobian, jacobian_theta = build_graphs(acceleration, N, n_theta, b, R, eta, Q)
    samples_fn, layout = sample_function(acceleration, N, n_theta, b, eta, Q)
    return HarmonicBalanceFunctions(R, eta, Q, N, b, residual, jacobian, jacobian_theta, samples_fn, layout)


def residual_norm(residual: np.ndarray, scale: float) -> float:
    """The scaled norm used for every convergence test: RMS of the residual coefficients / scale."""
    return float(np.sqrt(np.mean(np.square(residual))) / scale)


# names of the releases before this module was split, served from their new homes for one release
__getattr__ = moved_names("gear_casadi.periodic.harmonic_balance", {
    "PeriodicOrbit": "gear_casadi.periodic.orbit",
    "solve_orbit": "gear_casadi.periodic.orbit",
    "embed_coefficients": "gear_casadi.periodic.orbit",
    "initial_coefficients": "gear_casadi.periodic.orbit",
    "newton_solve": "gear_casadi.newton",
    "galerkin_dm": "gear_casadi.periodic.collocation",
})
