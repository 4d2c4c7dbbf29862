"""The kinematic reduction of a topology train: its graph, speeds, coordinates and equations.

From the records of :mod:`gear_casadi.model.topology` (and the planet meshes of
:mod:`gear_casadi.model.planetary`) this module derives the dimensionless parameters of the
train; nothing is typed in per topology.

Conventions
-----------
* Every shaft's rotation theta is measured in its own running direction.  A mesh
  deflection is ``delta = r_driver theta_driver - r_driven theta_driven + e(t)``, positive
  when the driver's flank is compressed; a coupling twist is ``theta_a - theta_b``.
* Kinematics from the tooth counts: across a mesh ``Z_a Omega_a = Z_b Omega_b`` (the mesh
  frequency), across a coupling ``Omega_a = Omega_b``; a fixed shaft is at rest.  Speeds
  are reported relative to the driver shaft of the reference (first) mesh, and each mesh
  frequency relative to the reference mesh's, as exact fractions.  Ratios without a short
  common period (hunting-tooth counts) are not refused: the meshes are grouped onto several
  base frequencies (:mod:`gear_casadi.model.excitation`) and the train is quasi-periodic.
* Coordinates are the deflections of the meshes and couplings.  For a train whose
  elements form a tree over its shafts (fixed shafts are one ground node) they are
  independent, and with inertias J and the deflection matrix R (delta = R theta)::

      q'' + R J^-1 R^T (C q' + K(t) g(q)) = R J^-1 T + e''(t)

  For the paper's train this is exactly Eq. (2), and in dimensionless form Eq. (4)-(5).
* Closed loops (two torque paths: a split-torque train, a planetary stage): the
  coordinates are the deflections of a spanning tree (the elements whose rows of R are
  independent, in file order); every other deflection is a combination of them,
  delta = Gamma q (R = Gamma R_c), and the dead zones act on those combinations.  The
  speeds around every loop must agree (the element that closes an inconsistent loop is
  named), and the train must have exactly one running motion.
* Planetary stages ([[planetary]], :mod:`gear_casadi.model.planetary`) add a body per
  planet and a sun-planet and a ring-planet mesh per planet, whose deflections involve
  the carrier's rotation (Willis); kinematics are then solved as the null space of the
  speed rows (sum teeth Omega = 0 per element), exactly in fractions.
* Dimensionless form as Eq. (5): time by omega_c, mesh deflections by b_c, coupling twists
  by ``b_c / r_ref`` (r_ref the base radius of the reference mesh's driver gear: a twist of
  one unit moves that gear's base circle by b_c).
* Torques: with ``balance`` the named shaft's mean torque makes the torques do no net work
  at the running speeds (sum T Omega = 0).  Without it the torques are taken as given; an
  imbalance accelerates the whole train as a rigid body, which drops out of the relative
  coordinates (the paper's published results are such a reading, see docs/model.md).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Mapping

import numpy as np

from .parameters import SystemParameters
from .planetary import Stage, stage_phases
from .topology import ElementRecord, read_topology
from .validation import Validator, check_reduced

__all__ = ["TopologyReduction", "fraction_text", "reduce_topology"]

# A power balance below this fraction of the largest shaft power counts as balanced.
_BALANCE_RTOL = 1e-9


@dataclass(frozen=True)
class TopologyReduction:
    """Every derived quantity of a topology model, in SI units, for reporting and checks.

    Element quantities are ordered like the coordinates (meshes, then couplings, each in
    file order); shaft quantities like the file's [[shaft]] list.
    """

    shaft_names: tuple[str, ...]
    free_shafts: tuple[str, ...]  # the shafts that move (columns of R, rows of J)
    shaft_speeds: tuple[Fraction, ...]  # per shaft, relative to the reference mesh's driver shaft
    shaft_inertia: np.ndarray  # per free shaft, its own plus its gears', kg m^2
    shaft_torque: np.ndarray  # per shaft, mean N m as used (balance applied); 0 for fixed shafts
    balance_shaft: str | None
    balanced: bool
    net_power: float  # sum T Omega per unit running speed of the reference driver shaft, N m
    element_names: tuple[str, ...]
    element_kinds: tuple[str, ...]  # "mesh" or "coupling"
    deflection_matrix: np.ndarray  # R: (elements, free shafts), m (meshes) or 1 (couplings)
    element_stiffness: np.ndarray  # k_m in N/m, or N m/rad
    element_damping: np.ndarray  # c in N s/m, or N m s/rad
    element_scale: np.ndarray  # b_c (m) for meshes, b_c / r_ref (rad) for couplings
    mesh_frequency_ratios: tuple[Fraction, ...]  # per element (0 for couplings)
    characteristic_frequency: float  # omega_c, rad/s
    characteristic_frequency_source: str  # "model file" or "reference mesh"
    characteristic_length: float  # b_c, m
    twist_scale: float  # b_c / r_ref, rad
    static_element_force: np.ndarray  # N (meshes) or N m (couplings), kappa = 1, all in contact
    natural_frequencies: np.ndarray  # dimensionless
    coordinate_elements: tuple[int, ...] = ()  # the element each coordinate is (a spanning tree)
    shaft_senses: tuple[int, ...] = ()  # per shaft, +1 / -1: its running direction against the reference's
    planet_names: tuple[str, ...] = ()  # the planets, free bodies after the shafts in free_shafts
    stages: tuple[Stage, ...] = ()
    running_motion: np.ndarray | None = None  # per free body, its speed (the rigid-body motion)
    rotation_map: np.ndarray | None = None  # (free bodies, coordinates): rad per m of coordinate deflection
    element_phases: tuple[float, ...] = ()  # per element, the delay of its stiffness and error, mesh periods
    reference_mesh_rate: Fraction = Fraction(1)  # the reference mesh frequency per unit of shaft_speeds (teeth)

    @property
    def natural_frequencies_rad_s(self) -> np.ndarray:
        return self.natural_frequencies * self.characteristic_frequency

    @property
    def element_force_scale(self) -> np.ndarray:
        """k_e s_e: the force (N or N m) of one dimensionless unit of element force."""
        return self.element_stiffness * self.element_scale



def _element_shafts(e: ElementRecord) -> tuple[str, ...]:
    """The bodies an element moves (shafts, and a planet for a planet mesh)."""
    return tuple(body for body, _, _ in e.row)


def _check_graph(v: Validator, shafts, gears, elements) -> None:
    """Every shaft connected to one train, nothing free to move excluded (fixed shafts are one node)."""
    if all(s.fixed for s in shafts.values()):
        v.fail("shaft", "every shaft is fixed: nothing is free to move; expected at least one shaft with fixed = false")
    # The fixed shafts are one ground node, None: a free shaft may be called "ground".
    node = {n: (None if s.fixed else n) for n, s in shafts.items()}
    touched = {n: False for n in shafts}
    for e in elements:
        for s in _element_shafts(e):
            if s in touched:
                touched[s] = True
    for n, used in touched.items():
        if not used:
            on = [g.name for g in gears.values() if g.shaft == n]
            detail = f" (its gears {', '.join(map(repr, on))} are in no mesh)" if on else ""
            v.fail(shafts[n].field, f"shaft {n!r} is connected to nothing{detail}; expected every shaft to have a "
                                    "gear in a mesh or a coupling")
    parent: dict[str, str] = {}

    def root(x):
        while parent.get(x, x) != x:
            x = parent[x]
        return x

    for e in elements:
        ends = [node.get(s, s) for s in _element_shafts(e)]
        if all(x is None for x in ends):
            v.fail(e.field, f"{e.kind} {e.name!r} joins two fixed shafts: nothing in it can move; expected at least "
                            "one end on a shaft that turns")
        for x in ends[1:]:
            ra, rb = root(ends[0]), root(x)
            if ra != rb:
                parent[ra] = rb
    ref = _reference(elements)
    first = _element_shafts(ref)[0]
    roots = {root(node[n]) for n in shafts}
    if len(roots) > 1:
        apart = [n for n in shafts if root(node[n]) != root(node[first])]
        v.fail(shafts[apart[0]].field, f"shaft {apart[0]!r} is not connected to the reference mesh "
                                       f"{ref.name!r} through meshes and couplings (neither are "
                                       f"{', '.join(map(repr, apart[1:])) or 'any others'}); expected one train")


def _reference(elements) -> ElementRecord:
    """The reference mesh: the first [[mesh]], else the first sun-planet mesh."""
    return next(e for e in elements if e.kind == "mesh")


def _path(adjacency, start, goal) -> list[str]:
    """Nodes from start to goal through the elements read so far (for a loop message)."""
    prev = {start: None}
    queue = deque([start])
    while queue:
        x = queue.popleft()
        if x == goal:
            break
        for y, _ in adjacency.get(x, []):
            if y not in prev:
                prev[y] = x
                queue.append(y)
    if goal not in prev:
        return []
    out = []
    x = goal
    while x is not None:
        out.append(x)
        x = prev[x]
    return out[::-1]


class _Echelon:
    """Rows of Fractions kept in reduced echelon form: rank, membership and the null space, exactly."""

    def __init__(self, columns: list[str]):
        self.col = {c: i for i, c in enumerate(columns)}
        self.n = len(columns)
        self.rows: dict[int, list[Fraction]] = {}  # pivot column -> row with 1 at the pivot

    def dense(self, row: Mapping[str, Fraction]) -> list[Fraction]:
        out = [Fraction(0)] * self.n
        for body, x in row.items():
            if body in self.col:
                out[self.col[body]] += x
        return out

    def reduce(self, x: list[Fraction]) -> list[Fraction]:
        x = list(x)
        for p, row in self.rows.items():
            if x[p]:
                f = x[p]
                x = [a - f * b for a, b in zip(x, row)]
        return x

    def add(self, x: list[Fraction]) -> bool:
        """Add a row; False if it depends on the rows already there."""
        x = self.reduce(x)
        piv = next((i for i, a in enumerate(x) if a), None)
        if piv is None:
            return False
        x = [a / x[piv] for a in x]
        for p, row in self.rows.items():
            if row[piv]:
                f = row[piv]
                self.rows[p] = [a - f * b for a, b in zip(row, x)]
        self.rows[piv] = x
        return True

    @property
    def nullity(self) -> int:
        return self.n - len(self.rows)

    def null_vector(self) -> list[Fraction]:
        """The null vector (nullity 1) with 1 in its free column."""
        free = next(i for i in range(self.n) if i not in self.rows)
        v = [Fraction(0)] * self.n
        v[free] = Fraction(1)
        for p, row in self.rows.items():
            v[p] = -row[free]
        return v


def _relative_speed(e: ElementRecord, speed: Mapping[str, Fraction]) -> Fraction:
    """Omega_driver - Omega_frame (counter-clockwise): the mesh frequency over the driver's teeth, signed."""
    return speed.get(e.driver, Fraction(0)) - (speed.get(e.frame, Fraction(0)) if e.frame else Fraction(0))


