"""Validation helpers shared by every model form: each failure names the file, the dotted field and
what was expected (:class:`~gear_casadi.errors.ModelFileError`)."""

from __future__ import annotations

import difflib
import unicodedata
import math
import re
from fractions import Fraction
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from ..errors import ModelFileError


class Key(NamedTuple):
    """One key of a model-file table: whether it is required, and what it means (quoted in messages)."""

    required: bool
    meaning: str  # quoted in messages, so a user sees what the key is for and its unit


#: Harmonics per list (stiffness, error, force, torque): a measured mesh stiffness needs tens;
#: every harmonic is a term of every equation, so thousands would make graphs of gigabytes.
MAX_HARMONICS = 100

#: The largest numerator or denominator of a tooth ratio: n = Z2/Z3 sets the common excitation
#: period (its denominator, in mesh periods); larger terms make every harmonic-balance system
#: needlessly long.  A topology train is not refused for it: its meshes are grouped onto base
#: frequencies whose groups each have a common period up to this (gear_casadi.model.excitation).
MAX_RATIO_TERM = 64


# ---------------------------------------------------------------------------
# Validation helpers: every failure names file, field and expectation.
# ---------------------------------------------------------------------------

def is_number(x: Any, *, numpy_scalars: bool = False) -> bool:
    """Whether x is a number: an int or a float, not a bool (and numpy integers and floats with ``numpy_scalars``)."""
    # bool is an int subclass, but `true` for a stiffness is a mistake, not 1.
    return (isinstance(x, (int, float)) and not isinstance(x, bool)) or (
        numpy_scalars and isinstance(x, (np.integer, np.floating)))


def _is_finite_number(x: Any) -> bool:
    if not is_number(x):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:  # TOML integers have no size limit in tomllib
        return False


def show(x: Any) -> str:
    """``repr(x)`` cut to 80 characters, for an error message."""
    text = repr(x)
    return text if len(text) <= 80 else text[:77] + "..."


