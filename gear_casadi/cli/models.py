"""``gear-casadi models [--json]``: the model files shipped with gear_casadi (the package gear_casadi.models)."""

from __future__ import annotations

import sys

from ._common import add_command, print_json


def register(sub) -> None:
    p = add_command(sub, "models", run=run, help=_HELP, description=_DESCRIPTION)
    p.add_argument("--json", action="store_true",
                   help="print a JSON list of {name, model_name, description, path} instead")


def _one_line(text: str) -> str:
    """``text`` with every run of whitespace (newlines of a multi-line TOML string too) as one space."""
    return " ".join(text.split())


def rows() -> list[dict]:
    """One dict per shipped model file, sorted by name: ``name``, ``model_name``, ``description``, ``path``.

    ``path`` is absolute; ``model_name`` and ``description`` are empty for a file that does not parse.
    """
    from ..model.catalogue import shipped_models

    return [{"name": m.name, "model_name": m.model_name, "description": _one_line(m.description),
             "path": str(m.path.resolve())} for m in shipped_models()]


def run(args) -> int:
    found = rows()
    if not found:
        print("error: the package gear_casadi.models holds no *.toml model files (a broken installation?)",
              file=sys.stderr)
        return 1
    if args.json:
        print_json(found)
        return 0
    # aligned columns; "-" keeps a column for a file whose [model] table could not be read
    cells = [[r["name"], r["model_name"] or "-", r["description"] or "-", r["path"]] for r in found]
    widths = [max(len(c[k]) for c in cells) for k in range(3)]
    for c in cells:
        print("  ".join([c[k].ljust(widths[k]) for k in range(3)] + [c[3]]))
    return 0


#: The sub-command's help line and description.
_HELP = "list the shipped model files (name, model name, description, path)"
_DESCRIPTION = (
    "List the model files installed with gear_casadi, one line per file: its name (the "
    "file name without .toml), the model's [model] name, its description and the absolute "
    "path. Exit status 1 when no model file is found (a broken installation)."
)
