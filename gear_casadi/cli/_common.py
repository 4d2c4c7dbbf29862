"""Helpers shared by the subcommands: argument types, model loading, output."""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import sys
import tempfile
from fractions import Fraction
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from ..model.catalogue import shipped_model_path
from ..model.modelfile import GearTrainModel, load_model
from ..results import jsonable as to_jsonable
from ..storage import atomic_write_bytes


def _argument(text: str, convert, ok, expected: str, unreadable: str | None = None):
    """``convert(text)`` when ``ok`` of it, else argparse's error "expected <expected>, got <text>"."""
    try:
        x = convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {unreadable or expected}, got {text!r}") from None
    if not ok(x):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return x


def positive_float(text: str) -> float:
    return _argument(text, float, lambda x: math.isfinite(x) and x > 0, "a positive number")


def finite_float(text: str) -> float:
    return _argument(text, float, math.isfinite, "a finite number", "a number")


def positive_int(text: str) -> int:
    return _argument(text, int, lambda x: x > 0, "a positive integer")


def nonnegative_int(text: str) -> int:
    return _argument(text, int, lambda x: x >= 0, "a non-negative integer")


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
    """Write ``fig`` to ``path`` (format from its suffix, PNG without one) and say so on stderr.

    Rendered in memory and written atomically (:mod:`gear_casadi.storage`): an interrupted
    run never leaves half an image over the previous one.
    """
    p = ensure_parent(path)
    buf = io.BytesIO()
    fig.savefig(buf, dpi=130, format=p.suffix[1:].lower() or None)
    atomic_write_bytes(p, buf.getvalue())
    print(f"wrote {p}", file=sys.stderr)


