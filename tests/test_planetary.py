"""Planetary stages and closed loops (docs/planetary.md).

Checked against what is known independently of the reduction:

* Lin & Parker (1999): planet modes of multiplicity N - 1, with sun, ring and carrier at rest and
  a frequency that does not depend on their inertias (here also sqrt((k_s + k_r) r_p^2 / I_p)).
* Parker (2000): with identical, equally spaced planets, harmonic l of the rotational response
  to a mesh-frequency excitation vanishes unless l Z_s / N is an integer.
* Closed loops (a two-path train, a planetary stage with transmission errors and contact loss)
  against the equations of motion of the bodies, written out by hand here and integrated by
  scipy's DOP853.
* One planet with the carrier held is the idler train sun -> planet -> ring.
"""

from __future__ import annotations

import copy
import math
import tomllib
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import gear_casadi as gc
from gear_casadi import ModelFileError, load_model
from gear_casadi.cli import main
from gear_casadi.model.forces import element_deflections
from gear_casadi.model.modelfile import parse_model
from gear_casadi.model.rotations import natural_modes, shaft_rotations
from gear_casadi.periodic.orbit import solve_orbit

MODELS = Path(__file__).resolve().parents[1] / "models"
P3 = MODELS / "planetary_3p.toml"
P4 = MODELS / "planetary_4p.toml"


def raw(path: Path) -> dict:
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def stage_doc(count=3, sun=25, planet=35, **changes) -> dict:
    """planetary_3p with other tooth counts (one base pitch 1 mm), planets or keys."""
    doc = raw(P3)
    st = doc["planetary"][0]
    ring = sun + 2 * planet
    st["sun"].update(teeth=sun, base_radius=sun * 1e-3)
    st["ring"].update(teeth=ring, base_radius=ring * 1e-3)
    st["planets"].update(count=count, teeth=planet, base_radius=planet * 1e-3)
    for key, value in changes.items():
        table, _, name = key.partition(".")
        st[table][name] = value
    return doc


def model_of(doc, name="test") -> gc.GearTrainModel:
    return parse_model(doc, source=name)


# ---------------------------------------------------------------------------
# Kinematics and statics
# ---------------------------------------------------------------------------

def test_fixed_ring_reducer_kinematics_and_load_sharing():
    model = load_model(P3)
    red = model.reduction
    speeds = dict(zip(red.shaft_names, red.shaft_speeds))
    assert speeds == {"input": 1, "housing": 0, "output": Fraction(25, 120)}  # 1 / (1 + Z_r / Z_s)
    assert red.shaft_senses == (1, 1, 1)  # sun and carrier turn the same way
    assert red.shaft_torque[2] == pytest.approx(-480.0, rel=1e-14)  # balanced: 100 N m x 4.8
    # every mesh at the reference mesh frequency Z_s |Omega_s - Omega_c|; per carrier turn Z_r mesh periods
    assert set(red.mesh_frequency_ratios) == {1}
    assert red.reference_mesh_rate / speeds["output"] == 95
    # 100 N m on r_s = 25 mm shared by three planets, sun and ring meshes alike
    np.testing.assert_allclose(red.static_element_force, 100.0 / 0.025 / 3, rtol=1e-12)
    np.testing.assert_allclose(load_model(P4).reduction.static_element_force, 1000.0, rtol=1e-12)
    # 4 coordinates: the planets' 3 + sun-carrier 1 = (2 + N bodies) - 1 running motion
    assert model.coordinate_names == ("stage1.sun-planet1", "stage1.ring-planet1", "stage1.sun-planet2",
                                      "stage1.sun-planet3")


def test_star_and_solar_arrangements():
    """Carrier held: the ring turns backwards at Z_s / Z_r; sun held: the ring drives the carrier."""
    doc = raw(P3)
    doc["shaft"] = [{"name": "input", "torque": 100.0}, {"name": "frame", "fixed": True}, {"name": "output"}]
    st = doc["planetary"][0]
    st["ring"]["shaft"], st["carrier"]["shaft"] = "output", "frame"
    red = model_of(doc).reduction
    assert dict(zip(red.shaft_names, red.shaft_speeds))["output"] == Fraction(25, 95)
    assert red.shaft_senses == (1, 1, -1)  # the ring turns against the sun
    assert red.shaft_torque[2] == pytest.approx(-100.0 * 95 / 25, rel=1e-14)
    doc = raw(P3)
    doc["shaft"] = [{"name": "sunshaft", "fixed": True}, {"name": "input", "torque": 100.0}, {"name": "output"}]
    st = doc["planetary"][0]
    st["sun"]["shaft"], st["ring"]["shaft"], st["carrier"]["shaft"] = "sunshaft", "input", "output"
    red = model_of(doc).reduction
    speeds = dict(zip(red.shaft_names, red.shaft_speeds))
    assert speeds["output"] / speeds["input"] == Fraction(95, 120)  # Omega_c / Omega_r = Z_r / (Z_s + Z_r)