def did_you_mean(word: str, options) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``options`` to ``word``, or an empty string."""
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.75)
    return f" (did you mean {close[0]!r}?)" if close else ""


def plain(value: Any) -> Any:
    """numpy values and Fractions as the plain TOML-like types the validator reads.

    Unlike :func:`gear_casadi.storage.jsonable` it keeps NaN and infinities (so that the validator
    refuses them as not finite, naming the field) and the mapping keys as they are.
    """
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Fraction):
        return int(value) if value.denominator == 1 else f"{value.numerator}/{value.denominator}"
    if isinstance(value, (list, tuple)):
        return [plain(x) for x in value]
    if isinstance(value, Mapping):
        return {k: plain(x) for k, x in value.items()}
    return value


#: what :meth:`Validator._value` returns for a key that is not in its table
_ABSENT = object()

_RATIO_RE = re.compile(r"\s*([0-9]+)\s*(?:/\s*([0-9]+)\s*)?")


class Validator:
    """Reads one model document: every failure names the file, the dotted field and what was expected."""

    def __init__(self, source: str | None):
        self.source = source
        self._schema: dict[str, dict[str, Key]] = {}

    def fail(self, fieldname: str | None, message: str):
        raise ModelFileError(self.source, fieldname, message)

    def _meaning(self, fieldname: str) -> str:
        table, key = fieldname.split(".", 1)
        entry = self._schema.get(table, {}).get(key)
        return f" ({entry.meaning})" if entry else ""

    def check_tables(self, doc: Mapping[str, Any], schema: dict[str, dict[str, Key]]):
        self._schema = schema
        tables = ", ".join(f"[{t}]" for t in schema)
        for table, body in doc.items():
            if table not in schema:
                what = "table" if isinstance(body, Mapping) else "top-level key"
                hint = did_you_mean(str(table), schema)
                self.fail(str(table), f"unknown {what}{hint}; expected only the tables {tables}")
        for table, keys in schema.items():
            if table not in doc:
                self.fail(table, f"missing table; expected [{table}] with the keys {', '.join(keys)}")
            body = doc[table]
            if not isinstance(body, Mapping):
                self.fail(table, f"expected a table [{table}], got {show(body)}")
            for key in body:
                if key not in keys:
                    hint = did_you_mean(str(key), keys)
                    self.fail(f"{table}.{key}", f"unknown key{hint}; expected one of {', '.join(keys)}")
            for key, spec in keys.items():
                if spec.required and key not in body:
                    self.fail(f"{table}.{key}", f"missing required key; expected {spec.meaning}")

    @staticmethod
    def _key(fieldname: str) -> str:
        return fieldname.split(".", 1)[1]

    def _missing(self, fieldname: str):
        entry = self._schema.get(fieldname.split(".", 1)[0], {}).get(self._key(fieldname))
        self.fail(fieldname, "missing required key; expected " + (entry.meaning if entry else "a value for it"))

    def _value(self, table, fieldname, required):
        """The value of the field's key in ``table``; :data:`_ABSENT` when it is not there (a missing
        required key fails)."""
        key = self._key(fieldname)
        if key not in table:
            if required:
                self._missing(fieldname)
            return _ABSENT
        return table[key]

    def string(self, table, fieldname, required=True):
        val = self._value(table, fieldname, required)
        if val is _ABSENT:
            return None
        if not isinstance(val, str) or (required and not val.strip()):
            kind = "a non-empty string" if required else "a string"
            self.fail(fieldname, f"expected {kind}{self._meaning(fieldname)}, got {show(val)}")
        # Names are printed to terminals and written into file headers: a newline or an ANSI
        # escape in one would forge output.  Free text (a description) may span lines.
        allowed = "\n\t" if not required else ""
        bad = [c for c in val if unicodedata.category(c)[0] == "C" and c not in allowed]
        if bad:
            self.fail(fieldname, f"expected printable text{self._meaning(fieldname)}, got {show(val)} with the "
                                 f"control character {bad[0]!r}")
        return val

    def choice(self, table, fieldname, options, default):
        key = self._key(fieldname)
        if key not in table:
            return default
        val = table[key]
        if not isinstance(val, str) or val not in options:
            self.fail(fieldname, f"expected one of {', '.join(repr(o) for o in options)}, got {show(val)}")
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
        if not is_number(x):
            return f"is {show(x)}, not a number"
        if not _is_finite_number(x):
            return f"is {show(x)}, not finite"
        if positive and not x > 0:
            return f"is {show(x)}, not positive"
        if nonnegative and not x >= 0:
            return f"is {show(x)}, negative"
        return None

    def number(self, table, fieldname, *, positive=False, nonnegative=False, required=True):
        val = self._value(table, fieldname, required)
        if val is _ABSENT:
            return None
        if self._problem(val, positive, nonnegative) is not None:
            what = self._what(positive, nonnegative)
            self.fail(fieldname, f"expected a {what}{self._meaning(fieldname)}, got {show(val)}")
        return float(val)

    def vector(self, table, fieldname, length, *, positive=False, nonnegative=False):
        val = table[self._key(fieldname)]
        what = f"a list of {length} {self._what(positive, nonnegative)}s{self._meaning(fieldname)}"
        if not isinstance(val, list):
            self.fail(fieldname, f"expected {what}, got {show(val)}")
        if len(val) != length:
            entries = "entry" if len(val) == 1 else "entries"
            self.fail(fieldname, f"expected {what}, got {len(val)} {entries}: {show(val)}")
        for i, x in enumerate(val):
            problem = self._problem(x, positive, nonnegative)
            if problem:
                self.fail(fieldname, f"expected {what}, got {show(val)}: entry [{i}] {problem}")
        return np.array(val, dtype=float)

    def matrix(self, table, fieldname, *, positive=False, nonnegative=False, scalar_ok=False):
        val = table[self._key(fieldname)]
        what = f"a 2x2 list of {self._what(positive, nonnegative)}s [[a11, a12], [a21, a22]]"
        if scalar_ok:
            what += " or one number for all four"
        what += self._meaning(fieldname)
        if (not isinstance(val, list) or len(val) != 2
                or not all(isinstance(row, list) and len(row) == 2 for row in val)):
            self.fail(fieldname, f"expected {what}, got {show(val)}")
        for i, row in enumerate(val):
            for j, x in enumerate(row):
                problem = self._problem(x, positive, nonnegative)
                if problem:
                    self.fail(fieldname, f"expected {what}, got {show(val)}: entry [{i}][{j}] {problem}")
        return np.array(val, dtype=float)

    def ratio(self, table, fieldname) -> Fraction:
        val = table[self._key(fieldname)]
        what = 'a positive integer or a string "p/q" of positive integers such as "3/2"' + self._meaning(fieldname)
        r = None
        if is_number(val):
            if isinstance(val, float) and math.isfinite(val) and not val.is_integer():
                self.fail(fieldname, f"expected {what}, got {show(val)}; write a non-integer ratio as a string")
            if _is_finite_number(val) and float(val).is_integer():
                r = Fraction(int(val))
        elif isinstance(val, str):
            m = _RATIO_RE.fullmatch(val)
            if m and not (m.group(2) is not None and int(m.group(2)) == 0):
                r = Fraction(int(m.group(1)), int(m.group(2) or 1))
        if r is None or r <= 0:
            self.fail(fieldname, f"expected {what}, got {show(val)}")
        if r.numerator > MAX_RATIO_TERM or r.denominator > MAX_RATIO_TERM:
            self.fail(
                fieldname,
                f"expected {what} with terms up to {MAX_RATIO_TERM} in lowest terms (the common "
                f"excitation period is the denominator, in mesh periods), got {show(val)}",
            )
        return r

    def _pairs(self, fieldname, pairs, what, val, where: str) -> None:
        """Check a list of [cos, sin] pairs; ``where`` prefixes entry indices in messages."""
        if not isinstance(pairs, list):
            self.fail(fieldname, f"expected {what}, got {show(val)}: entry {where or '[]'} is not a list")
        if len(pairs) > MAX_HARMONICS:
            self.fail(fieldname, f"expected {what} with at most {MAX_HARMONICS} harmonics (each is a term of every "
                                 f"equation), got {len(pairs)}")
        for h, p in enumerate(pairs):
            if not (isinstance(p, list) and len(p) == 2):
                self.fail(fieldname, f"expected {what}, got {show(val)}: entry {where}[{h}] is "
                                     f"{show(p)}, not a [cos, sin] pair")
            for c, x in enumerate(p):
                problem = self._problem(x, False, False)
                if problem:
                    self.fail(fieldname, f"expected {what}, got {show(val)}: entry {where}[{h}][{c}] {problem}")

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
        val = self._value(table, fieldname, required)
        if val is _ABSENT:
            return np.zeros((2, 0, 2))
        what = ("two lists (mesh 1, mesh 2) of [cos, sin] pairs of finite numbers, "
                f"e.g. [[[0.3, 0.0]], [[0.3, 0.0]]]{self._meaning(fieldname)}")
        if not isinstance(val, list) or len(val) != 2:
            self.fail(fieldname, f"expected {what}, got {show(val)}")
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
        for i in range(2):
            check_stiffness_positive(self, fieldname, kappa[i], f"kappa_{i + 1}")
        return kappa


def stiffness_minimum(kappa: np.ndarray) -> tuple[float, bool]:
    """A certain verdict on min over t of kappa(t) = 1 + sum_h [c_h cos(h t) + s_h sin(h t)].

    Returns ``(value, proven)``: ``proven`` is True when kappa > 0 is proved, False when a
    sample at ``value`` <= 0 (or too close to 0 to tell) disproves it.  The proof is
    sum_h |A_h| < 1, or a sampled minimum less the largest change between samples
    (|kappa'| <= sum_h h |A_h|, times half the spacing) that stays > 0; the sampling is
    refined until one of the two holds.
    """
    kappa = np.asarray(kappa, dtype=float).reshape(-1, 2)
    if not len(kappa):
        return 1.0, True
    amp = np.hypot(kappa[:, 0], kappa[:, 1])
    if amp.sum() < 1.0:
        return float(1.0 - amp.sum()), True
    h = np.arange(1, len(kappa) + 1)
    slope = float((h * amp).sum())
    n = 64 * len(kappa)
    while True:
        theta = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        curve = 1.0 + kappa[:, 0] @ np.cos(np.outer(h, theta)) + kappa[:, 1] @ np.sin(np.outer(h, theta))
        lowest = float(curve.min())
        if not lowest > 0:
            return lowest, False
        if lowest - slope * np.pi / n > 0:
            return lowest, True
        if n >= 2**20:
            return lowest, False
        n *= 4


def check_stiffness_positive(v: "Validator", fieldname: str, kappa: np.ndarray, label: str = "kappa") -> None:
    """Fail unless the stiffness variation ``kappa`` ((K, 2) [cos, sin]) provably keeps kappa(t) > 0."""
    lowest, proven = stiffness_minimum(kappa)
    if proven:
        return
    shown = show(np.asarray(kappa).tolist())
    if lowest > 0:
        v.fail(fieldname, f"expected harmonics that keep the mesh stiffness {label}(t) = 1 + sum(...) positive, got "
                          f"{shown}: its minimum {lowest:.3g} is too close to 0 to be told from it")
    v.fail(fieldname, f"expected harmonics that keep the mesh stiffness {label}(t) = 1 + sum(...) positive, got "
                      f"{shown}: {label} falls to {lowest:.4g}")


#: Dimensionless coefficients are O(1) for a well-scaled model; past this bound the solvers'
#: tolerances and residual scalings lose their meaning (and sums overflow soon after).
MAX_COEFFICIENT = 1e12
#: Natural frequencies in units of omega_c must lie within this factor of 1 either way.
MAX_FREQUENCY_SPREAD = 1e6


def check_reduced(v: "Validator", params, sources: Mapping[str, Sequence[str]], static_force=None,
                  force_scale=None) -> None:
    """Fail unless a reduction gave finite, bounded coefficients and a positive-definite stiffness.

    Takes the validator, the general dimensionless parameters, ``sources`` (coefficient name
    -> the fields it is made of, named in the message; the first is the error's field) and
    optionally the static element forces and the element force scales k_e s_e (N per unit
    dimensionless deflection, computed under ``np.errstate``: an overflow is an inf here, not
    a warning).  Raises ModelFileError naming those fields.
    """
    def fail(name, what):
        fields = list(sources.get(name, ())) or [None]
        made = f" (made of {', '.join(f for f in fields if f)})" if fields[0] else ""
        v.fail(fields[0], f"the reduction gives {what} dimensionless {name.replace('_', ' ')}{made}; expected finite "
                          f"coefficients of at most {MAX_COEFFICIENT:g}: check these values and the scales b_c, omega_c")

    for name in ("stiffness_matrix", "damping_matrix", "force", "backlash", "stiffness_harmonics", "force_harmonics",
                 "transmission_error_harmonics", "element_damping"):
        value = np.asarray(getattr(params, name), dtype=float)
        if not np.all(np.isfinite(value)):
            fail(name, "non-finite")
        if value.size and float(np.max(np.abs(value))) > MAX_COEFFICIENT:
            fail(name, f"{float(np.max(np.abs(value))):.3g} in")
    eig = np.linalg.eigvals(params.linear_stiffness)
    if not (np.all(np.isfinite(eig)) and np.all(np.abs(np.imag(eig)) <= 1e-9 * np.abs(eig)) and np.all(np.real(eig) > 0)):
        fields = list(sources.get("stiffness_matrix", ()))
        v.fail(fields[0] if fields else None, f"the reduced stiffness matrix has eigenvalues {show(np.round(eig, 6).tolist())}; "
                                              "expected a positive-definite stiffness (a static equilibrium)")
    wn = np.sqrt(np.real(eig))
    if float(wn.min()) < 1.0 / MAX_FREQUENCY_SPREAD or float(wn.max()) > MAX_FREQUENCY_SPREAD:
        v.fail("scales.frequency", f"the natural frequencies are {show(np.sort(wn).tolist())} times omega_c; expected "
                                   f"them within a factor {MAX_FREQUENCY_SPREAD:g} of 1: choose omega_c near them")
    if static_force is not None and not np.all(np.isfinite(static_force)):
        fields = list(sources.get("force", ()))
        v.fail(fields[0] if fields else None, "the static mesh forces are not finite; expected finite torques and "
                                              "stiffnesses")
    if force_scale is not None and not np.all(np.isfinite(force_scale)):
        v.fail("scales.length", "the mesh stiffness times b_c (the force per unit dimensionless deflection) is not "
                                "finite; expected a characteristic length near the backlash (metres, e.g. 30e-6)")
