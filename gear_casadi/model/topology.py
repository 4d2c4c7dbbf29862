"""Gear trains declared as a topology: reading and checking the tables of a model file.

A topology model file (docs/model.md, "Topology form") names its elements::

    [[shaft]]    a rigid body turning as one (inertia, torque, torque harmonics, fixed)
    [[gear]]     on a shaft (teeth, base radius, inertia)
    [[mesh]]     between two gears on different shafts, driver first (stiffness, damping,
                 backlash, stiffness and transmission-error harmonics, phase)
    [[coupling]] torsional flexibility between two shafts (stiffness, damping, clearance)
    [load]       balance = "shaft": that shaft's mean torque balances the train
    [scales]     length b_c, frequency omega_c

This module reads them, field by field, into records (:class:`ParsedTrain`): every key
known, every number in range, every name resolved, the teeth of a mesh in the ratio of its
base radii.  Each mesh and coupling carries its speed row (``sum teeth Omega = 0``) and its
deflection row (``sum radius theta``); :mod:`gear_casadi.model.kinematics` derives the
speeds, the coordinates and the equations from them.  [[planetary]] stages are read by
:mod:`gear_casadi.model.planetary`.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Mapping

import numpy as np

from .planetary import Stage, read_stages
from .validation import Validator, check_stiffness_positive, did_you_mean, show

__all__ = ["KEYS", "TOPOLOGY_TABLES", "ElementRecord", "GearRecord", "ParsedTrain", "ShaftRecord",
           "is_topology_document", "read_topology"]

#: The tables of the topology form; [[shaft]], [[gear]] and [[mesh]] are arrays of tables.
TOPOLOGY_TABLES = ("model", "shaft", "gear", "mesh", "coupling", "planetary", "load", "scales")
_ARRAYS = ("shaft", "gear", "mesh", "coupling", "planetary")

# The keys of each element, with their meaning (quoted in messages).
SHAFT_KEYS = {
    "name": "the shaft's name",
    "inertia": "inertia in kg m^2 besides its gears' own (default 0)",
    "torque": "mean torque in N m in the shaft's running direction (> 0 drives, < 0 loads; default 0)",
    "torque_harmonics": "alternating torque in N m, [cos, sin] pairs per harmonic of the reference mesh frequency",
    "fixed": "true if the shaft is held at rest (a housing, a brake); default false",
}
GEAR_KEYS = {
    "name": "the gear's name",
    "shaft": "the name of the shaft the gear sits on",
    "teeth": "number of teeth, a positive integer",
    "base_radius": "base-circle radius in m",
    "inertia": "polar inertia in kg m^2",
}
MESH_KEYS = {
    "name": "the mesh's name (its coordinate's name)",
    "gears": "the two gears in mesh, driver first",
    "mean_stiffness": "mean mesh stiffness in N/m",
    "damping": "mesh damping in N s/m (or damping_ratio)",
    "damping_ratio": "c / (2 sqrt(k m)) with m of the two gears' own inertias (or damping)",
    "half_backlash": "half the backlash in m (0 = none)",
    "stiffness_harmonics": "kappa(t) - 1, [cos, sin] pairs per harmonic of this mesh's frequency",
    "transmission_error_harmonics": "e(t) in m, [cos, sin] pairs per harmonic of this mesh's frequency",
    "phase": "delay of this mesh's stiffness and error, in its mesh periods",
}
COUPLING_KEYS = {
    "name": "the coupling's name (its coordinate's name)",
    "shafts": "the two coupled shafts",
    "stiffness": "torsional stiffness in N m/rad",
    "damping": "torsional damping in N m s/rad (default 0)",
    "half_backlash": "half the clearance in rad (spline play; default 0 = none)",
}
LOAD_KEYS = {"balance": "the shaft whose mean torque balances the train (optional)"}
SCALES_KEYS = {
    "length": "characteristic length b_c in m",
    "frequency": "characteristic frequency omega_c in rad/s (default sqrt(k_m / m_eq) of the reference mesh)",
}
_PLURAL = {"shaft": "shafts", "gear": "gears", "mesh": "meshes", "coupling": "couplings"}
KEYS = {"shaft": SHAFT_KEYS, "gear": GEAR_KEYS, "mesh": MESH_KEYS, "coupling": COUPLING_KEYS,
        "load": LOAD_KEYS, "scales": SCALES_KEYS}
REQUIRED = {"shaft": ("name",), "gear": ("name", "shaft", "teeth", "base_radius", "inertia"),
            "mesh": ("name", "gears", "mean_stiffness", "half_backlash"),
            "coupling": ("name", "shafts", "stiffness"), "scales": ("length",)}

# Teeth and base radii of a mesh must agree to this relative tolerance (r_a / r_b = Z_a / Z_b).
_RADIUS_RTOL = 1e-6


def is_topology_document(doc: Mapping[str, Any]) -> bool:
    """Whether a parsed model document is in the topology form (has [[shaft]], [[gear]] or [[mesh]])."""
    return any(k in doc for k in ("shaft", "gear", "mesh", "coupling", "planetary"))


@dataclass(frozen=True)
class ShaftRecord:
    """A [[shaft]] table as read: a rigid body, its inertia, torques and whether it is held."""

    name: str
    inertia: float
    torque: float
    torque_harmonics: np.ndarray
    fixed: bool
    field: str


@dataclass(frozen=True)
class GearRecord:
    """A [[gear]] table as read: the shaft it sits on, its teeth, base radius and inertia."""

    name: str
    shaft: str
    teeth: int
    base_radius: float
    inertia: float
    field: str


@dataclass(frozen=True)
class ElementRecord:
    """A mesh or a coupling as read, with its speed row (the deflection and kinematics it imposes)."""

    kind: str  # "mesh" or "coupling"
    name: str
    ends: tuple[str, str]  # gears (mesh) or shafts (coupling); for a planet mesh (sun or ring, planet)
    stiffness: float
    damping: float | None
    damping_ratio: float | None
    half_backlash: float
    stiffness_harmonics: np.ndarray
    error_harmonics: np.ndarray
    phase: float
    field: str
    # Kinematics, in counter-clockwise rotations of the bodies (shafts and planets): the
    # deflection is sigma * sum(radius * theta) and the speeds satisfy sum(teeth * Omega) = 0
    # (the two rows are proportional: one base pitch per mesh).  The mesh frequency is
    # driver_teeth |Omega_driver - Omega_frame| and sigma its sign (the driver loads the flank).
    row: tuple[tuple[str, float, Fraction], ...] = ()
    driver: str = ""
    frame: str | None = None
    driver_teeth: int = 0
    pair: tuple[tuple[str, float, float], ...] = ()  # (gear, inertia, base radius) x 2, for damping_ratio


@dataclass(frozen=True)
class ParsedTrain:
    """The tables of a topology document, read and checked field by field (before the kinematics)."""

    shafts: dict[str, ShaftRecord]  # by name, in file order
    gears: dict[str, GearRecord]  # by name, in file order
    elements: tuple[ElementRecord, ...]  # the [[mesh]] then the [[coupling]] tables, in file order
    stages: tuple[Stage, ...]  # the [[planetary]] stages
    balance: str | None  # [load] balance: the shaft whose mean torque balances the train
    length: float  # [scales] length, b_c in m
    frequency: float | None  # [scales] frequency, omega_c in rad/s (None: from the reference mesh)


class _Reader:
    """Field checks for arrays of tables; fields are named ``mesh.m1.gears`` (or ``mesh[2]``)."""

    def __init__(self, v: Validator):
        self.v = v

    def fail(self, field: str, message: str):
        self.v.fail(field, message)

    def entries(self, doc, table: str, *, required: bool):
        if table not in doc:
            if required:
                self.fail(table, f"missing; expected at least one [[{table}]] table with the keys "
                                 f"{', '.join(KEYS[table])}")
            return []
        val = doc[table]
        if isinstance(val, Mapping):
            self.fail(table, f"expected an array of tables [[{table}]] (double brackets), got a single [{table}] table")
        if not isinstance(val, list) or not all(isinstance(x, Mapping) for x in val):
            self.fail(table, f"expected an array of tables [[{table}]], got {show(val)}")
        if required and not val:
            self.fail(table, f"expected at least one [[{table}]] table")
        return val

    def named(self, table: str, body: Mapping, index: int, seen: dict[str, str]) -> tuple[str, str]:
        """The element's name and its field prefix, after checking its keys."""
        where = f"{table}[{index}]"
        name = body.get("name")
        if "name" not in body:
            self.fail(f"{where}.name", f"missing; expected a name ({KEYS[table]['name']}): every [[{table}]] has one")
        if not isinstance(name, str) or not name.strip():
            self.fail(f"{where}.name", f"expected a non-empty string, got {show(name)}")
        if name.strip() != name or any(c in name for c in "\n\r\t\x1b") or "." in name:
            self.fail(f"{where}.name", f"expected a name without dots, control characters or surrounding "
                                       f"blanks, got {name!r}")
        prefix = f"{table}.{name}"
        if name in seen:
            both = (f"two {_PLURAL[table]} are" if seen[name] == table else f"a {seen[name]} and a {table} are both")
            self.fail(f"{where}.name", f"{both} named {name!r}; expected names that are unique "
                                       + ("among the meshes and couplings (they name the coordinates)"
                                          if table in ("mesh", "coupling") else f"among the {_PLURAL[table]}"))
        seen[name] = table
        for key in body:
            if key not in KEYS[table]:
                hint = did_you_mean(str(key), KEYS[table])
                self.fail(f"{prefix}.{key}", f"unknown key{hint}; expected one of {', '.join(KEYS[table])}")
        for key in REQUIRED[table]:
            if key not in body:
                self.fail(f"{prefix}.{key}", f"missing required key; expected {KEYS[table][key]}")
        return name, prefix

    def number(self, body, field, key, table, *, default=None, positive=False, nonnegative=False):
        if key not in body:
            return default
        x = body[key]
        problem = Validator._problem(x, positive, nonnegative)
        if problem:
            what = Validator._what(positive, nonnegative)
            self.fail(f"{field}.{key}", f"expected a {what} ({KEYS[table][key]}), got {show(x)}")
        return float(x)

    def boolean(self, body, field, key, table, default=False) -> bool:
        if key not in body:
            return default
        x = body[key]
        if not isinstance(x, bool):
            self.fail(f"{field}.{key}", f"expected true or false ({KEYS[table][key]}), got {show(x)}")
        return x

    def pairs(self, body, field, key, table) -> np.ndarray:
        if key not in body:
            return np.zeros((0, 2))
        val = body[key]
        what = f"a list of [cos, sin] pairs of finite numbers ({KEYS[table][key]})"
        self.v._pairs(f"{field}.{key}", val, what, val, "")
        return np.array(val, dtype=float).reshape(len(val), 2)

    def names(self, body, field, key, table, known: Mapping[str, Any], what: str) -> tuple[str, str]:
        val = body[key]
        if not (isinstance(val, list) and len(val) == 2 and all(isinstance(x, str) for x in val)):
            self.fail(f"{field}.{key}", f"expected two {what} names [a, b] ({KEYS[table][key]}), got {show(val)}")
        for x in val:
            if x not in known:
                hint = did_you_mean(x, known)
                self.fail(f"{field}.{key}", f"unknown {what} {x!r}{hint}; expected one of the {what}s "
                                            f"{', '.join(known) or '(none declared)'}")
        return val[0], val[1]