def _kinematics(v: Validator, shafts, elements, bodies: list[str]):
    """Speeds from the tooth counts, and the coordinates.

    Every element's speed row (sum teeth Omega = 0) is added in turn; the running motion is
    the one motion left (nullity 1).  An element whose row depends on the earlier ones closes
    a consistent loop (its deflection is a combination of the others'); one that leaves no
    motion at all closes a loop whose speeds disagree, or ties the train to a fixed shaft.
    Returns the counter-clockwise speeds of every body (fixed ones 0), relative to the
    reference mesh's driver turning at +1 relative to its frame, and the indices of the
    coordinate elements (the independent rows, in order).
    """
    fixed = {n for n, s in shafts.items() if s.fixed}
    free = [b for b in bodies if b not in fixed]
    ech = _Echelon(free)
    coords: list[int] = []
    adjacency: dict[str, list[tuple[str, str]]] = {}
    for i, e in enumerate(elements):
        row = {}
        for body, _, z in e.row:
            row[body] = row.get(body, Fraction(0)) + z
        before = ech.nullity
        if ech.add(ech.dense(row)):
            coords.append(i)
        if before >= 1 and ech.nullity == 0:
            _locked(v, shafts, elements[: i + 1], bodies, adjacency, e)
        ends = _element_shafts(e)
        for x in ends[1:]:
            adjacency.setdefault(ends[0], []).append((x, e.name))
            adjacency.setdefault(x, []).append((ends[0], e.name))
    if ech.nullity > 1:
        v.fail(elements[-1].field.split(".")[0], f"the train can turn in {ech.nullity} independent ways (a "
               "differential, or a stage with no member held): its speeds do not follow from the tooth counts; "
               "expected one running motion: hold or connect one more member")
    motion = ech.null_vector()
    speed = {b: Fraction(0) for b in bodies}
    for b, x in zip(free, motion):
        speed[b] = x
    ref = _reference(elements)
    unit = _relative_speed(ref, speed)
    if unit == 0:
        v.fail(ref.field, f"the reference mesh {ref.name!r} does not turn (its driver stands still relative to its "
                          "frame); expected a first mesh that runs")
    # Speeds relative to the reference driver's shaft (to its speed relative to the carrier
    # when that shaft stands still), with the reference driver loading its flank at +1.
    drv = speed.get(ref.driver, Fraction(0))
    norm = abs(drv) if drv != 0 else abs(unit)
    sign = 1 if unit > 0 else -1
    return {b: sign * x / norm for b, x in speed.items()}, coords