# ---------------------------------------------------------------------------
# Lin & Parker (1999): planet modes
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("count", [3, 4, 5])
def test_planet_modes_lin_parker(count):
    sun, teeth = {3: (25, 35), 4: (25, 35), 5: (40, 20)}[count]
    # (Z_s + Z_r) / N integer (120 teeth in both), and five planets of 20 teeth fit around a sun of 40
    model = model_of(stage_doc(count=count, sun=sun, planet=teeth))
    modes = natural_modes(model)
    w = model.reduction.natural_frequencies_rad_s
    planet = [i for i, t in enumerate(modes.types) if t == "planet"]
    assert len(planet) == count - 1, modes.types
    assert np.ptp(w[planet]) < 1e-9 * w[planet[0]]  # one frequency, multiplicity N - 1
    # the central members do not rotate in a planet mode
    central = [i for i, n in enumerate(modes.body_names) if "planet" not in n]
    assert np.max(np.abs(modes.shapes[np.ix_(central, planet)])) < 1e-9
    # the planet held between a fixed sun and ring: omega^2 = (k_s + k_r) r_p^2 / I_p
    st = model.reduction.stages[0]
    k = st.sun_mesh["stiffness"] + st.ring_mesh["stiffness"]
    assert w[planet[0]] == pytest.approx(math.sqrt(k * st.planet_radius**2 / st.planet_inertia), rel=1e-12)
    # ... and does not depend on the sun's, ring's or carrier's inertia (the rotational modes do)
    for key in ("sun.inertia", "carrier.inertia"):
        member = key.split(".")[0]
        heavier = model_of(stage_doc(count=count, sun=sun, planet=teeth,
                                     **{key: 7.0 * stage_doc()["planetary"][0][member]["inertia"]}))
        w2 = heavier.reduction.natural_frequencies_rad_s
        t2 = natural_modes(heavier).types
        p2 = [i for i, t in enumerate(t2) if t == "planet"]
        assert w2[p2[0]] == pytest.approx(w[planet[0]], rel=1e-12)
        rot, rot2 = [i for i in range(len(w)) if i not in planet], [i for i in range(len(w2)) if i not in p2]
        assert np.max(np.abs(w2[rot2] / w[rot] - 1)) > 1e-3


# ---------------------------------------------------------------------------
# Parker (2000): mesh-phasing suppression
# ---------------------------------------------------------------------------

ORDERS = 8


def _rotational_harmonics(doc, mesh_frequency=0.37):
    """Amplitudes (rad) per order 1..ORDERS of every body's rotation, linear regime (no backlash)."""
    st = doc["planetary"][0]
    te = [[1e-6 / h, 0.3e-6 / h] for h in range(1, ORDERS + 1)]
    for key in ("sun_mesh", "ring_mesh"):
        st[key].update(half_backlash=0.0, stiffness_harmonics=[], transmission_error_harmonics=te)
    model = model_of(doc)
    system = model.system()
    orbit = solve_orbit(system, mesh_frequency, harmonics=ORDERS, tol=1e-13)
    assert orbit.success, orbit.message
    Q = 64
    t = np.arange(Q) * orbit.period / Q
    theta = shaft_rotations(model).rotations(system, t, orbit.state(t).T, mesh_frequency)
    c = np.fft.rfft(theta, axis=0) / Q * 2
    return shaft_rotations(model).names, np.abs(c[1: ORDERS + 1]).T, model


@pytest.mark.parametrize("count, sun, planet", [(3, 25, 35), (4, 25, 35), (3, 24, 36), (4, 24, 34)],
                         ids=["N3-Zs25", "N4-Zs25", "N3-Zs24", "N4-Zs24"])
def test_mesh_phasing_suppresses_rotational_orders(count, sun, planet):
    names, amps, model = _rotational_harmonics(stage_doc(count=count, sun=sun, planet=planet))
    moving = [i for i, n in enumerate(names) if "planet" not in n]  # sun and carrier (the ring is held)
    assert len(moving) == 2
    top = np.max(amps[moving])
    for l in range(1, ORDERS + 1):
        a = np.max(amps[moving, l - 1])
        if (l * sun) % count == 0:
            assert a > 1e-3 * top, (l, a, top)
        else:
            assert a < 1e-12 * top, (l, a, top)  # round-off
    # in phase (every planet's meshes at once) nothing is suppressed
    doc = stage_doc(count=count, sun=sun, planet=planet)
    doc["planetary"][0]["planets"].update(sun_mesh_phases=[0.0] * count, ring_mesh_phases=[0.0] * count)
    names, amps, _ = _rotational_harmonics(doc)
    assert np.all(np.max(amps[moving], axis=0) > 1e-3 * np.max(amps[moving]))


