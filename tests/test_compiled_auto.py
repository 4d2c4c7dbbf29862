"""compiled="auto": generated C where a compiler exists, CasADi's VM otherwise, the same results."""

import numpy as np
import pytest

import gear_casadi as gc
from gear_casadi import native
from gear_casadi.cli import build_parser
from gear_casadi.errors import CompilerFallbackWarning, ParameterError
from gear_casadi.native import CompilerError, compiled_or_vm, find_compiler, resolve_compiled
from gear_casadi.periodic.analysis import _hb
from gear_casadi.periodic.continuation import ContinuationOptions
from gear_casadi.periodic.options import HarmonicBalanceOptions
from gear_casadi.stability.floquet import FloquetSolver

needs_gcc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on PATH")


@pytest.fixture(scope="module")
def system():
    return gc.load_model(gc.shipped_model_path("al_shyyab_2005")).system()


@pytest.fixture
def no_compiler(monkeypatch):
    monkeypatch.setattr(native, "find_compiler", lambda compiler=None: None)


def test_resolve_compiled_takes_true_false_and_auto():
    assert resolve_compiled(True) is True
    assert resolve_compiled(False) is False
    assert resolve_compiled("auto") is (find_compiler() is not None)


@pytest.mark.parametrize("bad", ["yes", "AUTO", "", 1, 0, None, 1.0, "c"])
def test_resolve_compiled_refuses_anything_else(bad):
    with pytest.raises(ParameterError, match="compiled: expected True, False or 'auto'"):
        resolve_compiled(bad)


def test_auto_without_a_compiler_is_the_vm(no_compiler):
    assert resolve_compiled("auto") is False
    assert resolve_compiled(True) is True  # forcing C is the caller's choice (compiling then fails)


def test_a_failed_compile_falls_back_under_auto_only():
    def fail():
        raise CompilerError("gcc: boom")

    assert compiled_or_vm(False, fail, lambda: "vm", what="x") == "vm"
    if find_compiler() is not None:
        with pytest.warns(CompilerFallbackWarning) as record:
            assert compiled_or_vm("auto", fail, lambda: "vm", what="the test functions") == "vm"
        assert [str(w.message) for w in record] == [
            "gear_casadi: compiling the test functions failed (gcc: boom); using the CasADi VM"]
    with pytest.raises(CompilerError, match="boom"):
        compiled_or_vm(True, fail, lambda: "vm", what="x")


@needs_gcc
def test_auto_is_c_where_gcc_exists(system):
    assert _hb(system, harmonics=6, period_multiple=1).compiled is True
    assert FloquetSolver(system, period_multiple=1, harmonics=6).compiled is True


def test_auto_without_a_compiler_builds_vm_functions(system, no_compiler):
    assert _hb(system, harmonics=6, period_multiple=1).compiled is False
    assert FloquetSolver(system, period_multiple=1, harmonics=6).compiled is False


def _branch(system, **kw):
    opts = ContinuationOptions(cross_check=False)
    return gc.frequency_response(system, start=4.2, stop=3.6, harmonics=6, continuation=opts, **kw).branches[0]


def _same(a, b):
    # the tolerances of the compiled-vs-VM comparison (tests/test_speed_paths.py)
    assert len(a) == len(b)
    np.testing.assert_allclose(a.coefficients, b.coefficients, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.multipliers, b.multipliers, rtol=0, atol=1e-6)
    assert [p.kind for p in a.special_points] == [p.kind for p in b.special_points]


@needs_gcc
def test_the_default_branch_is_the_compiled_one(system):
    _same(_branch(system), _branch(system, harmonic_balance=HarmonicBalanceOptions(compiled=True)))


def test_the_default_branch_without_a_compiler_is_the_vm_one(system, monkeypatch):
    vm = _branch(system, harmonic_balance=HarmonicBalanceOptions(compiled=False))
    monkeypatch.setattr(native, "find_compiler", lambda compiler=None: None)
    _same(_branch(system), vm)


def test_frequency_response_refuses_a_bad_compiled(system):
    with pytest.raises(ParameterError, match="compiled"):
        gc.frequency_response(system, start=4.2, stop=3.6, harmonics=6,
                              harmonic_balance=HarmonicBalanceOptions(compiled="yes"))


@pytest.mark.parametrize("argv, expected", [([], "auto"), (["--vm"], False), (["--compiled"], True)])
def test_hbm_flags(argv, expected):
    args = build_parser().parse_args(["hbm", str(gc.shipped_model_path("al_shyyab_2005")), "--from", "1", "--to", "2", *argv])
    assert args.compiled == expected
