"""Planetary stages of the topology form: sun, ring, carrier and planets, with mesh phasing.

A ``[[planetary]]`` table (docs/planetary.md) puts a stage on three shafts of the train::

    [[planetary]]
    name = "stage1"
    sun = { shaft = "input", teeth = 25, base_radius = 0.025, inertia = 0.0005 }
    ring = { shaft = "housing", teeth = 95, base_radius = 0.095, inertia = 0.05 }
    carrier = { shaft = "output", inertia = 0.02 }
    planets = { count = 3, teeth = 35, base_radius = 0.035, inertia = 0.0008 }
    sun_mesh = { mean_stiffness = 4e8, damping_ratio = 0.05, half_backlash = 20e-6, ... }
    ring_mesh = { mean_stiffness = 5e8, damping_ratio = 0.05, half_backlash = 20e-6, ... }

and this module turns it into bodies (one per planet) and elements (a sun-planet and a
ring-planet mesh per planet) of the general topology reduction.

The torsional model
-------------------
Rotations are small vibrations about the running motion, in a frame that turns with the
carrier's mean speed (Lin & Parker 1999).  With theta_s, theta_r, theta_c the rotations of
the sun, ring and carrier shafts and phi_n the (absolute) rotation of planet n, all
counter-clockwise, the mesh deflections along the lines of action are (Willis: in the
carrier's frame the stage is a fixed-axis train sun -> planet -> ring)::

    sun-planet n:   delta = r_s theta_s + r_p phi_n - (r_s + r_p) theta_c        (external mesh)
    ring-planet n:  delta = r_r theta_r - r_p phi_n - (r_r - r_p) theta_c        (internal mesh)

with base radii r; the carrier term is the planet centre's motion along the line of action
(r_c cos(alpha) theta_c of Lin & Parker, r_c the centre distance).  Each is signed so that
it is positive when the sun, turning relative to the carrier, loads the planet (the sun
drives in the carrier's frame).  The planet bearings are rigid: the planets only spin, and
gyroscopic and centrifugal effects of the carrier's rotation are not modelled.  The
carrier's inertia is ``carrier.inertia`` plus, with ``planets.mass``, N m_p a^2 (a the
centre distance (r_s + r_p) / cos(pressure_angle)).

Mesh phasing (Parker & Lin 2004)
--------------------------------
The time origin of every mesh's stiffness and error harmonics is the instant a tooth pair of
that mesh passes its pitch point on the loaded flank.  With planet n at angle psi_n from
planet 1, measured in the direction the sun turns relative to the carrier, the sun-planet
mesh of planet n lags that of planet 1 by ``Z_s psi_n / 2 pi`` mesh periods and the
ring-planet mesh by ``-Z_r psi_n / 2 pi``, both modulo 1.  The ring mesh of a planet lags its
sun mesh by the sun-ring phase gamma_rs: on the planet the two pitch points are half a turn
apart and the loaded flanks are opposite ones (the trailing flank takes the sun's load, the
leading flank drives the ring), so with teeth half a circular pitch thick
``gamma_rs = (Z_p - 1) / 2`` modulo 1 (0 for an odd planet, 1/2 for an even one).
``sun_ring_phase``, ``planets.sun_mesh_phases`` and ``planets.ring_mesh_phases`` override
the computed values; ``sun_mesh.phase`` and ``ring_mesh.phase`` add a common delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Mapping

import numpy as np

from .validation import Validator, did_you_mean, show

__all__ = ["MEMBER_KEYS", "MESH_SUBKEYS", "PLANETARY_KEYS", "Stage", "read_stages", "stage_phases"]

PLANETARY_KEYS = {
    "name": "the stage's name (it prefixes its planets and meshes: stage1.sun-planet2)",
    "sun": "{ shaft, teeth, base_radius, inertia } of the sun gear",
    "ring": "{ shaft, teeth, base_radius, inertia } of the ring gear",
    "carrier": "{ shaft, inertia } of the carrier",
    "planets": "{ count, teeth, base_radius, inertia, mass, angles, sun_mesh_phases, ring_mesh_phases }",
    "sun_mesh": "the keys of a [[mesh]] (stiffness, damping, backlash, harmonics, phase), for every sun-planet mesh",
    "ring_mesh": "the keys of a [[mesh]] (stiffness, damping, backlash, harmonics, phase), for every ring-planet mesh",
    "sun_ring_phase": "delay of each planet's ring mesh after its sun mesh, in mesh periods (default from Z_p)",
    "pressure_angle": "pressure angle in degrees (default 20), for the planets' orbit radius with planets.mass",
}
MEMBER_KEYS = {
    "sun": {"shaft": "the shaft the sun gear sits on", "teeth": "number of teeth, a positive integer",
            "base_radius": "base-circle radius in m", "inertia": "polar inertia of the sun gear in kg m^2"},
    "ring": {"shaft": "the shaft the ring gear sits on (fixed = true for a housing)",
             "teeth": "number of teeth, a positive integer (Z_s + 2 Z_p)",
             "base_radius": "base-circle radius in m", "inertia": "polar inertia of the ring gear in kg m^2"},
    "carrier": {"shaft": "the shaft the carrier sits on", "inertia": "polar inertia of the carrier in kg m^2"},
    "planets": {"count": "number of planets, a positive integer", "teeth": "teeth per planet",
                "base_radius": "base-circle radius per planet in m", "inertia": "polar inertia per planet in kg m^2",
                "mass": "mass per planet in kg, added to the carrier's inertia as m a^2 (default 0)",
                "angles": "planet positions in degrees from planet 1, in the direction the sun turns relative "
                          "to the carrier (default equally spaced)",
                "sun_mesh_phases": "per planet, the delay of its sun mesh in mesh periods (default from the angles)",
                "ring_mesh_phases": "per planet, the delay of its ring mesh in mesh periods (default from the angles)"},
}
_MEMBER_REQUIRED = {"sun": ("shaft", "teeth", "base_radius", "inertia"),
                    "ring": ("shaft", "teeth", "base_radius", "inertia"),
                    "carrier": ("shaft", "inertia"),
                    "planets": ("count", "teeth", "base_radius", "inertia")}
MESH_SUBKEYS = ("mean_stiffness", "damping", "damping_ratio", "half_backlash", "stiffness_harmonics",
                 "transmission_error_harmonics", "phase")
# Teeth and base radii within a stage must agree to this relative tolerance.
_RADIUS_RTOL = 1e-6
# A planet angle assembles if (Z_s + Z_r) psi / 360 is this close to an integer.
_ASSEMBLY_TOL = 1e-6
#: Planets per stage: each adds a body and two meshes to every equation.
MAX_PLANETS = 16


@dataclass(frozen=True)
class Member:
    shaft: str
    teeth: int
    base_radius: float
    inertia: float


@dataclass(frozen=True)
class Stage:
    """A validated planetary stage (SI units, angles in degrees)."""

    name: str
    sun: Member
    ring: Member
    carrier_shaft: str
    carrier_inertia: float
    planet_count: int
    planet_teeth: int
    planet_radius: float
    planet_inertia: float
    planet_mass: float
    angles: tuple[float, ...]
    sun_mesh: Mapping[str, Any]
    ring_mesh: Mapping[str, Any]
    sun_ring_phase: float | None
    sun_mesh_phases: tuple[float, ...] | None
    ring_mesh_phases: tuple[float, ...] | None
    pressure_angle: float
    field: str

    @property
    def planet_names(self) -> tuple[str, ...]:
        return tuple(f"{self.name}.planet{k + 1}" for k in range(self.planet_count))

    @property
    def centre_distance(self) -> float:
        """a = (r_s + r_p) / cos(alpha): the planets' orbit radius, m."""
        return (self.sun.base_radius + self.planet_radius) / math.cos(math.radians(self.pressure_angle))

    @property
    def carrier_total_inertia(self) -> float:
        """The carrier's own inertia plus N m_p a^2 of the orbiting planets."""
        return self.carrier_inertia + self.planet_count * self.planet_mass * self.centre_distance**2

    @property
    def ratio_fixed_ring(self) -> Fraction:
        """Omega_s / Omega_c with the ring held: 1 + Z_r / Z_s."""
        return 1 + Fraction(self.ring.teeth, self.sun.teeth)


