"""The CSV files of stored branches: columns to bytes, and bytes back checked against their record.

Shared by the periodic branches (:mod:`.store`) and the quasi-periodic ones (:mod:`.torus_store`):
one header row, one row per branch point, floats written exactly (``repr``) and an empty cell for
a value that was not computed.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..storage import DamagedFileError, digest_of

__all__ = ["columns_csv_bytes", "read_checked_csv"]


def columns_csv_bytes(columns: Mapping[str, Sequence]) -> bytes:
    """The CSV text (UTF-8) of ``columns``: name -> one value per row (None: an empty cell).

    Every value is written as ``repr(float(x))``, which reads back to the same float.
    """
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(list(columns))
    for row in zip(*columns.values()):
        w.writerow(["" if x is None else repr(float(x)) for x in row])
    return buf.getvalue().encode("utf-8")


def read_checked_csv(csv_path: str | Path, record: Mapping, needed: Sequence[str]) -> tuple[list[str], np.ndarray]:
    """The header and the (rows, columns) numbers of a branch CSV, checked against its record.

    Takes the path, the branch's JSON record and the columns the reader needs.  Checks the size
    and SHA-256 (``bytes``, ``sha256``) where the record has them, that the ``needed`` columns
    exist, the number of rows (``points``, or the length of the record's ``mesh_frequency``),
    that every row is complete and numeric (an empty cell reads as NaN), and that the mesh
    frequencies are the record's.  Raises DamagedFileError naming the file and what differs.
    """
    path = Path(csv_path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise DamagedFileError(path, "missing (listed in the manifest)") from None
    if "bytes" in record and len(raw) != record["bytes"]:
        raise DamagedFileError(path, f"has {len(raw)} bytes, the manifest says {record['bytes']}")
    if "sha256" in record and digest_of(raw)["sha256"] != record["sha256"]:
        raise DamagedFileError(path, "its SHA-256 differs from the manifest's (the file was altered)")
    try:
        rows = list(csv.reader(io.StringIO(raw.decode("utf-8"), newline="")))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise DamagedFileError(path, f"not a CSV text file ({type(exc).__name__})") from None
    if not rows:
        raise DamagedFileError(path, "empty; expected a header and one row per branch point")
    header = rows[0]
    missing = [h for h in needed if h not in header]
    if missing:
        raise DamagedFileError(path, f"lacks the column(s) {', '.join(missing[:4])}"
                                     f"{' ...' if len(missing) > 4 else ''}")
    points = record.get("points", len(record["mesh_frequency"]) if "mesh_frequency" in record else None)
    if points is not None and len(rows) - 1 != points:
        raise DamagedFileError(path, f"has {len(rows) - 1} rows, the manifest says {points} branch points")
    data = np.empty((len(rows) - 1, len(header)))
    for i, r in enumerate(rows[1:]):
        if len(r) != len(header):
            raise DamagedFileError(path, f"row {i + 2} has {len(r)} fields, expected {len(header)}")
        try:
            data[i] = [float(x) if x != "" else np.nan for x in r]
        except ValueError:
            raise DamagedFileError(path, f"row {i + 2} holds a field that is not a number") from None
    if "mesh_frequency" in record and "mesh_frequency" in header:
        stored = np.array([np.nan if x is None else x for x in record["mesh_frequency"]], dtype=float)
        lam = data[:, header.index("mesh_frequency")]
        if stored.shape != lam.shape or not np.allclose(lam, stored, rtol=1e-12, atol=0.0, equal_nan=True):
            raise DamagedFileError(path, "its mesh frequencies differ from the manifest's")
    return header, data
