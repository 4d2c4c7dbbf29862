"""Validation helpers shared by every model form: each failure names the file, the dotted field and
what was expected (:class:`~gear_casadi.errors.ModelFileError`)."""

from __future__ import annotations

import difflib
import math
import re
from fractions import Fraction
from typing import Any, Mapping, NamedTuple

import numpy as np

from ..errors import ModelFileError


class _Key(NamedTuple):
    required: bool
    meaning: str  # quoted in messages, so a user sees what the key is for and its unit


# n = Z2/Z3 sets the common excitation period (its denominator, in mesh
# periods); larger terms make every harmonic-balance system needlessly long.
_MAX_RATIO_TERM = 64


# ---------------------------------------------------------------------------
# Validation helpers: every failure names file, field and expectation.
# ---------------------------------------------------------------------------

def _is_number(x: Any) -> bool:
    # bool is an int subclass, but `true` for a stiffness is a mistake, not 1.
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _is_finite_number(x: Any) -> bool:
    if not _is_number(x):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:  # TOML integers have no size limit in tomllib
        return False


def _show(x: Any) -> str:
    text = repr(x)
    return text if len(text) <= 80 else text[:77] + "..."


def _did_you_mean(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.75)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _plain(value: Any) -> Any:
    """numpy values and Fractions as the plain TOML-like types the validator reads."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Fraction):
        return int(value) if value.denominator == 1 else f"{value.numerator}/{value.denominator}"
    if isinstance(value, (list, tuple)):
        return [_plain(x) for x in value]
    if isinstance(value, Mapping):
        return {k: _plain(x) for k, x in value.items()}
    return value


_RATIO_RE = re.compile(r"\s*([0-9]+)\s*(?:/\s*([0-9]+)\s*)?")


class _Validator:
    def __init__(self, source: str | None):
        self.source = source
        self._schema: dict[str, dict[str, _Key]] = {}

    def fail(self, fieldname: str | None, message: str):
        raise ModelFileError(self.source, fieldname, message)

    def _meaning(self, fieldname: str) -> str:
        table, key = fieldname.split(".", 1)
        entry = self._schema.get(table, {}).get(key)
        return f" ({entry.meaning})" if entry else ""

    def check_tables(self, doc: Mapping[str, Any], schema: dict[str, dict[str, _Key]]):
        self._schema = schema
        tables = ", ".join(f"[{t}]" for t in schema)
        for table, body in doc.items():
            if table not in schema:
                what = "table" if isinstance(body, Mapping) else "top-level key"
                hint = _did_you_mean(str(table), schema)
                self.fail(str(table), f"unknown {what}{hint}; expected only the tables {tables}")
        for table, keys in schema.items():
            if table not in doc:
                self.fail(table, f"missing table; expected [{table}] with the keys {', '.join(keys)}")
            body = doc[table]
            if not isinstance(body, Mapping):
                self.fail(table, f"expected a table [{table}], got {_show(body)}")
            for key in body:
                if key not in keys:
                    hint = _did_you_mean(str(key), keys)
                    self.fail(f"{table}.{key}", f"unknown key{hint}; expected one of {', '.join(keys)}")
            for key, spec in keys.items():
                if spec.required and key not in body:
                    self.fail(f"{table}.{key}", f"missing required key; expected {spec.meaning}")

    @staticmethod
    def _key(fieldname: str) -> str:
        return fieldname.split(".", 1)[1]

    def _missing(self, fieldname: str):
        entry = self._schema.get(fieldname.split(".", 1)[0], {}).get(self._key(fieldname))
        self.fail(fieldname, "missing required key" + (f"; expected {entry.meaning}" if entry else ""))

    def string(self, table, fieldname, required=True):
        key = self._key(fieldname)
        if key not in table:
            if required:
                self._missing(fieldname)
            return None
        val = table[key]
        if not isinstance(val, str) or (required and not val.strip()):
            kind = "a non-empty string" if required else "a string"
            self.fail(fieldname, f"expected {kind}{self._meaning(fieldname)}, got {_show(val)}")
        return val

    def choice(self, table, fieldname, options, default):
        key = self._key(fieldname)
        if key not in table:
            return default
        val = table[key]
        if not isinstance(val, str) or val not in options:
            self.fail(fieldname, f"expected one of {', '.join(repr(o) for o in options)}, got {_show(val)}")
        return val

    @staticmethod
    def _what(positive, nonnegative):
        if positive:
            return "positive finite number"
        if nonnegative:
            return "non-negative finite number"
        return "finite number"

    @staticmethod
    def _problem(x, positive, nonnegative) -> str | None:
        """Why x is not acceptable, or None if it is."""
        if not _is_number(x):
            return f"is {_show(x)}, not a number"
        if not _is_finite_number(x):
            return f"is {_show(x)}, not finite"
        if positive and not x > 0:
            return f"is {_show(x)}, not positive"
        if nonnegative and not x >= 0:
            return f"is {_show(x)}, negative"
        return None

    def number(self, table, fieldname, *, positive=False, nonnegative=False, required=True):
        key = self._key(fieldname)
        if key not in table:
            if required:
                self._missing(fieldname)
            return None
        val = table[key]
        if self._problem(val, positive, nonnegative) is not None:
            what = self._what(positive, nonnegative)
            self.fail(fieldname, f"expected a {what}{self._meaning(fieldname)}, got {_show(val)}")
        return float(val)

    def vector(self, table, fieldname, length, *, positive=False, nonnegative=False):
        val = table[self._key(fieldname)]
        what = f"a list of {length} {self._what(positive, nonnegative)}s{self._meaning(fieldname)}"
        if not isinstance(val, list):
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        if len(val) != length:
            entries = "entry" if len(val) == 1 else "entries"
            self.fail(fieldname, f"expected {what}, got {len(val)} {entries}: {_show(val)}")
        for i, x in enumerate(val):
            problem = self._problem(x, positive, nonnegative)
            if problem:
                self.fail(fieldname, f"expected {what}, got {_show(val)}: entry [{i}] {problem}")
        return np.array(val, dtype=float)

    def matrix(self, table, fieldname, *, positive=False, nonnegative=False, scalar_ok=False):
        val = table[self._key(fieldname)]
        what = f"a 2x2 list of {self._what(positive, nonnegative)}s [[a11, a12], [a21, a22]]"
        if scalar_ok:
            what += " or one number for all four"
        what += self._meaning(fieldname)
        if (not isinstance(val, list) or len(val) != 2
                or not all(isinstance(row, list) and len(row) == 2 for row in val)):
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        for i, row in enumerate(val):
            for j, x in enumerate(row):
                problem = self._problem(x, positive, nonnegative)
                if problem:
                    self.fail(fieldname, f"expected {what}, got {_show(val)}: entry [{i}][{j}] {problem}")
        return np.array(val, dtype=float)

    def ratio(self, table, fieldname) -> Fraction:
        val = table[self._key(fieldname)]
        what = 'a positive integer or a string "p/q" of positive integers such as "3/2"' + self._meaning(fieldname)
        r = None
        if _is_number(val):
            if isinstance(val, float) and math.isfinite(val) and not val.is_integer():
                self.fail(fieldname, f"expected {what}, got {_show(val)}; write a non-integer ratio as a string")
            if _is_finite_number(val) and float(val).is_integer():
                r = Fraction(int(val))
        elif isinstance(val, str):
            m = _RATIO_RE.fullmatch(val)
            if m and not (m.group(2) is not None and int(m.group(2)) == 0):
                r = Fraction(int(m.group(1)), int(m.group(2) or 1))
        if r is None or r <= 0:
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        if r.numerator > _MAX_RATIO_TERM or r.denominator > _MAX_RATIO_TERM:
            self.fail(
                fieldname,
                f"expected {what} with terms up to {_MAX_RATIO_TERM} in lowest terms (the common "
                f"excitation period is the denominator, in mesh periods), got {_show(val)}",
            )
        return r

    def _pairs(self, fieldname, pairs, what, val, where: str) -> None:
        """Check a list of [cos, sin] pairs; ``where`` prefixes entry indices in messages."""
        if not isinstance(pairs, list):
            self.fail(fieldname, f"expected {what}, got {_show(val)}: entry {where or '[]'} is not a list")
        for h, p in enumerate(pairs):
            if not (isinstance(p, list) and len(p) == 2):
                self.fail(fieldname, f"expected {what}, got {_show(val)}: entry {where}[{h}] is "
                                     f"{_show(p)}, not a [cos, sin] pair")
            for c, x in enumerate(p):
                problem = self._problem(x, False, False)
                if problem:
                    self.fail(fieldname, f"expected {what}, got {_show(val)}: entry {where}[{h}][{c}] {problem}")

    def harmonics_list(self, table, fieldname) -> np.ndarray:
        """``[[cos, sin], ...]`` for l = 1..L; missing means none."""
        key = self._key(fieldname)
        if key not in table:
            return np.zeros((0, 2))
        val = table[key]
        what = f"a list of [cos, sin] pairs of finite numbers, one per harmonic{self._meaning(fieldname)}"
        self._pairs(fieldname, val, what, val, "")
        return np.array(val, dtype=float).reshape(len(val), 2)

    def harmonics_per_mesh(self, table, fieldname, required=True) -> np.ndarray:
        """``[[[cos, sin], ...], [[cos, sin], ...]]`` per mesh; the shorter list is zero-padded."""
        key = self._key(fieldname)
        if key not in table:
            if required:
                self._missing(fieldname)
            return np.zeros((2, 0, 2))
        val = table[key]
        what = ("two lists (mesh 1, mesh 2) of [cos, sin] pairs of finite numbers, "
                f"e.g. [[[0.3, 0.0]], [[0.3, 0.0]]]{self._meaning(fieldname)}")
        if not isinstance(val, list) or len(val) != 2:
            self.fail(fieldname, f"expected {what}, got {_show(val)}")
        for i, mesh in enumerate(val):
            self._pairs(fieldname, mesh, what, val, f"[{i}]")
        k = max(len(val[0]), len(val[1]))
        out = np.zeros((2, k, 2))
        for i, mesh in enumerate(val):
            if mesh:
                out[i, : len(mesh)] = np.array(mesh, dtype=float)
        return out

    def stiffness_harmonics(self, table, fieldname) -> np.ndarray:
        """Like harmonics_per_mesh, and kappa_i(t) of Eq. (6a,b) must stay positive."""
        kappa = self.harmonics_per_mesh(table, fieldname)
        k = kappa.shape[1]
        if k:
            # 64 samples per period of the highest harmonic: the sampled minimum
            # exceeds the true one by at most |kappa''| dtheta^2 / 8, i.e. 0.12 % of
            # the sum of the harmonic amplitudes -- ample to tell a stiffness that
            # changes sign from one that does not.
            theta = np.linspace(0.0, 2.0 * np.pi, 64 * k, endpoint=False)
            h = np.arange(1, k + 1)[:, None] * theta[None, :]
            for i in range(2):
                curve = 1.0 + kappa[i, :, 0] @ np.cos(h) + kappa[i, :, 1] @ np.sin(h)
                lowest = float(curve.min())
                if not lowest > 0:
                    self.fail(
                        fieldname,
                        f"expected harmonics that keep the mesh stiffness kappa_{i + 1}(t) = 1 + sum(...) "
                        f"positive, got {_show(table[self._key(fieldname)])}: kappa_{i + 1} falls to {lowest:.4g}",
                    )
        return kappa