def _number(v: Validator, body, field: str, key: str, meaning: str, *, default=None, positive=False,
            nonnegative=False):
    if key not in body:
        if default is None:
            v.fail(f"{field}.{key}", f"missing required key; expected {meaning}")
        return default
    x = body[key]
    problem = Validator._problem(x, positive, nonnegative)
    if problem:
        v.fail(f"{field}.{key}", f"expected a {Validator._what(positive, nonnegative)} ({meaning}), got {show(x)}")
    return float(x)


def _integer(v: Validator, body, field: str, key: str, meaning: str, *, low: int = 1) -> int:
    x = body.get(key)
    if isinstance(x, bool) or not isinstance(x, int) or x < low:
        v.fail(f"{field}.{key}", f"expected a positive integer ({meaning}), got {show(x)}")
    return x


def _table(v: Validator, stage_body, field: str, key: str) -> Mapping[str, Any]:
    if key not in stage_body:
        v.fail(f"{field}.{key}", f"missing required key; expected {PLANETARY_KEYS[key]}")
    body = stage_body[key]
    if not isinstance(body, Mapping):
        v.fail(f"{field}.{key}", f"expected an inline table {PLANETARY_KEYS[key]}, got {show(body)}")
    return body


def _member(v: Validator, stage_body, field: str, key: str, shafts: Mapping[str, Any]) -> Member:
    body = _table(v, stage_body, field, key)
    f = f"{field}.{key}"
    keys = MEMBER_KEYS[key]
    for k in body:
        if k not in keys:
            v.fail(f"{f}.{k}", f"unknown key{did_you_mean(str(k), keys)}; expected one of {', '.join(keys)}")
    for k in _MEMBER_REQUIRED[key]:
        if k not in body:
            v.fail(f"{f}.{k}", f"missing required key; expected {keys[k]}")
    shaft = body["shaft"]
    if not isinstance(shaft, str) or shaft not in shafts:
        hint = did_you_mean(str(shaft), shafts) if isinstance(shaft, str) else ""
        v.fail(f"{f}.shaft", f"unknown shaft {show(shaft)}{hint}; expected one of the shafts {', '.join(shafts)}")
    if key == "carrier":
        return Member(shaft=shaft, teeth=0, base_radius=0.0,
                      inertia=_number(v, body, f, "inertia", keys["inertia"], nonnegative=True))
    return Member(shaft=shaft, teeth=_integer(v, body, f, "teeth", keys["teeth"]),
                  base_radius=_number(v, body, f, "base_radius", keys["base_radius"], positive=True),
                  inertia=_number(v, body, f, "inertia", keys["inertia"], nonnegative=True))


