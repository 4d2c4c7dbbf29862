"""C code of the equations of motion and the harmonic-balance residual: describe, generate, build, load.

:mod:`~gear_casadi.codegen.plan` describes what is exported, :mod:`~gear_casadi.codegen.generate`
writes the sources (C from CasADi, the driver and Makefile from the templates in ``_c/``),
:mod:`~gear_casadi.codegen.build` compiles and loads them.
"""

from .build import CompilerError, build, load
from .generate import CodegenResult, generate, generate_code
from .plan import FUNCTION_ROLES, CodegenPlan, ExamplePoint, ExportedFunction, ThetaEntry, c_identifier, describe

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