# ---------------------------------------------------------------------------
# Closed loops against the bodies' equations written out here
# ---------------------------------------------------------------------------

def _bodies_integration(model, R, J, torque, elements, mesh_frequency, periods, x0_theta):
    """Integrate J theta'' = T - R^T (c delta' + k kappa(t) g(delta)), delta = R theta + e(t) (dimensionless time).

    ``elements``: per element (k, c, b, ratio, kappa [cos, sin] pairs, error [cos, sin] pairs (m), phase).
    Returns the element deflections (m) at t = j T / 16.
    """
    wc = model.reduction.characteristic_frequency
    lam = mesh_frequency

    def parts(t):
        kap, e, ed = [], [], []
        for k_, c_, b_, ratio, kh, eh, phase in elements:
            w = ratio * lam
            kk, ee, eed = 1.0, 0.0, 0.0
            for h, (a_, s_) in enumerate(kh, start=1):
                ph = h * w * t - 2 * math.pi * h * phase
                kk += a_ * math.cos(ph) + s_ * math.sin(ph)
            for h, (a_, s_) in enumerate(eh, start=1):
                ph = h * w * t - 2 * math.pi * h * phase
                ee += a_ * math.cos(ph) + s_ * math.sin(ph)
                eed += h * w * (-a_ * math.sin(ph) + s_ * math.cos(ph))
            kap.append(kk)
            e.append(ee)
            ed.append(eed)
        return np.array(kap), np.array(e), np.array(ed)

    k = np.array([x[0] for x in elements])
    c = np.array([x[1] for x in elements])
    b = np.array([x[2] for x in elements])
    F = len(J)

    def f(t, y):
        th, om = y[:F], y[F:]
        kap, e, ed = parts(t)
        d = R @ th + e
        dd = R @ om + ed * 1.0  # d/dtau
        g = d - np.clip(d, -b, b)
        force = c * wc * dd + k * kap * g  # N (delta' in m per dimensionless time: x omega_c)
        return np.concatenate([om, (torque - R.T @ force) / J / wc**2])

    T = 2 * math.pi / lam
    t_eval = np.arange(periods * 16 + 1) * T / 16
    sol = solve_ivp(f, (0.0, t_eval[-1]), np.concatenate([x0_theta, np.zeros(F)]), method="DOP853",
                    rtol=1e-11, atol=1e-16, t_eval=t_eval)
    assert sol.success, sol.message
    out = []
    for t, y in zip(sol.t, sol.y.T):
        out.append(R @ y[:F] + parts(t)[1])
    return sol.t, np.array(out)


def _compare(model, R, J, torque, elements, mesh_frequency, periods=12):
    """Both integrations from the static configuration of the bodies; the worst deflection difference / b_c."""
    # a static configuration of the bodies (kappa = 1, in contact, no error): from the model's static guess
    system = model.system()
    red = model.reduction
    delta_c = system.static_guess * red.element_scale[list(red.coordinate_elements or range(model.n_dof))]
    theta0 = shaft_rotations(model).matrix @ delta_c
    t, ref = _bodies_integration(model, R, J, torque, elements, mesh_frequency, periods, theta0)
    # the same initial state in coordinates: delta_c(0) = R_c theta0 + e_c(0)
    e0 = np.array([sum(a for a, _ in _rot(x[5], x[6], 1)) for x in elements])
    ed0 = np.array([sum(h * x[3] * mesh_frequency * s for h, (_, s) in enumerate(_rot(x[5], x[6], 1), 1))
                    for x in elements])
    ce = list(red.coordinate_elements or range(model.n_dof))
    scale = red.element_scale[ce]
    q0 = (R[ce] @ theta0 + e0[ce]) / scale
    v0 = ed0[ce] / scale
    sim = gc.simulate(system, mesh_frequency, transient=0, periods=periods, initial_state=np.concatenate([q0, v0]),
                      samples_per_period=16, rtol=1e-11, atol=1e-12)
    assert sim.success, sim.message
    ours = element_deflections(system, sim.t, sim.x, mesh_frequency) * red.element_scale[None, :]
    assert ours.shape == ref.shape
    return np.max(np.abs(ours - ref)) / red.characteristic_length, ref


def _rot(pairs, phase, _):
    """[cos, sin] pairs delayed by phase mesh periods (as the reduction does)."""
    out = []
    for h, (a, s) in enumerate(pairs, start=1):
        ang = 2 * math.pi * h * phase
        out.append((a * math.cos(ang) - s * math.sin(ang), a * math.sin(ang) + s * math.cos(ang)))
    return out