def _locked(v: Validator, shafts, elements, bodies, adjacency, e: ElementRecord):
    """Report the element that leaves the train no motion: a fixed shaft it ties in, or its loop."""
    ech = _Echelon(list(bodies))  # the same rows with every shaft free
    for x in elements:
        row = {}
        for body, _, z in x.row:
            row[body] = row.get(body, Fraction(0)) + z
        ech.add(ech.dense(row))
    ref = _reference(elements) if any(x.kind == "mesh" for x in elements) else e
    if ech.nullity == 1:
        motion = dict(zip(bodies, ech.null_vector()))
        unit = motion.get(ref.driver, Fraction(0))
        moving = [n for n in bodies if n in shafts and shafts[n].fixed and motion[n] != 0]
        if moving and unit != 0:
            n = moving[0]
            v.fail(shafts[n].field, f"shaft {n!r} is fixed (held at rest), but {e.name!r} ties it to the turning "
                                    f"train, whose tooth counts give it {abs(float(motion[n] / unit)):.6g} x the "
                                    f"speed of shaft {ref.driver!r}: the train could not run; expected a fixed shaft only where "
                                    "the kinematics let it stand still (a planetary stage's housing); for a heavy load "
                                    "give the shaft a large inertia")
    ends = _element_shafts(e)
    a, b = ends[0], ends[-1]
    path = _path(adjacency, a, b)
    loop = " -> ".join(path + [a] if path else [a, b])
    v.fail(e.field, f"{e.kind} {e.name!r} closes a loop through the shafts {loop} whose speeds from the tooth "
                    "counts disagree: going round it the ratios do not multiply to 1 (or the senses of rotation "
                    "clash), so the train could not turn; expected the speeds of every closed loop to agree")