def read_topology(doc: Mapping[str, Any], v: Validator) -> ParsedTrain:
    """Check every table of a topology document and read its shafts, gears, elements and stages.

    Raises ModelFileError (through ``v``) naming the file, the element and what is wrong.
    """
    r = _Reader(v)
    for table in doc:
        if table not in TOPOLOGY_TABLES:
            hint = did_you_mean(str(table), TOPOLOGY_TABLES)
            extra = ""
            if table in ("gears", "meshes", "dimensionless"):
                extra = "; the two-mesh forms ([gears], [meshes], [dimensionless]) cannot be mixed with [[shaft]]/[[gear]]/[[mesh]]"
            r.fail(str(table), f"unknown table{hint}{extra}; expected only the tables of a topology model, "
                               f"{', '.join(f'[[{t}]]' if t in _ARRAYS else f'[{t}]' for t in TOPOLOGY_TABLES)}")
    for table in ("load", "scales"):
        if table in doc:
            if not isinstance(doc[table], Mapping):
                r.fail(table, f"expected a table [{table}], got {show(doc[table])}")
            for key in doc[table]:
                if key not in KEYS[table]:
                    hint = did_you_mean(str(key), KEYS[table])
                    r.fail(f"{table}.{key}", f"unknown key{hint}; expected one of {', '.join(KEYS[table])}")
    if "scales" not in doc:
        r.fail("scales", "missing table; expected [scales] with length (b_c in m) and optionally frequency")
    shaft_names: dict[str, str] = {}
    gear_names: dict[str, str] = {}
    element_names: dict[str, str] = {}  # meshes and couplings name the coordinates: one namespace

    shafts: dict[str, ShaftRecord] = {}
    for i, body in enumerate(r.entries(doc, "shaft", required=True)):
        name, f = r.named("shaft", body, i, shaft_names)
        shafts[name] = ShaftRecord(
            name=name, inertia=r.number(body, f, "inertia", "shaft", default=0.0, nonnegative=True),
            torque=r.number(body, f, "torque", "shaft", default=0.0),
            torque_harmonics=r.pairs(body, f, "torque_harmonics", "shaft"),
            fixed=r.boolean(body, f, "fixed", "shaft"), field=f,
        )
    gears: dict[str, GearRecord] = {}
    for i, body in enumerate(r.entries(doc, "gear", required="planetary" not in doc)):
        name, f = r.named("gear", body, i, gear_names)
        shaft = body["shaft"]
        if not isinstance(shaft, str) or shaft not in shafts:
            hint = did_you_mean(str(shaft), shafts) if isinstance(shaft, str) else ""
            r.fail(f"{f}.shaft", f"unknown shaft {show(shaft)}{hint}; expected one of the shafts "
                                 f"{', '.join(shafts)} (the one the gear sits on)")
        teeth = body["teeth"]
        if isinstance(teeth, bool) or not isinstance(teeth, int) or teeth < 1:
            r.fail(f"{f}.teeth", f"expected a positive integer number of teeth, got {show(teeth)}")
        gears[name] = GearRecord(
            name=name, shaft=shaft, teeth=teeth,
            base_radius=r.number(body, f, "base_radius", "gear", positive=True),
            inertia=r.number(body, f, "inertia", "gear", nonnegative=True), field=f,
        )
    elements: list[ElementRecord] = []
    pairs_seen: dict[frozenset, str] = {}
    for i, body in enumerate(r.entries(doc, "mesh", required="planetary" not in doc)):
        name, f = r.named("mesh", body, i, element_names)
        a, b = r.names(body, f, "gears", "mesh", gears, "gear")
        if a == b:
            r.fail(f"{f}.gears", f"expected two different gears, got {a!r} twice")
        ga, gb = gears[a], gears[b]
        if ga.shaft == gb.shaft:
            r.fail(f"{f}.gears", f"gears {a!r} and {b!r} are both on shaft {ga.shaft!r}; a mesh joins gears "
                                 "on different shafts (expected gears on two different shafts)")
        key = frozenset((a, b))
        if key in pairs_seen:
            r.fail(f"{f}.gears", f"gears {a!r} and {b!r} already mesh in {pairs_seen[key]!r}; "
                                 "expected one mesh per pair of gears")
        pairs_seen[key] = name
        ratio_r, ratio_z = ga.base_radius / gb.base_radius, ga.teeth / gb.teeth
        if abs(ratio_r - ratio_z) > _RADIUS_RTOL * ratio_z:
            r.fail(f"{f}.gears", f"teeth and base radii disagree: {a!r} has {ga.teeth} teeth on r = "
                                 f"{ga.base_radius:g} m and {b!r} {gb.teeth} on r = {gb.base_radius:g} m, so "
                                 f"r_a/r_b = {ratio_r:.9g} but Z_a/Z_b = {ratio_z:.9g}; in mesh they must be equal "
                                 "(the same base pitch): expected teeth in the ratio of the base radii")
        props = _mesh_properties(r, body, f)
        elements.append(ElementRecord(
            kind="mesh", name=name, ends=(a, b), field=f, **props,
            # external mesh: the gears turn in opposite senses, Z_a Omega_a + Z_b Omega_b = 0
            row=((ga.shaft, ga.base_radius, Fraction(ga.teeth)), (gb.shaft, gb.base_radius, Fraction(gb.teeth))),
            driver=ga.shaft, driver_teeth=ga.teeth,
            pair=((a, ga.inertia, ga.base_radius), (b, gb.inertia, gb.base_radius)),
        ))
    for i, body in enumerate(r.entries(doc, "coupling", required=False)):
        name, f = r.named("coupling", body, i, element_names)
        a, b = r.names(body, f, "shafts", "coupling", shafts, "shaft")
        if a == b:
            r.fail(f"{f}.shafts", f"couples shaft {a!r} to itself; expected two different shafts")
        elements.append(ElementRecord(
            kind="coupling", name=name, ends=(a, b),
            stiffness=r.number(body, f, "stiffness", "coupling", positive=True),
            damping=r.number(body, f, "damping", "coupling", default=0.0, nonnegative=True), damping_ratio=None,
            half_backlash=r.number(body, f, "half_backlash", "coupling", default=0.0, nonnegative=True),
            stiffness_harmonics=np.zeros((0, 2)), error_harmonics=np.zeros((0, 2)), phase=0.0, field=f,
            row=((a, 1.0, Fraction(1)), (b, -1.0, Fraction(-1))), driver=a,
        ))
    stages = read_stages(doc, v, shafts, element_names, lambda body, f: _mesh_properties(r, body, f))
    if not any(e.kind == "mesh" for e in elements) and not stages:
        r.fail("mesh", "missing; expected at least one [[mesh]] or [[planetary]] stage (a train needs a mesh)")
    load = doc.get("load", {})
    balance = load.get("balance")
    if "balance" in load:
        if not isinstance(balance, str) or balance not in shafts:
            hint = did_you_mean(str(balance), shafts) if isinstance(balance, str) else ""
            r.fail("load.balance", f"unknown shaft {show(balance)}{hint}; expected one of {', '.join(shafts)}")
        if shafts[balance].fixed:
            r.fail("load.balance", f"shaft {balance!r} is fixed: it does not turn, so its torque does no work and "
                                   "cannot balance the train; expected a shaft that turns")
    scales = doc["scales"]
    if "length" not in scales:
        r.fail("scales.length", f"missing required key; expected {SCALES_KEYS['length']}")
    length = v.number(scales, "scales.length", positive=True)
    frequency = v.number(scales, "scales.frequency", positive=True, required=False)
    return ParsedTrain(shafts=shafts, gears=gears, elements=tuple(elements), stages=tuple(stages),
                       balance=balance, length=length, frequency=frequency)


