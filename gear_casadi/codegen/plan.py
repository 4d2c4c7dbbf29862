"""What the C export writes, decided before anything is written (step 1 of four: describe).

:func:`describe` chooses the functions to export -- the first-order equations of
motion ``rhs`` and their state Jacobian ``rhs_jacobian`` (Eq. 5a), the
harmonic-balance residual ``hb_residual`` of Eq. (9) and ``hb_jacobian``
(residual, dS/dU, dS/dLambda) for given R, eta and Q -- their C names and the
parameter layout, and returns a :class:`CodegenPlan`.  Every function takes the
mesh frequency Lambda and the flat parameter vector theta as inputs, so one
library serves a whole frequency sweep and any parameter values of the same
structure; the model's own theta is written out as the documented default.
The manifest (:func:`manifest_document`, :func:`read_manifest`) is the plan as JSON, for
:mod:`gear_casadi.codegen.build` and for other programs.

The other steps: :mod:`gear_casadi.codegen.generate` writes the files,
:mod:`gear_casadi.codegen.build` compiles and loads them.  (The solvers' own
compiled functions, behind a disk cache, are :mod:`gear_casadi.native`; this
package is the export.)

Nothing from a model file reaches C source except the model name, and that
only through :func:`c_identifier`; everything else written into C is numbers
and identifiers chosen here, checked against a C-identifier pattern.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import unicodedata
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import casadi as ca
import numpy as np

from .._equality import ValueEquality
from ..model.system import MechanicalSystem
from ..errors import GearCasadiError, ParameterError
from ..limits import resolve_harmonics
from ..periodic.harmonic_balance import hb_functions

__all__ = [
    "CodegenPlan",
    "ExamplePoint",
    "ExportedFunction",
    "ThetaEntry",
    "FUNCTION_ROLES",
    "MANIFEST_NAME",
    "c_identifier",
    "describe",
]

#: Functions :func:`describe` can export, in the order they are written.
FUNCTION_ROLES = ("rhs", "rhs_jacobian", "hb_residual", "hb_jacobian")

#: The file name of the manifest in a generated directory.
MANIFEST_NAME = "manifest.json"
#: The manifest's format number (:func:`read_manifest` refuses any other).
MANIFEST_FORMAT = 1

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


# ---------------------------------------------------------------------------
# Values
# ---------------------------------------------------------------------------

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


def check_identifier(name: str, what: str) -> str:
    """``name`` if it is a C identifier (and no keyword); raises GearCasadiError naming ``what`` otherwise."""
    if not isinstance(name, str) or not _IDENTIFIER.match(name) or name in _C_KEYWORDS:
        # Reaching here means a name chosen inside gear_casadi is unfit for C,
        # not that the user passed something wrong.
        raise GearCasadiError(f"{what} {name!r} is not a valid C identifier; refusing to write it to C")
    return name


def library_name(prefix: str) -> str:
    """The file name of the shared library built for ``prefix``."""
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


def function_io(f: ca.Function, output: bool) -> tuple[tuple[str, tuple[int, int], int], ...]:
    """``(name, (rows, cols), nnz)`` of every output (``output=True``) or input of ``f``."""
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
        check_identifier(g.name(), "function name")
        for i in range(g.n_in()):
            check_identifier(g.name_in(i), f"input name of {g.name()}")
        for i in range(g.n_out()):
            check_identifier(g.name_out(i), f"output name of {g.name()}")


def _check_expectedfunction_io(f: ca.Function, role: str, inputs: Sequence[tuple[str, int]]) -> None:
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
        _check_expectedfunction_io(f, role, expected)
        symbol = check_identifier(f"{prefix}_{role}", "function symbol")
        g = _renamed(f, symbol)
        _check_function_names(g)
        exported.append(ExportedFunction(
            role=role, symbol=symbol, summary=_SUMMARIES[role],
            inputs=function_io(g, False), outputs=function_io(g, True), function=g,
        ))
    layout = _theta_layout(system)
    for entry in layout:
        check_identifier(entry.name, "parameter name")
    return CodegenPlan(
        prefix=prefix, model_name=default_name, n_dof=system.n_dof, n_state=system.n_state,
        excitation_period=int(system.excitation_period), harmonics=R, period_multiple=eta, samples=Q,
        theta_layout=layout, theta_default=theta.copy(),
        example=_example_point(system, mesh_frequency, R), functions=tuple(exported),
    )


# ---------------------------------------------------------------------------
# The manifest
# ---------------------------------------------------------------------------

def manifest_document(plan: CodegenPlan, source_sha256: str) -> dict:
    """The manifest of ``plan`` as a JSON-ready dict (what :func:`read_manifest` reads back)."""
    return {
        "format": MANIFEST_FORMAT,
        "generator": "gear_casadi.codegen",
        "casadi_version": ca.__version__,
        "prefix": plan.prefix,
        "library": library_name(plan.prefix),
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


def read_manifest(out_dir: Path) -> dict:
    """The manifest of a generated directory; raises ParameterError when it is missing, unreadable or of another format."""
    path = out_dir / MANIFEST_NAME
    try:
        data = json.loads(path.read_text(encoding="ascii"))
    except FileNotFoundError:
        raise ParameterError(f"out_dir: {str(out_dir)!r} has no {MANIFEST_NAME}; run generate() first") from None
    except (OSError, ValueError) as exc:
        raise ParameterError(f"out_dir: {str(path)!r} is unreadable ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        raise ParameterError(f"out_dir: {str(path)!r} is not a manifest of format {MANIFEST_FORMAT}")
    check_identifier(data.get("prefix"), "prefix in manifest")
    return data
