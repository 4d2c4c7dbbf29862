"""The fixed-step loop with its excitation tabulated at the RK4 stage times is plain RK4 on the model."""

import numpy as np
import pytest

import gear_casadi as gc
from gear_casadi.errors import ParameterError
from gear_casadi.ni.fixed_step import fixed_step_integrator


def plain_rk4(system, x0, lam, steps_per_period, periods):
    """Classical RK4 on dx/dtau = T f(x, tau T), the model's right-hand side called at every stage."""
    T, h = 2 * np.pi / lam, 1.0 / steps_per_period
    m = steps_per_period * system.excitation_period

    def f(x, tau):
        return T * np.asarray(system.rhs(x, tau * T, lam, system.theta)).ravel()

    x, out = np.asarray(x0, dtype=float), []
    for _ in range(periods):
        for k in range(m):
            tau = k / steps_per_period
            k1 = f(x, tau)
            k2 = f(x + h / 2 * k1, tau + h / 2)
            k3 = f(x + h / 2 * k2, tau + h / 2)
            k4 = f(x + h * k3, tau + h)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return np.array(out)


# the baseline, a chain whose excitation repeats every 2 mesh periods, and a planetary train
@pytest.mark.parametrize("name", ["al_shyyab_2005", "three_mesh_chain", "planetary_3p"])
@pytest.mark.parametrize("backend", ["auto", "vm"])
def test_tabulated_loop_is_rk4_on_the_model(name, backend):
    system = gc.load_model(gc.shipped_model_path(name)).system()
    integ = fixed_step_integrator(system, steps_per_period=16, backend=backend)
    x0 = np.linspace(0.6, 1.4, system.n_state)
    for lam in (0.9, 2.7):  # two runs: the tables follow Lambda
        got = integ.advance(x0, lam, 3)
        ref = plain_rk4(system, x0, lam, 16, 3)
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))


def test_tangent_run_follows_the_same_states():
    system = gc.load_model(gc.shipped_model_path("three_mesh_chain")).system()
    integ = fixed_step_integrator(system, steps_per_period=16)
    x0 = np.linspace(0.6, 1.4, system.n_state)
    run = integ.advance_tangent(x0, np.ones(system.n_state), 1.3, 4)
    np.testing.assert_array_equal(run.states, integ.advance(x0, 1.3, 4))
    assert np.linalg.norm(run.tangent) == pytest.approx(1.0, rel=1e-14)
    assert np.all(np.isfinite(run.log_growth))


def test_a_compiler_rejecting_the_fast_flags_gets_the_default_ones(monkeypatch, tmp_path):
    from gear_casadi import native
    from gear_casadi.ni import fixed_step

    if native.find_compiler() is None:
        pytest.skip("no C compiler")
    real, seen = native.compile_functions, []

    def picky(functions, **kw):
        seen.append(tuple(kw.get("cflags", native.DEFAULT_CFLAGS)))
        if "-std=gnu89" in seen[-1]:
            raise native.CompilerError("cc: unknown option -std=gnu89")
        return real(functions, **kw)

    monkeypatch.setenv("GEAR_CASADI_CACHE", str(tmp_path))
    monkeypatch.setattr(fixed_step, "compile_functions", picky)
    monkeypatch.setattr(fixed_step, "_CACHE", {})
    system = gc.load_model(gc.shipped_model_path("gear_pair")).system()
    integ = fixed_step_integrator(system, steps_per_period=16)
    assert integ.backend == "c" and seen == [(*native.DEFAULT_CFLAGS, *fixed_step._FAST_CFLAGS),
                                             native.DEFAULT_CFLAGS]
    x0 = [0.5, 0.1]
    np.testing.assert_allclose(integ.advance(x0, 1.1, 2), plain_rk4(system, x0, 1.1, 16, 2), rtol=1e-12, atol=1e-12)


def test_auto_backend_without_a_compiler_is_the_vm(monkeypatch):
    from gear_casadi import native
    from gear_casadi.ni import fixed_step

    monkeypatch.setattr(native, "find_compiler", lambda compiler=None: None)
    monkeypatch.setattr(fixed_step, "find_compiler", lambda compiler=None: None)
    monkeypatch.setattr(fixed_step, "_CACHE", {})
    system = gc.load_model(gc.shipped_model_path("gear_pair")).system()
    assert fixed_step_integrator(system, steps_per_period=16).backend == "vm"
    with pytest.raises(ParameterError, match="backend=.c. needs a C compiler"):
        fixed_step_integrator(system, steps_per_period=16, backend="c")
