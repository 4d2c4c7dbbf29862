"""Command-line interface: ``gear-casadi SUBCOMMAND ...``.

The CLI only parses arguments, calls the library and writes files.  Exit
status: 0 on success, 1 on a numerical failure, 2 on bad usage or bad input.
Messages go to stderr; a traceback is shown only with ``--debug``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback

# A program may set its own environment, the library does not (gear_casadi/__init__.py): the
# solvers' dense algebra is on small matrices, where OpenBLAS threads only contend.  Set before
# any subcommand imports numpy; an explicit user setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ..errors import ConvergenceError, GearCasadiError

# Subcommand modules, each with ``register(subparsers)`` and ``run(args) -> int``.
_SUBCOMMANDS = ("info", "models", "simulate", "hbm", "bifurcation", "study", "chart", "figure", "codegen")


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so ``main`` controls status and stderr."""

    def error(self, message):
        raise _UsageError(f"{self.prog}: {message}")


class _UsageError(Exception):
    pass


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gear-casadi", description=(
        "Non-linear dynamics of gear trains with backlash and time-varying mesh stiffness: harmonic balance "
        "with continuation and Floquet stability, numerical integration, figures, C code."))
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND", parser_class=_Parser)
    for name in _SUBCOMMANDS:
        try:
            module = importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as exc:  # a subcommand not shipped in this build
            if exc.name and exc.name.endswith(f"cli.{name}"):
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help(sys.stderr)
            return 2
        return int(args.run(args) or 0)
    except _UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except GearCasadiError as exc:
        if debug:
            traceback.print_exc()
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ConvergenceError as exc:
        if debug:
            traceback.print_exc()
        print(f"numerical failure: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. piped into `head`: not an error of ours
        try:
            sys.stdout = open("/dev/null", "w")
        except OSError:
            pass
        return 0
    except Exception as exc:  # pragma: no cover - last resort, still one line
        if debug:
            traceback.print_exc()
        print(f"internal error: {type(exc).__name__}: {exc} (run with --debug for a traceback)", file=sys.stderr)
        return 1