def _floats(v: Validator, body, field: str, key: str, count: int) -> tuple[float, ...] | None:
    if key not in body:
        return None
    x = body[key]
    if not (isinstance(x, list) and len(x) == count and all(Validator._problem(a, False, False) is None for a in x)):
        v.fail(f"{field}.{key}", f"expected a list of {count} finite numbers, one per planet "
                                 f"({MEMBER_KEYS['planets'][key]}), got {show(x)}")
    return tuple(float(a) for a in x)


def read_stages(doc: Mapping[str, Any], v: Validator, shafts: Mapping[str, Any], used_names: dict[str, str],
                mesh_properties) -> list[Stage]:
    """Read and check every [[planetary]] table (geometry, assembly, fit; see the module docstring).

    ``mesh_properties(body, field)`` checks a mesh sub-table and returns its properties (the
    topology reader's); ``used_names`` holds the element names already taken.
    """
    if "planetary" not in doc:
        return []
    rows = doc["planetary"]
    if isinstance(rows, Mapping):
        v.fail("planetary", "expected an array of tables [[planetary]] (double brackets), got a single "
                            "[planetary] table")
    if not isinstance(rows, list) or not all(isinstance(x, Mapping) for x in rows):
        v.fail("planetary", f"expected an array of tables [[planetary]], got {show(rows)}")
    stages: list[Stage] = []
    names: set[str] = set()
    for i, body in enumerate(rows):
        where = f"planetary[{i}]"
        name = body.get("name")
        if not isinstance(name, str) or not name.strip() or "." in name or name.strip() != name \
                or any(c in name for c in "\n\r\t\x1b"):
            v.fail(f"{where}.name", f"expected a non-empty name without dots, control characters or surrounding "
                                    f"blanks ({PLANETARY_KEYS['name']}), got {show(name)}")
        if name in names:
            v.fail(f"{where}.name", f"two planetary stages are named {name!r}; expected unique names")
        names.add(name)
        f = f"planetary.{name}"
        for key in body:
            if key not in PLANETARY_KEYS:
                v.fail(f"{f}.{key}", f"unknown key{did_you_mean(str(key), PLANETARY_KEYS)}; expected one of "
                                     f"{', '.join(PLANETARY_KEYS)}")
        sun = _member(v, body, f, "sun", shafts)
        ring = _member(v, body, f, "ring", shafts)
        carrier = _member(v, body, f, "carrier", shafts)
        pl = _table(v, body, f, "planets")
        fp = f"{f}.planets"
        for k in pl:
            if k not in MEMBER_KEYS["planets"]:
                v.fail(f"{fp}.{k}", f"unknown key{did_you_mean(str(k), MEMBER_KEYS['planets'])}; expected one "
                                    f"of {', '.join(MEMBER_KEYS['planets'])}")
        for k in _MEMBER_REQUIRED["planets"]:
            if k not in pl:
                v.fail(f"{fp}.{k}", f"missing required key; expected {MEMBER_KEYS['planets'][k]}")
        count = _integer(v, pl, fp, "count", MEMBER_KEYS["planets"]["count"])
        if count > MAX_PLANETS:
            v.fail(f"{fp}.count", f"{count} planets; expected at most {MAX_PLANETS}")
        zp = _integer(v, pl, fp, "teeth", MEMBER_KEYS["planets"]["teeth"])
        rp = _number(v, pl, fp, "base_radius", MEMBER_KEYS["planets"]["base_radius"], positive=True)
        ip = _number(v, pl, fp, "inertia", MEMBER_KEYS["planets"]["inertia"], nonnegative=True)
        mp = _number(v, pl, fp, "mass", MEMBER_KEYS["planets"]["mass"], default=0.0, nonnegative=True)
        alpha = _number(v, body, f, "pressure_angle", PLANETARY_KEYS["pressure_angle"], default=20.0, positive=True)
        if not alpha < 60.0:
            v.fail(f"{f}.pressure_angle", f"expected a pressure angle below 60 degrees, got {alpha:g}")
        if not ip > 0:
            v.fail(f"{fp}.inertia", "a planet is free to spin and needs a positive inertia; expected > 0")
        # -- the members on three different shafts, at most one held
        on = {"sun": sun.shaft, "ring": ring.shaft, "carrier": carrier.shaft}
        for a, b in (("sun", "ring"), ("sun", "carrier"), ("ring", "carrier")):
            if on[a] == on[b]:
                v.fail(f"{f}.{b}.shaft", f"the {a} and the {b} are both on shaft {on[a]!r}: the stage would be "
                                         "locked; expected the sun, ring and carrier on three different shafts")
        held = [m for m in ("sun", "ring", "carrier") if shafts[on[m]].fixed]
        if len(held) > 1:
            v.fail(f"{f}.{held[1]}.shaft", f"the {held[0]} and the {held[1]} are both on fixed shafts: the stage "
                                           "cannot turn; expected at most one member held")
        # -- geometry: Z_r = Z_s + 2 Z_p, one base pitch for the stage
        if ring.teeth != sun.teeth + 2 * zp:
            v.fail(f"{f}.ring.teeth", f"expected Z_r = Z_s + 2 Z_p = {sun.teeth} + 2 x {zp} = {sun.teeth + 2 * zp} "
                                      f"(coaxial sun and ring, standard gears), got {ring.teeth}")
        pitch = sun.base_radius / sun.teeth
        for label, r_, z_, fld in (("planet", rp, zp, f"{fp}.base_radius"), ("ring", ring.base_radius, ring.teeth,
                                                                             f"{f}.ring.base_radius")):
            if abs(r_ / z_ - pitch) > _RADIUS_RTOL * pitch:
                v.fail(fld, f"teeth and base radii disagree within the stage: the sun has r/Z = {pitch:.9g} m, "
                            f"the {label} {r_ / z_:.9g} m; expected radii proportional to the teeth (one base "
                            f"pitch): {label} base_radius = {pitch * z_:.9g} m")
        # -- planet positions: assembly and fit
        if "angles" in pl:
            angles = _floats(v, pl, fp, "angles", count)
        else:
            angles = tuple(float(Fraction(360 * k, count)) for k in range(count))
        rel = [a - angles[0] for a in angles]
        zsum = sun.teeth + ring.teeth
        for k, a in enumerate(rel):
            teeth_passed = zsum * a / 360.0
            if abs(teeth_passed - round(teeth_passed)) > _ASSEMBLY_TOL:
                near = sorted({round(teeth_passed) * 360.0 / zsum, (math.floor(teeth_passed) + (1 if
                               round(teeth_passed) == math.floor(teeth_passed) else 0)) * 360.0 / zsum})
                spaced = "" if "angles" in pl else (
                    f"; equally spaced planets need (Z_s + Z_r) / N = {zsum}/{count} to be an integer, so give "
                    "angles")
                v.fail(f"{fp}.angles", f"planet {k + 1} at {angles[k]:g} deg cannot be assembled: (Z_s + Z_r) psi / "
                                       f"360 = {zsum} x {a:g} / 360 = {teeth_passed:.6g} is not an integer{spaced}; "
                                       "expected angles (from planet 1) that are multiples of 360 / (Z_s + Z_r) = "
                                       f"{360.0 / zsum:.6g} deg, e.g. {', '.join(f'{x:.6g}' for x in near)}")
        order = sorted(range(count), key=lambda k: rel[k] % 360.0)
        if count > 1:
            for j, k in enumerate(order):
                nxt = order[(j + 1) % count]
                gap = (rel[nxt] - rel[k]) % 360.0 or 360.0 * (count == 1)
                # tip circles (Z_p + 2) m apart? centre distance (Z_s + Z_p) m / 2 at the pitch circles
                if (sun.teeth + zp) * math.sin(math.radians(gap) / 2.0) <= zp + 2:
                    need = 2.0 * math.degrees(math.asin(min(1.0, (zp + 2) / (sun.teeth + zp))))
                    v.fail(f"{fp}.angles" if "angles" in pl else f"{fp}.count",
                           f"planets {k + 1} and {nxt + 1} are {gap:.6g} deg apart: their tip circles (diameter "
                           f"(Z_p + 2) m) overlap; expected at least {need:.6g} deg between neighbouring planets "
                           f"with Z_s = {sun.teeth}, Z_p = {zp}")
        sr = _number(v, body, f, "sun_ring_phase", PLANETARY_KEYS["sun_ring_phase"], default=math.nan)
        sun_mesh = _table(v, body, f, "sun_mesh")
        ring_mesh = _table(v, body, f, "ring_mesh")
        props = {}
        for key, mesh_body in (("sun_mesh", sun_mesh), ("ring_mesh", ring_mesh)):
            for k in mesh_body:
                if k not in MESH_SUBKEYS:
                    v.fail(f"{f}.{key}.{k}", f"unknown key{did_you_mean(str(k), MESH_SUBKEYS)}; expected the keys "
                                             f"of a [[mesh]] without name and gears: {', '.join(MESH_SUBKEYS)}")
            props[key] = mesh_properties(mesh_body, f"{f}.{key}")
        for label in ("sun", "ring"):
            for k in range(count):
                used_names[f"{name}.{label}-planet{k + 1}"] = "planetary"
        stages.append(Stage(
            name=name, sun=sun, ring=ring, carrier_shaft=carrier.shaft, carrier_inertia=carrier.inertia,
            planet_count=count, planet_teeth=zp, planet_radius=rp, planet_inertia=ip, planet_mass=mp,
            angles=tuple(angles), sun_mesh=props["sun_mesh"], ring_mesh=props["ring_mesh"],
            sun_ring_phase=None if math.isnan(sr) else sr,
            sun_mesh_phases=_floats(v, pl, fp, "sun_mesh_phases", count),
            ring_mesh_phases=_floats(v, pl, fp, "ring_mesh_phases", count),
            pressure_angle=alpha, field=f,
        ))
    return stages


