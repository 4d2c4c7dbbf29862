"""C code of the equations of motion and the harmonic-balance residual: describe, generate, build, load."""

from .export import (
    CodegenPlan,
    CodegenResult,
    CompilerError,
    ExamplePoint,
    ExportedFunction,
    ThetaEntry,
    FUNCTION_ROLES,
    build,
    c_identifier,
    describe,
    generate,
    generate_code,
    load,
)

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
