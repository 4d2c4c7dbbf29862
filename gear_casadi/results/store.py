"""Branches on disk: CSV columns plus a JSON manifest (never pickle).

:class:`BranchWriter` writes branches one at a time, atomically, with a manifest of their
digests; :func:`save_branches` writes a list; :func:`load_branch` reads one back from its CSV
and record, :func:`load_branches` a whole directory.  Periodic branches (:class:`Branch`,
record ``"kind": "periodic"``) and quasi-periodic ones (:class:`TorusBranch`, ``"kind":
"quasi-periodic"``, columns and record in :mod:`.torus_store`) share a manifest.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..errors import ParameterError
from ..interrupt import deferred
from ..periodic.branch import Branch, BranchEnd, SpecialPoint
from ..periodic.quasi.branch import TorusBranch
from ..storage import (DamagedFileError, atomic_write_bytes, atomic_write_json, jsonable, read_manifest,
                       remove_leftovers, versions)
from .branch_csv import columns_csv_bytes, read_checked_csv
from .torus_store import is_torus_record, load_torus_branch, torus_csv_bytes, torus_record

__all__ = ["BRANCHES_FORMAT", "BranchWriter", "load_branch", "load_branches", "save_branches"]


# The messages the releases before BranchEnd wrote, first match wins ("closed loop: returned to
# the starting orbit" is a closed loop, not a return to a parent).
_OLD_MESSAGES = (
    ("closed loop", BranchEnd.CLOSED_LOOP),
    ("returned to the start bound", BranchEnd.RETURNED_TO_START),
    ("reached ", BranchEnd.REACHED),
    ("returned to the ", BranchEnd.RETURNED_TO_PARENT),
    ("passed a symmetric orbit", BranchEnd.SYMMETRIC_COPY),
    ("stopped by callback", BranchEnd.CALLBACK),
    ("stopped where the Eq. (14a) r.m.s. exceeded max_rms", BranchEnd.MAX_RMS),
    ("stopped at max_points", BranchEnd.MAX_POINTS),
    ("step fell below min_step", BranchEnd.MIN_STEP),
    ("interrupted", BranchEnd.INTERRUPTED),
)


def _end_from_message(message: str) -> BranchEnd:
    """The end of a branch stored before ``end`` was recorded, read from its message.

    The one place a message is parsed: :func:`load_branch`, for old ``branch.json`` files.
    The two halves of a branch traced both ways are joined by "; " (the worse end wins); a
    message none of the old texts starts is a caller's stop condition.
    """
    end = None
    for part in str(message).split("; "):
        found = next((e for prefix, e in _OLD_MESSAGES if part.startswith(prefix)), BranchEnd.STOPPED)
        end = found if end is None else end.worse(found)
    return end or BranchEnd.STOPPED


def _columns(branch: Branch):
    names = branch.coordinate_names
    cols: dict[str, np.ndarray] = {"parameter": branch.parameter_values, "mesh_frequency": branch.mesh_frequency}
    rms, mean, amp = branch.rms, branch.mean, branch.amplitudes
    for i, nm in enumerate(names):
        cols[f"rms_{nm}"] = rms[:, i]
    for i, nm in enumerate(names):
        cols[f"mean_{nm}"] = mean[:, i]
    # an empty cell where stability was not computed (load_branch reads it back as None)
    cols["stable"] = [None] * len(branch) if branch.stable is None else branch.stable.astype(int)
    cols["max_multiplier"] = branch.max_multiplier
    cols["residual_norm"] = branch.residual_norm
    cols["arclength"] = branch.arclength
    if branch.point_harmonics is not None:
        cols["harmonics"] = branch.point_harmonics
    for k in range(branch.multipliers.shape[1]):
        cols[f"multiplier_{k}_re"] = branch.multipliers[:, k].real
        cols[f"multiplier_{k}_im"] = branch.multipliers[:, k].imag
    for i, nm in enumerate(names):
        for r in range(amp.shape[2]):
            cols[f"A_{nm}_{r + 1}"] = amp[:, i, r]
    R = branch.harmonics
    for i, nm in enumerate(names):
        cols[f"c_{nm}_0"] = branch.coefficients[:, i, 0]
        for r in range(1, R + 1):
            cols[f"c_{nm}_a{r}"] = branch.coefficients[:, i, 2 * r - 1]
            cols[f"c_{nm}_b{r}"] = branch.coefficients[:, i, 2 * r]
    return cols


def _csv_bytes(branch: Branch) -> bytes:
    """The CSV file of one branch (header, then one row per point; floats exactly as repr)."""
    return columns_csv_bytes(_columns(branch))


def _branch_record(br: Branch, name: str) -> dict[str, Any]:
    """The JSON record of one branch in ``<stem>.json`` (without the file's size and checksum)."""
    return {
        "file": name, "kind": "periodic", "period_multiple": br.period_multiple, "harmonics": br.harmonics,
        "samples": br.samples, "excitation_period": br.excitation_period, "parameter": br.parameter,
        "success": br.success, "end": str(br.end), "message": br.message, "origin": br.origin,
        "stability_method": br.stability_method, "coordinate_names": list(br.coordinate_names),
        "start_method": br.start_method,
        "elapsed_seconds": br.elapsed,
        "special_points": [p.to_dict() for p in br.special_points],
        **({} if br.accuracy is None else {"accuracy": jsonable(br.accuracy)}),
        "coordinates": list(br.coordinate_names),
        "mesh_frequency": br.mesh_frequency.tolist(),
        "rms": br.rms.T.tolist(),
        "mean": br.mean.T.tolist(),
    }


#: ``format`` of a ``<stem>.json`` written by :class:`BranchWriter` (files without it are older).
BRANCHES_FORMAT = "gear_casadi.branches/1"


class BranchWriter:
    """Writes branches to a directory one at a time, each as soon as it is finished.

    Every :meth:`add` writes ``<stem>_<k>.csv`` and then rewrites the manifest
    ``<stem>.json``, both atomically (:mod:`gear_casadi.storage`), so after a kill the
    manifest lists exactly the branches whose files are complete.  The manifest holds
    ``format`` (:data:`BRANCHES_FORMAT`), ``complete`` (False until :meth:`finish`),
    ``branches`` (one record per CSV with its ``file``, ``bytes``, ``sha256`` and
    ``points``, which :func:`load_branch` checks), ``versions`` and the caller's metadata.

    A directory that holds an earlier run keeps it until this run writes its first file:
    then every ``<stem>_<k>.csv`` (and leftover temporary file) of the earlier run is
    removed, so no stale branch lies around or is listed.  Other files are left alone.
    """

    def __init__(self, directory: str | Path, *, metadata: Mapping[str, Any] | None = None, stem: str = "branch"):
        """Takes the directory (created at the first write), metadata merged into the manifest
        and the file stem.  Writes nothing yet."""
        self.directory = Path(directory)
        self.stem = stem
        self.metadata = dict(metadata or {})
        self.records: list[dict[str, Any]] = []
        self.paths: list[Path] = []
        self._started = False

    @property
    def manifest(self) -> Path:
        return self.directory / f"{self.stem}.json"

    def _start(self) -> None:
        if self._started:
            return
        self.directory.mkdir(parents=True, exist_ok=True)
        stale = re.compile(rf"{re.escape(self.stem)}_\d+\.csv")
        for p in self.directory.iterdir():
            if stale.fullmatch(p.name) and p.is_file():
                p.unlink()
        remove_leftovers(self.directory, lambda name: bool(stale.fullmatch(name)) or name == self.manifest.name)
        self._started = True

    def _write_manifest(self, complete: bool) -> dict:
        meta = {"format": BRANCHES_FORMAT, "complete": complete, "branches": self.records, "versions": versions()}
        # the caller's metadata may replace "versions" (as before) but not what the writer vouches for
        meta.update({k: v for k, v in self.metadata.items() if k not in ("format", "complete", "branches")})
        return atomic_write_json(self.manifest, jsonable(meta))

    def add(self, branch: Branch | TorusBranch, extra: Mapping[str, Any] | None = None) -> Path:
        """Write one branch, periodic or quasi-periodic (``extra`` entries go into its record).

        ``extra["dynamic_factor"]`` (``{mesh: value per point}``) of a TorusBranch also becomes
        its ``dynamic_factor_<mesh>`` CSV columns.

        Returns the CSV path.  Raises OSError when the directory cannot be written.
        """
        torus = isinstance(branch, TorusBranch)
        data = (torus_csv_bytes(branch, (extra or {}).get("dynamic_factor")) if torus else _csv_bytes(branch))
        # a Ctrl-C between the file and the manifest that lists it would orphan the file
        with deferred():
            self._start()
            path = self.directory / f"{self.stem}_{len(self.records)}.csv"
            digest = atomic_write_bytes(path, data)
            record = torus_record(branch, path.name) if torus else _branch_record(branch, path.name)
            rec = {**record, **digest, "points": len(branch)}
            if extra:
                rec.update(extra)
            self.records.append(rec)
            self.paths.append(path)
            self._write_manifest(False)
        return path

    def finish(self, **metadata) -> dict:
        """Write the manifest with ``complete`` True and ``metadata`` merged in (e.g. ``success``).

        Returns the manifest's ``{"bytes", "sha256"}`` (:func:`gear_casadi.storage.digest_of`).
        """
        self._start()
        self.metadata.update(metadata)
        return self._write_manifest(True)


def save_branches(branches: Iterable[Branch], directory: str | Path, *, metadata: dict | None = None,
                  stem: str = "branch", extra: Sequence[Mapping[str, Any]] | None = None) -> list[Path]:
    """Write ``<stem>_<k>.csv`` per branch and ``<stem>.json`` with metadata and special points.

    Takes the branches, the directory (created if missing), ``metadata`` merged into the
    JSON document, the file stem and ``extra``: one mapping per branch whose entries are
    added to that branch's JSON record (e.g. ``dynamic_factor``).  Every record also holds
    ``coordinates`` and, per coordinate, ``rms`` and ``mean`` over the branch points, and
    the file's ``bytes``, ``sha256`` and ``points`` (see :class:`BranchWriter`, which this
    uses: files are written atomically and earlier ``<stem>_<k>.csv`` files removed).
    Returns the written paths; :func:`load_branch` reads a branch back.  Raises
    ParameterError when ``extra`` does not have one entry per branch.
    """
    branches = list(branches)
    if extra is not None and len(extra) != len(branches):
        raise ParameterError(f"extra: expected one mapping per branch ({len(branches)}), got {len(extra)}")
    writer = BranchWriter(directory, metadata=metadata, stem=stem)
    for k, br in enumerate(branches):
        writer.add(br, None if extra is None else extra[k])
    writer.finish()
    return [*writer.paths, writer.manifest]


def load_branch(csv_path: str | Path, record: dict) -> Branch | TorusBranch:
    """Read one branch back from its CSV and its JSON record (see :func:`save_branches`).

    A record of ``kind`` "quasi-periodic" is read by
    :func:`~gear_casadi.results.torus_store.load_torus_branch` (a TorusBranch); every other
    (``kind`` "periodic", or none in older files) gives a Branch.

    Files written before ``end`` was recorded get it from their message; before an unknown
    stability was written as empty ``stable`` cells, a branch traced with ``stability_method``
    "none" gets ``stable`` None.

    The CSV is checked against the record before it is used: its size and SHA-256 (records
    written since they were stored), its number of rows (``points``, or the length of the
    record's ``mesh_frequency`` in older files), that every row is complete and numeric, and
    that its mesh frequencies are the record's.  Raises DamagedFileError (naming the file and
    what differs) when any of that fails or the file is missing; KeyError or TypeError for a
    record that lacks its fields.
    """
    if is_torus_record(record):
        return load_torus_branch(csv_path, record)
    header, data = _read_checked_csv(csv_path, record)
    col = {h: data[:, i] for i, h in enumerate(header)}
    names = tuple(record["coordinate_names"])
    R = record["harmonics"]
    n = data.shape[0]
    coeffs = np.zeros((n, len(names), 2 * R + 1))
    for i, nm in enumerate(names):
        coeffs[:, i, 0] = col[f"c_{nm}_0"]
        for r in range(1, R + 1):
            coeffs[:, i, 2 * r - 1] = col[f"c_{nm}_a{r}"]
            coeffs[:, i, 2 * r] = col[f"c_{nm}_b{r}"]
    k = 0
    mult = []
    while f"multiplier_{k}_re" in col:
        mult.append(col[f"multiplier_{k}_re"] + 1j * col[f"multiplier_{k}_im"])
        k += 1
    sps = tuple(_special_point_from_record(p) for p in record["special_points"])
    unknown = np.isnan(col["stable"]).all() or record.get("stability_method") == "none"
    stable = None if unknown else col["stable"].astype(bool)
    return Branch(
        period_multiple=record["period_multiple"], harmonics=R, samples=record["samples"],
        excitation_period=record["excitation_period"], parameter=record["parameter"],
        parameter_values=col["parameter"], mesh_frequency=col["mesh_frequency"], coefficients=coeffs,
        residual_norm=col["residual_norm"], multipliers=np.array(mult).T if mult else np.zeros((n, 0)),
        stable=stable, arclength=col["arclength"], special_points=sps,
        success=record["success"], message=record["message"],
        end=record["end"] if "end" in record else _end_from_message(record["message"]),
        stability_method=record["stability_method"],
        coordinate_names=names, elapsed=record.get("elapsed_seconds", 0.0), origin=record.get("origin", ""),
        accuracy=record.get("accuracy"),
        point_harmonics=col["harmonics"].astype(int) if "harmonics" in col else None,
        start_method=record.get("start_method", ""),
    )


def load_branches(directory: str | Path, *, stem: str = "branch", expected: Mapping[str, Any] | None = None,
                  complete: bool = True) -> list[Branch | TorusBranch]:
    """Every branch :func:`save_branches` (or a :class:`BranchWriter`) wrote to ``directory``.

    Reads ``<stem>.json`` (checked against ``expected``, the ``{"bytes", "sha256"}`` another
    manifest recorded for it, when given; see :func:`gear_casadi.storage.read_manifest`), then
    every CSV it lists with :func:`load_branch` (a TorusBranch for a quasi-periodic record).  With ``complete`` (default) a manifest whose
    writer did not finish is refused.  Returns the branches in the order written.  Raises
    DamagedFileError naming the file and what is wrong.
    """
    d = Path(directory)
    path = d / f"{stem}.json"
    stored = read_manifest(path, expected=None if expected is None else dict(expected),
                           what="branch manifest save_branches writes", required=("branches",))
    records = stored["branches"]
    if not isinstance(records, list):
        raise DamagedFileError(path, "lacks its list of branches")
    if complete and stored.get("complete") is False:
        raise DamagedFileError(path, "was not finished (complete is false)")
    branches = []
    for r in records:
        name = r.get("file") if isinstance(r, dict) else None
        if not isinstance(name, str) or Path(name).name != name:
            raise DamagedFileError(path, f"a branch record names the file {name!r}; expected {stem}_K.csv")
        try:
            branches.append(load_branch(d / name, r))
        except DamagedFileError:
            raise
        except (KeyError, TypeError, ValueError) as exc:  # ValueError: GearCasadiError from a bad record
            raise DamagedFileError(path, f"the record of {name} is unusable ({type(exc).__name__}: {exc})") from None
    return branches


def _special_point_from_record(p: Mapping[str, Any]) -> SpecialPoint:
    """A SpecialPoint from its ``branch.json`` entry (records without certification: not certified).

    Records of the releases before the one vocabulary name ``kind`` "type", ``value``
    "parameter" and so on; both are read.
    """
    ex = p.get("exact_multiplier")
    state = p.get("exact_state")
    return SpecialPoint(
        kind=p["kind"] if "kind" in p else p["type"], index=p["index"],
        value=p["value"] if "value" in p else p["parameter"], mesh_frequency=p["mesh_frequency"],
        coefficients=np.array(p["coefficients"]), state=np.array(p["state"]),
        multiplier=complex(*p["multiplier"]), eigenvector=None, cross_check=p["cross_check"],
        period_multiple=p["period_multiple"],
        certified_value=p["certified_value"] if "certified_value" in p else p.get("certified_parameter"),
        certified_mesh_frequency=p.get("certified_mesh_frequency"),
        certified_kind=p["certified_kind"] if "certified_kind" in p else p.get("certified_type"),
        exact_multiplier=None if ex is None else complex(*ex),
        exact_state=None if state is None else np.array(state, dtype=float),
        distance=p.get("distance"), certification=p.get("certification"),
        certification_message=p.get("certification_message", ""),
    )


def _read_checked_csv(csv_path: str | Path, record: Mapping[str, Any]) -> tuple[list[str], np.ndarray]:
    """The header and the (rows, columns) numbers of a periodic branch CSV, checked against its record.

    See :func:`load_branch` for the checks; raises DamagedFileError naming the file.
    """
    names = list(record["coordinate_names"])
    needed = ["parameter", "mesh_frequency", "stable", "residual_norm", "arclength"]
    needed += [f"c_{nm}_{part}" for nm in names for part in
               ["0", *(f"{ab}{r}" for r in range(1, int(record["harmonics"]) + 1) for ab in "ab")]]
    return read_checked_csv(csv_path, record, needed)