TWO_PATH = {
    "model": {"name": "two-path"},
    "shaft": [{"name": "A", "torque": 40.0}, {"name": "B", "inertia": 0.002}, {"name": "C", "inertia": 0.001},
              {"name": "D"}],
    "gear": [{"name": "a", "shaft": "A", "teeth": 20, "base_radius": 0.04, "inertia": 0.001},
             {"name": "b", "shaft": "B", "teeth": 30, "base_radius": 0.06, "inertia": 0.003},
             {"name": "c", "shaft": "C", "teeth": 30, "base_radius": 0.06, "inertia": 0.003},
             {"name": "b2", "shaft": "B", "teeth": 25, "base_radius": 0.05, "inertia": 0.002},
             {"name": "c2", "shaft": "C", "teeth": 25, "base_radius": 0.05, "inertia": 0.002},
             {"name": "d", "shaft": "D", "teeth": 50, "base_radius": 0.10, "inertia": 0.03}],
    "mesh": [
        {"name": "ab", "gears": ["a", "b"], "mean_stiffness": 3e8, "damping": 800.0, "half_backlash": 10e-6,
         "stiffness_harmonics": [[0.25, 0.05]], "transmission_error_harmonics": [[3e-6, 1e-6]]},
        {"name": "ac", "gears": ["a", "c"], "mean_stiffness": 2.5e8, "damping": 600.0, "half_backlash": 10e-6,
         "stiffness_harmonics": [[0.2, 0.0]], "transmission_error_harmonics": [[2e-6, 0.0]], "phase": 0.3},
        {"name": "bd", "gears": ["b2", "d"], "mean_stiffness": 4e8, "damping": 900.0, "half_backlash": 10e-6,
         "stiffness_harmonics": [[0.15, 0.0]], "transmission_error_harmonics": [[1e-6, 2e-6]]},
        {"name": "cd", "gears": ["c2", "d"], "mean_stiffness": 3.5e8, "damping": 700.0, "half_backlash": 10e-6,
         "stiffness_harmonics": [[0.1, 0.1]], "transmission_error_harmonics": [[1.5e-6, 0.0]], "phase": 0.55},
    ],
    "load": {"balance": "D"},
    "scales": {"length": 10e-6},
}


def test_two_path_train_against_the_bodies_equations():
    """One pinion drives two gears that both drive one output gear: a closed loop of four meshes."""
    model = model_of(copy.deepcopy(TWO_PATH), "two-path")
    red = model.reduction
    assert model.n_dof == 3 and model.system_parameters.element_map is not None
    speeds = dict(zip(red.shaft_names, red.shaft_speeds))
    assert speeds == {"A": 1, "B": Fraction(2, 3), "C": Fraction(2, 3), "D": Fraction(1, 3)}
    assert red.mesh_frequency_ratios == (1, 1, Fraction(5, 6), Fraction(5, 6))
    # by hand: each shaft in its running direction, delta = r_driver theta_driver - r_driven theta_driven + e
    R = np.array([[0.04, -0.06, 0.0, 0.0], [0.04, 0.0, -0.06, 0.0], [0.0, 0.05, 0.0, -0.10], [0.0, 0.0, 0.05, -0.10]])
    J = np.array([0.001, 0.002 + 0.003 + 0.002, 0.001 + 0.003 + 0.002, 0.03])
    torque = np.array([40.0, 0.0, 0.0, -120.0])
    # the reduction delays kappa and e by the phase: the undelayed pairs and the phase
    elements = [(m["mean_stiffness"], m["damping"], m["half_backlash"], float(ratio),
                 [tuple(p) for p in m["stiffness_harmonics"]], [tuple(p) for p in m["transmission_error_harmonics"]],
                 m.get("phase", 0.0)) for m, ratio in zip(TWO_PATH["mesh"], red.mesh_frequency_ratios)]
    np.testing.assert_allclose(red.deflection_matrix, R, rtol=0, atol=1e-15)
    err, ref = _compare(model, R, J, torque, elements, mesh_frequency=0.9)
    print(f"\ntwo-path train: gear_casadi (CVODES) vs the bodies' equations (DOP853): {err:.2e} b_c")
    assert err < 1e-5
    # the motion crosses the dead zones (contact loss), so the switching surfaces are exercised
    assert np.any(np.abs(ref) < 10e-6)


