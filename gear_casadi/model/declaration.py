"""Gear trains declared in Python: the same elements as the topology form of a model file.

::

    import gear_casadi as gc

    train = gc.GearTrain(
        name="gear pair",
        shafts=[gc.Shaft("input", torque=100.0), gc.Shaft("output", torque=-50.0)],
        gears=[gc.Gear("pinion", shaft="input", teeth=25, base_radius=0.05, inertia=0.0046),
               gc.Gear("wheel", shaft="output", teeth=50, base_radius=0.10, inertia=0.074)],
        meshes=[gc.Mesh("mesh", gears=("pinion", "wheel"), mean_stiffness=5e8, damping_ratio=0.05,
                        half_backlash=30e-6, stiffness_harmonics=[(0.3, 0.0)])],
        length_scale=30e-6,
    )
    model = train.model()          # validated as a whole, exactly as a model file is

A train is plain data: :meth:`GearTrain.document` is the TOML document it stands for, and
:meth:`GearTrain.model` validates it with the model-file reader, so a Python-built train
and a file give the same errors and the same equations.  Scripts build families of trains
with :func:`dataclasses.replace`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .modelfile import GearTrainModel, parse_model

__all__ = ["Carrier", "Coupling", "Gear", "GearTrain", "Mesh", "PlanetaryStage", "Planets", "Shaft", "StageGear", "StageMesh"]


def _pairs(x) -> list[list[float]]:
    return [[float(c), float(s)] for c, s in np.asarray(x, dtype=float).reshape(-1, 2)] if len(x) else []


def _add_harmonics(out: dict, key: str, harmonics) -> None:
    """``out[key]`` = the [cos, sin] pairs of ``harmonics`` when there are any."""
    if len(harmonics):
        out[key] = _pairs(harmonics)


def _plain_number(x):
    return x.item() if isinstance(x, np.generic) else x


@dataclass(frozen=True)
class Shaft:
    """A rigid body turning as one: its own inertia (kg m^2, besides its gears'), mean torque (N m, in
    its running direction: > 0 drives, < 0 loads), torque harmonics ([cos, sin] N m per harmonic of the
    reference mesh frequency) and whether it is held at rest."""

    name: str
    inertia: float = 0.0
    torque: float = 0.0
    torque_harmonics: Sequence[Sequence[float]] = ()
    fixed: bool = False

    def document(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "inertia": _plain_number(self.inertia),
                               "torque": _plain_number(self.torque)}
        _add_harmonics(out, "torque_harmonics", self.torque_harmonics)
        if self.fixed:
            out["fixed"] = bool(self.fixed)
        return out


@dataclass(frozen=True)
class Gear:
    """A gear on a shaft: teeth, base radius (m), polar inertia (kg m^2)."""

    name: str
    shaft: str
    teeth: int
    base_radius: float
    inertia: float

    def document(self) -> dict[str, Any]:
        return {"name": self.name, "shaft": self.shaft, "teeth": _plain_number(self.teeth),
                "base_radius": _plain_number(self.base_radius), "inertia": _plain_number(self.inertia)}


@dataclass(frozen=True)
class Mesh:
    """A mesh between two gears, driver first: mean stiffness (N/m), damping (N s/m) or damping ratio,
    half backlash (m), stiffness and transmission-error harmonics per harmonic of its own mesh frequency,
    and a phase (its stiffness and error delayed by phase x its mesh period)."""

    name: str
    gears: tuple[str, str]
    mean_stiffness: float
    half_backlash: float
    damping: float | None = None
    damping_ratio: float | None = None
    stiffness_harmonics: Sequence[Sequence[float]] = ()
    transmission_error_harmonics: Sequence[Sequence[float]] = ()
    phase: float = 0.0

    def document(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "gears": list(self.gears),
                               "mean_stiffness": _plain_number(self.mean_stiffness),
                               "half_backlash": _plain_number(self.half_backlash)}
        if self.damping is not None:
            out["damping"] = _plain_number(self.damping)
        if self.damping_ratio is not None:
            out["damping_ratio"] = _plain_number(self.damping_ratio)
        out["stiffness_harmonics"] = _pairs(self.stiffness_harmonics)
        _add_harmonics(out, "transmission_error_harmonics", self.transmission_error_harmonics)
        if self.phase:
            out["phase"] = _plain_number(self.phase)
        return out


@dataclass(frozen=True)
class Coupling:
    """Torsional flexibility between two shafts: stiffness (N m/rad), damping (N m s/rad), half
    clearance (rad; 0 = none)."""

    name: str
    shafts: tuple[str, str]
    stiffness: float
    damping: float = 0.0
    half_backlash: float = 0.0

    def document(self) -> dict[str, Any]:
        return {"name": self.name, "shafts": list(self.shafts), "stiffness": _plain_number(self.stiffness),
                "damping": _plain_number(self.damping), "half_backlash": _plain_number(self.half_backlash)}


@dataclass(frozen=True)
class StageGear:
    """The sun or the ring of a planetary stage: its shaft, teeth, base radius (m), inertia (kg m^2)."""

    shaft: str
    teeth: int
    base_radius: float
    inertia: float

    def document(self) -> dict[str, Any]:
        return {"shaft": self.shaft, "teeth": _plain_number(self.teeth),
                "base_radius": _plain_number(self.base_radius), "inertia": _plain_number(self.inertia)}


@dataclass(frozen=True)
class Carrier:
    """The carrier of a planetary stage: its shaft and inertia (kg m^2)."""

    shaft: str
    inertia: float

    def document(self) -> dict[str, Any]:
        return {"shaft": self.shaft, "inertia": _plain_number(self.inertia)}


@dataclass(frozen=True)
class Planets:
    """Identical planets: count, teeth, base radius (m), inertia (kg m^2), mass (kg, 0: not counted in the
    carrier's inertia), angles (deg from planet 1 in the sense the sun turns relative to the carrier; None:
    equally spaced) and per-planet phase overrides (mesh periods)."""

    count: int
    teeth: int
    base_radius: float
    inertia: float
    mass: float = 0.0
    angles: Sequence[float] | None = None
    sun_mesh_phases: Sequence[float] | None = None
    ring_mesh_phases: Sequence[float] | None = None

    def document(self) -> dict[str, Any]:
        out: dict[str, Any] = {"count": _plain_number(self.count), "teeth": _plain_number(self.teeth),
                               "base_radius": _plain_number(self.base_radius), "inertia": _plain_number(self.inertia)}
        if self.mass:
            out["mass"] = _plain_number(self.mass)
        for key in ("angles", "sun_mesh_phases", "ring_mesh_phases"):
            value = getattr(self, key)
            if value is not None:
                out[key] = [float(x) for x in value]
        return out


@dataclass(frozen=True)
class StageMesh:
    """The sun-planet or ring-planet meshes of a stage: every key of a :class:`Mesh` but name and gears."""

    mean_stiffness: float
    half_backlash: float
    damping: float | None = None
    damping_ratio: float | None = None
    stiffness_harmonics: Sequence[Sequence[float]] = ()
    transmission_error_harmonics: Sequence[Sequence[float]] = ()
    phase: float = 0.0

    def document(self) -> dict[str, Any]:
        out = Mesh("m", ("a", "b"), self.mean_stiffness, self.half_backlash, self.damping, self.damping_ratio,
                   self.stiffness_harmonics, self.transmission_error_harmonics, self.phase).document()
        out.pop("name")
        out.pop("gears")
        return out


@dataclass(frozen=True)
class PlanetaryStage:
    """A planetary stage (docs/planetary.md): sun, ring and carrier on shafts of the train, its planets,
    and the sun-planet and ring-planet meshes (each planet's with its phase from the tooth counts)."""

    name: str
    sun: StageGear
    ring: StageGear
    carrier: Carrier
    planets: Planets
    sun_mesh: StageMesh
    ring_mesh: StageMesh
    sun_ring_phase: float | None = None
    pressure_angle: float | None = None

    def document(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name}
        for key in ("sun", "ring", "carrier", "planets", "sun_mesh", "ring_mesh"):
            out[key] = getattr(self, key).document()
        for key in ("sun_ring_phase", "pressure_angle"):
            if getattr(self, key) is not None:
                out[key] = _plain_number(getattr(self, key))
        return out


@dataclass(frozen=True)
class GearTrain:
    """A gear train: shafts, gears, meshes (the first is the reference mesh), couplings and planetary
    stages (the first stage's first sun-planet mesh is the reference mesh when there is no [[mesh]]).

    ``balance`` names the shaft whose mean torque balances the train; ``length_scale`` is b_c
    (m) and ``frequency_scale`` omega_c (rad/s; None: that of the reference mesh).
    """

    name: str
    shafts: Sequence[Shaft]
    gears: Sequence[Gear] = ()
    meshes: Sequence[Mesh] = ()
    couplings: Sequence[Coupling] = ()
    planetary: Sequence[PlanetaryStage] = ()
    length_scale: float = 30e-6
    frequency_scale: float | None = None
    balance: str | None = None
    description: str = ""
    source: str | None = field(default=None, compare=False)

    def document(self) -> dict[str, Any]:
        """The model-file document (a TOML-like mapping) this train stands for."""
        doc: dict[str, Any] = {"model": {"name": self.name}}
        if self.description:
            doc["model"]["description"] = self.description
        doc["shaft"] = [s.document() for s in self.shafts]
        if self.gears or not self.planetary:
            doc["gear"] = [g.document() for g in self.gears]
        if self.meshes or not self.planetary:
            doc["mesh"] = [m.document() for m in self.meshes]
        if self.couplings:
            doc["coupling"] = [c.document() for c in self.couplings]
        if self.planetary:
            doc["planetary"] = [p.document() for p in self.planetary]
        if self.balance is not None:
            doc["load"] = {"balance": self.balance}
        doc["scales"] = {"length": _plain_number(self.length_scale)}
        if self.frequency_scale is not None:
            doc["scales"]["frequency"] = _plain_number(self.frequency_scale)
        return doc

    def model(self) -> GearTrainModel:
        """The validated model; raises ModelFileError naming the element, exactly as for a file."""
        return parse_model(self.document(), source=self.source or f"GearTrain {self.name!r}")