def stage_phases(stage: Stage) -> tuple[np.ndarray, np.ndarray, float]:
    """The delays (mesh periods, in [0, 1)) of each planet's sun and ring mesh, and gamma_rs.

    Parker & Lin (2004), with the angles measured from planet 1 in the direction the sun turns
    relative to the carrier (module docstring); overrides replace the computed values, and
    each mesh table's ``phase`` is added.
    """
    zs, zr = stage.sun.teeth, stage.ring.teeth
    gamma_rs = stage.sun_ring_phase if stage.sun_ring_phase is not None else ((stage.planet_teeth - 1) / 2.0) % 1.0
    # angles as exact fractions of a turn where they are (equally spaced planets are), so that
    # Z psi / 360 is exactly an integer plus a fraction
    rel = [_turns(a - stage.angles[0]) for a in stage.angles]
    sun = [float((zs * x) % 1) for x in rel] if stage.sun_mesh_phases is None else list(stage.sun_mesh_phases)
    ring = ([float((Fraction(gamma_rs).limit_denominator(10**9) - zr * x) % 1) for x in rel]
            if stage.ring_mesh_phases is None else list(stage.ring_mesh_phases))
    sun = np.mod(np.array(sun) + stage.sun_mesh["phase"], 1.0)
    ring = np.mod(np.array(ring) + stage.ring_mesh["phase"], 1.0)
    return sun, ring, float(gamma_rs)


def _turns(degrees: float) -> Fraction:
    """An angle in turns, exactly when it is a simple fraction of 360 degrees."""
    exact = Fraction(degrees).limit_denominator(720720) / 360
    return exact if abs(float(exact) * 360 - degrees) < 1e-9 else Fraction(degrees) / 360
