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
import re
import secrets
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

from .errors import GearCasadiError

__all__ = [
    "DamagedFileError",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "digest_of",
    "file_digest",
    "remove_leftovers",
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
