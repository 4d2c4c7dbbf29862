"""The package layout: no import cycles (not even inside functions), solvers never import the export layer."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "gear_casadi"

# Layers that compute must not depend on the ones that present or export.
SOLVERS = ("gear_casadi.model", "gear_casadi.periodic", "gear_casadi.stability", "gear_casadi.ni",
           "gear_casadi.results", "gear_casadi.studies", "gear_casadi.native")
EXPORT = ("gear_casadi.codegen", "gear_casadi.cli", "gear_casadi.plotting", "gear_casadi.paper")


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Every gear_casadi module imported anywhere in the file (function bodies included)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("gear_casadi")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("gear_casadi"):
                continue
            for alias in node.names:  # "from . import fourier" imports a module
                sub = f"{target}.{alias.name}"
                out.add(sub if (PKG.parent / Path(*sub.split("."))).with_suffix(".py").exists()
                        or (PKG.parent / Path(*sub.split(".")) / "__init__.py").exists() else target)
    return out


def _graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in PKG.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        deps = set()
        for target in _imports(path):
            # importing a.b.c also runs the packages a and a.b
            parts = target.split(".")
            deps |= {".".join(parts[:i]) for i in range(2, len(parts) + 1)} & set(modules)
        graph[name] = deps - {name}
    return graph


def test_no_import_cycles():
    graph = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(m):] + [m]))
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    # The top-level package re-exports the public names, so every module "imports" it only
    # through its subpackage path; leave the root out of the walk.
    for n in sorted(graph):
        if n != "gear_casadi" and n not in state:
            visit(n)


def test_solvers_never_import_the_export_layer():
    graph = _graph()
    for name, deps in graph.items():
        if name.startswith(SOLVERS):
            bad = sorted(d for d in deps if d.startswith(EXPORT))
            assert not bad, f"{name} imports {bad}"
        assert "gear_casadi" not in deps or name == "gear_casadi.__main__", f"{name} imports the package root"
