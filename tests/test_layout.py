"""The package layout: layers that run one way, checked on every import (function bodies included).

The layers, lowest first (docs: README.md#layout).  A module may import its own layer's
modules (without cycles) and any lower layer's, never a higher one's nor a sibling's of the
same rank: ``ni`` and ``stability`` know nothing of each other, nor do ``charts`` and
``studies``, nor ``codegen`` and ``plotting``.
"""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "gear_casadi"

#: rank -> the top-level names (modules or subpackages of gear_casadi) of that layer
LAYERS = {
    0: ("_equality", "_version", "errors", "deprecation", "interrupt", "progress", "limits", "storage", "native",
        "fourier"),
    1: ("model",),
    2: ("ni", "stability"),
    3: ("periodic",),
    4: ("results",),
    5: ("charts", "studies"),
    6: ("codegen", "plotting"),
    7: ("paper",),
    8: ("cli", "__main__"),
}
RANK = {name: rank for rank, names in LAYERS.items() for name in names}
#: the ranks whose members are independent of each other (the base modules and the CLI build on each other)
INDEPENDENT = (2, 5, 6)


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
            if n.startswith(m + "."):
                # a module's own package: Python has begun running its __init__ (which may re-export
                # the module's names); a cycle between two submodules still shows, edge by edge
                continue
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


def _top(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_every_module_belongs_to_a_layer():
    unplaced = sorted(n for n in _graph() if n != "gear_casadi" and _top(n) not in RANK)
    assert not unplaced, f"modules in no layer of LAYERS: {unplaced}"


def test_imports_run_down_the_layers():
    bad = []
    for name, deps in sorted(_graph().items()):
        if name == "gear_casadi":  # the package root re-exports the public names of every layer
            continue
        for dep in sorted(deps):
            if dep == "gear_casadi":
                bad.append(f"{name} imports the package root")
                continue
            a, b = _top(name), _top(dep)
            if a != b and (RANK[b] > RANK[a] or (RANK[b] == RANK[a] and RANK[a] in INDEPENDENT)):
                bad.append(f"{name} (layer {RANK[a]}) imports {dep} (layer {RANK[b]})")
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)


def test_no_module_reaches_into_another_modules_private_names():
    """What two modules share is public in the lower one (``from x import _name`` is refused)."""
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("gear_casadi")):
                private = [a.name for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
                if private:
                    bad.append(f"{path.relative_to(PKG.parent)}:{node.lineno} imports {', '.join(private)}")
    assert not bad, "private names imported across modules:\n" + "\n".join(bad)
