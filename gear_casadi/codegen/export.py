"""C code generation for the equations of motion and the harmonic-balance equations.

Four steps, each its own function, so that any of them can be repeated or
replaced (e.g. building with another compiler):

1. :func:`describe` -- choose what to export: the first-order equations of
   motion ``rhs`` and their state Jacobian ``rhs_jacobian`` (Eq. 5a), the
   harmonic-balance residual ``hb_residual`` of Eq. (9) and ``hb_jacobian``
   (residual, dS/dU, dS/dLambda) for given R, eta and Q.  Every function takes
   the mesh frequency Lambda and the flat parameter vector theta as inputs, so
   one library serves a whole frequency sweep and any parameter values of the
   same structure; the model's own theta is written out as the documented
   default.
2. :func:`generate` -- write ``<prefix>.c`` and ``<prefix>.h`` through
   ``casadi.CodeGenerator``, plus ``<prefix>_defaults.h`` (theta layout,
   default theta, an example point), ``driver.c``, a ``Makefile``, a
   ``README.md`` and ``manifest.json`` (what :func:`load` reads).
3. :func:`build` -- compile the shared library (and optionally the driver).
4. :func:`load` -- ``casadi.external`` Functions with the names, inputs and
   outputs of the in-memory ones.

:func:`generate_code` runs steps 1-2.  (The solvers' own compiled functions,
behind a disk cache, are :mod:`gear_casadi.native`; this module is the export.)

Nothing from a model file reaches C source except the model name, and that
only through :func:`c_identifier`; everything else written into C is numbers
and identifiers chosen here, checked against a C-identifier pattern.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import subprocess
import tempfile
import unicodedata
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import casadi as ca
import numpy as np

from .._equality import ValueEquality
from ..model.system import MechanicalSystem
from ..errors import GearCasadiError, ParameterError
from ..native import CompilerError
from ..limits import resolve_harmonics
from ..storage import atomic_path, atomic_write_text
from ..periodic.harmonic_balance import hb_functions

__all__ = [
    "CodegenPlan",
    "CodegenResult",
    "CompilerError",
    "ExamplePoint",
    "ExportedFunction",
    "ThetaEntry",
    "FUNCTION_ROLES",
    "build",
    "c_identifier",
    "describe",
    "generate",
    "generate_code",
    "load",
]

#: Functions :func:`describe` can export, in the order they are written.
FUNCTION_ROLES = ("rhs", "rhs_jacobian", "hb_residual", "hb_jacobian")

MANIFEST_NAME = "manifest.json"
_MANIFEST_FORMAT = 1

# -Wextra's unused-parameter warnings come from CasADi's fixed function
# signature (iw, w, mem are unused by most generated functions); every other
# warning is kept so that a real problem in generated code shows up.
GENERATED_CODE_WARNINGS = ("-Wall", "-Wextra", "-Wno-unused-parameter")
DRIVER_WARNINGS = ("-Wall", "-Wextra", "-pedantic")
DEFAULT_CFLAGS = ("-O2",)

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_C_KEYWORDS = frozenset("""
    auto break case char const continue default do double else enum extern float for goto if inline int
    long register restrict return short signed sizeof static struct switch typedef union unsigned void
    volatile while _Alignas _Alignof _Atomic _Bool _Complex _Generic _Imaginary _Noreturn _Static_assert
    _Thread_local main
