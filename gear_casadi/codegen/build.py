"""Compiling the generated C and loading the library back (steps 3 and 4 of four: build, load).

:func:`build` compiles the shared library (and optionally the driver) with the
commands of the Makefile; :func:`load` returns ``casadi.external`` Functions
with the names, inputs and outputs of the in-memory ones.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
from pathlib import Path
from typing import Sequence

import casadi as ca

from ..errors import GearCasadiError, ParameterError
from ..native import CompilerError
from ..storage import atomic_path
from .generate import CodegenResult
from .plan import (
    DEFAULT_CFLAGS,
    DRIVER_WARNINGS,
    GENERATED_CODE_WARNINGS,
    MANIFEST_NAME,
    check_identifier,
    function_io,
    library_name,
    read_manifest,
)

__all__ = ["CompilerError", "build", "load"]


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
    manifest = read_manifest(out)
    p = manifest["prefix"]
    lib = out / library_name(p)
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
    manifest = read_manifest(out)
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
        symbol = check_identifier(entry["symbol"], "function symbol")
        try:
            f = ca.external(symbol, key)
        except RuntimeError as exc:
            raise ParameterError(f"library: {key!r} has no function {symbol!r} ({str(exc).splitlines()[0]})") from None
        got_in = [{"name": n, "shape": list(s), "nnz": z} for n, s, z in function_io(f, False)]
        got_out = [{"name": n, "shape": list(s), "nnz": z} for n, s, z in function_io(f, True)]
        if got_in != entry["inputs"] or got_out != entry["outputs"]:
            raise ParameterError(f"library: {symbol} in {key!r} does not match {MANIFEST_NAME}; rebuild it")
        functions[entry["role"]] = f
    return functions