def _damping(v: Validator, e: ElementRecord) -> float:
    if e.damping is not None:
        return e.damping
    (na, ia, ra), (nb, ib, rb) = e.pair
    if not (ia > 0 and ib > 0):
        v.fail(f"{e.field}.damping_ratio", f"damping_ratio is c / (2 sqrt(k m)) with m = I_a I_b / (r_a^2 I_b + "
                                           f"r_b^2 I_a) of the two gears' own inertias, but gear "
                                           f"{(na if not ia > 0 else nb)!r} has inertia 0; expected "
                                           "damping in N s/m instead")
    m = ia * ib / (ra**2 * ib + rb**2 * ia)
    return 2.0 * e.damping_ratio * math.sqrt(e.stiffness * m)


def _rotate(pairs: np.ndarray, phase: float) -> np.ndarray:
    """[cos, sin] of f(t - phase T) where f has period T: harmonic h turns by 2 pi h phase."""
    if not len(pairs) or phase == 0.0:
        return pairs.copy()
    a = 2.0 * np.pi * np.mod(phase * np.arange(1, len(pairs) + 1), 1.0)
    c, s = pairs[:, 0], pairs[:, 1]
    return np.column_stack([c * np.cos(a) - s * np.sin(a), c * np.sin(a) + s * np.cos(a)])


def _padded(rows: list[np.ndarray]) -> np.ndarray:
    k = max((len(x) for x in rows), default=0)
    out = np.zeros((len(rows), k, 2))
    for i, x in enumerate(rows):
        out[i, : len(x)] = x
    return out


