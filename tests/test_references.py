"""Every dotted name ``gear_casadi.x.y`` cited in the code, the docs, the examples and the
benchmarks exists: a module that can be imported, and attributes of it that it defines.

Docstrings and documents that cite a module that has moved mislead a reader as much as a
wrong formula; this finds them.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [*sorted((ROOT / "gear_casadi").rglob("*.py")), ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
           *sorted((ROOT / "examples").glob("*.py")), ROOT / "examples" / "README.md",
           *sorted((ROOT / "benchmarks").glob("*.py")), ROOT / "benchmarks" / "README.md"]
DOTTED = re.compile(r"(?<![\w./-])gear_casadi(?:\.[A-Za-z_]\w*)+")


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    # the longest importable module prefix, then attributes of it
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def _citations():
    found: dict[str, list[str]] = {}
    for path in SOURCES:
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for m in DOTTED.finditer(line):
                name = m.group(0).rstrip(".")
                if name.endswith((".py", ".toml", ".json", ".md")) or "/" in line[m.end():m.end() + 1]:
                    continue  # a file path such as gear_casadi/models/x.toml, not a dotted name
                found.setdefault(name, []).append(f"{path.relative_to(ROOT)}:{n}")
    return found


def test_every_cited_dotted_name_exists():
    missing = {name: where for name, where in sorted(_citations().items()) if not _resolves(name)}
    assert not missing, "cited but not found:\n" + "\n".join(f"  {k}  ({', '.join(v[:3])})" for k, v in missing.items())


@pytest.mark.parametrize("module", ["gear_casadi." + p for p in ("ni", "stability", "periodic", "results", "model",
                                                                  "studies", "plotting", "codegen", "paper")])
def test_subpackages_export_their_public_names(module):
    mod = importlib.import_module(module)
    names = getattr(mod, "__all__", None)
    assert names, f"{module} has no __all__"
    for name in names:
        assert hasattr(mod, name), f"{module}.__all__ lists {name!r}, which it does not define"
