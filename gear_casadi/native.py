"""Compiled CasADi functions behind a disk cache: generate C, compile once per source, load.

The solvers use this for speed (the fixed-step integrator, the compiled harmonic-balance
functions); the user-facing C export (:mod:`gear_casadi.codegen`) has its own, documented
bundle.  A library is keyed by a hash of its generated source, the compiler flags and the
CasADi version, so models that differ in parameter values only share one library.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path
from typing import Mapping, Sequence

import casadi as ca

from .errors import CompilerFallbackWarning, GearCasadiError, ParameterError
from .storage import atomic_path

__all__ = ["COMPILED_CHOICES", "CompilerError", "c_function", "cache_directory", "compile_functions", "compiled_or_vm",
           "find_compiler", "resolve_compiled"]

DEFAULT_CFLAGS = ("-O2",)
_SHARED_FLAGS = ("-shared", "-fPIC")


class CompilerError(GearCasadiError):
    """The C compiler is missing or failed; the message carries its diagnostics."""


def cache_directory() -> Path:
    """Directory of compiled libraries: $GEAR_CASADI_CACHE, $XDG_CACHE_HOME/gear_casadi or ~/.cache/gear_casadi."""
    env = os.environ.get("GEAR_CASADI_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg and os.path.isabs(os.path.expanduser(xdg)) else Path.home() / ".cache"
    return base / "gear_casadi"


def find_compiler(compiler: str | None = None) -> str | None:
    """The path of ``compiler`` (default $CC or gcc) on PATH, or None."""
    return shutil.which(compiler or os.environ.get("CC", "gcc"))


#: The values of every ``compiled=`` option: generated C where a compiler exists ("auto", the
#: default), always (True: a missing or failing compiler is an error) or never (False: CasADi's VM).
COMPILED_CHOICES = ("auto", True, False)


def resolve_compiled(value) -> bool:
    """Whether ``compiled=value`` runs generated C: True, False, or "auto" (a C compiler is on PATH).

    Raises ParameterError for any other value (a string other than "auto", a number, None).
    """
    if value is True or value is False:
        return value
    if isinstance(value, str) and value == "auto":
        return find_compiler() is not None
    raise ParameterError(f"compiled: expected True, False or 'auto', got {value!r}")


def compiled_or_vm(compiled, build_c, build_vm, *, what: str):
    """``build_c()`` when ``compiled`` resolves to C (:func:`resolve_compiled`), else ``build_vm()``.

    With ``compiled="auto"`` a :class:`CompilerError` of ``build_c`` falls back to ``build_vm`` with a
    :class:`~gear_casadi.errors.CompilerFallbackWarning` naming ``what`` was built; with
    ``compiled=True`` it propagates.
    """
    if not resolve_compiled(compiled):
        return build_vm()
    try:
        return build_c()
    except CompilerError as exc:
        if compiled is True:
            raise
        warnings.warn(f"gear_casadi: compiling {what} failed ({exc}); using the CasADi VM", CompilerFallbackWarning,
                      stacklevel=2)
    return build_vm()


def _writable(cache: Path) -> Path:
    try:
        cache.mkdir(parents=True, exist_ok=True)
        probe = cache / f".probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
        return cache
    except OSError:
        fallback = Path(tempfile.gettempdir()) / "gear_casadi_cache"
        fallback.mkdir(parents=True, exist_ok=True)
        return fallback


def compile_functions(
    functions: Mapping[str, ca.Function],
    *,
    stem: str,
    cache_dir=None,
    compiler: str | None = None,
    cflags: Sequence[str] = DEFAULT_CFLAGS,
    extra_source: str = "",
) -> tuple[dict[str, ca.Function], Path]:
    """Compile ``functions`` (name -> Function) into one cached shared library and load them.

    Takes the functions, a file-name ``stem`` for the library, and optionally the cache
    directory (default :func:`cache_directory`), the compiler (default $CC or gcc), its
    optimisation flags and ``extra_source``: hand-written C appended to the generated file
    (it may call the generated functions by name and use ``casadi_real``/``casadi_int``;
    the caller loads its symbols from the returned library with ctypes).  Returns ``({name: casadi.external Function}, library path)``; the
    external functions have the inputs and outputs of the originals, without derivatives.
    Raises ParameterError for bad arguments, CompilerError when no compiler is found or
    compiling fails.
    """
    if isinstance(cflags, str) or not all(isinstance(f, str) for f in cflags):
        raise ParameterError(f"cflags: expected a sequence of strings, got {cflags!r}")
    if cache_dir is not None and not isinstance(cache_dir, (str, os.PathLike)):
        raise ParameterError(f"cache_dir: expected a path, got {type(cache_dir).__name__}")
    cache = Path(cache_dir) if cache_dir is not None else cache_directory()
    if cache.exists() and not cache.is_dir():
        raise ParameterError(f"cache_dir: expected a directory, got the file {str(cache)!r}")
    cc = find_compiler(compiler)
    if cc is None:
        raise CompilerError(f"no C compiler {compiler or os.environ.get('CC', 'gcc')!r} on PATH")
    with tempfile.TemporaryDirectory(prefix="gear_casadi_cg_") as tmp:
        cg = ca.CodeGenerator(f"{stem}.c", {"with_header": False})
        for f in functions.values():
            cg.add(f)
        cg.generate(tmp + os.sep)
        source = (Path(tmp) / f"{stem}.c").read_text()
    if not isinstance(extra_source, str):
        raise ParameterError(f"extra_source: expected C source text, got {type(extra_source).__name__}")
    if extra_source:
        source += "\n" + extra_source
    flags = (*cflags, *_SHARED_FLAGS)
    digest = hashlib.sha256("\0".join([source, os.path.basename(cc), *flags, ca.__version__]).encode()).hexdigest()[:20]
    cache = _writable(cache) if cache_dir is None else cache
    cache.mkdir(parents=True, exist_ok=True)
    lib = cache / f"{stem}_{digest}.so"
    if not lib.is_file():
        # Compile next to the target and rename atomically: concurrent processes may race here.
        src = cache / f"{stem}_{digest}.{os.getpid()}.c"
        src.write_text(source)
        try:
            with atomic_path(lib) as tmp_lib:
                run = subprocess.run([cc, *flags, str(src), "-o", str(tmp_lib), "-lm"], capture_output=True,
                                     text=True)
                if run.returncode != 0:
                    raise CompilerError(f"{os.path.basename(cc)} failed on the generated {stem}.c: "
                                        f"{run.stderr.strip()[:2000]}")
        except OSError as exc:
            raise CompilerError(f"compiling {stem}.c failed: {exc}") from exc
        finally:
            src.unlink(missing_ok=True)
    return {key: ca.external(f.name(), str(lib)) for key, f in functions.items()}, lib


_C_FUNCTIONS: dict = {}


def c_function(library, symbol: str, restype, argtypes):
    """The ctypes function ``symbol`` of a compiled library (loaded once per library and symbol).

    For the hand-written C that :func:`compile_functions` appends (``extra_source``): takes the
    library path, the exported name and the ctypes result and argument types.
    """
    key = (str(library), symbol)
    fn = _C_FUNCTIONS.get(key)
    if fn is None:
        fn = getattr(ctypes.CDLL(str(library)), symbol)
        fn.restype = restype
        fn.argtypes = list(argtypes)
        _C_FUNCTIONS[key] = fn
    return fn