""".split())
_MAX_PREFIX = 40

_SUMMARIES = {
    "rhs": "first-order equations of motion xdot = f(x, t; Lambda, theta), x = [p; p'] (Eq. 5a)",
    "rhs_jacobian": "Jacobian d xdot / d x of the equations of motion (sparse)",
    "hb_residual": "harmonic-balance residual S(U; Lambda, theta) of Eq. (9)",
    "hb_jacobian": "harmonic-balance residual with its Jacobians dS/dU and dS/dLambda",
}

_IO_MEANINGS = {
    "x": "state [p; p'] (displacements, then velocities)",
    "t": "dimensionless time",
    "mesh_frequency": "dimensionless mesh frequency Lambda",
    "theta": "model parameters, layout below",
    "coefficients": "Fourier coefficients U, one row [c0, a1, b1, ..., aR, bR] per coordinate, rows concatenated",
    "xdot": "time derivative of the state",
    "A": "d xdot / d x",
    "residual": "harmonic-balance residual S, ordered like the coefficients",
    "jac_coefficients": "dS/dU",
    "jac_mesh_frequency": "dS/dLambda",
}

# Which example value the driver passes for each input name.
_DRIVER_INPUTS = {
    "x": "example_x",
    "t": "example_t",
    "mesh_frequency": "mesh_frequency",
    "theta": "theta_default",
    "coefficients": "example_coefficients",
}


# ---------------------------------------------------------------------------
# Values
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class ThetaEntry:
    """One named block of theta: ``theta[offset:offset+size]`` reshaped (row-major) to ``shape``."""

    name: str
    shape: tuple[int, ...]
    offset: int
    size: int


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class ExamplePoint(ValueEquality):
    """The point at which the generated driver evaluates every function.

    ``x`` is a state with one coordinate inside and one outside the dead zone
    of unit backlash, ``coefficients`` a motion that enters the dead zone, so
    both branches of the non-smooth terms are exercised.
    """

    mesh_frequency: float
    t: float
    x: np.ndarray
    coefficients: np.ndarray


@dataclass(frozen=True)
class ExportedFunction:
    """One function written to C.

    ``role`` is one of :data:`FUNCTION_ROLES`; ``symbol`` the C name (and the
    name of ``function``, the in-memory CasADi Function that is generated).
    ``inputs`` and ``outputs`` are ``(name, (rows, cols), nnz)`` triples.
    """

    role: str
    symbol: str
    summary: str
    inputs: tuple[tuple[str, tuple[int, int], int], ...]
    outputs: tuple[tuple[str, tuple[int, int], int], ...]
    function: ca.Function


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class CodegenPlan(ValueEquality):
    """What :func:`generate` writes: the output of :func:`describe`.

    ``harmonics``, ``period_multiple`` and ``samples`` are None when no
    harmonic-balance function is exported.
    """

    prefix: str
    model_name: str
    n_dof: int
    n_state: int
    excitation_period: int
    harmonics: int | None
    period_multiple: int | None
    samples: int | None
    theta_layout: tuple[ThetaEntry, ...]
    theta_default: np.ndarray
    example: ExamplePoint
    functions: tuple[ExportedFunction, ...]

    def function(self, role: str) -> ExportedFunction:
        """The exported function with the given role; raises ParameterError if not exported."""
        for f in self.functions:
            if f.role == role:
                return f
        raise ParameterError(f"role: {role!r} is not exported; exported are {', '.join(self.roles)}")

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(f.role for f in self.functions)


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class CodegenResult(ValueEquality):
    """The files :func:`generate` wrote, and the plan they came from."""

    out_dir: Path
    prefix: str
    source: Path
    header: Path
    defaults_header: Path
    driver: Path
    makefile: Path
    readme: Path
    manifest: Path
    source_sha256: str
    plan: CodegenPlan

    @property
    def library(self) -> Path:
        """Where :func:`build` puts the shared library."""
        return self.out_dir / _library_name(self.prefix)

    @property
    def files(self) -> tuple[Path, ...]:
        return (self.source, self.header, self.defaults_header, self.driver, self.makefile, self.readme,
                self.manifest)


# ---------------------------------------------------------------------------
# Names
# ---------------------------------------------------------------------------

def c_identifier(text: str, *, max_length: int = _MAX_PREFIX) -> str:
    """A valid, lower-case C identifier derived from arbitrary text.

    Accented letters lose their accents, every other run of characters outside
    ``[A-Za-z0-9]`` becomes one underscore, leading/trailing underscores go
    (so no reserved ``_X`` or ``__x`` identifiers), a leading digit, a C
    keyword or a name starting with ``casadi`` (CasADi's own symbols) gets
    ``m_`` in front, and an empty result becomes ``model``.  Text longer than
    ``max_length`` is cut and given a hash of the full text, so that distinct
    long names stay distinct.

    Takes: ``text`` (str), ``max_length`` (int >= 16).
    Returns: the identifier (str).
    Raises: ParameterError if ``text`` is not a string or ``max_length`` < 16.
    """
    if not isinstance(text, str):
        raise ParameterError(f"name: expected a string, got {type(text).__name__}")
    if isinstance(max_length, bool) or not isinstance(max_length, int) or max_length < 16:
        raise ParameterError(f"max_length: expected an integer >= 16, got {max_length!r}")
    ascii_text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    ident = re.sub(r"[^A-Za-z0-9]+", "_", ascii_text).strip("_").lower() or "model"
    if ident[0].isdigit() or ident in _C_KEYWORDS or ident.startswith("casadi"):
        ident = "m_" + ident
    if len(ident) > max_length:
        digest = hashlib.sha256(text.encode("utf-8")).hexdigest()[:8]
        ident = ident[: max_length - 9].rstrip("_") + "_" + digest
    return ident


def _macro(ident: str) -> str:
    return ident.upper()


def _check_identifier(name: str, what: str) -> str:
    if not isinstance(name, str) or not _IDENTIFIER.match(name) or name in _C_KEYWORDS:
        # Reaching here means a name chosen inside gear_casadi is unfit for C,
        # not that the user passed something wrong.
        raise GearCasadiError(f"{what} {name!r} is not a valid C identifier; refusing to write it to C")
    return name


def _library_name(prefix: str) -> str:
    return f"lib{prefix}.so"


# ---------------------------------------------------------------------------
# Step 1: describe
# ---------------------------------------------------------------------------

def _positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
        raise ParameterError(f"{name}: expected a positive integer, got {value!r}")
    return int(value)


def _finite_float(value, name: str, *, positive: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a finite number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(x) or (positive and x <= 0):
        what = "a positive finite number" if positive else "a finite number"
        raise ParameterError(f"{name}: expected {what}, got {value!r}")
    return x


def _system_and_name(model_or_system) -> tuple[MechanicalSystem, str]:
    if isinstance(model_or_system, MechanicalSystem):
        return model_or_system, model_or_system.name
    system = getattr(model_or_system, "system", None)
    name = getattr(model_or_system, "name", None)
    if callable(system) and isinstance(name, str):
        sys_ = system()
        if isinstance(sys_, MechanicalSystem):
            return sys_, name
    raise ParameterError(
        "model_or_system: expected a GearTrainModel or a MechanicalSystem, "
        f"got {type(model_or_system).__name__}"
    )


def _theta_layout(system: MechanicalSystem) -> tuple[ThetaEntry, ...]:
    entries = []
    offset = 0
    for name, shape in system.layout.entries:
        size = int(np.prod(shape))
        entries.append(ThetaEntry(name=name, shape=tuple(int(s) for s in shape), offset=offset, size=size))
        offset += size
    return tuple(entries)


def _example_point(system: MechanicalSystem, mesh_frequency: float, harmonics: int | None) -> ExamplePoint:
    k = np.arange(system.n_state)
    x = (-1.0) ** k * (0.5 + 0.7 * k)
    if harmonics is not None:
        r = np.arange(1, harmonics + 1)
        rows = []
        for i in range(system.n_dof):
            row = np.empty(2 * harmonics + 1)
            row[0] = 1.2 + 0.3 * i
            row[1::2] = (-1.0) ** i * 0.9 / r**2
            row[2::2] = 0.4 / r**2
            rows.append(row)
        coefficients = np.concatenate(rows)
    else:
        coefficients = np.zeros(0)
    return ExamplePoint(mesh_frequency=mesh_frequency, t=0.3, x=x, coefficients=coefficients)


def _io(f: ca.Function, output: bool) -> tuple[tuple[str, tuple[int, int], int], ...]:
    n = f.n_out() if output else f.n_in()
    out = []
    for i in range(n):
        sp = f.sparsity_out(i) if output else f.sparsity_in(i)
        name = f.name_out(i) if output else f.name_in(i)
        out.append((name, (int(sp.size1()), int(sp.size2())), int(sp.nnz())))
    return tuple(out)


def _renamed(f: ca.Function, name: str) -> ca.Function:
    """``f`` under a new name, its body inlined so the generated code has no extra call layer."""
    if f.is_a("SXFunction"):
        args = f.sx_in()
    else:
        args = f.mx_in()
    outs = f.call(args, True, False)
    return ca.Function(name, args, outs, f.name_in(), f.name_out())


def _check_function_names(f: ca.Function) -> None:
    """Every name CasADi will print into C (function, input and output names) must be an identifier."""
    for g in [f] + list(f.find_functions(-1)):
        _check_identifier(g.name(), "function name")
        for i in range(g.n_in()):
            _check_identifier(g.name_in(i), f"input name of {g.name()}")
        for i in range(g.n_out()):
            _check_identifier(g.name_out(i), f"output name of {g.name()}")


def _check_expected_io(f: ca.Function, role: str, inputs: Sequence[tuple[str, int]]) -> None:
    got = [(f.name_in(i), f.nnz_in(i)) for i in range(f.n_in())]
    if got != list(inputs):
        raise GearCasadiError(
            f"{role}: expected inputs {list(inputs)} (name, size), the solver function has {got}"
        )


def _build_hb(system: MechanicalSystem, harmonics, period_multiple, samples):
    if harmonics is not None:
        _positive_int(harmonics, "harmonics")
    eta = _positive_int(period_multiple, "period_multiple")
    # None: the default count (raised where 12 would not reach the excitation); a count below an
    # excitation frequency is refused: the exported balance would not see that excitation
    R, _ = resolve_harmonics(system, harmonics, eta)
    Q = None
    if samples is not None:
        Q = _positive_int(samples, "samples")
        if Q <= 2 * R:
            raise ParameterError(f"samples: expected more than 2*harmonics = {2 * R}, got {Q}")
    return hb_functions(system, harmonics=R, period_multiple=eta, samples=Q)


def describe(
    model_or_system,
    *,
    harmonics: int | None = None,
    period_multiple: int = 1,
    samples: int | None = None,
    name: str | None = None,
    mesh_frequency: float = 1.0,
    functions: Sequence[str] = FUNCTION_ROLES,
    hb=None,
) -> CodegenPlan:
    """Decide what to export, without writing anything.

    Takes: a GearTrainModel or MechanicalSystem; ``harmonics`` R (None:
    :func:`gear_casadi.limits.default_harmonics`; a count below an excitation frequency is
    refused), ``period_multiple`` eta and ``samples`` Q (None: the harmonic-balance module's
    default) for the HB functions; ``name``, the text the C prefix is derived from (default:
    the model's name; always passed through :func:`c_identifier`);
    ``mesh_frequency``, the Lambda of the driver's example point;
    ``functions``, a subset of :data:`FUNCTION_ROLES`; ``hb``, already built
    HarmonicBalanceFunctions to export instead of building new ones (its
    harmonics, period_multiple and samples then win).
    Returns: a :class:`CodegenPlan`.
    Raises: ParameterError for bad arguments.
    """
    system, default_name = _system_and_name(model_or_system)
    if name is not None and (not isinstance(name, str) or not name.strip()):
        raise ParameterError(f"name: expected a non-empty string, got {name!r}")
    prefix = c_identifier(default_name if name is None else name)
    mesh_frequency = _finite_float(mesh_frequency, "mesh_frequency", positive=True)
    if isinstance(functions, str) or not functions:
        raise ParameterError(f"functions: expected a non-empty sequence of {', '.join(FUNCTION_ROLES)}, got {functions!r}")
    unknown = [f for f in functions if f not in FUNCTION_ROLES]
    if unknown or len(set(functions)) != len(functions):
        raise ParameterError(
            f"functions: expected distinct entries from {', '.join(FUNCTION_ROLES)}, got {list(functions)!r}"
        )
    roles = [r for r in FUNCTION_ROLES if r in functions]
    want_hb = any(r.startswith("hb_") for r in roles)

    R = eta = Q = None
    if want_hb:
        if hb is None:
            hb = _build_hb(system, harmonics, period_multiple, samples)
        missing = [a for a in ("residual", "jacobian", "harmonics", "period_multiple", "samples")
                   if not hasattr(hb, a)]
        if missing:
            raise ParameterError(
                f"hb: expected HarmonicBalanceFunctions, got {type(hb).__name__} without {', '.join(missing)}"
            )
        R, eta, Q = int(hb.harmonics), int(hb.period_multiple), int(hb.samples)
    n_coefficients = system.n_dof * (2 * R + 1) if want_hb else 0

    theta = np.asarray(system.theta, dtype=float).ravel()
    if theta.size != system.layout.size:
        raise ParameterError(f"model_or_system: theta has {theta.size} entries, its layout {system.layout.size}")
    if not np.all(np.isfinite(theta)):
        raise ParameterError("model_or_system: theta has non-finite entries; they cannot be written as C defaults")

    sources = {
        "rhs": (system.rhs, [("x", system.n_state), ("t", 1), ("mesh_frequency", 1), ("theta", theta.size)]),
        "rhs_jacobian": (system.rhs_jacobian,
                         [("x", system.n_state), ("t", 1), ("mesh_frequency", 1), ("theta", theta.size)]),
    }
    if want_hb:
        hb_in = [("coefficients", n_coefficients), ("mesh_frequency", 1), ("theta", theta.size)]
        sources["hb_residual"] = (hb.residual, hb_in)
        sources["hb_jacobian"] = (hb.jacobian, hb_in)

    exported = []
    for role in roles:
        f, expected = sources[role]
        _check_expected_io(f, role, expected)
        symbol = _check_identifier(f"{prefix}_{role}", "function symbol")
        g = _renamed(f, symbol)
        _check_function_names(g)
        exported.append(ExportedFunction(
            role=role, symbol=symbol, summary=_SUMMARIES[role],
            inputs=_io(g, False), outputs=_io(g, True), function=g,
        ))
    layout = _theta_layout(system)
    for entry in layout:
        _check_identifier(entry.name, "parameter name")
    return CodegenPlan(
        prefix=prefix, model_name=default_name, n_dof=system.n_dof, n_state=system.n_state,
        excitation_period=int(system.excitation_period), harmonics=R, period_multiple=eta, samples=Q,
        theta_layout=layout, theta_default=theta.copy(),
        example=_example_point(system, mesh_frequency, R), functions=tuple(exported),
    )


# ---------------------------------------------------------------------------
# Step 2: generate
# ---------------------------------------------------------------------------

def _c_double(x: float) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise GearCasadiError(f"cannot write the non-finite value {x!r} as a C constant")
    # repr round-trips a double exactly and is a valid C literal ("1.0", "2.5e-05").
    return repr(x)


def _c_array(ctype: str, name: str, values: np.ndarray, per_line: int = 4) -> str:
    vals = [_c_double(v) for v in np.asarray(values, dtype=float).ravel()]
    if not vals:
        # Zero-length arrays are not ISO C; a one-element array keeps the name usable.
        return f"static const {ctype} {name}[1] = {{0.0}};\n"
    lines = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
    body = ",\n    ".join(lines)
    return f"static const {ctype} {name}[{len(vals)}] = {{\n    {body}\n}};\n"


def _defaults_header(plan: CodegenPlan) -> str:
    p, P = plan.prefix, _macro(plan.prefix)
    guard = f"{P}_DEFAULTS_H"
    out = [
        f"/* Parameter layout, default parameters and an example point for {p}.c. */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        f"#define {P}_N_DOF {plan.n_dof}",
        f"#define {P}_N_STATE {plan.n_state}",
        f"#define {P}_N_THETA {plan.theta_default.size}",
        f"#define {P}_EXCITATION_PERIOD {plan.excitation_period}",
    ]
    if plan.harmonics is not None:
        out += [
            f"#define {P}_HARMONICS {plan.harmonics}",
            f"#define {P}_PERIOD_MULTIPLE {plan.period_multiple}",
            f"#define {P}_SAMPLES {plan.samples}",
            f"#define {P}_N_COEFFICIENTS {plan.example.coefficients.size}",
        ]
    out += ["", "/* theta[OFFSET .. OFFSET+SIZE-1] holds each parameter, matrices row by row. */"]
    for e in plan.theta_layout:
        shape = "x".join(str(s) for s in e.shape) or "scalar"
        out.append(f"#define {P}_THETA_{_macro(e.name)}_OFFSET {e.offset} /* shape {shape} */")
        out.append(f"#define {P}_THETA_{_macro(e.name)}_SIZE {e.size}")
    out.append("")
    out.append("/* The model's parameter values. */")
    out.append(_c_array("double", f"{p}_theta_default", plan.theta_default).rstrip("\n"))
    out.append("")
    out.append("/* Example point evaluated by driver.c. */")
    out.append(f"static const double {p}_example_mesh_frequency = {_c_double(plan.example.mesh_frequency)};")
    out.append(f"static const double {p}_example_t = {_c_double(plan.example.t)};")
    out.append(_c_array("double", f"{p}_example_x", plan.example.x).rstrip("\n"))
    if plan.harmonics is not None:
        out.append(_c_array("double", f"{p}_example_coefficients", plan.example.coefficients).rstrip("\n"))
    out += ["", f"#endif /* {guard} */", ""]
    return "\n".join(out)


_DRIVER_TEMPLATE = r"""/* Evaluates the generated functions at the example point of @P@_defaults.h.
 *
 * Usage: ./driver [MESH_FREQUENCY]
 * Prints one line per structural non-zero of every output:
 *     FUNCTION OUTPUT ROW COLUMN VALUE
 * with VALUE printed as %.17g (exact round trip of a double).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "@P@.h"
#include "@P@_defaults.h"

typedef struct {
  const char *role;
  int (*eval)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
  int (*checkout)(void);
  void (*release)(int mem);
  void (*incref)(void);
  void (*decref)(void);
  casadi_int (*n_in)(void);
  casadi_int (*n_out)(void);
  const char *(*name_out)(casadi_int i);
  const casadi_int *(*sparsity_out)(casadi_int i);
  int (*work)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);
} generated_function;

/* CasADi sparsity: {nrow, ncol, 1} for dense, else {nrow, ncol, colind[ncol+1], row[nnz]}. */
static int is_dense(const casadi_int *sp) { return sp[2] == 1; }

static casadi_int nnz(const casadi_int *sp) {
  return is_dense(sp) ? sp[0] * sp[1] : sp[2 + sp[1]];
}

static int evaluate(const generated_function *f, const casadi_real **inputs) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w, i, k, c;
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
  int mem, status = 0;

  if (f->work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return 1;
  arg = malloc(sizeof(*arg) * (size_t)(sz_arg > 0 ? sz_arg : 1));
  res = malloc(sizeof(*res) * (size_t)(sz_res > 0 ? sz_res : 1));
  iw = malloc(sizeof(*iw) * (size_t)(sz_iw > 0 ? sz_iw : 1));
  w = malloc(sizeof(*w) * (size_t)(sz_w > 0 ? sz_w : 1));
  if (!arg || !res || !iw || !w) return 1;
  for (i = 0; i < f->n_in(); ++i) arg[i] = inputs[i];
  for (i = 0; i < f->n_out(); ++i) {
    casadi_int n = nnz(f->sparsity_out(i));
    res[i] = malloc(sizeof(casadi_real) * (size_t)(n > 0 ? n : 1));
    if (!res[i]) return 1;
  }
  f->incref();
  mem = f->checkout();
  if (f->eval(arg, res, iw, w, mem)) status = 1;
  f->release(mem);
  f->decref();
  for (i = 0; status == 0 && i < f->n_out(); ++i) {
    const casadi_int *sp = f->sparsity_out(i);
    const char *name = f->name_out(i);
    if (is_dense(sp)) {
      for (k = 0; k < sp[0] * sp[1]; ++k) {
        printf("%s %s %lld %lld %.17g\n", f->role, name, (long long)(k % sp[0]), (long long)(k / sp[0]),
               (double)res[i][k]);
      }
    } else {
      const casadi_int *colind = sp + 2, *row = sp + 3 + sp[1];
      for (c = 0; c < sp[1]; ++c) {
        for (k = colind[c]; k < colind[c + 1]; ++k) {
          printf("%s %s %lld %lld %.17g\n", f->role, name, (long long)row[k], (long long)c, (double)res[i][k]);
        }
      }
    }
  }
  for (i = 0; i < f->n_out(); ++i) free(res[i]);
  free(arg);
  free(res);
  free(iw);
  free(w);
  return status;
}

int main(int argc, char **argv) {
  double mesh_frequency = @P@_example_mesh_frequency;
  int status = 0;
  if (argc > 2) {
    fprintf(stderr, "usage: %s [MESH_FREQUENCY]\n", argv[0]);
    return 2;
  }
  if (argc == 2) {
    char *end;
    mesh_frequency = strtod(argv[1], &end);
    if (end == argv[1] || *end != '\0' || !isfinite(mesh_frequency)) {
      fprintf(stderr, "%s: MESH_FREQUENCY: expected a finite number, got '%s'\n", argv[0], argv[1]);
      return 2;
    }
  }
  {
@CALLS@
  }
  if (status) fprintf(stderr, "%s: evaluation failed\n", argv[0]);
  return status;
}
"""


def _driver_source(plan: CodegenPlan) -> str:
    p = plan.prefix
    values = {
        "example_x": f"{p}_example_x",
        "example_t": f"&{p}_example_t",
        "mesh_frequency": "&mesh_frequency",
        "theta_default": f"{p}_theta_default",
        "example_coefficients": f"{p}_example_coefficients",
    }
    calls = []
    for f in plan.functions:
        s = f.symbol
        args = ", ".join(values[_DRIVER_INPUTS[name]] for name, _, _ in f.inputs)
        calls.append(
            f"    static const generated_function f_{f.role} = {{\"{f.role}\", {s}, {s}_checkout, {s}_release,\n"
            f"        {s}_incref, {s}_decref, {s}_n_in, {s}_n_out, {s}_name_out, {s}_sparsity_out, {s}_work}};\n"
            f"    const casadi_real *in_{f.role}[] = {{{args}}};\n"
            f"    status |= evaluate(&f_{f.role}, in_{f.role});"
        )
    return _DRIVER_TEMPLATE.replace("@P@", p).replace("@CALLS@", "\n".join(calls))


def _makefile(plan: CodegenPlan) -> str:
    p = plan.prefix
    lib = _library_name(p)
    gen_warn = " ".join(GENERATED_CODE_WARNINGS)
    drv_warn = " ".join(DRIVER_WARNINGS)
    return (
        f"# Shared library {lib} and the example driver; 'make run' prints the driver's values.\n"
        f"CFLAGS ?= {' '.join(DEFAULT_CFLAGS)}\n"
        f"GENERATED_WARNINGS = {gen_warn}\n"
        f"DRIVER_WARNINGS = {drv_warn}\n"
        "\n"
        f"all: {lib} driver\n"
        "\n"
        f"{lib}: {p}.c {p}.h\n"
        f"\t$(CC) $(CFLAGS) $(GENERATED_WARNINGS) -fPIC -shared -o $@ {p}.c -lm\n"
        "\n"
        f"driver: driver.c {p}.h {p}_defaults.h {lib}\n"
        f"\t$(CC) $(CFLAGS) $(DRIVER_WARNINGS) -o $@ driver.c -L. -l{p} -Wl,-rpath,'$$ORIGIN' -lm\n"
        "\n"
        "run: driver\n"
        "\t./driver\n"
        "\n"
        "clean:\n"
        f"\trm -f {lib} driver\n"
        "\n"
        ".PHONY: all run clean\n"
    )


def _md_literal(text: str) -> str:
    """Free text as an inline-code JSON string: escaped, one line, no markdown effect."""
    return "`" + json.dumps(text, ensure_ascii=True).replace("`", "\\u0060") + "`"


def _shape_text(shape: tuple[int, int], nnz: int) -> str:
    rows, cols = shape
    text = f"{rows}" if cols == 1 else f"{rows}x{cols}"
    if nnz != rows * cols:
        text += f" ({nnz} non-zeros)"
    return text


def _readme(plan: CodegenPlan) -> str:
    p = plan.prefix
    lib = _library_name(p)
    out = [
        f"# Generated C code: `{p}`",
        "",
        f"Model: {_md_literal(plan.model_name)}; {plan.n_dof} degrees of freedom, state of size {plan.n_state}, "
        f"excitation period {plan.excitation_period} mesh period(s).",
    ]
    if plan.harmonics is not None:
        out.append(
            f"Harmonic balance: R = {plan.harmonics} harmonics, period multiple eta = {plan.period_multiple}, "
            f"Q = {plan.samples} time samples per period; fundamental frequency "
            f"Lambda / (eta * {plan.excitation_period}), {plan.example.coefficients.size} coefficients."
        )
    out += [
        "",
        "Files: "
        f"`{p}.c`, `{p}.h` (generated by CasADi), `{p}_defaults.h` (theta layout, default theta, example point), "
        "`driver.c`, `Makefile`, `manifest.json` (the same information for programs).",
        "",
        "## Functions",
        "",
    ]
    for f in plan.functions:
        out.append(f"### `{f.symbol}`: {f.summary}")
        out.append("")
        out.append("| | name | size | meaning |")
        out.append("|---|---|---|---|")
        for i, (name, shape, nnz) in enumerate(f.inputs):
            out.append(f"| in {i} | `{name}` | {_shape_text(shape, nnz)} | {_IO_MEANINGS.get(name, '')} |")
        for i, (name, shape, nnz) in enumerate(f.outputs):
            out.append(f"| out {i} | `{name}` | {_shape_text(shape, nnz)} | {_IO_MEANINGS.get(name, '')} |")
        out.append("")
    out += [
        "Every function has CasADi's C interface: "
        "`int NAME(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)` "
        "with `NAME_work` giving the sizes of `arg`, `res`, `iw`, `w`, `NAME_checkout` / `NAME_release` "
        "the memory slot `mem`, and `NAME_sparsity_out(i)` the sparsity of output i "
        "(`{nrow, ncol, 1}` when dense, otherwise compressed columns `{nrow, ncol, colind[ncol+1], row[nnz]}`; "
        "`res[i]` holds the non-zeros in that order, matrices column by column). "
        "A null input pointer means zeros; a null output pointer skips that output.",
        "",
        "## Parameters theta",
        "",
        f"{plan.theta_default.size} entries; each parameter occupies `theta[offset : offset + size]`, "
        "matrices row by row. Defaults are the model's values "
        f"(`{p}_theta_default` in `{p}_defaults.h`).",
        "",
        "| name | shape | offset | size | default |",
        "|---|---|---|---|---|",
    ]
    for e in plan.theta_layout:
        vals = plan.theta_default[e.offset:e.offset + e.size]
        shape = "x".join(str(s) for s in e.shape) or "scalar"
        shown = ", ".join(_c_double(v) for v in vals) if e.size else "(empty)"
        out.append(f"| `{e.name}` | {shape} | {e.offset} | {e.size} | {shown} |")
    out += [
        "",
        "## Building",
        "",
        "```sh",
        "make            # " + lib + " and ./driver",
        "make run        # ./driver at the example point",
        "./driver 1.3    # the same at mesh frequency 1.3",
        "```",
        "",
        "or by hand:",
        "",
        "```sh",
        f"gcc -O2 {' '.join(GENERATED_CODE_WARNINGS)} -fPIC -shared -o {lib} {p}.c -lm",
        f"gcc -O2 {' '.join(DRIVER_WARNINGS)} -o driver driver.c -L. -l{p} -Wl,-rpath,'$ORIGIN' -lm",
        "```",
        "",
        "`-Wno-unused-parameter` only silences CasADi's fixed signature (`iw`, `w`, `mem` unused by most "
        "functions). From Python: `casadi.external(\"" + (plan.functions[0].symbol if plan.functions else p)
        + "\", \"./" + lib + "\")`, or `gear_casadi.codegen.load(DIR)`.",
        "",
        "## Driver output",
        "",
        "`./driver [MESH_FREQUENCY]` evaluates every function at the example point with the default theta "
        "and prints one line per structural non-zero: `FUNCTION OUTPUT ROW COLUMN VALUE` (VALUE as `%.17g`). "
        f"Example point: mesh frequency {_c_double(plan.example.mesh_frequency)}, t = {_c_double(plan.example.t)}, "
        "x_k = (-1)^k (0.5 + 0.7 k)",
    ]
    if plan.harmonics is not None:
        out[-1] += (", coefficients of coordinate i: c0 = 1.2 + 0.3 i, a_r = (-1)^i 0.9 / r^2, b_r = 0.4 / r^2")
    out[-1] += "."
    out.append("")
    return "\n".join(out)


def _manifest(plan: CodegenPlan, source_sha256: str) -> dict:
    return {
        "format": _MANIFEST_FORMAT,
        "generator": "gear_casadi.codegen",
        "casadi_version": ca.__version__,
        "prefix": plan.prefix,
        "library": _library_name(plan.prefix),
        "source_sha256": source_sha256,
        "model_name": plan.model_name,
        "n_dof": plan.n_dof,
        "n_state": plan.n_state,
        "excitation_period": plan.excitation_period,
        "harmonics": plan.harmonics,
        "period_multiple": plan.period_multiple,
        "samples": plan.samples,
        "theta_layout": [
            {"name": e.name, "shape": list(e.shape), "offset": e.offset, "size": e.size} for e in plan.theta_layout
        ],
        "theta_default": plan.theta_default.tolist(),
        "example": {
            "mesh_frequency": plan.example.mesh_frequency,
            "t": plan.example.t,
            "x": plan.example.x.tolist(),
            "coefficients": plan.example.coefficients.tolist(),
        },
        "functions": [
            {
                "role": f.role,
                "symbol": f.symbol,
                "summary": f.summary,
                "inputs": [{"name": n, "shape": list(s), "nnz": z} for n, s, z in f.inputs],
                "outputs": [{"name": n, "shape": list(s), "nnz": z} for n, s, z in f.outputs],
            }
            for f in plan.functions
        ],
    }


def _write_text(path: Path, text: str) -> None:
    # Write then rename, so a reader never sees a half-written file.
    atomic_write_text(path, text, encoding="ascii")


def _check_generated_text(text: str, path: Path) -> None:
    try:
        text.encode("ascii")
    except UnicodeEncodeError:
        raise GearCasadiError(f"{path}: generated C contains non-ASCII characters; refusing to keep it") from None


def generate(plan: CodegenPlan, out_dir) -> CodegenResult:
    """Write the C code, headers, driver, Makefile, README and manifest for ``plan``.

    Takes: a :class:`CodegenPlan` from :func:`describe`; ``out_dir`` (created
    if missing; files of the same names are overwritten, nothing else is touched).
    Returns: a :class:`CodegenResult`.
    Raises: ParameterError if ``out_dir`` exists and is not a directory.
    """
    if not isinstance(plan, CodegenPlan):
        raise ParameterError(f"plan: expected a CodegenPlan from describe(), got {type(plan).__name__}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"out_dir: expected a directory, got the file {str(out)!r}")
    out.mkdir(parents=True, exist_ok=True)
    p = plan.prefix
    source, header = out / f"{p}.c", out / f"{p}.h"

    # CasADi writes <prefix>.c/.h into a scratch directory first, so that a
    # failure leaves an earlier, consistent set of files in place.
    with tempfile.TemporaryDirectory(dir=out, prefix=".codegen-") as tmp:
        cg = ca.CodeGenerator(f"{p}.c", {"with_header": True})
        for f in plan.functions:
            cg.add(f.function)
        cg.generate(str(tmp) + os.sep)
        c_text = (Path(tmp) / f"{p}.c").read_text(encoding="utf-8")
        h_text = (Path(tmp) / f"{p}.h").read_text(encoding="utf-8")
    _check_generated_text(c_text, source)
    _check_generated_text(h_text, header)
    digest = hashlib.sha256(c_text.encode("ascii")).hexdigest()

    defaults_header = out / f"{p}_defaults.h"
    driver, makefile, readme, manifest = out / "driver.c", out / "Makefile", out / "README.md", out / MANIFEST_NAME
    _write_text(source, c_text)
    _write_text(header, h_text)
    _write_text(defaults_header, _defaults_header(plan))
    _write_text(driver, _driver_source(plan))
    _write_text(makefile, _makefile(plan))
    _write_text(readme, _readme(plan))
    _write_text(manifest, json.dumps(_manifest(plan, digest), indent=2, ensure_ascii=True) + "\n")
    return CodegenResult(
        out_dir=out, prefix=p, source=source, header=header, defaults_header=defaults_header, driver=driver,
        makefile=makefile, readme=readme, manifest=manifest, source_sha256=digest, plan=plan,
    )


def generate_code(
    model_or_system,
    out_dir,
    *,
    harmonics: int | None = None,
    period_multiple: int = 1,
    samples: int | None = None,
    name: str | None = None,
    mesh_frequency: float = 1.0,
) -> CodegenResult:
    """Write C code for the equations of motion and the harmonic-balance equations.

    :func:`describe` followed by :func:`generate`; see both for the arguments.
    Returns: a :class:`CodegenResult`.  Raises: ParameterError for bad arguments.
    """
    plan = describe(model_or_system, harmonics=harmonics, period_multiple=period_multiple, samples=samples,
                    name=name, mesh_frequency=mesh_frequency)
    return generate(plan, out_dir)


# ---------------------------------------------------------------------------
# Step 3: build
# ---------------------------------------------------------------------------

def _read_manifest(out_dir: Path) -> dict:
    path = out_dir / MANIFEST_NAME
    try:
        data = json.loads(path.read_text(encoding="ascii"))
    except FileNotFoundError:
        raise ParameterError(f"out_dir: {str(out_dir)!r} has no {MANIFEST_NAME}; run generate() first") from None
    except (OSError, ValueError) as exc:
        raise ParameterError(f"out_dir: {str(path)!r} is unreadable ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != _MANIFEST_FORMAT:
        raise ParameterError(f"out_dir: {str(path)!r} is not a manifest of format {_MANIFEST_FORMAT}")
    _check_identifier(data.get("prefix"), "prefix in manifest")
    return data


def _out_dir(out_dir) -> Path:
    if isinstance(out_dir, CodegenResult):
        return out_dir.out_dir
    if not isinstance(out_dir, (str, os.PathLike)):
        raise ParameterError(f"out_dir: expected a path or a CodegenResult, got {type(out_dir).__name__}")
    out = Path(out_dir)
    if not out.is_dir():
        raise ParameterError(f"out_dir: expected an existing directory, got {str(out)!r}")
    return out


def _run_compiler(cmd: list[str], cwd: Path, what: str) -> str:
    try:
        proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    except FileNotFoundError:
        raise CompilerError(f"compiler: {cmd[0]!r} not found on PATH") from None
    if proc.returncode != 0:
        detail = "\n".join(proc.stderr.strip().splitlines()[:20])
        raise CompilerError(f"compiling {what} failed ({' '.join(cmd)}):\n{detail}")
    return proc.stderr


def build(
    out_dir,
    *,
    compiler: str = "gcc",
    cflags: Sequence[str] = DEFAULT_CFLAGS,
    driver: bool = False,
) -> Path:
    """Compile the generated code to ``lib<prefix>.so`` (and ``driver`` if asked).

    The same commands as the Makefile, without needing make.  The library is
    compiled under a temporary name and renamed into place, so a process that
    has the old library loaded keeps a consistent file.

    Takes: the directory (or CodegenResult) of :func:`generate`; ``compiler``
    (a gcc-compatible command); ``cflags``; ``driver``.
    Returns: the path of the shared library.
    Raises: ParameterError for a directory without generated code;
    CompilerError when the compiler is missing or fails.
    """
    out = _out_dir(out_dir)
    if not isinstance(compiler, str) or not compiler:
        raise ParameterError(f"compiler: expected a command name, got {compiler!r}")
    if isinstance(cflags, str) or not all(isinstance(f, str) for f in cflags):
        raise ParameterError(f"cflags: expected a sequence of strings, got {cflags!r}")
    manifest = _read_manifest(out)
    p = manifest["prefix"]
    lib = out / _library_name(p)
    if not (out / f"{p}.c").is_file():
        raise ParameterError(f"out_dir: {str(out)!r} has no {p}.c; run generate() first")
    # compiled under temporary names and renamed: a failed or killed build never leaves half a binary
    with atomic_path(lib) as tmp_lib:
        _run_compiler([compiler, *cflags, *GENERATED_CODE_WARNINGS, "-fPIC", "-shared", "-o", tmp_lib.name,
                       f"{p}.c", "-lm"], out, f"{p}.c")
    if driver:
        with atomic_path(out / "driver") as tmp_drv:
            _run_compiler([compiler, *cflags, *DRIVER_WARNINGS, "-o", tmp_drv.name, "driver.c", "-L.", f"-l{p}",
                           "-Wl,-rpath,$ORIGIN", "-lm"], out, "driver.c")
    return lib


# ---------------------------------------------------------------------------
# Step 4: load
# ---------------------------------------------------------------------------

# The dynamic loader returns the already loaded image for a path it has seen,
# even after the file was replaced; remember what was loaded from where so
# that a rebuilt library is never silently served as the old code.
_LOADED: dict[str, str] = {}


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def load(out_dir, *, library=None) -> dict[str, ca.Function]:
    """Load the compiled functions through ``casadi.external``.

    Takes: the directory (or CodegenResult) of :func:`generate`; ``library``,
    the shared library to load (default: ``lib<prefix>.so`` in that directory,
    as :func:`build` writes it).
    Returns: a dict role -> casadi.Function (roles as in :data:`FUNCTION_ROLES`),
    each named by its C symbol with the input and output names and sparsity of
    the generated function.  The functions have no derivatives; use
    ``hb_jacobian`` / ``rhs_jacobian`` for those.
    Raises: ParameterError if the directory has no manifest or no library,
    or the library does not match the manifest; GearCasadiError if a library
    of different contents was already loaded from the same path in this process.
    """
    out = _out_dir(out_dir)
    manifest = _read_manifest(out)
    lib = Path(library) if library is not None else out / manifest["library"]
    if not lib.is_file():
        raise ParameterError(f"library: {str(lib)!r} does not exist; run build() first")
    key = str(lib.resolve())
    digest = _file_sha256(lib)
    if _LOADED.setdefault(key, digest) != digest:
        raise GearCasadiError(
            f"library: {key!r} was rebuilt after this process loaded it, and the dynamic loader would keep "
            "serving the old code; load it in a new process or build into another directory"
        )
    functions = {}
    for entry in manifest["functions"]:
        symbol = _check_identifier(entry["symbol"], "function symbol")
        try:
            f = ca.external(symbol, key)
        except RuntimeError as exc:
            raise ParameterError(f"library: {key!r} has no function {symbol!r} ({str(exc).splitlines()[0]})") from None
        got_in = [{"name": n, "shape": list(s), "nnz": z} for n, s, z in _io(f, False)]
        got_out = [{"name": n, "shape": list(s), "nnz": z} for n, s, z in _io(f, True)]
        if got_in != entry["inputs"] or got_out != entry["outputs"]:
            raise ParameterError(f"library: {symbol} in {key!r} does not match {MANIFEST_NAME}; rebuild it")
        functions[entry["role"]] = f
    return functions