def _planet_elements(stage: Stage) -> list[ElementRecord]:
    """A sun-planet and a ring-planet mesh per planet (planetary module docstring), with their phases."""
    sun_phase, ring_phase, _ = stage_phases(stage)
    zs, zr, zp = stage.sun.teeth, stage.ring.teeth, stage.planet_teeth
    rs, rr, rp = stage.sun.base_radius, stage.ring.base_radius, stage.planet_radius
    c = stage.carrier_shaft
    out = []
    for k, planet in enumerate(stage.planet_names):
        for label, props, phase, row, gear in (
            ("sun", stage.sun_mesh, sun_phase[k],
             ((stage.sun.shaft, rs, Fraction(zs)), (planet, rp, Fraction(zp)), (c, -(rs + rp), Fraction(-(zs + zp)))),
             (f"{stage.name}.sun", stage.sun.inertia, rs)),
            ("ring", stage.ring_mesh, ring_phase[k],
             ((stage.ring.shaft, rr, Fraction(zr)), (planet, -rp, Fraction(-zp)), (c, -(rr - rp), Fraction(-(zr - zp)))),
             (f"{stage.name}.ring", stage.ring.inertia, rr)),
        ):
            body = dict(props)
            body["phase"] = float(phase)
            out.append(ElementRecord(
                kind="mesh", name=f"{stage.name}.{label}-planet{k + 1}", ends=(gear[0], planet),
                field=f"{stage.field}.{label}_mesh", **body,
                row=row, driver=stage.sun.shaft, frame=c, driver_teeth=zs,
                pair=(gear, (planet, stage.planet_inertia, rp)),
            ))
    return out