def save_coordinate_panels(path, draw, title: str, n_panels: int) -> None:
    """Write a figure with one panel per coordinate, stacked, drawn by ``draw(ax, coordinate, legend)``.

    Takes the PNG path, the drawing callback (called with the axes, the coordinate index and
    whether this panel carries the legend: the first), the title and ``n_panels``, the
    model's number of coordinates N.  Raises ParameterError for ``n_panels`` < 1.
    """
    if isinstance(n_panels, bool) or not isinstance(n_panels, int) or n_panels < 1:
        raise ParameterError(f"n_panels: expected a positive integer (the number of coordinates), got {n_panels!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # 4 in per panel reads well for one or two; more coordinates get flatter panels
    height = 4.0 * n_panels if n_panels <= 2 else 1.0 + 3.0 * n_panels
    fig, axes = plt.subplots(n_panels, 1, figsize=(7.5, height), sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        draw(ax, i, i == 0)
        if i < n_panels - 1:  # the shared axis is labelled once, under the last panel
            ax.set_xlabel("")
    import textwrap

    axes[0, 0].set_title("\n".join(textwrap.wrap(title, 70)), fontsize=11)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


# ---------------------------------------------------------------------------
# Models of any size: states, coordinates, contact and dynamic factors
# ---------------------------------------------------------------------------

#: Metavar and help text of every option that takes a whole state vector.
STATE_METAVAR = "STATE"
STATE_HELP = "N coordinates then N velocities, comma-separated (2N numbers for a model of N coordinates)"


def check_state(option: str, values, system) -> None:
    """Raise ParameterError unless ``values`` has one number per state of ``system`` (2N).

    Takes the option's name as typed (``"--initial"``), the parsed numbers and the
    MechanicalSystem; the message names the option, the expected count and the states.
    """
    from ..ni.integration import MAX_INITIAL_STATE

    if values is not None and len(values) != system.n_state:
        raise ParameterError(
            f"{option}: expected {system.n_state} comma-separated numbers, {system.n_dof} coordinates then "
            f"{system.n_dof} velocities ({','.join(system.state_names)}), got {len(values)}")
    if values is not None and not all(math.isfinite(v) and abs(v) <= MAX_INITIAL_STATE for v in values):
        # larger states only overflow the integrator, which then floods stderr before failing
        raise ParameterError(f"{option}: expected finite numbers of magnitude at most {MAX_INITIAL_STATE:g} "
                             f"(units of b_c), got {','.join(f'{v:g}' for v in values)}")


def coordinate_index(option: str, text, names) -> int:
    """The index of a coordinate (or state) given by name or by 0-based index.

    Takes the option's name, its value (a name from ``names`` or an integer index, as text
    or int) and the names in order.  Returns the index.  Raises ParameterError otherwise.
    """
    names = list(names)
    if isinstance(text, int) and not isinstance(text, bool):
        index = text
    elif str(text) in names:
        return names.index(str(text))
    else:
        try:
            index = int(str(text))
        except ValueError:
            index = -1
    if not 0 <= index < len(names):
        raise ParameterError(f"{option}: expected one of {', '.join(names)} or an index 0-{len(names) - 1}, "
                             f"got {text!r}")
    return index


def coordinate_backlash(model) -> np.ndarray | None:
    """The half-backlash b of every coordinate, or None when the coordinates are not the elements.

    Dead zones belong to the elements (meshes, couplings); a coordinate has one only when
    it is the deflection of an element (element map the identity, as in every model so far).
    """
    sp = model.system_parameters
    if sp.element_map is not None:
        return None
    return np.asarray(sp.backlash, dtype=float)


def contact_summary(model, states, *, times=None, mesh_frequency=None, system=None) -> dict:
    """Per element: whether the motion separates its teeth (or opens its clearance) and hits the back flank.

    Takes the model and the recorded states (samples, 2N).  Returns ``{"elements": names,
    "contact_loss": [...], "back_contact": [...]}``.  The element deflection delta = Gamma p
    is measured in the direction its static load presses (Eq. 5b for a positive load):
    contact is lost where delta < b somewhere and the back flank is hit where delta < -b.
    An element without clearance (b = 0, e.g. a rigid coupling spring) never separates.
    """
    sp = model.system_parameters
    N = sp.n_dof
    system = model.system() if system is None else system
    if system.switching_offset is not None:
        if times is None or mesh_frequency is None:
            raise ValueError("contact_summary: this train's deflections depend on time (transmission errors in a "
                             "closed loop); pass times and mesh_frequency")
        from ..model.forces import element_deflections

        delta = element_deflections(system, times, states, mesh_frequency)
    else:
        p = np.asarray(states, dtype=float)[:, :N]
        delta = p @ sp.gamma.T
    # the static load sets which flank is the working one; an unloaded element counts as positive
    sign = np.where(np.asarray(sp.static_deflection()) < 0, -1.0, 1.0)
    low = np.min(delta * sign[None, :], axis=0)
    b = np.asarray(sp.backlash, dtype=float)
    clearance = b > 0
    return {
        "elements": list(sp.element_names),
        "contact_loss": (clearance & (low < b)).tolist(),
        "back_contact": (clearance & (low < -b)).tolist(),
    }


def branch_dynamic_factors(model, system, branches) -> list[dict | None]:
    """``dynamic_factor`` per branch: ``{mesh name: [value per branch point]}``, None without units.

    Takes the model, the MechanicalSystem the branches were traced on and the branches;
    see :meth:`gear_casadi.results.Branch.dynamic_factors` (256 or more samples per period).
    """
    out = []
    for br in branches:
        factors = br.dynamic_factors(model, system)
        out.append(None if factors is None else {k: v.tolist() for k, v in factors.items()})
    return out


# ---------------------------------------------------------------------------
# Output paths: checked before any computing, so a long run never ends unable to write
# ---------------------------------------------------------------------------

def _nearest_existing(path: Path) -> Path:
    """``path`` itself if it exists, else its nearest existing ancestor (the folder a mkdir would start in)."""
    p = path
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return p


def _probe_writable(option: str, target: Path, folder: Path, expected: str) -> None:
    """Raise ParameterError unless a file can be created in the existing directory ``folder``.

    A real probe (create and remove a hidden temporary file) rather than ``os.access``: the
    permission bits say nothing about read-only mounts, /proc, or a root user.
    """
    try:
        fd, probe = tempfile.mkstemp(prefix=".gear-casadi-probe-", dir=folder)
    except OSError as exc:
        why = exc.strerror or str(exc)
        if folder == Path(os.path.abspath(target)):
            text = f"no file can be created in {target} ({why})"
        else:
            text = f"cannot create {target}: no file can be created in {folder}, the nearest existing folder ({why})"
        raise ParameterError(f"{option}: {text}; expected {expected}") from None
    os.close(fd)
    os.unlink(probe)


def check_outputs(*, out=None, plot=None, resume: bool = False, holds: tuple[str, str] | None = None,
                  out_option: str = "--out", plot_option: str = "--plot") -> None:
    """Check the output paths of a subcommand before it computes anything.

    Takes ``out``, a directory to write into (existing, or to be created), and ``plot``, a
    figure file to write (None: not asked for); ``holds``: ``(manifest name, what)``, e.g.
    ``("sweep.json", "a sweep")``, for a command that refuses a directory already holding
    its output unless ``resume`` is True; and the option names used in the messages.
    Creates nothing (a probe file is created and removed at once).  Returns None.

    Raises ParameterError -- one line naming the option, the path and what was expected --
    when ``out`` is an existing file, lies under a file, cannot be created or written
    (read-only or unwritable folder, /proc), already holds ``holds`` without ``resume``,
    or when ``plot`` is a directory or its folder cannot be created or written.
    """
    if out is not None:
        d = Path(os.path.abspath(os.fspath(out)))
        expected = "a directory that can be created and written"
        if os.path.lexists(d) and not d.is_dir():
            raise ParameterError(f"{out_option}: {out} is an existing file; expected a directory (an existing "
                                 "one or one to create)")
        base = _nearest_existing(d)
        if not base.is_dir():
            raise ParameterError(f"{out_option}: cannot create the directory {out}: {base} is a file, not a "
                                 f"directory; expected {expected}")
        _probe_writable(out_option, Path(out), base, expected)
        if holds is not None and not resume:
            manifest, what = holds
            if os.path.lexists(d / manifest):
                raise ParameterError(f"{out_option}: {out} already holds {what} ({manifest}); expected a directory "
                                     "without one, or --resume to continue it")
    if plot is not None:
        f = Path(os.path.abspath(os.fspath(plot)))
        expected = "a file name (PNG) in a folder that can be created and written"
        if f.is_dir():
            raise ParameterError(f"{plot_option}: {plot} is a directory; expected {expected}")
        base = _nearest_existing(f.parent)
        if not base.is_dir():
            raise ParameterError(f"{plot_option}: cannot create the folder of {plot}: {base} is a file, not a "
                                 f"directory; expected {expected}")
        _probe_writable(plot_option, Path(plot), base, expected)
        if f.exists() and not os.access(f, os.W_OK):
            raise ParameterError(f"{plot_option}: {plot} exists and cannot be overwritten; expected {expected}")


# ---------------------------------------------------------------------------
# Arguments shared by the analyses (hbm, study, chart) and the options built from them
# ---------------------------------------------------------------------------

def number(text: str) -> float:
    """A finite number, also written as a fraction such as ``1/3``."""
    try:
        x = float(Fraction(text.strip()))
    except (ValueError, ZeroDivisionError):
        raise ValueError(text) from None
    if not math.isfinite(x):
        raise ValueError(text)
    return x


def value_list(text: str) -> list[float]:
    """Comma-separated numbers (fractions such as 1/3 allowed)."""
    parts = [p for p in text.replace(" ", "").split(",") if p]
    try:
        vals = [number(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers (fractions such as 1/3 allowed), "
                                         f"got {text!r}") from None
    if not vals:
        raise argparse.ArgumentTypeError(f"expected at least one number, got {text!r}")
    return vals


def assignment(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` with VALUE a number (or fraction), a JSON array, or a string."""
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key or not raw:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE (e.g. backlash=1/3), got {text!r}")
    try:
        return key, number(raw)
    except ValueError:
        pass
    try:
        return key, json.loads(raw)
    except json.JSONDecodeError:
        return key, raw


HARMONICS_HELP = ("harmonics R of Lambda/eta per coordinate (default 12, raised to 4 times the highest "
                  "excitation harmonic where the excitation sits higher in the series, and said so; a count "
                  "below an excitation frequency is refused)")


def add_series_arguments(parser: argparse.ArgumentParser, *, set_help: str, eta_help: str,
                         start: float, stop: float, start_help: str, stop_help: str,
                         harmonics_type=None, harmonics_help: str = HARMONICS_HELP) -> None:
    """``--set``, ``--period-multiple``, ``--harmonics``, ``--from`` and ``--to`` (study and chart)."""
    parser.add_argument("--set", dest="fixed", type=assignment, action="append", default=[], metavar="KEY=VALUE",
                        help=set_help)
    parser.add_argument("--period-multiple", type=positive_int, default=1, metavar="ETA", help=eta_help)
    parser.add_argument("--harmonics", type=harmonics_type or positive_int, default=None, metavar="R",
                        help=harmonics_help)
    parser.add_argument("--from", dest="start", type=positive_float, default=start, metavar="LAMBDA",
                        help=start_help)
    parser.add_argument("--to", dest="stop", type=positive_float, default=stop, metavar="LAMBDA", help=stop_help)


def add_continuation_arguments(parser: argparse.ArgumentParser, *, max_points: int, max_points_help: str,
                               stability_help: str, stability_choices: tuple[str, ...] = ("product", "cvodes", "none"),
                               stability_default: str | None = "product") -> None:
    """``--step``, ``--max-step``, ``--max-points`` and ``--stability`` (hbm and study).

    ``stability_choices`` and ``stability_default``: hbm adds ``lyapunov`` (quasi-periodic
    branches) and leaves the default to the kind of model (None).
    """
    parser.add_argument("--step", type=positive_float, default=0.02, help="initial arclength step (default 0.02)")
    parser.add_argument("--max-step", type=positive_float, default=0.15,
                        help="largest arclength step (default 0.15)")
    parser.add_argument("--max-points", type=positive_int, default=max_points, help=max_points_help)
    parser.add_argument("--stability", choices=stability_choices, default=stability_default,
                        help=stability_help)


#: the spellings ``--harmonic-set`` takes
HARMONIC_SET_SPELLINGS = "box:H1xH2 (e.g. box:10x10), box:H (H x H) or diamond:H (e.g. diamond:8)"


def harmonic_set(text: str):
    """``--harmonic-set``: ``box:H1xH2``, ``box:H`` or ``diamond:H`` -> a HarmonicSet (orders >= 1).

    Raises argparse.ArgumentTypeError naming the spellings for anything else.
    """
    from ..periodic.quasi.harmonics import HarmonicSet

    kind, sep, orders = text.strip().lower().partition(":")
    parts = orders.split("x")
    try:
        values = [int(p) for p in parts]
    except ValueError:
        values = []
    ok = sep and all(v >= 1 for v in values) and (
        (kind == "box" and len(values) in (1, 2)) or (kind == "diamond" and len(values) == 1))
    if not ok:
        raise argparse.ArgumentTypeError(f"expected {HARMONIC_SET_SPELLINGS}, got {text!r}")
    if kind == "box":
        return HarmonicSet.box(values[0], values[-1])
    return HarmonicSet.diamond(values[0])


def harmonic_set_label(hset) -> str:
    """The ``--harmonic-set`` spelling of a HarmonicSet, e.g. ``box:10x10`` or ``diamond:8``."""
    h1, h2 = hset.orders
    return f"box:{h1}x{h2}" if hset.kind == "box" else f"{hset.kind}:{h1}"


def torus_continuation_options(args):
    """The TorusContinuationOptions of ``--step``, ``--max-step`` and ``--max-points`` (the step at most the largest)."""
    from ..periodic.quasi.continuation import TorusContinuationOptions

    step = min(args.step, args.max_step)
    return TorusContinuationOptions(step=step, min_step=min(1e-5, step), max_step=args.max_step,
                                    max_points=max(args.max_points, 2))


def continuation_options(args):
    """The ContinuationOptions of ``--step``, ``--max-step`` and ``--max-points`` (the step at most the largest)."""
    from ..periodic.continuation import ContinuationOptions

    return ContinuationOptions(step=min(args.step, args.max_step), max_step=args.max_step,
                               max_points=max(args.max_points, 2))


def stability_options(args):
    """The StabilityOptions of ``--stability`` (``none``: no stability)."""
    from ..periodic.options import StabilityOptions

    return StabilityOptions(method=None if args.stability == "none" else args.stability)


# ---------------------------------------------------------------------------
# sub-commands

def add_command(sub, name: str, *, help: str, description: str, run) -> argparse.ArgumentParser:
    """Register the sub-command ``name`` (help line, description) that runs ``run(args)``; returns its parser."""
    p = sub.add_parser(name, help=help, description=description)
    p.set_defaults(run=run)
    return p


def largest_dynamic_factors(factor, lam) -> str | None:
    """The text line naming each mesh's largest dynamic factor and where it is, or None when there is none."""
    worst = []
    for mesh, values in factor.items():
        v = np.asarray(values, dtype=float)
        if np.any(np.isfinite(v)):
            i = int(np.nanargmax(v))
            worst.append(f"{mesh} {v[i]:.3g} at Lambda = {lam[i]:.4f}")
    return "  largest dynamic factor: " + ", ".join(worst) if worst else None
