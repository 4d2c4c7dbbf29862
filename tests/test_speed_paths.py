"""The compiled fast paths give the numbers of the reference paths they replace.

* the C kernel of ``compiled_hb_functions`` (synthesis, the generated model at the samples,
  analysis and Galerkin gathers in one call) against the numpy evaluator;
* the C switching roots and smooth pieces of the compiled Floquet product against the numpy
  roots and ``FloquetSolver._pieces``;
* the baseline 1T branch traced with them: the same points as the virtual machine and the same
  special points as before the fast paths existed.
"""

import shutil
from pathlib import Path

import numpy as np
import pytest

from gear_casadi import load_model
from gear_casadi.periodic.analysis import frequency_response
from gear_casadi.periodic.continuation import ContinuationOptions
from gear_casadi.periodic.harmonic_balance import hb_functions
from gear_casadi.periodic.options import HarmonicBalanceOptions
from gear_casadi.periodic.orbit import solve_orbit
from gear_casadi.stability.floquet import FloquetSolver

BASELINE = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not available")


@pytest.fixture(scope="module")
def system():
    return load_model(BASELINE).system()


@pytest.mark.parametrize("variant", ["baseline", "nonlinear damping"])
@pytest.mark.parametrize("R, eta, Q", [(5, 2, 64), (12, 1, None)])
def test_native_kernel_matches_the_numpy_evaluator(system, tmp_path, variant, R, eta, Q):
    from gear_casadi.periodic.compiled import compiled_hb_functions
    from gear_casadi.periodic.kernel import KernelBinding
    from test_harmonic_balance import _with_nonlinear_damping

    sys_ = system if variant == "baseline" else _with_nonlinear_damping(system)
    ref = hb_functions(sys_, harmonics=R, period_multiple=eta, samples=Q)
    fast = compiled_hb_functions(sys_, harmonics=R, period_multiple=eta, hb=ref, cache_dir=tmp_path)
    assert fast.native_library is not None
    ev_ref, ev = ref.bordered(), fast.bordered()
    assert isinstance(ev.into.__self__, KernelBinding)
    rng = np.random.default_rng(7)
    n = ref.n_unknowns
    u = np.zeros(n)
    u[0], u[ref.n_coefficients] = 1.02, 1.03
    for lam in (0.7, 2.3):
        x = u + 0.4 * rng.standard_normal(n) / (1 + np.arange(n) % ref.n_coefficients)
        r0 = ev_ref.into(x, lam, sys_.theta).copy()
        r = ev.into(x, lam, sys_.theta)
        scale = np.abs(ev_ref.matrix[:n, :n]).max()
        np.testing.assert_allclose(r, r0, rtol=0, atol=1e-13 * max(1.0, np.abs(r0).max()))
        np.testing.assert_allclose(ev.matrix[:n, :n], ev_ref.matrix[:n, :n], rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(ev.matrix[:n, n], ev_ref.matrix[:n, n], rtol=0,
                                   atol=1e-13 * max(1.0, np.abs(ev_ref.matrix[:n, n]).max()))
        # evaluate() returns fresh copies of the same numbers
        a = fast.evaluate(x, lam, sys_.theta)
        np.testing.assert_array_equal(a[0], r)
        np.testing.assert_array_equal(a[1], ev.matrix[:n, :n])


def test_a_compiler_that_rejects_the_kernel_leaves_the_numpy_maps(system, tmp_path, monkeypatch):
    import gear_casadi.periodic.compiled as compiled
    from gear_casadi.native import CompilerError, compile_functions

    def picky(functions, *, extra_source="", **kw):
        if extra_source:
            raise CompilerError("the kernel does not compile here")
        return compile_functions(functions, **kw)

    monkeypatch.setattr(compiled, "compile_functions", picky)
    ref = hb_functions(system, harmonics=4, period_multiple=1, samples=40)
    fast = compiled.compiled_hb_functions(system, harmonics=4, period_multiple=1, hb=ref, cache_dir=tmp_path)
    assert fast.compiled and fast.native_library is None and fast.sample_function.is_a("External")
    u = solve_orbit(system, 1.9, harmonics=4, samples=40).coefficients.ravel()
    for a, b in zip(fast.evaluate(u, 1.9, system.theta), ref.evaluate(u, 1.9, system.theta)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * max(1.0, np.abs(b).max()))


def test_switching_pieces_kernel_matches_numpy(system):
    solver = FloquetSolver(system, period_multiple=1, harmonics=12, compiled=True)
    roots = solver._roots
    assert roots._kernel() is not None
    seen = set()
    for lam in (3.0, 1.9, 1.0, 0.7, 0.56):
        C = solve_orbit(system, lam, harmonics=12).coefficients
        edges, lengths, phases = roots.pieces(C, system.theta)
        ref_phases = roots.phases(C, system.theta)
        ref_edges, ref_lengths = FloquetSolver._pieces(ref_phases)
        np.testing.assert_allclose(phases, ref_phases, rtol=0, atol=1e-14)
        np.testing.assert_allclose(edges, ref_edges, rtol=0, atol=1e-14)
        np.testing.assert_allclose(lengths, ref_lengths, rtol=0, atol=1e-14)
        assert np.all(np.diff(edges) > 0) and edges[0] == 0.0 and edges[-1] == 2 * np.pi
        seen.add(phases.size)
    assert 0 in seen and max(seen) >= 2  # orbits in contact and with contact loss
    # more roots than the buffers hold: they grow
    roots._kernel_buffers(1)
    C = solve_orbit(system, 0.7, harmonics=12).coefficients
    np.testing.assert_allclose(roots.pieces(C, system.theta)[2], roots.phases(C, system.theta), rtol=0, atol=1e-14)


# the special points of the downward 1T branch at R = 12 as the continuation located them before
# the compiled fast paths (kind, Lambda); they may move by rounding only
BEFORE = [("period-doubling", 3.924341528), ("period-doubling", 3.508661213), ("period-doubling", 2.052314313),
          ("period-doubling", 1.733732983), ("branch-point", 1.240604207), ("fold", 1.241824345),
          ("fold", 1.532808586), ("branch-point", 0.560137882), ("fold", 0.558674447), ("fold", 0.834703892)]


def test_the_1T_branch_is_the_same_on_every_path(system):
    opts = ContinuationOptions(cross_check=False)
    fast = frequency_response(system, start=4.5, stop=0.5, harmonics=12,
                              harmonic_balance=HarmonicBalanceOptions(compiled=True), continuation=opts).branches[0]
    vm = frequency_response(system, start=4.5, stop=0.5, harmonics=12,
                            harmonic_balance=HarmonicBalanceOptions(compiled=False), continuation=opts).branches[0]
    assert len(fast) == len(vm) == 165
    np.testing.assert_allclose(fast.coefficients, vm.coefficients, rtol=0, atol=1e-9)
    # the compiled product and the numpy kernels may settle on different step counts
    np.testing.assert_allclose(fast.multipliers, vm.multipliers, rtol=0, atol=1e-6)
    for br in (fast, vm):
        got = [(p.kind, p.mesh_frequency) for p in br.special_points]
        assert [k for k, _ in got] == [k for k, _ in BEFORE]
        for (_, lam), (_, ref) in zip(got, BEFORE):
            assert abs(lam - ref) < 1e-6, (lam, ref)


def test_compiled_corrector_takes_the_steps_of_the_python_one(system):
    from gear_casadi.periodic.evaluators import AFTEvaluator
    from gear_casadi.periodic.analysis import _hb
    from gear_casadi.periodic.problem import ContinuationProblem

    fns = _hb(system, harmonics=12, period_multiple=1, compiled=True)
    fast = ContinuationProblem(system, fns, "mesh_frequency", system.theta, None)
    slow = ContinuationProblem(system, fns, "mesh_frequency", system.theta, None)
    slow.ev.correct = lambda *a, **k: None  # the numpy iteration of ContinuationProblem.correct
    assert fast.ev.correct.__func__ is AFTEvaluator.correct
    n = fns.n_unknowns
    for lam in (3.0, 1.0, 0.7):
        y0 = np.append(solve_orbit(system, lam, harmonics=12, functions=fns).coefficients.ravel(), lam)
        t = np.zeros(n + 1)
        t[-1] = -1.0
        t[1] = 0.3
        t /= np.linalg.norm(t)
        for ds in (0.02, 0.1):
            got = [p.correct(y0 + ds * t, t, tol=1e-10, max_iter=8) for p in (fast, slow)]
            (ya, na, ia, oka, Ma), (yb, nb, ib, okb, Mb) = got
            assert ia == ib and oka == okb
            np.testing.assert_allclose(ya, yb, rtol=0, atol=1e-12)
            assert na == pytest.approx(nb, rel=1e-6, abs=1e-14)
            if oka:
                np.testing.assert_allclose(Ma, Mb, rtol=0, atol=1e-10 * np.abs(Mb).max())


def test_compiled_product_driver_gives_the_python_loop_s_multipliers(system):
    a = FloquetSolver(system, period_multiple=1, harmonics=12, compiled=True)
    b = FloquetSolver(system, period_multiple=1, harmonics=12, compiled=True)
    assert a._driver is not None
    b._driver = None
    for lam in (3.9, 3.0, 1.9, 1.0, 0.7, 0.56):
        C = solve_orbit(system, lam, harmonics=12).coefficients
        ma, _ = a.multipliers(C, lam, system.theta, vectors=False)
        mb, _ = b.multipliers(C, lam, system.theta, vectors=False)
        np.testing.assert_allclose(ma, mb, rtol=0, atol=1e-14)
        assert (a._auto_steps, a._squarings) == (b._auto_steps, b._squarings)
    # a fixed step count (no adaptation) and the compute() entry point
    fixed = FloquetSolver(system, period_multiple=1, harmonics=12, compiled=True, steps=40)
    ref = FloquetSolver(system, period_multiple=1, harmonics=12, compiled=True, steps=40)
    ref._driver = None
    C = solve_orbit(system, 0.7, harmonics=12).coefficients
    ra, rb = fixed.compute(C, 0.7), ref.compute(C, 0.7)
    assert ra.success and ra.steps == rb.steps
    np.testing.assert_allclose(ra.multipliers, rb.multipliers, rtol=0, atol=1e-14)


def test_switching_offsets_enter_the_roots_on_both_paths(system):
    """switching(p) + switching_offset(t) changes sign at the roots, in C and in numpy alike."""
    import dataclasses

    import casadi as ca

    if "switching_offset" not in {f.name for f in dataclasses.fields(system)}:
        pytest.skip("this MechanicalSystem has no switching offsets")
    t, lam, th = ca.SX.sym("t"), ca.SX.sym("mesh_frequency"), ca.SX.sym("theta", system.layout.size)
    n_switch = system.switching.size1_out(0)
    wave = 0.05 * ca.cos(lam * t) + 0.02 * ca.sin(2 * lam * t)
    offset = ca.Function("switching_offset", [t, lam, th], [ca.vertcat(*[wave] * n_switch)])
    shifted = dataclasses.replace(system, switching_offset=offset)
    compiled = FloquetSolver(shifted, period_multiple=1, harmonics=12, compiled=True)
    plain = FloquetSolver(shifted, period_multiple=1, harmonics=12, compiled=False)
    mesh = 0.7
    C = solve_orbit(system, mesh, harmonics=12).coefficients
    omega = mesh / system.excitation_period
    _, _, fast = compiled._roots.pieces(C, system.theta, mesh, omega)
    slow = plain._roots.phases(C, system.theta, mesh, omega)
    unshifted = FloquetSolver(system, period_multiple=1, harmonics=12)._roots.phases(C, system.theta)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-12)
    assert fast.size >= 2  # the offset moved the roots (or made them)
    assert fast.size != unshifted.size or np.max(np.abs(fast - unshifted)) > 1e-4

    def total(phase):
        p = C[:, 0] + sum(C[:, 2 * r - 1] * np.cos(r * phase) + C[:, 2 * r] * np.sin(r * phase) for r in range(1, 13))
        s = np.array(system.switching(p, system.theta)).ravel()
        return s + np.array(offset(phase / omega, mesh, system.theta)).ravel()

    for x in fast:
        before, after = total(x - 1e-7), total(x + 1e-7)
        assert np.any(np.sign(before) != np.sign(after)), x
