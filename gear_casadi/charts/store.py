"""The storage of a chart: each curve written as soon as it is finished (CSV + JSON, atomic), and read back.

``curve_<k>.csv`` and ``curve_<k>.json`` per curve, listed with their sizes and SHA-256 in the
manifest ``chart.json`` (:class:`ChartWriter`); :func:`load_chart` reads the intact curves of
a directory (every JSON file through :func:`gear_casadi.storage.read_manifest`).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import ParameterError
from ..interrupt import deferred
from ..periodic.codim2 import Codim2Point, SpecialPointCurve
from ..storage import (DamagedFileError, atomic_write_bytes, atomic_write_json, file_digest, jsonable, read_manifest,
                       report_damage, versions)

__all__ = ["CHART_FORMAT", "ChartWriter", "curve_from_record", "curve_record", "load_chart", "resumable"]

CHART_FORMAT = "gear_casadi.chart/1"


def curve_record(curve: SpecialPointCurve) -> dict:
    """Everything of a curve as JSON-ready data (:func:`curve_from_record` reads it back)."""
    d = curve.to_dict(coefficients=True)
    d["codim2_points"] = [{**q.to_dict(curve.parameter), "coefficients": np.asarray(q.coefficients).tolist()}
                          for q in curve.codim2]
    if curve.multipliers is not None:
        m = np.asarray(curve.multipliers, dtype=complex)
        d["multipliers"] = [[[float(z.real), float(z.imag)] for z in row] for row in m]
    return d


def _complex_rows(x):
    return np.array([[complex(a, b) for a, b in row] for row in x], dtype=complex)


def curve_from_record(d: Mapping[str, Any]) -> SpecialPointCurve:
    """The :class:`SpecialPointCurve` of a :func:`curve_record` (ParameterError when it is incomplete)."""
    try:
        pts = []
        for q in d["codim2_points"]:
            mult = None if "multipliers" not in q else np.array([complex(a, b) for a, b in q["multipliers"]])
            pts.append(Codim2Point(kind=q["type"], mesh_frequency=float(q["mesh_frequency"]),
                                   value=float(q["parameter"]), index=int(q["index"]),
                                   coefficients=np.array(q["coefficients"], dtype=float), multipliers=mult,
                                   check=q.get("check"), detail=dict(q.get("detail", {}))))
        return SpecialPointCurve(
            kind=d["type"], parameter=d["parameter"], mesh_frequency=np.array(d["mesh_frequency"], dtype=float),
            values=np.array(d["values"], dtype=float), period_multiple=int(d["period_multiple"]),
            harmonics=int(d["harmonics"]), coefficients=np.array(d["coefficients"], dtype=float),
            multipliers=None if "multipliers" not in d else _complex_rows(d["multipliers"]),
            beta_T=None if "beta_T" not in d else np.array(d["beta_T"], dtype=float), codim2=tuple(pts),
            checks=tuple(d.get("checks", ())), criticality=tuple(d.get("criticality", ())),
            seed=(float(d["seed"]["mesh_frequency"]), float(d["seed"]["parameter"])), success=bool(d["success"]),
            message=str(d["message"]), end=str(d["end"]), elapsed=float(d.get("elapsed", 0.0)),
            gaps=tuple((int(i), float(h)) for i, h in d.get("gaps", ())),
            contact_loss=None if "contact_loss" not in d else np.array(d["contact_loss"], dtype=bool))
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(f"not a curve record: {exc}") from None


def _curve_csv(curve: SpecialPointCurve) -> bytes:
    buf = io.StringIO()
    wr = csv.writer(buf, lineterminator="\n")
    head = ["point", "mesh_frequency", curve.parameter, "max_multiplier", "contact_loss"]
    if curve.beta_T is not None:
        head.append("beta_T")
    wr.writerow(head)
    mm = (np.max(np.abs(curve.multipliers), axis=1) if curve.multipliers is not None
          else np.full(len(curve), np.nan))
    loss = curve.contact_loss if curve.contact_loss is not None else np.zeros(len(curve), dtype=bool)
    for i in range(len(curve)):
        row = [i, repr(float(curve.mesh_frequency[i])), repr(float(curve.values[i])), repr(float(mm[i])),
               int(bool(loss[i]))]
        if curve.beta_T is not None:
            row.append(repr(float(curve.beta_T[i])))
        wr.writerow(row)
    return buf.getvalue().encode()


class ChartWriter:
    """Writes the curves of a chart to a directory, each as soon as it is finished.

    Curve k goes to ``curve_<k>.csv`` (Lambda, p, largest multiplier, contact, per point) and
    ``curve_<k>.json`` (:func:`curve_record`), then the manifest ``chart.json`` is rewritten
    with both files' sizes and SHA-256 -- every file atomically (:mod:`gear_casadi.storage`),
    and a Ctrl-C between a curve's files and the manifest is held until all are written.
    ``records`` may start from the good records of an earlier run (resume).
    """

    def __init__(self, directory, *, metadata: Mapping[str, Any] | None = None,
                 records: Mapping[int, dict] | None = None):
        self.directory = Path(directory)
        self.metadata = dict(metadata or {})
        self.records: dict[int, dict] = dict(records or {})

    @property
    def manifest(self):
        return self.directory / "chart.json"

    def _write_manifest(self, complete: bool) -> dict:
        meta = {"format": CHART_FORMAT, "complete": complete,
                "curves": [self.records[k] for k in sorted(self.records)], "versions": versions()}
        meta.update({k: v for k, v in self.metadata.items() if k not in ("format", "complete", "curves")})
        return atomic_write_json(self.manifest, jsonable(meta))

    def add(self, k: int, curve: SpecialPointCurve, extra: Mapping[str, Any] | None = None):
        csv_bytes = _curve_csv(curve)
        with deferred():
            self.directory.mkdir(parents=True, exist_ok=True)
            csv_path = self.directory / f"curve_{k}.csv"
            json_path = self.directory / f"curve_{k}.json"
            dc = atomic_write_bytes(csv_path, csv_bytes)
            dj = atomic_write_json(json_path, jsonable(curve_record(curve)), indent=None)
            rec = {"index": int(k), "type": curve.kind, "period_multiple": curve.period_multiple,
                   "seed": {"mesh_frequency": curve.seed[0], "parameter": curve.seed[1]},
                   "csv": {"file": csv_path.name, **dc}, "json": {"file": json_path.name, **dj},
                   "points": len(curve), "end": curve.end, "success": curve.success}
            if extra:
                rec.update(extra)
            self.records[int(k)] = rec
            self._write_manifest(False)
        return csv_path

    def finish(self, **metadata) -> dict:
        self.directory.mkdir(parents=True, exist_ok=True)
        self.metadata.update(metadata)
        return self._write_manifest(True)


def load_chart(directory, *, report=None) -> tuple[dict | None, dict[int, SpecialPointCurve], dict[int, dict]]:
    """Read a chart directory: ``(manifest, {k: curve}, {k: record})`` of every curve whose files are intact.

    A curve whose CSV or JSON is missing or does not match the manifest's size and SHA-256 is
    left out (and reported through ``report(text)``, by default one warning line on stderr);
    a missing or unreadable manifest gives ``(None, {}, {})``.
    """
    report = report or report_damage
    d = Path(directory)
    path = d / "chart.json"
    if not path.exists():
        return None, {}, {}
    try:
        manifest = read_manifest(path, what="chart manifest")
        if manifest.get("format") != CHART_FORMAT:
            raise DamagedFileError(path, f"format {manifest.get('format')!r}")
    except DamagedFileError as exc:
        report(f"{path} is damaged ({exc.reason}); starting afresh")
        return None, {}, {}
    curves, records = {}, {}
    for rec in manifest.get("curves", []):
        try:
            k = int(rec["index"])
            f = d / rec["csv"]["file"]
            dig = file_digest(f)
            if dig["sha256"] != rec["csv"]["sha256"] or dig["bytes"] != rec["csv"]["bytes"]:
                raise ValueError(f"{f} has {dig['bytes']} bytes and another SHA-256 than the manifest says")
            curves[k] = curve_from_record(read_manifest(d / rec["json"]["file"], expected=rec["json"],
                                                        what="curve record"))
            records[k] = rec
        except (OSError, KeyError, TypeError, ValueError, ParameterError, DamagedFileError) as exc:
            report(f"curve {rec.get('index', '?')} in {d} is damaged ({exc}); it is computed again")
    return manifest, curves, records


def resumable(curve: SpecialPointCurve, seed) -> bool:
    """Whether a stored ``curve`` may stand for the curve of ``seed`` on resume (None: a seed not known).

    It must have been started from a special point of the seed's kind at the seed's mesh
    frequency (to 1e-6 relative).
    """
    if seed is None:
        return True
    return not (curve.kind != seed.kind
                or abs(curve.seed[0] - seed.mesh_frequency) > 1e-6 * max(1, abs(curve.seed[0])))