def test_planetary_stage_against_the_bodies_equations():
    """Three planets with transmission errors and contact loss, against Lin & Parker's torsional equations."""
    doc = raw(P3)
    doc["shaft"][0]["torque"] = 15.0
    st = doc["planetary"][0]
    st["sun_mesh"]["transmission_error_harmonics"] = [[4e-6, 1e-6], [1e-6, 0.0]]
    st["ring_mesh"]["transmission_error_harmonics"] = [[3e-6, 0.0]]
    model = model_of(doc, "stage")
    red = model.reduction
    assert model.system().switching_offset is not None  # the loops carry errors into the chords
    # bodies: input (sun), output (carrier), planets 1..3, counter-clockwise = running direction here
    rs, rp, rr = 0.025, 0.035, 0.095
    R = []
    for k in range(3):
        row_s = np.zeros(5)
        row_s[[0, 1, 2 + k]] = rs, -(rs + rp), rp  # delta_sn = r_s th_s + r_p phi_n - (r_s + r_p) th_c
        row_r = np.zeros(5)
        row_r[[1, 2 + k]] = -(rr - rp), -rp  # delta_rn = r_r th_r - r_p phi_n - (r_r - r_p) th_c, ring held
        R += [row_s, row_r]
    R = np.array(R)
    # the planets turn backwards: in their running direction phi_run = -phi
    R_run = R * np.array([1, 1, -1, -1, -1])[None, :]
    np.testing.assert_allclose(red.deflection_matrix, R_run, rtol=0, atol=1e-15)
    J = np.array([0.0005, 0.02, 0.0008, 0.0008, 0.0008])  # the sun (the input shaft has none of its own), carrier
    torque = np.array([15.0, -15.0 * 4.8, 0.0, 0.0, 0.0])
    phases = red.element_phases
    elements = []
    for i, name in enumerate(red.element_names):
        mesh = st["sun_mesh"] if ".sun-" in name else st["ring_mesh"]
        elements.append((mesh["mean_stiffness"], red.element_damping[i], mesh["half_backlash"], 1.0,
                         [tuple(p) for p in mesh["stiffness_harmonics"]],
                         [tuple(p) for p in mesh["transmission_error_harmonics"]], phases[i]))
    err, ref = _compare(model, R, J, torque, elements, mesh_frequency=0.8)
    print(f"\nplanetary stage with errors: gear_casadi (CVODES) vs the bodies' equations (DOP853): {err:.2e} b_c")
    assert err < 1e-5
    assert np.any(np.abs(ref) < 20e-6)  # contact loss


def test_one_planet_with_the_carrier_held_is_an_idler_train():
    doc = raw(P3)
    doc["shaft"] = [{"name": "input", "torque": 100.0}, {"name": "frame", "fixed": True}, {"name": "output"}]
    st = doc["planetary"][0]
    st["ring"]["shaft"], st["carrier"]["shaft"] = "output", "frame"
    st["planets"]["count"] = 1
    stage = model_of(doc, "one planet")
    gamma_rs = stage.reduction.element_phases[1]
    assert gamma_rs == 0.0  # Z_p = 35 is odd: (Z_p - 1) / 2 = 17
    idler = {
        "model": {"name": "idler"},
        "shaft": [{"name": "input", "torque": 100.0}, {"name": "planet"}, {"name": "output"}],
        "gear": [{"name": "sun", "shaft": "input", "teeth": 25, "base_radius": 0.025, "inertia": 0.0005},
                 {"name": "planet", "shaft": "planet", "teeth": 35, "base_radius": 0.035, "inertia": 0.0008},
                 {"name": "ring", "shaft": "output", "teeth": 95, "base_radius": 0.095, "inertia": 0.05}],
        "mesh": [dict(name="sun-planet", gears=["sun", "planet"], **st["sun_mesh"]),
                 dict(name="planet-ring", gears=["planet", "ring"], **st["ring_mesh"])],
        "load": {"balance": "output"},
        "scales": doc["scales"],
    }
    chain = model_of(idler, "idler")
    a, b = stage.system_parameters, chain.system_parameters
    assert a.element_map is None  # no loop with one planet
    for field in ("stiffness_matrix", "damping_matrix", "force", "backlash", "stiffness_harmonics",
                  "element_damping"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=1e-12, atol=1e-14, err_msg=field)
    np.testing.assert_allclose(stage.natural_frequencies, chain.natural_frequencies, rtol=1e-12)
    assert stage.reduction.characteristic_frequency == pytest.approx(chain.reduction.characteristic_frequency,
                                                                      rel=1e-12)


# ---------------------------------------------------------------------------
# Downstream: harmonic balance, stability and NI on a stage with contact loss
# ---------------------------------------------------------------------------