def reduce_topology(doc: Mapping[str, Any], v: Validator) -> tuple[SystemParameters, TopologyReduction]:
    """Validate a topology document and derive its equations (see the module docstring).

    Takes the parsed document and the validator naming its source.  Returns the general
    dimensionless parameters and the SI reduction.  Raises ModelFileError naming the file,
    the element and what is wrong.
    """
    train = read_topology(doc, v)
    shafts, gears, stages, balance = train.shafts, train.gears, train.stages, train.balance
    length, frequency = train.length, train.frequency
    elements = list(train.elements)
    for st in stages:
        elements = elements + _planet_elements(st)
    planets = [p for st in stages for p in st.planet_names]
    bodies = list(shafts) + planets
    _check_graph(v, shafts, gears, elements)
    omega, coords = _kinematics(v, shafts, elements, bodies)
    speed = {b: abs(x) for b, x in omega.items()}
    sense = {b: (-1.0 if x < 0 else 1.0) for b, x in omega.items()}  # running direction, counter-clockwise = +1

    ref = _reference(elements)
    ratios = []
    for e in elements:
        if e.kind == "mesh":
            ratios.append(e.driver_teeth * abs(_relative_speed(e, omega))
                          / (ref.driver_teeth * abs(_relative_speed(ref, omega))))
        else:
            ratios.append(Fraction(0))
    # Ratios whose common period is too long to be one period are grouped onto several base
    # frequencies (gear_casadi.model.excitation): the train is then quasi-periodic, not refused.

    free = [n for n in bodies if n not in shafts or not shafts[n].fixed]
    col = {n: i for i, n in enumerate(free)}
    J = np.zeros(len(free))
    extra = {n: 0.0 for n in shafts}
    for st in stages:
        extra[st.sun.shaft] += st.sun.inertia
        extra[st.ring.shaft] += st.ring.inertia
        extra[st.carrier_shaft] += st.carrier_total_inertia
    for n in free:
        if n in shafts:
            J[col[n]] = shafts[n].inertia + extra[n] + sum(g.inertia for g in gears.values() if g.shaft == n)
            if not J[col[n]] > 0:
                v.fail(f"{shafts[n].field}.inertia", f"shaft {n!r} has no inertia (its own and its gears' are all "
                                                     "0); expected a positive inertia for a shaft that is free to move")
        else:
            J[col[n]] = next(st.planet_inertia for st in stages if n in st.planet_names)
    E = len(elements)
    # R: deflections per rotation of every free body, each measured in its running direction.
    R = np.zeros((E, len(free)))
    for i, e in enumerate(elements):
        sigma = -1.0 if _relative_speed(e, omega) < 0 else 1.0  # the driver's running sense loads the flank
        for body, radius, _ in e.row:
            if body in col:
                R[i, col[body]] += sigma * radius * sense[body]
    r_ref = next(radius for body, radius, _ in ref.row if body == ref.driver)
    if frequency is None:
        # Eq. (4a,f): 1/m_eq = r_a^2 / J_a + r_b^2 / J_b with the bodies' total inertias (sum over the row).
        inv_m = sum(radius**2 / J[col[body]] for body, radius, _ in ref.row if body in col)
        wc, wc_src = np.sqrt(np.float64(ref.stiffness) * inv_m), "reference mesh"
    else:
        wc, wc_src = np.float64(frequency), "model file"
    twist = length / r_ref
    scale = np.array([length if e.kind == "mesh" else twist for e in elements])
    k = np.array([e.stiffness for e in elements])
    c = np.array([_damping(v, e) for e in elements])

    torque = np.array([shafts[n].torque for n in shafts])
    names = list(shafts)
    w = np.array([float(speed[n]) for n in names])
    for n, sh in shafts.items():
        if sh.fixed and (sh.torque != 0.0 or np.any(sh.torque_harmonics)):
            v.fail(f"{sh.field}.torque", f"shaft {n!r} is fixed: a torque on it is taken by the housing and moves "
                                         "nothing; expected no torque on a fixed shaft (the reaction follows from the "
                                         "others)")
    if balance is not None:
        j = names.index(balance)
        if w[j] == 0:
            v.fail("load.balance", f"shaft {balance!r} does not turn: its torque does no work and cannot balance "
                                   "the train; expected a shaft that turns")
        with np.errstate(all="ignore"):  # a torque that overflows is reported by check_reduced, by field
            others = sum(torque[i] * w[i] for i in range(len(names)) if i != j)
            torque[j] = -others / w[j]
    with np.errstate(all="ignore"):
        power = float(torque @ w)
        balanced = abs(power) <= _BALANCE_RTOL * max(float(np.max(np.abs(torque * w))), 1e-300)
    T = np.array([torque[names.index(n)] if n in shafts else 0.0 for n in free])
    tl = max((len(shafts[n].torque_harmonics) for n in free if n in shafts), default=0)
    Th = np.zeros((len(free), tl, 2))
    for n in free:
        if n in shafts:
            h = shafts[n].torque_harmonics
            Th[col[n], : len(h)] = h

    with np.errstate(all="ignore"):  # overflow is reported below, by field
        params, static, extra_info = _dimensionless(R, J, k, c, scale, wc, T, Th, elements, ratios, coords)
        force_scale = k * scale
    check_reduced(v, params, _TOPOLOGY_SOURCES, static, force_scale)
    u = np.array([float(speed[n]) for n in free])  # the running motion in running-direction rotations
    red = TopologyReduction(
        shaft_names=tuple(names), free_shafts=tuple(free), shaft_speeds=tuple(speed[n] for n in names),
        shaft_inertia=J, shaft_torque=torque, balance_shaft=balance, balanced=bool(balanced), net_power=power,
        element_names=params.element_names, element_kinds=tuple(e.kind for e in elements), deflection_matrix=R,
        element_stiffness=k, element_damping=c, element_scale=scale, mesh_frequency_ratios=tuple(ratios),
        characteristic_frequency=float(wc), characteristic_frequency_source=wc_src, characteristic_length=length,
        twist_scale=float(twist), static_element_force=static, natural_frequencies=params.natural_frequencies,
        coordinate_elements=tuple(coords), shaft_senses=tuple(int(sense[n]) for n in names),
        planet_names=tuple(planets), stages=tuple(stages), running_motion=u,
        rotation_map=extra_info["rotation_map"],
        element_phases=tuple(float(e.phase) for e in elements),
        reference_mesh_rate=ref.driver_teeth * abs(_relative_speed(ref, omega)),
    )
    return params, red


# The fields each reduced coefficient is made of, named when a reduction overflows.
_GEOMETRY = ("gear.inertia", "gear.base_radius", "shaft.inertia", "scales.frequency")
_TOPOLOGY_SOURCES = {
    "stiffness_matrix": ("mesh.mean_stiffness", "coupling.stiffness") + _GEOMETRY,
    "damping_matrix": ("mesh.damping", "coupling.damping") + _GEOMETRY,
    "element_damping": ("mesh.damping", "coupling.damping", "scales.frequency"),
    "force": ("shaft.torque", "scales.length") + _GEOMETRY,
    "force_harmonics": ("shaft.torque_harmonics", "scales.length") + _GEOMETRY,
    "backlash": ("mesh.half_backlash", "coupling.half_backlash", "scales.length"),
    "stiffness_harmonics": ("mesh.stiffness_harmonics",),
    "transmission_error_harmonics": ("mesh.transmission_error_harmonics", "scales.length"),
}