def _mesh_properties(r: _Reader, body, f: str) -> dict[str, Any]:
    """The stiffness, damping, backlash, harmonics and phase of a mesh table (or a stage's sun_mesh)."""
    for key in ("mean_stiffness", "half_backlash"):
        if key not in body:
            r.fail(f"{f}.{key}", f"missing required key; expected {MESH_KEYS[key]}")
    has_c, has_z = "damping" in body, "damping_ratio" in body
    if has_c == has_z:
        r.fail(f"{f}.damping", "expected exactly one of damping (N s/m) and damping_ratio, got "
                               + ("both" if has_c else "neither"))
    kappa = r.pairs(body, f, "stiffness_harmonics", "mesh")
    check_stiffness_positive(r.v, f"{f}.stiffness_harmonics", kappa)
    return dict(
        stiffness=r.number(body, f, "mean_stiffness", "mesh", positive=True),
        damping=r.number(body, f, "damping", "mesh", nonnegative=True),
        damping_ratio=r.number(body, f, "damping_ratio", "mesh", nonnegative=True),
        half_backlash=r.number(body, f, "half_backlash", "mesh", nonnegative=True),
        stiffness_harmonics=kappa, error_harmonics=r.pairs(body, f, "transmission_error_harmonics", "mesh"),
        phase=r.number(body, f, "phase", "mesh", default=0.0),
    )
