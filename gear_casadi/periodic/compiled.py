"""Harmonic-balance functions compiled to C, for any solver that takes HarmonicBalanceFunctions.

The residual and Jacobian graphs of :func:`~gear_casadi.periodic.harmonic_balance.hb_functions`
are generated to C, compiled once per structure (:mod:`gear_casadi.native` keys the cache by
the generated source) and loaded with ``casadi.external``.  The library takes Lambda and theta
as inputs, so models that differ in parameter values only share it.

The same library carries the C kernel of :mod:`gear_casadi.periodic.kernel` (the package file
``periodic/_c/bordered.c``), which does all of ``HarmonicBalanceFunctions.evaluate`` and the
continuation's Newton corrector in one call each; a compiler that rejects it leaves the linear
maps in numpy around the compiled sample function.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Sequence

from ..errors import ParameterError
from ..model.system import MechanicalSystem
from ..native import DEFAULT_CFLAGS, CompilerError, compile_functions
from .harmonic_balance import HarmonicBalanceFunctions, hb_functions
from .kernel import bordered_source

__all__ = ["AUTO_COMPILE_MAX_SIZE", "compiled_hb_functions"]


# Within one process the same in-memory functions map to the same library: skip
# regenerating the source (tens of ms) just to find the cache entry again.
_LOADED: dict = {}


def _positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ParameterError(f"{name}: expected a positive integer, got {value!r}")
    return value


#: ``compiled="auto"`` compiles a harmonic-balance series only up to this many samples x
#: coefficients (Q (2R+1)): the DFT tables are written into the C source, and gcc took 2 s at
#: R = 24 (Q = 256), 17 s at R = 96 (Q = 1024) and minutes on the 310 MB source of R = 248
#: (Q = 3968, a train whose excitation repeats every 62 mesh periods).  Past it "auto" keeps the VM.
AUTO_COMPILE_MAX_SIZE = 1 << 18


def compiled_hb_functions(
    system: MechanicalSystem,
    *,
    harmonics: int,
    period_multiple: int,
    samples: int | None = None,
    cache_dir=None,
    compiler: str | None = None,
    cflags: Sequence[str] = DEFAULT_CFLAGS,
    hb: HarmonicBalanceFunctions | None = None,
) -> HarmonicBalanceFunctions:
    """A copy of the harmonic-balance functions with ``residual`` and ``jacobian`` compiled.

    Takes the system; ``harmonics``, ``period_multiple``, ``samples`` as for ``hb_functions``;
    ``cache_dir``, ``compiler``, ``cflags`` as for :func:`gear_casadi.native.compile_functions`;
    ``hb``, in-memory functions already built (then the three sizes are theirs).  Returns the
    functions object with the compiled residual, Jacobian and sample function (same inputs and
    outputs, no derivatives).  Raises ParameterError for bad arguments, CompilerError if compiling fails.
    """
    if not isinstance(system, MechanicalSystem):
        raise ParameterError(f"system: expected a MechanicalSystem, got {type(system).__name__}")
    if hb is None:
        R = _positive_int(harmonics, "harmonics")
        eta = _positive_int(period_multiple, "period_multiple")
        if samples is not None and _positive_int(samples, "samples") <= 2 * R:
            raise ParameterError(f"samples: expected more than 2*harmonics = {2 * R}, got {samples}")
        hb = hb_functions(system, harmonics=R, period_multiple=eta, samples=samples)
    key = (id(hb), str(Path(cache_dir).resolve()) if cache_dir is not None else None, compiler, tuple(cflags))
    hit = _LOADED.get(key)
    if hit is not None and hit[0] is hb and hit[2].is_file():
        return hit[1]
    functions = {"residual": hb.residual, "jacobian": hb.jacobian}
    extra = ""
    if hb.sample_function is not None:
        functions["sample_function"] = hb.sample_function  # what evaluate() runs (the model at the samples)
        extra = bordered_source(hb.sample_function.name())  # and the linear maps around it
    try:
        loaded, library = compile_functions(functions, stem="hb", cache_dir=cache_dir, compiler=compiler,
                                            cflags=cflags, extra_source=extra)
    except CompilerError:
        if not extra:
            raise
        # a compiler that rejects the kernel (e.g. no target_clones): the generated functions alone,
        # with the linear maps in numpy as for the virtual machine
        extra = ""
        loaded, library = compile_functions(functions, stem="hb", cache_dir=cache_dir, compiler=compiler,
                                            cflags=cflags)
    compiled = dataclasses.replace(hb, **loaded, compiled=True, native_library=str(library) if extra else None)
    _LOADED[key] = (hb, compiled, library)  # hb kept alive so its id is not reused
    return compiled