def _dimensionless(R, J, k, c, scale, wc, T, Th, elements, ratios, coords):
    """The general dimensionless parameters of a train, its static element forces and its rotation map.

    Coordinates are the deflections of the elements ``coords`` (independent rows R_c of R);
    the others are ``delta = Gamma delta_c`` with R = Gamma R_c.  With the element scales S
    (S_c those of the coordinates) the equations of motion q'' = R_c J^-1 (T - R^T (C delta' +
    K g(delta))) + e_c'' become q'' + D Gamma q' + W kappa g(Gamma q) = f with::

        W = S_c^-1 R_c J^-1 R^T K S / omega_c^2,   D = S_c^-1 R_c J^-1 R^T C S / omega_c,
        f = S_c^-1 R_c J^-1 T / omega_c^2,          Gamma = S^-1 (R R_c^+) S_c

    (for a tree R_c = R and Gamma = I: Eq. (4)-(5) for the paper's train).
    """
    E = len(elements)
    cidx = np.array(coords, dtype=int)
    Rc = R[cidx]
    Jinv = np.diag(1.0 / J)
    Sc_inv = np.diag(1.0 / scale[cidx])
    S = np.diag(scale)
    W = Sc_inv @ Rc @ Jinv @ R.T @ np.diag(k) @ S / wc**2
    D = Sc_inv @ Rc @ Jinv @ R.T @ np.diag(c) @ S / wc
    f = Sc_inv @ Rc @ Jinv @ T / wc**2
    fh = np.einsum("ij,jlc->ilc", Sc_inv @ Rc @ Jinv, Th) / wc**2 if Th.shape[1] else np.zeros((len(cidx), 0, 2))
    Rc_pinv = np.linalg.pinv(Rc)
    if len(cidx) == E:
        gamma = None
        coordinate_elements = None
    else:
        G = R @ Rc_pinv  # exact: every row of R is a combination of the rows of R_c
        G[np.abs(G) < 1e-13 * max(1.0, float(np.max(np.abs(G))))] = 0.0
        gamma = np.diag(1.0 / scale) @ G @ np.diag(scale[cidx])
        coordinate_elements = tuple(int(i) for i in cidx)
    params = SystemParameters(
        coordinate_names=tuple(elements[i].name for i in cidx), element_names=tuple(e.name for e in elements),
        stiffness_matrix=W, damping_matrix=D, force=f, backlash=np.array([e.half_backlash for e in elements]) / scale,
        frequency_ratios=tuple(ratios),
        stiffness_harmonics=_padded([_rotate(e.stiffness_harmonics, e.phase) for e in elements]),
        force_harmonics=fh,
        transmission_error_harmonics=_padded([_rotate(e.error_harmonics, e.phase) / s
                                              for e, s in zip(elements, scale)]),
        element_damping=c * wc / k, element_map=gamma, coordinate_elements=coordinate_elements,
    )
    try:
        static = params.static_deflection() * k * scale
    except np.linalg.LinAlgError:
        static = np.full(E, np.nan)
    # Rotations from deflections: theta = P (delta_c - e_c), P = (I - u u^T J / u^T J u) R_c^+ with the
    # running motion u (the null vector of R_c): the vibration about the running motion, with no momentum.
    null = np.linalg.svd(Rc)[2][-1] if Rc.shape[1] > Rc.shape[0] else np.zeros(Rc.shape[1])
    Ju = J * null
    den = float(null @ Ju)
    proj = np.eye(len(J)) - (np.outer(null, Ju) / den if den > 0 else 0.0)
    return params, static, {"rotation_map": proj @ Rc_pinv}


def fraction_text(x: Fraction) -> int | str:
    """A Fraction as an int when whole, else "p/q" (the model file's spelling)."""
    return int(x) if x.denominator == 1 else f"{x.numerator}/{x.denominator}"
