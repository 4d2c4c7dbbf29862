"""scipy's LAPACK routines, looked up once: the direct wrappers where scipy is installed, else None.

scipy is optional; a caller that gets None uses numpy's routine (the same LAPACK call behind
numpy's wrapper).  The lookup is lazy (scipy is imported on the first call, not at import of
gear_casadi) and cached per routine.
"""

from __future__ import annotations

import ctypes
import functools
import importlib

__all__ = ["blas_routine", "cython_address", "lapack_routine"]


def _routine(kind: str, name: str):
    try:
        module = importlib.import_module(f"scipy.linalg.{kind}")
    except ImportError:  # scipy is optional
        return None
    return getattr(module, name)


@functools.lru_cache(maxsize=None)
def lapack_routine(name: str):
    """``scipy.linalg.lapack.<name>`` (e.g. ``"dgeev"``, ``"dgesv"``), or None without scipy."""
    return _routine("lapack", name)


@functools.lru_cache(maxsize=None)
def blas_routine(name: str):
    """``scipy.linalg.blas.<name>`` (e.g. ``"dgemm"``), or None without scipy."""
    return _routine("blas", name)


@functools.lru_cache(maxsize=None)
def cython_address(kind: str, name: str):
    """The C address of ``scipy.linalg.cython_<kind>.<name>`` (kind ``"lapack"`` or ``"blas"``), or None.

    For C code that calls the routine directly (through ctypes); None without scipy or when the
    routine is not exported.
    """
    try:
        module = importlib.import_module(f"scipy.linalg.cython_{kind}")
        get_name = ctypes.pythonapi.PyCapsule_GetName
        get_name.restype, get_name.argtypes = ctypes.c_char_p, [ctypes.py_object]
        get_pointer = ctypes.pythonapi.PyCapsule_GetPointer
        get_pointer.restype, get_pointer.argtypes = ctypes.c_void_p, [ctypes.py_object, ctypes.c_char_p]
        capsule = module.__pyx_capi__[name]
        return get_pointer(capsule, get_name(capsule)) or None
    except (ImportError, AttributeError, KeyError, ValueError):  # scipy is optional
        return None
