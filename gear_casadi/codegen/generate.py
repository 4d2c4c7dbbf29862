"""Writing the C export to disk (step 2 of four: generate).

:func:`generate` writes ``<prefix>.c`` and ``<prefix>.h`` through
``casadi.CodeGenerator``, plus ``<prefix>_defaults.h`` (theta layout, default
theta, an example point), ``driver.c`` and a ``Makefile`` (rendered from the
templates shipped in ``gear_casadi/codegen/_c/``), a ``README.md`` and
``manifest.json``.  :func:`generate_code` is :func:`~gear_casadi.codegen.plan.describe`
followed by :func:`generate`.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from .._equality import ValueEquality
from ..errors import GearCasadiError, ParameterError
from ..storage import atomic_write_text
from .plan import (
    DEFAULT_CFLAGS,
    DRIVER_WARNINGS,
    GENERATED_CODE_WARNINGS,
    MANIFEST_NAME,
    CodegenPlan,
    describe,
    library_name,
    manifest_document,
)

__all__ = ["CodegenResult", "c_double", "generate", "generate_code"]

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
        return self.out_dir / library_name(self.prefix)

    @property
    def files(self) -> tuple[Path, ...]:
        return (self.source, self.header, self.defaults_header, self.driver, self.makefile, self.readme,
                self.manifest)


def _macro(ident: str) -> str:
    return ident.upper()


def c_double(x: float) -> str:
    """``x`` as an exact C double literal; raises GearCasadiError for a non-finite value."""
    x = float(x)
    if not math.isfinite(x):
        raise GearCasadiError(f"cannot write the non-finite value {x!r} as a C constant")
    # repr round-trips a double exactly and is a valid C literal ("1.0", "2.5e-05").
    return repr(x)


def _c_array(ctype: str, name: str, values: np.ndarray, per_line: int = 4) -> str:
    vals = [c_double(v) for v in np.asarray(values, dtype=float).ravel()]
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
    out.append(f"static const double {p}_example_mesh_frequency = {c_double(plan.example.mesh_frequency)};")
    out.append(f"static const double {p}_example_t = {c_double(plan.example.t)};")
    out.append(_c_array("double", f"{p}_example_x", plan.example.x).rstrip("\n"))
    if plan.harmonics is not None:
        out.append(_c_array("double", f"{p}_example_coefficients", plan.example.coefficients).rstrip("\n"))
    out += ["", f"#endif /* {guard} */", ""]
    return "\n".join(out)




@lru_cache(maxsize=None)
def _template(name: str) -> str:
    """The text of the template ``name`` shipped in ``gear_casadi/codegen/_c/``."""
    return resources.files(__package__).joinpath("_c", name).read_text(encoding="ascii")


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
    return _template("driver.c.in").replace("@P@", p).replace("@CALLS@", "\n".join(calls))


def _makefile(plan: CodegenPlan) -> str:
    p = plan.prefix
    text = _template("Makefile.in")
    for key, value in (("@LIB@", library_name(p)), ("@CFLAGS@", " ".join(DEFAULT_CFLAGS)),
                       ("@GENERATED_WARNINGS@", " ".join(GENERATED_CODE_WARNINGS)),
                       ("@DRIVER_WARNINGS@", " ".join(DRIVER_WARNINGS)), ("@P@", p)):
        text = text.replace(key, value)
    return text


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
    lib = library_name(p)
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
        shown = ", ".join(c_double(v) for v in vals) if e.size else "(empty)"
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
        f"Example point: mesh frequency {c_double(plan.example.mesh_frequency)}, t = {c_double(plan.example.t)}, "
        "x_k = (-1)^k (0.5 + 0.7 k)",
    ]
    if plan.harmonics is not None:
        out[-1] += (", coefficients of coordinate i: c0 = 1.2 + 0.3 i, a_r = (-1)^i 0.9 / r^2, b_r = 0.4 / r^2")
    out[-1] += "."
    out.append("")
    return "\n".join(out)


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
    _write_text(manifest, json.dumps(manifest_document(plan, digest), indent=2, ensure_ascii=True) + "\n")
    return CodegenResult(
        out_dir=out, prefix=p, source=source, header=header, defaults_header=defaults_header, driver=driver,
        makefile=makefile, readme=readme, manifest=manifest, source_sha256=digest, plan=plan,
    )


def generate_code(model_or_system, out_dir, **options) -> CodegenResult:
    """Write C code for the equations of motion and the harmonic-balance equations.

    :func:`~gear_casadi.codegen.plan.describe` followed by :func:`generate`: takes the model or
    system, the output folder and describe's keyword options (``harmonics``, ``period_multiple``,
    ``samples``, ``name``, ``mesh_frequency``, ``functions``, ``hb``; the same defaults).
    Returns: a :class:`CodegenResult`.  Raises: ParameterError for bad arguments.
    """
    return generate(describe(model_or_system, **options), out_dir)