def test_harmonic_balance_matches_integration_on_a_stage_with_contact_loss():
    doc = raw(P3)
    doc["shaft"][0]["torque"] = 20.0
    # planets in phase: the first harmonic drives the first rotational mode (0.87), the teeth separate
    doc["planetary"][0]["planets"].update(sun_mesh_phases=[0.0] * 3, ring_mesh_phases=[0.0] * 3)
    model = model_of(doc)
    system = model.system()
    lam = 0.9
    orbit = solve_orbit(system, lam, harmonics=24)
    assert orbit.success
    x0 = orbit.state(0.0)
    sim = gc.simulate(system, lam, transient=300, periods=8, initial_state=x0, rtol=1e-10, atol=1e-12)
    assert sim.period_multiple == 1
    np.testing.assert_allclose(orbit.rms, sim.rms, rtol=5e-3)
    assert np.min(element_deflections(system, sim.t, sim.x, lam)) < model.system_parameters.backlash[0]


# ---------------------------------------------------------------------------
# Bad input: every geometry problem named
# ---------------------------------------------------------------------------

def _set(path: str, value):
    def change(doc):
        st = doc["planetary"][0]
        keys = path.split(".")
        target = st
        for k in keys[:-1]:
            target = target[k]
        if value is None:
            target.pop(keys[-1])
        else:
            target[keys[-1]] = value
    return change


def _fix(name):
    def change(doc):
        for s in doc["shaft"]:
            if s["name"] == name:
                s["fixed"] = True
                s.pop("torque", None)
        doc.pop("load", None)
    return change


