"""The shipped model files: where they are, what they are, and finding one by name.

The top-level ``models/`` folder of the source tree is installed as the package
``gear_casadi.models``, so an installed copy finds the same files.  Every command that
takes a MODEL accepts a path or the name of a shipped model (``al_shyyab_2005`` or
``al_shyyab_2005.toml``).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

__all__ = ["ShippedModel", "shipped_model_path", "shipped_models"]


@dataclass(frozen=True)
class ShippedModel:
    """A shipped model file: its name (the file name without ``.toml``), path, model name and description."""

    name: str
    path: Path
    model_name: str
    description: str


def _folder() -> Path:
    return Path(str(resources.files("gear_casadi.models")))


def shipped_models() -> tuple[ShippedModel, ...]:
    """Every shipped model file, sorted by name (a file that does not parse as TOML is listed without a description)."""
    out = []
    for path in sorted(_folder().glob("*.toml")):
        try:
            meta = tomllib.loads(path.read_text(encoding="utf-8")).get("model", {})
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            meta = {}
        out.append(ShippedModel(
            name=path.stem, path=path, model_name=str(meta.get("name", "")),
            description=str(meta.get("description", "")),
        ))
    return tuple(out)


def shipped_model_path(name: str) -> Path | None:
    """The path of the shipped model called ``name`` (with or without ``.toml``), or None."""
    if not isinstance(name, str) or not name or "/" in name or "\\" in name:
        return None
    stem = name[:-5] if name.endswith(".toml") else name
    path = _folder() / f"{stem}.toml"
    return path if path.is_file() else None
