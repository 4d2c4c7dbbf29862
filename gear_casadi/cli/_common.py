"""Helpers shared by the subcommands: argument types, model loading, output."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..model.catalogue import shipped_model_path
from ..model.modelfile import GearTrainModel, load_model
from ..results import jsonable as to_jsonable


def positive_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not math.isfinite(x) or x <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return x


def finite_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return x


def positive_int(text: str) -> int:
    try:
        x = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if x <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return x


def nonnegative_int(text: str) -> int:
    try:
        x = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if x < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return x


def float_list(n: int | None = None):
    """Comma-separated finite numbers, e.g. ``0.5,0,0,0``."""

    def parse(text: str) -> list[float]:
        parts = [p for p in text.replace(" ", "").split(",") if p != ""]
        what = f"{n} comma-separated numbers" if n else "comma-separated numbers"
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if (n is not None and len(vals) != n) or not vals or not all(math.isfinite(v) for v in vals):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return vals

    return parse


def add_model_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL",
                        help="model file (TOML), or the name of a shipped model (see gear-casadi models)")


def read_model(args) -> GearTrainModel:
    """The model named by ``args.model``: a path, else a shipped model's name (``al_shyyab_2005``)."""
    path = Path(args.model)
    if not path.exists():
        shipped = shipped_model_path(args.model)
        if shipped is not None:
            return load_model(shipped)
    return load_model(args.model)


def print_json(data) -> None:
    json.dump(to_jsonable(data), sys.stdout, indent=2)
    sys.stdout.write("\n")


def ensure_parent(path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    return p


def save_figure(fig, path: str | Path) -> None:
    p = ensure_parent(path)
    fig.savefig(p, dpi=130)
    print(f"wrote {p}", file=sys.stderr)


def save_coordinate_panels(path, draw, title: str, n_panels: int = 2) -> None:
    """A figure with one panel per coordinate (p1, p2, ...), drawn by ``draw(ax, coordinate, legend)``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(n_panels, 1, figsize=(7.5, 4 * n_panels), sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        draw(ax, i, i == 0)
    axes[0, 0].set_title(title)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