BAD = [
    ("ring-teeth", _set("ring.teeth", 94), "planetary.stage1.ring.teeth", ["Z_r = Z_s + 2 Z_p", "95", "got 94"]),
    ("planet-radius", _set("planets.base_radius", 0.036), "planetary.stage1.planets.base_radius",
     ["teeth and base radii disagree", "0.035"]),
    ("cannot-assemble", _set("planets.angles", [0.0, 120.0, 241.0]), "planetary.stage1.planets.angles",
     ["planet 3 at 241 deg cannot be assembled", "multiples of 360 / (Z_s + Z_r) = 3 deg"]),
    ("equal-spacing-impossible", _set("planets.count", 7), "planetary.stage1.planets.angles",
     ["(Z_s + Z_r) / N = 120/7", "give angles"]),
    ("planets-overlap", _set("planets.angles", [0.0, 60.0, 120.0]), "planetary.stage1.planets.angles",
     ["planets 1 and 2 are 60 deg apart", "tip circles", "overlap"]),
    ("too-many-planets", _set("planets.count", 6), "planetary.stage1.planets.count",
     ["60 deg apart", "overlap"]),
    ("same-shaft", _set("carrier.shaft", "input"), "planetary.stage1.carrier.shaft",
     ["the sun and the carrier are both on shaft 'input'"]),
    ("unknown-member-shaft", _set("ring.shaft", "housng"), "planetary.stage1.ring.shaft",
     ["unknown shaft 'housng' (did you mean 'housing'?)"]),
    ("two-held", _fix("output"), "planetary.stage1.carrier.shaft", ["ring and the carrier are both on fixed shafts"]),
    ("unknown-key", _set("planets.inertias", 1.0), "planetary.stage1.planets.inertias",
     ["unknown key (did you mean 'inertia'?)"]),
    ("mesh-key", _set("sun_mesh.gears", ["a", "b"]), "planetary.stage1.sun_mesh.gears",
     ["unknown key", "without name and gears"]),
    ("no-damping", _set("ring_mesh.damping_ratio", None), "planetary.stage1.ring_mesh.damping",
     ["exactly one of damping"]),
    ("angles-length", _set("planets.angles", [0.0, 120.0]), "planetary.stage1.planets.angles",
     ["a list of 3 finite numbers"]),
    ("planet-count-zero", _set("planets.count", 0), "planetary.stage1.planets.count", ["positive integer"]),
    ("kappa-negative", _set("ring_mesh.stiffness_harmonics", [[1.1, 0.0]]),
     "planetary.stage1.ring_mesh.stiffness_harmonics", ["positive"]),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_planetary(tmp_path, capsys, case):
    from test_topology import assert_one_line_error, dump_toml

    _, change, field, fragments = case
    doc = raw(P3)
    change(doc)
    path = tmp_path / "bad_stage.toml"
    path.write_text(dump_toml(doc), encoding="utf-8")
    assert_one_line_error(capsys, path, field, *fragments)


def test_a_differential_has_two_running_motions(tmp_path, capsys):
    from test_topology import assert_one_line_error, dump_toml

    doc = raw(P3)
    doc["shaft"][1].pop("fixed")
    doc["shaft"][1]["torque"] = 0.0
    path = tmp_path / "differential.toml"
    path.write_text(dump_toml(doc), encoding="utf-8")
    assert_one_line_error(capsys, path, "planetary", "can turn in 2 independent ways")


def test_info_reports_the_stage(capsys):
    assert main(["info", str(P4), "--json"]) == 0
    import json

    s = json.loads(capsys.readouterr().out)
    st = s["stages"][0]
    assert st["ratio_fixed_ring"] == pytest.approx(4.8)
    assert st["load_sharing"] == pytest.approx([0.25] * 4)
    assert st["mesh_frequency_per_speed"]["carrier"] == pytest.approx(95.0)
    assert [st["mesh_phases"][f"stage1.sun-planet{k}"] for k in range(1, 5)] == pytest.approx([0, 0.25, 0.5, 0.75])
    assert s["mode_types"].count("planet") == 3
    assert main(["info", str(P3)]) == 0
    text = capsys.readouterr().out
    assert "mode types:" in text and "planet" in text and "ratio with the ring held" in text


def test_a_stage_declared_in_python_equals_the_file():
    mesh = dict(damping_ratio=0.05, half_backlash=20e-6, stiffness_harmonics=[(0.2, 0.0), (0.08, 0.0), (0.04, 0.0)])
    train = gc.GearTrain(
        name="planetary-3p",
        shafts=[gc.Shaft("input", torque=100.0), gc.Shaft("housing", fixed=True), gc.Shaft("output")],
        planetary=[gc.PlanetaryStage(
            "stage1",
            sun=gc.StageGear("input", teeth=25, base_radius=0.025, inertia=0.0005),
            ring=gc.StageGear("housing", teeth=95, base_radius=0.095, inertia=0.05),
            carrier=gc.Carrier("output", inertia=0.02),
            planets=gc.Planets(count=3, teeth=35, base_radius=0.035, inertia=0.0008),
            sun_mesh=gc.StageMesh(mean_stiffness=4e8, **mesh), ring_mesh=gc.StageMesh(mean_stiffness=5e8, **mesh),
        )],
        balance="output", length_scale=20e-6,
    )
    a, b = train.model().system_parameters, load_model(P3).system_parameters
    for field in ("stiffness_matrix", "damping_matrix", "force", "stiffness_harmonics", "element_map"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    with pytest.raises(ModelFileError, match="planetary.stage1.ring.teeth"):
        import dataclasses

        dataclasses.replace(train, planetary=[dataclasses.replace(
            train.planetary[0], ring=gc.StageGear("housing", teeth=96, base_radius=0.096, inertia=0.05))]).model()


def test_overrides_and_studies_reach_the_stage():
    model = load_model(P3)
    stiffer = model.with_overrides({"planetary.stage1.sun_mesh.mean_stiffness": 6e8})
    assert list(stiffer.reduction.element_stiffness[0::2]) == [6e8] * 3
    w = stiffer.reduction.natural_frequencies_rad_s[[i for i, t in enumerate(natural_modes(stiffer).types)
                                                     if t == "planet"][0]]
    assert w == pytest.approx(math.sqrt((6e8 + 5e8) * 0.035**2 / 0.0008), rel=1e-12)
    with pytest.raises(ModelFileError, match="did you mean 'planetary.stage1.sun_mesh.mean_stiffness'"):
        model.with_overrides({"planetary.stage1.sun_mesh.mean_stifness": 1.0})


def test_shaft_harmonics_of_a_gear_pair_by_hand(capsys):
    """The pinion's vibratory rotation about the running motion: theta_1 = delta I_2 r_1 / (I_2 r_1^2 + I_1 r_2^2)."""
    import json

    path = MODELS / "gear_pair.toml"
    assert main(["simulate", str(path), "-L", "0.8", "--json", "--transient", "200", "--periods", "4"]) == 0
    s = json.loads(capsys.readouterr().out)
    doc = raw(path)
    g = {x["name"]: x for x in doc["gear"]}
    r1, r2, i1, i2 = g["pinion"]["base_radius"], g["wheel"]["base_radius"], g["pinion"]["inertia"], g["wheel"]["inertia"]
    bc = doc["scales"]["length"]
    amps = np.array(s["amplitudes"][0]) * bc  # m
    np.testing.assert_allclose(s["shaft_harmonics"]["input"], amps * i2 * r1 / (i2 * r1**2 + i1 * r2**2),
                               rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(s["shaft_harmonics"]["output"], amps * i1 * r2 / (i2 * r1**2 + i1 * r2**2),
                               rtol=1e-9, atol=1e-18)
    assert len(s["shaft_harmonics"]["input"]) == len(s["orders"])


@pytest.mark.parametrize("name", ["al_shyyab_2005", "al_shyyab_2005_dimensionless", "planetary_4p"])
def test_shaft_harmonics_for_every_form(capsys, name):
    import json

    assert main(["simulate", name, "-L", "1.3", "--json", "--transient", "100", "--periods", "4"]) == 0
    s = json.loads(capsys.readouterr().out)
    if name.endswith("dimensionless"):
        assert s["shaft_harmonics"] == {} and "no radii" in s["shaft_harmonics_note"]
        return
    names = {"al_shyyab_2005": {"input", "intermediate", "output"},
             "planetary_4p": {"input", "output"} | {f"stage1.planet{k}" for k in range(1, 5)}}[name]
    assert set(s["shaft_harmonics"]) == names
    for amps in s["shaft_harmonics"].values():
        assert len(amps) == len(s["orders"]) and all(np.isfinite(amps))
    # the rotations reproduce the coordinates: R theta = b_c p - e (no error here)
    model = load_model(MODELS / f"{name}.toml")
    rot = shaft_rotations(model)
    system = model.system()
    sim = gc.simulate(system, 1.3, transient=50, periods=2)
    theta = rot.rotations(system, sim.t, sim.x, 1.3)
    if model.form == "topology":
        R = model.reduction.deflection_matrix[list(model.reduction.coordinate_elements)]
    else:
        d = model.dimensional
        r1, r2, r3, r4 = d.base_radius
        R = np.array([[r1, -r2, 0.0], [0.0, r3, -r4]])
    np.testing.assert_allclose(theta @ R.T, sim.x[:, : model.n_dof] * rot.scale[None, :], rtol=1e-10,
                               atol=1e-12 * np.max(np.abs(sim.x[:, : model.n_dof] * rot.scale[None, :])))


@pytest.mark.parametrize("mesh_frequency", [0.9, 1.3])
def test_floquet_product_method_on_a_loop_with_transmission_errors(mesh_frequency):
    """The dead zones of the chord meshes move with the errors the loops carry: the product method
    splits its steps at the true switching times (switching + switching_offset) and agrees with CVODES."""
    from gear_casadi import fourier
    from gear_casadi.stability.floquet import floquet_multipliers, monodromy_from_state

    doc = raw(P3)
    st = doc["planetary"][0]
    st["sun_mesh"]["transmission_error_harmonics"] = [[3e-6, 0.0]]
    st["ring_mesh"]["transmission_error_harmonics"] = [[2e-6, 1e-6]]
    model = model_of(doc)
    system = model.system()
    lam = mesh_frequency
    sim = gc.simulate(system, lam, transient=400, periods=4, rtol=1e-11, atol=1e-13)
    assert sim.period_multiple == 1
    x0 = sim.final_state
    one = gc.simulate(system, lam, transient=0, periods=1, initial_state=x0, samples_per_period=512, rtol=1e-12,
                      atol=1e-14)
    C = fourier.coefficients_from_samples(one.x[:-1, : system.n_dof], 200)  # the shot orbit, R = 200
    d = element_deflections(system, one.t, one.x, lam)
    b = model.system_parameters.backlash
    assert np.min(d) < b[0]  # contact loss
    # the true switching times: sign changes of delta_e -+ b_e on the 512 samples
    s = np.concatenate([d - b[None, :], d + b[None, :]], axis=1)
    crossings = int(np.sum(np.sign(s[1:]) != np.sign(s[:-1])))
    prod = floquet_multipliers(system, C, lam, 1)
    cv = monodromy_from_state(system, x0, lam)
    assert len(prod.switching_times) == crossings
    dist = np.max(np.abs(np.sort_complex(prod.multipliers) - np.sort_complex(cv.multipliers)))
    print(f"\nloop with errors at Lambda = {lam}: {crossings} switchings, product vs CVODES multipliers {dist:.1e}")
    assert dist < 1e-6


def test_default_samples_keep_the_symmetry_of_sequentially_phased_planets():
    """Meshes delayed by 1/N period: HB samples a multiple of N, so that with contact loss the sun still
    sees only the orders l Z_s / N an integer (a power-of-two grid leaks ~1e-3 into order 1)."""
    from gear_casadi.periodic.harmonic_balance import hb_functions

    doc = raw(P3)
    doc["planetary"][0]["sun_mesh"]["transmission_error_harmonics"] = [[2e-6, 0.0]]
    model = model_of(doc)
    system = model.system()
    assert system.sample_multiple == 3 and hb_functions(system, harmonics=12).samples == 192
    lam = 1.2
    leak = {}
    for samples in (None, 128):
        orbit = solve_orbit(system, lam, harmonics=12, samples=samples)
        assert orbit.success
        t = np.arange(64) * orbit.period / 64
        assert np.min(element_deflections(system, t, orbit.state(t).T, lam)) < 1.0  # contact loss
        sun = shaft_rotations(model).rotations(system, t, orbit.state(t).T, lam)[:, 0]
        c = np.abs(np.fft.rfft(sun)) / 32
        leak[samples] = max(c[1], c[2]) / c[3]
    print(f"\norders 1, 2 over order 3 of the sun's rotation: {leak[None]:.1e} (192 samples), "
          f"{leak[128]:.1e} (128 samples)")
    assert leak[None] < 1e-10 < leak[128]
