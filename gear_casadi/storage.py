"""Writing result files so that an interruption never leaves a half-written one.

Every file gear_casadi writes for later reading (branch CSVs and their JSON records,
sweep records, study files, generated C, compiled libraries) goes through this module:
the bytes are written to a temporary name in the target's directory, flushed to disk and
renamed onto the target (``os.replace``, atomic on POSIX).  A reader -- or a resume after
``kill -9`` -- therefore sees either the previous file or the complete new one.

Each write returns the size and SHA-256 of what it wrote, so a manifest can record them
and a resume can tell a damaged file (truncated, overwritten) from a good one
(:func:`file_digest`, :class:`DamagedFileError`).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import re
import secrets
import sys
from contextlib import contextmanager
from pathlib import Path
from fractions import Fraction
from typing import Callable, Iterator, Mapping

import numpy as np

from ._version import __version__
from .errors import GearCasadiError

__all__ = [
    "DamagedFileError",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "digest_of",
    "file_digest",
    "read_manifest",
    "jsonable",
    "remove_leftovers",
    "versions",
    "report_damage",
]


class DamagedFileError(GearCasadiError):
    """A stored result file is not what its manifest describes (missing, truncated, altered).

    ``path`` is the file, ``reason`` what is wrong with it (e.g. "has 812 bytes, the
    manifest says 2466"); the message is ``"<path>: <reason>"``.
    """

    def __init__(self, path, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


def digest_of(data: bytes) -> dict:
    """``{"bytes": size, "sha256": hex digest}`` of ``data``: what a manifest records per file."""
    return {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def file_digest(path) -> dict:
    """:func:`digest_of` the contents of the file at ``path``.  Raises OSError if it cannot be read."""
    return digest_of(Path(path).read_bytes())


def _fsync_directory(directory: Path) -> None:
    # Makes the rename itself durable (a power cut after it keeps the new name).  Some file
    # systems do not support fsync on a directory; the rename is atomic all the same.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path) -> Iterator[Path]:
    """A temporary path beside ``path`` that becomes ``path`` when the block succeeds.

    Takes the final path.  Yields a new, unused path in the same directory (hidden name
    ``.<name>.<pid>.<random>.tmp``) for the block to create -- e.g. a compiler's ``-o`` output.
    On normal exit the file is flushed to disk and renamed onto ``path``; if the block
    raises, the temporary file is removed and the exception propagates.  Raises
    FileNotFoundError when the block did not create the file.
    """
    final = Path(path)
    # not created here (as mkstemp would, mode 0600): the block creates it with the usual
    # permissions, and a compiler may replace it with an executable
    tmp = final.with_name(f".{final.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)
    _fsync_directory(final.parent)


def atomic_write_bytes(path, data: bytes) -> dict:
    """Write ``data`` to ``path`` atomically (see the module docstring).

    Takes the path (its directory must exist) and the bytes.  Returns :func:`digest_of`
    the bytes written.  Raises OSError when the directory cannot be written.
    """
    data = bytes(data)
    with atomic_path(path) as tmp:
        with open(tmp, "xb") as fh:
            fh.write(data)
    return digest_of(data)


def atomic_write_text(path, text: str, *, encoding: str = "utf-8") -> dict:
    """:func:`atomic_write_bytes` of ``text`` encoded with ``encoding``; returns its digest."""
    return atomic_write_bytes(path, text.encode(encoding))


def atomic_write_json(path, data, *, indent: int | None = 1) -> dict:
    """:func:`atomic_write_text` of ``data`` as JSON (it must be JSON-ready); returns its digest."""
    return atomic_write_text(path, json.dumps(data, indent=indent))


def read_manifest(path, *, expected: dict | None = None, what: str = "manifest",
                  required: tuple[str, ...] = ()) -> dict:
    """The JSON object of a manifest file, checked before it is used (every store reads through this).

    Takes the path, ``expected`` (the ``{"bytes", "sha256"}`` another manifest recorded for
    this file, checked when given), what the file is (for the messages) and the keys it must
    hold.  Returns the parsed object.  Raises DamagedFileError naming the file and what is wrong:
    missing, a size or checksum that differs from ``expected``, not JSON (half-written), not an
    object, or without a required key.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise DamagedFileError(path, f"missing; expected the {what}") from None
    if isinstance(expected, dict):
        if len(raw) != expected.get("bytes"):
            raise DamagedFileError(path, f"has {len(raw)} bytes, expected {expected.get('bytes')}")
        if digest_of(raw)["sha256"] != expected.get("sha256"):
            raise DamagedFileError(path, "its SHA-256 differs from the one recorded (the file was altered)")
    try:
        data = json.loads(raw)
    except ValueError:  # JSONDecodeError, UnicodeDecodeError
        raise DamagedFileError(path, f"not valid JSON; it may be half-written (expected the {what})") from None
    if not isinstance(data, dict):
        raise DamagedFileError(path, f"not a JSON object; expected the {what}")
    missing = [k for k in required if k not in data]
    if missing:
        raise DamagedFileError(path, f"lacks {', '.join(missing)}; expected the {what}")
    return data


#: The temporary names of :func:`atomic_path`: ``.<final name>.<pid>.<8 hex digits>.tmp``.
_TEMPORARY = re.compile(r"\.(?P<name>.+)\.\d+\.[0-9a-f]{8}\.tmp")


def remove_leftovers(directory, names: Callable[[str], bool] | None = None) -> int:
    """Remove the temporary files a killed writer left in ``directory``.

    Takes the directory and optionally a test on the final file names (only the
    temporaries of those files are removed; default all).  Only files named as
    :func:`atomic_path` names them are touched.  Returns how many were removed (0 for a
    missing directory).
    """
    d = Path(directory)
    if not d.is_dir():
        return 0
    removed = 0
    for p in d.iterdir():
        m = _TEMPORARY.fullmatch(p.name)
        if m and p.is_file() and (names is None or names(m["name"])):
            p.unlink(missing_ok=True)
            removed += 1
    return removed


def report_damage(text: str) -> None:
    """Say on stderr, in one line, that a stored file was found damaged and what is done about it."""
    print(f"warning: {text}", file=sys.stderr, flush=True)


def jsonable(x):
    """A JSON-ready copy of a value: numpy arrays and scalars as plain types, complex numbers as
    [re, im], Fractions as an int or "p/q", paths as strings, NaN and inf as null."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, (complex, np.complexfloating)):
        return [jsonable(x.real), jsonable(x.imag)]
    if isinstance(x, Fraction):
        return int(x) if x.denominator == 1 else f"{x.numerator}/{x.denominator}"
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    return x


def versions() -> dict[str, str]:
    import casadi
    import matplotlib

    return {"gear_casadi": __version__, "casadi": casadi.__version__, "numpy": np.__version__,
            "matplotlib": matplotlib.__version__, "python": platform.python_version()}
