"""The topology form of a model file ([[shaft]], [[gear]], [[mesh]], [[coupling]]), checked independently.

Every expected number here is computed in the test from the raw TOML numbers (tomllib) or from
the paper's two-mesh model, never read back from the reduction under test.  Tolerances are stated
at each assertion.  ``pytest -s`` prints the flexible-shaft convergence table and the measured
errors of the integration and harmonic-balance comparisons.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
from collections import deque
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

import gear_casadi as gc
from gear_casadi import ModelFileError, load_model
from gear_casadi.cli import main
from gear_casadi.stability.floquet import monodromy_from_state

MODELS = Path(__file__).resolve().parents[1] / "models"
BASELINE = MODELS / "al_shyyab_2005.toml"
TOPOLOGY = MODELS / "al_shyyab_2005_topology.toml"
BALANCED = MODELS / "al_shyyab_2005_balanced.toml"
FLEXIBLE = MODELS / "al_shyyab_2005_flexible_shaft.toml"
GEAR_PAIR = MODELS / "gear_pair.toml"
IDLER = MODELS / "idler_train.toml"
CHAIN = MODELS / "three_mesh_chain.toml"


def raw(path: Path) -> dict:
    return tomllib.loads(path.read_text(encoding="utf-8"))


def row(doc: dict, table: str, name: str) -> dict:
    """The [[table]] entry called ``name`` (a live reference into doc)."""
    return next(r for r in doc[table] if r.get("name") == name)


@pytest.fixture(scope="module")
def baseline():
    return load_model(BASELINE)


@pytest.fixture(scope="module")
def topology():
    return load_model(TOPOLOGY)


@pytest.fixture(scope="module")
def flipped(topology):
    """The paper's train with mesh p2 declared gear 3 first: its coordinate is -p2."""
    return topology.with_overrides({"mesh.p2.gears": ["gear3", "gear4"]})


# ---------------------------------------------------------------------------
# 1. Table 1: the topology file reproduces the paper's two-mesh model
# ---------------------------------------------------------------------------

def test_topology_reproduces_table1_coefficients(baseline, topology):
    a, b = baseline.system_parameters, topology.system_parameters
    assert topology.form == "topology" and baseline.form == "dimensional"
    assert a.coordinate_names == b.coordinate_names == ("p1", "p2")
    assert b.element_map is None
    for name in ("stiffness_matrix", "damping_matrix", "force", "backlash", "stiffness_harmonics",
                 "element_damping"):
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.shape == y.shape, name
        np.testing.assert_allclose(y, x, rtol=1e-12, atol=0, err_msg=name)
    assert a.force_harmonics.size == b.force_harmonics.size == 0
    assert a.transmission_error_harmonics.size == b.transmission_error_harmonics.size == 0
    assert b.frequency_ratios == a.frequency_ratios == (Fraction(1), Fraction(1))
    assert topology.reduction.mesh_frequency_ratios == (Fraction(1), Fraction(1))
    np.testing.assert_allclose(topology.natural_frequencies, baseline.natural_frequencies, rtol=1e-12, atol=0)
    np.testing.assert_allclose(topology.reduction.natural_frequencies_rad_s,
                               baseline.reduction.natural_frequencies_rad_s, rtol=1e-12, atol=0)
    np.testing.assert_allclose(topology.static_element_force, baseline.static_element_force, rtol=1e-12, atol=0)
    assert topology.reduction.characteristic_frequency == baseline.reduction.characteristic_frequency == 9874.0
    # the built systems carry the same numbers
    np.testing.assert_allclose(topology.system().theta, baseline.system().theta, rtol=1e-12, atol=0)


def test_reversed_mesh_flips_its_coordinate(baseline, flipped):
    """p2 declared gears ["gear3", "gear4"]: W -> diag(s) W diag(s), f -> s f with s = [1, -1]."""
    s = np.array([1.0, -1.0])
    S = np.diag(s)
    a, b = baseline.system_parameters, flipped.system_parameters
    np.testing.assert_allclose(b.stiffness_matrix, S @ a.stiffness_matrix @ S, rtol=1e-12, atol=0)
    np.testing.assert_allclose(b.damping_matrix, S @ a.damping_matrix @ S, rtol=1e-12, atol=0)
    np.testing.assert_allclose(b.force, s * a.force, rtol=1e-12, atol=0)
    assert b.force[1] < 0 < a.force[1]
    np.testing.assert_allclose(b.backlash, a.backlash, rtol=1e-12, atol=0)
    np.testing.assert_allclose(b.stiffness_harmonics, a.stiffness_harmonics, rtol=1e-12, atol=0)
    np.testing.assert_allclose(b.element_damping, a.element_damping, rtol=1e-12, atol=0)
    assert b.frequency_ratios == a.frequency_ratios
    np.testing.assert_allclose(flipped.natural_frequencies, baseline.natural_frequencies, rtol=1e-12, atol=0)
    np.testing.assert_allclose(flipped.static_element_force, s * baseline.static_element_force, rtol=1e-12, atol=0)
    # the deflection matrix row of p2 is the negative of the file's (gear 4 first)
    r = flipped.reduction.deflection_matrix
    np.testing.assert_array_equal(r[1], [0.0, 0.10, -0.05])


@pytest.fixture(scope="module")
def upper_period_doublings(baseline, topology, flipped):
    """The 1T branch from Lambda = 4.2 down to 3.3 of each model and its period-doublings."""
    out = {}
    for name, model in (("baseline", baseline), ("topology", topology), ("flipped", flipped)):
        fr = gc.frequency_response(model.system(), start=4.2, stop=3.3, harmonics=12)
        branch = fr.branches[0]
        assert branch.success, branch.message
        out[name] = sorted(p.mesh_frequency for p in branch.period_doublings())
    return out


def test_period_doublings_of_the_topology_match_the_paper_model(upper_period_doublings):
    base = upper_period_doublings["baseline"]
    print(f"\n1T period-doublings in (3.3, 4.2): {upper_period_doublings}")
    assert len(base) == 2
    # the paper: 1T is unstable in (3.5, 3.92)
    assert base[0] == pytest.approx(3.51, abs=0.02)
    assert base[1] == pytest.approx(3.92, abs=0.02)
    for name in ("topology", "flipped"):
        other = upper_period_doublings[name]
        assert len(other) == 2, name
        np.testing.assert_allclose(other, base, rtol=0, atol=1e-8, err_msg=name)


# ---------------------------------------------------------------------------
# 2. The balanced train
# ---------------------------------------------------------------------------

def test_balanced_train_has_the_equation2_load():
    model = load_model(BALANCED)
    red = model.reduction
    assert red.balanced is True
    assert red.balance_shaft == "output"
    doc = raw(BALANCED)
    r = {g["name"]: g["base_radius"] for g in doc["gear"]}
    t1 = row(doc, "shaft", "input")["torque"]
    # T4 = -r2 r4 T1 / (r1 r3) = -25 N m; mesh forces T1 / r1 = 1000 N and -T4 / r4 = 500 N
    t4 = -r["gear2"] * r["gear4"] * t1 / (r["gear1"] * r["gear3"])
    assert t4 == pytest.approx(-25.0, rel=1e-12)
    np.testing.assert_allclose(red.shaft_torque, [t1, 0.0, t4], rtol=1e-12, atol=0)
    np.testing.assert_allclose(model.static_element_force, [1000.0, 500.0], rtol=1e-12, atol=0)
    np.testing.assert_allclose(model.static_element_force, [t1 / r["gear1"], -t4 / r["gear4"]], rtol=1e-12)
    assert abs(red.net_power) <= 1e-12 * abs(t1)


def test_paper_reading_is_not_balanced(topology):
    red = topology.reduction
    assert red.balanced is False
    assert red.balance_shaft is None
    # T1 Omega1 + T4 Omega4 = 100 * 1 + 25 * 4 per unit speed of the input shaft
    assert red.net_power == pytest.approx(200.0, rel=1e-12)
    np.testing.assert_allclose(red.shaft_torque, [100.0, 0.0, 25.0], rtol=0, atol=0)


# ---------------------------------------------------------------------------
# 3. The gear pair
# ---------------------------------------------------------------------------

def test_gear_pair_by_hand():
    doc = raw(GEAR_PAIR)
    model = load_model(GEAR_PAIR)
    red = model.reduction
    p, w = row(doc, "gear", "pinion"), row(doc, "gear", "wheel")
    mesh = row(doc, "mesh", "mesh")
    ip, iw, rp, rw = p["inertia"], w["inertia"], p["base_radius"], w["base_radius"]
    k, zeta, bc = mesh["mean_stiffness"], mesh["damping_ratio"], doc["scales"]["length"]
    t_in = row(doc, "shaft", "input")["torque"]
    m_eq = ip * iw / (rp**2 * iw + rw**2 * ip)
    wn = math.sqrt(k / m_eq)
    np.testing.assert_allclose(red.natural_frequencies_rad_s, [wn], rtol=1e-12)
    # omega_c is that of the reference mesh, so the dimensionless natural frequency is 1
    assert red.characteristic_frequency == pytest.approx(wn, rel=1e-12)
    np.testing.assert_allclose(model.natural_frequencies, [1.0], rtol=1e-12)
    # static deflection T_in / (r_p k), in metres
    x_static = t_in / (rp * k)
    assert x_static == pytest.approx(4e-6, rel=1e-12)
    np.testing.assert_allclose(model.static_element_force / k, [x_static], rtol=1e-12)
    np.testing.assert_allclose(model.system_parameters.force * bc, [x_static], rtol=1e-12)
    np.testing.assert_allclose(model.system_parameters.static_deflection() * bc, [x_static], rtol=1e-12)
    # balanced: the wheel takes -T_in r_w / r_p = -200 N m
    np.testing.assert_allclose(red.shaft_torque, [t_in, -t_in * rw / rp], rtol=1e-12)
    # damping_ratio means c = 2 zeta sqrt(k m) with m of the two gears' own inertias
    c = 2 * zeta * math.sqrt(k * m_eq)
    np.testing.assert_allclose(red.element_damping, [c], rtol=1e-12)
    # and in dimensionless form D = c / (m_eq omega_c) = 2 zeta
    np.testing.assert_allclose(model.system_parameters.damping_matrix, [[2 * zeta]], rtol=1e-12)


# ---------------------------------------------------------------------------
# 4. Natural frequencies against the constraint-free shaft-rotation model
# ---------------------------------------------------------------------------

def shaft_rotation_model(doc: dict):
    """J (free shafts), R (delta = R theta) and K (diagonal) from the raw TOML numbers.

    A mesh's deflection is r_driver theta_driver - r_driven theta_driven (the first gear
    drives), a coupling's twist theta_a - theta_b; rotations in each shaft's running direction.
    """
    shafts = [s for s in doc["shaft"] if not s.get("fixed", False)]
    col = {s["name"]: i for i, s in enumerate(shafts)}
    gears = {g["name"]: g for g in doc["gear"]}
    J = np.array([s.get("inertia", 0.0) + sum(g["inertia"] for g in doc["gear"] if g["shaft"] == s["name"])
                  for s in shafts])
    rows, k = [], []
    for m in doc["mesh"]:
        a, b = (gears[x] for x in m["gears"])
        r = np.zeros(len(shafts))
        r[col[a["shaft"]]] += a["base_radius"]
        r[col[b["shaft"]]] -= b["base_radius"]
        rows.append(r)
        k.append(m["mean_stiffness"])
    for c in doc.get("coupling", []):
        r = np.zeros(len(shafts))
        r[col[c["shafts"][0]]] += 1.0
        r[col[c["shafts"][1]]] -= 1.0
        rows.append(r)
        k.append(c["stiffness"])
    return J, np.array(rows), np.diag(k)


def shaft_speeds(doc: dict) -> dict[str, Fraction]:
    """Speeds from the tooth counts (Z_a Omega_a = Z_b Omega_b), relative to the first mesh's driver."""
    gears = {g["name"]: g for g in doc["gear"]}
    links = [(gears[m["gears"][0]]["shaft"], gears[m["gears"][1]]["shaft"],
              Fraction(gears[m["gears"][0]]["teeth"], gears[m["gears"][1]]["teeth"])) for m in doc["mesh"]]
    links += [(c["shafts"][0], c["shafts"][1], Fraction(1)) for c in doc.get("coupling", [])]
    start = gears[doc["mesh"][0]["gears"][0]]["shaft"]
    speed = {start: Fraction(1)}
    queue = deque([start])
    while queue:
        s = queue.popleft()
        for a, b, ratio in links:  # Omega_b = Omega_a * ratio
            for here, there, factor in ((a, b, ratio), (b, a, 1 / ratio)):
                if here == s and there not in speed:
                    speed[there] = speed[s] * factor
                    queue.append(there)
    return speed


SHIPPED_TOPOLOGIES = [IDLER, CHAIN, GEAR_PAIR, TOPOLOGY, BALANCED, FLEXIBLE]


@pytest.mark.parametrize("path", SHIPPED_TOPOLOGIES, ids=lambda p: p.stem)
def test_natural_frequencies_against_shaft_rotation_eigenproblem(path):
    doc = raw(path)
    model = load_model(path)
    J, R, K = shaft_rotation_model(doc)
    lam = scipy.linalg.eigh(R.T @ K @ R, np.diag(J), eigvals_only=True)  # ascending
    # one rigid-body mode (the train turns as a whole), all others positive
    assert abs(lam[0]) < 1e-9 * lam[-1]
    assert np.all(lam[1:] > 0)
    expected = np.sqrt(lam[1:])
    measured = model.reduction.natural_frequencies_rad_s
    err = np.max(np.abs(measured / expected - 1))
    print(f"\n{path.stem}: natural frequencies {measured} rad/s, relative error vs eigh {err:.2e}")
    np.testing.assert_allclose(measured, expected, rtol=1e-9, atol=0)
    np.testing.assert_allclose(model.reduction.shaft_inertia, J, rtol=1e-15, atol=0)


@pytest.mark.parametrize("path, ratios, output_torque", [
    (IDLER, (Fraction(1), Fraction(1)), -200.0),
    (CHAIN, (Fraction(1), Fraction(1, 2), Fraction(1, 2)), -400.0),
    (GEAR_PAIR, (Fraction(1),), -200.0),
], ids=lambda x: x.stem if isinstance(x, Path) else None)
def test_mesh_frequency_ratios_and_balanced_torque_from_the_teeth(path, ratios, output_torque):
    doc = raw(path)
    model = load_model(path)
    speed = shaft_speeds(doc)
    gears = {g["name"]: g for g in doc["gear"]}
    mesh_freq = [gears[m["gears"][0]]["teeth"] * speed[gears[m["gears"][0]]["shaft"]] for m in doc["mesh"]]
    from_teeth = tuple(f / mesh_freq[0] for f in mesh_freq)
    assert from_teeth == ratios
    assert model.reduction.mesh_frequency_ratios == ratios
    assert model.system_parameters.frequency_ratios == ratios
    names = [s["name"] for s in doc["shaft"]]
    assert model.reduction.shaft_speeds == tuple(speed[n] for n in names)
    # the driven flank of every mesh turns at the same mesh frequency as the driver's
    for m, f in zip(doc["mesh"], mesh_freq):
        driven = gears[m["gears"][1]]
        assert driven["teeth"] * speed[driven["shaft"]] == f
    balance = doc["load"]["balance"]
    others = sum(s.get("torque", 0.0) * speed[s["name"]] for s in doc["shaft"] if s["name"] != balance)
    t_out = -others / speed[balance]
    assert float(t_out) == pytest.approx(output_torque, rel=1e-12)
    measured = model.reduction.shaft_torque[names.index(balance)]
    assert measured == pytest.approx(output_torque, rel=1e-12)
    assert model.reduction.balanced is True
    assert model.system().excitation_period == math.lcm(*(r.denominator for r in ratios))


# ---------------------------------------------------------------------------
# 5. The package's CVODES integration against scipy's DOP853 on the same right-hand side
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("path, mesh_frequency", [(IDLER, 0.6), (CHAIN, 0.8)], ids=["idler_train", "three_mesh_chain"])
def test_cvodes_integration_matches_scipy(path, mesh_frequency):
    model = load_model(path)
    system = model.system()
    lam, P = mesh_frequency, 20
    E = system.excitation_period
    # a state on the steady motion (the package's integration from the static configuration)
    start = np.concatenate([system.static_guess, np.zeros(system.n_dof)])
    x0 = gc.simulate(system, lam, transient=200, periods=E, initial_state=start).final_state.copy()
    samples = 8
    sim = gc.simulate(system, lam, transient=0, periods=P, initial_state=x0, samples_per_period=samples,
                      rtol=1e-11, atol=1e-12)
    assert sim.success, sim.message
    T = 2 * math.pi / lam
    theta = system.theta

    def f(t, x):
        return np.asarray(system.rhs(x, t, lam, theta)).ravel()

    sol = solve_ivp(f, (0.0, P * T), x0, method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=np.arange(P + 1) * T)
    assert sol.success, sol.message
    gc_states = sim.x[::samples]  # t = k T, k = 0..P
    assert gc_states.shape == sol.y.T.shape
    size = np.max(np.abs(x0))
    err_final = np.max(np.abs(sim.final_state - sol.y[:, -1])) / size
    err_all = np.max(np.abs(gc_states - sol.y.T)) / size
    print(f"\n{path.stem} at Lambda = {lam}: CVODES vs DOP853 after {P} mesh periods: final {err_final:.2e}, "
          f"worst over the periods {err_all:.2e} (relative to max|x0| = {size:.3g})")
    assert err_final < 1e-6
    assert err_all < 1e-6
    # contact is lost in the window: some mesh deflection enters its dead zone |delta| < b
    b = model.system_parameters.backlash
    positions = sim.x[:, : system.n_dof]
    assert system.switching is not None and model.system_parameters.element_map is None
    assert np.any(np.abs(positions) < b), "no contact loss: the test would not cross the switching surfaces"


# ---------------------------------------------------------------------------
# 6. The flexible middle shaft tends to the rigid one
# ---------------------------------------------------------------------------

def test_flexible_shaft_converges_to_the_rigid_shaft(topology):
    flexible = load_model(FLEXIBLE)
    rigid = topology.reduction.natural_frequencies_rad_s
    doc = raw(FLEXIBLE)
    j2 = row(doc, "gear", "gear2")["inertia"]  # middle-a carries gear 2 only
    j3 = row(doc, "gear", "gear3")["inertia"]  # middle-b carries gear 3 only
    torsion = math.sqrt(1 / j2 + 1 / j3)  # the twist mode of the two middle gears alone, per sqrt(k)
    ks = [1e6, 1e7, 1e8, 1e9, 1e10]
    errors, third = [], []
    print("\nflexible middle shaft: natural frequencies [rad/s] vs the rigid shaft "
          f"({rigid[0]:.6f}, {rigid[1]:.6f})")
    print(f"{'k [N m/rad]':>12} {'omega_1':>14} {'omega_2':>14} {'omega_3':>14} {'err_1':>10} {'err_2':>10} "
          f"{'k err_1':>10} {'omega_3/sqrt(k(1/J2+1/J3))':>28}")
    for k in ks:
        m = flexible.with_overrides({"coupling.s23.stiffness": k})
        assert m.reduction.element_stiffness[2] == k
        w = m.reduction.natural_frequencies_rad_s
        assert len(w) == 3
        err = np.abs(w[:2] / rigid - 1)
        errors.append(err)
        third.append(w[2])
        print(f"{k:12.0e} {w[0]:14.6f} {w[1]:14.6f} {w[2]:14.3f} {err[0]:10.3e} {err[1]:10.3e} {k * err[0]:10.4g} "
              f"{w[2] / (math.sqrt(k) * torsion):28.8f}")
    errors = np.array(errors)
    # monotone, and roughly 1/k: each decade of stiffness cuts the error by a factor 6-11
    # (6.7 from 1e6 to 1e7, where the twist mode is still close; 9.6-10 beyond)
    for i in range(2):
        drop = errors[:-1, i] / errors[1:, i]
        assert np.all(drop > 6.0) and np.all(drop < 11.0), (i, drop)
        # from 1e7 on the error times k is constant to 5 %
        kerr = np.array(ks[1:]) * errors[1:, i]
        assert np.ptp(kerr) < 0.05 * kerr.mean(), (i, kerr)
    assert np.all(errors[-1] < 1e-4)
    # the third frequency grows like sqrt(k): sqrt(10) per decade, towards sqrt(k (1/J2 + 1/J3))
    # (the excess over that limit falls like 1/k too)
    growth = np.array(third[1:]) / np.array(third[:-1])
    assert growth[-1] == pytest.approx(math.sqrt(10), rel=1e-3)
    excess = np.array(third) / (np.sqrt(ks) * torsion) - 1
    assert np.all(excess > 0)
    assert np.all(excess[1:-1] / excess[2:] > 9.0) and np.all(excess[:-1] / excess[1:] < 11.0), excess
    assert excess[-1] < 1e-4


# ---------------------------------------------------------------------------
# 7. Harmonic balance against numerical integration on 3-DOF models
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("path, mesh_frequency", [(FLEXIBLE, 1.8), (CHAIN, 0.8)],
                         ids=["flexible_shaft", "three_mesh_chain"])
def test_harmonic_balance_rms_matches_integration(path, mesh_frequency):
    model = load_model(path)
    system = model.system()
    assert system.n_dof == 3
    L, R = mesh_frequency, 24
    orbit = gc.solve_orbit(system, L, harmonics=R)
    assert orbit.success, orbit.message
    assert orbit.period_multiple == 1
    # the motion loses contact: over the orbit a mesh deflection enters its dead zone, and its
    # r.m.s. exceeds the static deflection of that mesh (g = W^-1 f)
    b = model.system_parameters.backlash
    t = np.linspace(0.0, orbit.period, 4001)
    p = orbit.state(t)[: system.n_dof]
    lost = [i for i in range(system.n_dof) if b[i] > 0 and np.min(p[i]) < b[i]]
    assert lost, "the orbit stays in contact"
    g_static = model.system_parameters.static_deflection()
    assert all(orbit.rms[i] > g_static[i] for i in lost)
    # it is stable (CVODES monodromy of the flow through its state at t = 0)
    floquet = monodromy_from_state(system, orbit.state(0.0), L, 1)
    assert floquet.success and floquet.stable, floquet.max_multiplier
    # NI from the orbit's state settles on the same 1T motion
    sim = gc.simulate(system, L, initial_state=orbit.state(0.0), rtol=1e-10, atol=1e-12)
    assert sim.success, sim.message
    assert sim.period_multiple == 1, sim.message
    err = np.abs(orbit.rms / sim.rms - 1)
    drift = np.max(np.abs(sim.poincare[-1] - orbit.state(0.0))) / np.max(np.abs(orbit.state(0.0)))
    print(f"\n{path.stem} at Lambda = {L}, R = {R}: r.m.s. HB {orbit.rms}, NI {sim.rms}, relative errors {err}; "
          f"max |mu| = {floquet.max_multiplier:.4f}; contact lost in {[model.coordinate_names[i] for i in lost]}; "
          f"NI Poincaré point vs HB state {drift:.2e}")
    assert np.all(err < 0.01)
    assert drift < 1e-3


# ---------------------------------------------------------------------------
# 8. The Python API
# ---------------------------------------------------------------------------

def gear_pair_train(**changes) -> gc.GearTrain:
    parts = dict(
        name="gear pair",
        shafts=[gc.Shaft("input", torque=100.0), gc.Shaft("output")],
        gears=[gc.Gear("pinion", shaft="input", teeth=25, base_radius=0.05, inertia=0.0046),
               gc.Gear("wheel", shaft="output", teeth=50, base_radius=0.10, inertia=0.074)],
        meshes=[gc.Mesh("mesh", gears=("pinion", "wheel"), mean_stiffness=5e8, damping_ratio=0.05,
                        half_backlash=30e-6, stiffness_harmonics=[(0.3, 0.0)])],
        balance="output",
        length_scale=30e-6,
    )
    parts.update(changes)
    return gc.GearTrain(**parts)


def test_python_train_equals_the_file():
    from_file = load_model(GEAR_PAIR)
    built = gear_pair_train().model()
    a, b = from_file.system_parameters, built.system_parameters
    for name in ("coordinate_names", "element_names", "frequency_ratios"):
        assert getattr(a, name) == getattr(b, name), name
    for name in ("stiffness_matrix", "damping_matrix", "force", "backlash", "stiffness_harmonics",
                 "force_harmonics", "transmission_error_harmonics", "element_damping"):
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.shape == y.shape, name
        assert np.array_equal(x, y), name  # exactly: the same document, the same reader
    assert a.element_map is None and b.element_map is None
    np.testing.assert_array_equal(built.static_element_force, from_file.static_element_force)
    assert built.reduction.characteristic_frequency == from_file.reduction.characteristic_frequency
    assert built.source == "GearTrain 'gear pair'"


@pytest.mark.parametrize("changes, field, fragment", [
    (dict(meshes=[gc.Mesh("mesh", gears=("pinion", "wheeel"), mean_stiffness=5e8, damping_ratio=0.05,
                          half_backlash=30e-6)]), "mesh.mesh.gears", "unknown gear 'wheeel' (did you mean 'wheel'?)"),
    (dict(gears=[gc.Gear("pinion", shaft="input", teeth=25, base_radius=0.05, inertia=0.0046),
                 gc.Gear("wheel", shaft="outptu", teeth=50, base_radius=0.10, inertia=0.074)]),
     "gear.wheel.shaft", "unknown shaft 'outptu' (did you mean 'output'?)"),
    (dict(meshes=[gc.Mesh("mesh", gears=("pinion", "wheel"), mean_stiffness=5e8, damping_ratio=0.05,
                          damping=2000.0, half_backlash=30e-6)]), "mesh.mesh.damping", "got both"),
    (dict(gears=[gc.Gear("pinion", shaft="input", teeth=25, base_radius=0.05, inertia=0.0046),
                 gc.Gear("wheel", shaft="output", teeth=51, base_radius=0.10, inertia=0.074)]),
     "mesh.mesh.gears", "teeth and base radii disagree"),
    (dict(couplings=[gc.Coupling("c", shafts=("output", "output"), stiffness=1e6)]),
     "coupling.c.shafts", "to itself"),
    (dict(balance="wheel"), "load.balance", "unknown shaft 'wheel'"),
], ids=["unknown-gear", "unknown-shaft", "both-dampings", "teeth", "self-coupling", "balance-on-a-gear"])
def test_python_api_errors_name_the_element(changes, field, fragment):
    with pytest.raises(ModelFileError) as info:
        gear_pair_train(**changes).model()
    exc = info.value
    assert exc.path == "GearTrain 'gear pair'"
    assert exc.field == field
    assert fragment in exc.detail
    assert "expected" in exc.detail
    assert str(exc) == f"GearTrain 'gear pair': {field}: {exc.detail}"
    assert "\n" not in str(exc)


# ---------------------------------------------------------------------------
# 9. Bad input: one line naming the file, the element and what was expected
# ---------------------------------------------------------------------------

def _toml_value(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, (int, float)):
        return repr(x)
    if isinstance(x, str):
        return json.dumps(x)
    if isinstance(x, list):
        return "[" + ", ".join(_toml_value(v) for v in x) + "]"
    if isinstance(x, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in x.items()) + "}"
    raise TypeError(f"cannot write {x!r} as TOML")


def dump_toml(doc: dict) -> str:
    """TOML with [table]s and [[array]]s of tables (enough for model files)."""
    lines = []
    for table, body in doc.items():
        if isinstance(body, dict):
            lines.append(f"\n[{table}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in body.items()]
        elif isinstance(body, list) and body and all(isinstance(x, dict) for x in body):
            for item in body:
                lines.append(f"\n[[{table}]]")
                lines += [f"{k} = {_toml_value(v)}" for k, v in item.items()]
        else:
            lines.insert(0, f"{table} = {_toml_value(body)}")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("path", SHIPPED_TOPOLOGIES, ids=lambda p: p.stem)
def test_writer_roundtrips_the_shipped_topologies(tmp_path, path):
    doc = raw(path)
    out = tmp_path / "copy.toml"
    out.write_text(dump_toml(doc), encoding="utf-8")
    assert tomllib.loads(out.read_text()) == doc
    np.testing.assert_array_equal(load_model(out).system().theta, load_model(path).system().theta)


def assert_one_line_error(capsys, path: Path, field: str, *fragments: str) -> str:
    """``gear-casadi info path`` exits 2 with one stderr line: file, field, "expected", fragments."""
    rc = main(["info", str(path)])
    out, err = capsys.readouterr()
    assert rc == 2, (out, err)
    assert out == ""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    line = lines[0]
    prefix = f"error: {path}: {field}: "
    assert line.startswith(prefix), line
    detail = line[len(prefix):]
    assert "expected" in detail, line
    for fragment in fragments:
        assert fragment in detail, line
    with pytest.raises(ModelFileError) as info:  # the API reports the same
        load_model(path)
    assert info.value.path == str(path) and info.value.field == field and info.value.detail == detail
    return line


def _mesh(name, gears, **extra):
    body = {"name": name, "gears": gears, "mean_stiffness": 5e8, "damping": 2721.0, "half_backlash": 30e-6}
    body.update(extra)
    return body


def _set(table, name, key, value):
    def change(doc):
        row(doc, table, name)[key] = value
    return change


def _delete(table, name, key):
    def change(doc):
        del row(doc, table, name)[key]
    return change


def _append(table, body):
    def change(doc):
        doc.setdefault(table, []).append(copy.deepcopy(body))
    return change


def _all(*changes):
    def change(doc):
        for c in changes:
            c(doc)
    return change


def _fix_every_shaft(doc):
    for s in doc["shaft"]:
        s["fixed"] = True


def _single_mesh_table(doc):
    doc["mesh"] = doc["mesh"][0]


def _two_mesh_gears(doc):
    doc["gears"] = {"base_radius": [0.10, 0.05, 0.10, 0.05], "inertia": [0.074, 0.0046, 0.0375, 0.0023]}


def _set_load(doc, **values):
    doc.setdefault("load", {}).update(values)


def _triangle() -> dict:
    """Three gears on three shafts, each meshing with the other two (a closed loop of meshes).

    The base pitch is the same for all (r / Z = 0.002 m), so every mesh's teeth agree with its radii.
    """
    return {
        "model": {"name": "triangle"},
        "shaft": [{"name": "A", "torque": 10.0}, {"name": "B"}, {"name": "C"}],
        "gear": [{"name": "a", "shaft": "A", "teeth": 20, "base_radius": 0.04, "inertia": 0.001},
                 {"name": "b", "shaft": "B", "teeth": 30, "base_radius": 0.06, "inertia": 0.003},
                 {"name": "c", "shaft": "C", "teeth": 40, "base_radius": 0.08, "inertia": 0.008}],
        "mesh": [_mesh("ab", ["a", "b"]), _mesh("bc", ["b", "c"]), _mesh("ca", ["c", "a"])],
        "scales": {"length": 30e-6},
    }


def _two_pairs() -> dict:
    """Two gear pairs that share nothing: not one train."""
    doc = raw(GEAR_PAIR)
    doc.pop("load")
    doc["shaft"] += [{"name": "input2", "torque": 10.0}, {"name": "output2"}]
    doc["gear"] += [{"name": "pinion2", "shaft": "input2", "teeth": 25, "base_radius": 0.05, "inertia": 0.0046},
                    {"name": "wheel2", "shaft": "output2", "teeth": 50, "base_radius": 0.10, "inertia": 0.074}]
    doc["mesh"].append(_mesh("mesh2", ["pinion2", "wheel2"]))
    return doc


# (id, base file, change, field, fragments)
BAD = [
    ("unknown-shaft", TOPOLOGY, _set("gear", "gear2", "shaft", "midle"), "gear.gear2.shaft",
     ["unknown shaft 'midle' (did you mean 'middle'?)"]),
    ("unknown-gear", TOPOLOGY, _set("mesh", "p1", "gears", ["gear1", "gear5"]), "mesh.p1.gears",
     ["unknown gear 'gear5'", "gear1, gear2, gear3, gear4"]),
    ("gear-without-shaft", TOPOLOGY, _delete("gear", "gear1", "shaft"), "gear.gear1.shaft",
     ["missing required key", "the shaft the gear sits on"]),
    ("same-pair-twice", TOPOLOGY, _append("mesh", _mesh("p3", ["gear2", "gear1"])), "mesh.p3.gears",
     ["already mesh in 'p1'"]),
    ("mesh-on-one-shaft", TOPOLOGY, _set("mesh", "p2", "gears", ["gear2", "gear3"]), "mesh.p2.gears",
     ["both on shaft 'middle'"]),
    ("gear-on-itself", TOPOLOGY, _set("mesh", "p2", "gears", ["gear3", "gear3"]), "mesh.p2.gears",
     ["two different gears"]),
    ("shaft-connected-to-nothing", TOPOLOGY, _append("shaft", {"name": "spare", "inertia": 1.0}), "shaft.spare",
     ["connected to nothing"]),
    ("shaft-whose-gear-meshes-nowhere", TOPOLOGY,
     _all(_append("shaft", {"name": "spare"}),
          _append("gear", {"name": "idle", "shaft": "spare", "teeth": 30, "base_radius": 0.06, "inertia": 0.01})),
     "shaft.spare", ["connected to nothing", "'idle'"]),
    ("two-shafts-one-name", TOPOLOGY, _set("shaft", "middle", "name", "input"), "shaft[1].name",
     ["'input'", "unique"]),
    ("two-gears-one-name", TOPOLOGY, _set("gear", "gear2", "name", "gear1"), "gear[1].name", ["'gear1'", "unique"]),
    ("two-meshes-one-name", TOPOLOGY, _set("mesh", "p2", "name", "p1"), "mesh[1].name", ["'p1'", "unique"]),
    ("mesh-and-coupling-one-name", FLEXIBLE, _set("coupling", "s23", "name", "p1"), "coupling[0].name",
     ["'p1'", "unique"]),
    ("teeth-disagree-with-radii", TOPOLOGY, _set("gear", "gear2", "teeth", 41), "mesh.p1.gears",
     ["teeth and base radii disagree", "Z_a/Z_b = 1.95121951"]),
    ("teeth-25.5", GEAR_PAIR, _set("gear", "pinion", "teeth", 25.5), "gear.pinion.teeth",
     ["positive integer", "25.5"]),
    ("teeth-string", GEAR_PAIR, _set("gear", "pinion", "teeth", "25"), "gear.pinion.teeth",
     ["positive integer", "'25'"]),
    ("teeth-zero", GEAR_PAIR, _set("gear", "pinion", "teeth", 0), "gear.pinion.teeth", ["positive integer"]),
    ("teeth-bool", GEAR_PAIR, _set("gear", "pinion", "teeth", True), "gear.pinion.teeth", ["positive integer"]),
    ("coupling-to-itself", FLEXIBLE, _set("coupling", "s23", "shafts", ["middle-a", "middle-a"]),
     "coupling.s23.shafts", ["couples shaft 'middle-a' to itself"]),
    ("coupling-unknown-shaft", FLEXIBLE, _set("coupling", "s23", "shafts", ["middle-a", "middle-c"]),
     "coupling.s23.shafts", ["unknown shaft 'middle-c'"]),
    ("loop-through-a-coupling", TOPOLOGY,
     _append("coupling", {"name": "s12", "shafts": ["input", "middle"], "stiffness": 1e6}), "coupling.s12",
     ["closes a loop", "input -> middle -> input", "speeds from the tooth counts disagree"]),
    ("loop-of-meshes", None, _triangle, "mesh.ca", ["closes a loop", "C -> B -> A -> C", "senses of rotation clash"]),
    ("not-one-train", None, _two_pairs, "shaft.input2", ["not connected to the reference mesh 'mesh'"]),
    ("nothing-free-to-move", TOPOLOGY, _fix_every_shaft, "shaft", ["every shaft is fixed"]),
    ("balance-on-a-fixed-shaft", TOPOLOGY,
     _all(_append("shaft", {"name": "housing", "fixed": True}), lambda d: _set_load(d, balance="housing")),
     "load.balance", ["'housing' is fixed"]),
    ("balance-on-an-unknown-shaft", TOPOLOGY, lambda d: _set_load(d, balance="outptu"), "load.balance",
     ["unknown shaft 'outptu' (did you mean 'output'?)"]),
    ("fixed-shaft-in-the-train", TOPOLOGY,
     _all(_set("shaft", "output", "fixed", True), _delete("shaft", "output", "torque")), "shaft.output",
     ["'output' is fixed", "'p2' ties it to the turning train", "4 x the speed of shaft 'input'"]),
    ("coupling-between-two-fixed-shafts", TOPOLOGY,
     _all(_append("shaft", {"name": "h1", "fixed": True}), _append("shaft", {"name": "h2", "fixed": True}),
          _append("coupling", {"name": "h12", "shafts": ["h1", "h2"], "stiffness": 1e6})),
     "coupling.h12", ["joins two fixed shafts"]),
    ("damping-and-damping-ratio", TOPOLOGY, _set("mesh", "p1", "damping_ratio", 0.05), "mesh.p1.damping",
     ["exactly one of damping", "got both"]),
    ("neither-damping", TOPOLOGY, _delete("mesh", "p1", "damping"), "mesh.p1.damping",
     ["exactly one of damping", "got neither"]),
    ("kappa-reaches-zero", TOPOLOGY, _set("mesh", "p1", "stiffness_harmonics", [[1.2, 0.0]]),
     "mesh.p1.stiffness_harmonics", ["positive", "kappa falls to -0.2"]),
    ("kappa-touches-zero", TOPOLOGY, _set("mesh", "p2", "stiffness_harmonics", [[1.0, 0.0]]),
     "mesh.p2.stiffness_harmonics", ["positive", "kappa falls to 0"]),
    ("kappa-too-close-to-zero", TOPOLOGY, _set("mesh", "p2", "stiffness_harmonics", [[0.0, 0.0], [0.6, 0.8]]),
     "mesh.p2.stiffness_harmonics", ["positive", "too close to 0"]),
    ("free-shaft-without-inertia", TOPOLOGY, _set("gear", "gear4", "inertia", 0.0), "shaft.output.inertia",
     ["'output' has no inertia"]),
    ("damping-ratio-with-massless-gear", GEAR_PAIR,
     _all(_set("gear", "pinion", "inertia", 0.0), _set("shaft", "input", "inertia", 0.01)),
     "mesh.mesh.damping_ratio", ["'pinion' has inertia 0"]),
    ("unknown-key", TOPOLOGY,
     _all(_set("mesh", "p1", "mean_stifness", 5e8), _delete("mesh", "p1", "mean_stiffness")),
     "mesh.p1.mean_stifness", ["unknown key (did you mean 'mean_stiffness'?)"]),
    ("unknown-shaft-key", TOPOLOGY, _set("shaft", "input", "torqe", 1.0), "shaft.input.torqe",
     ["unknown key (did you mean 'torque'?)"]),
    ("mesh-as-single-table", TOPOLOGY, _single_mesh_table, "mesh", ["[[mesh]]", "double brackets", "single [mesh]"]),
    ("mixing-two-mesh-gears", TOPOLOGY, _two_mesh_gears, "gears", ["cannot be mixed", "[[shaft]]"]),
    ("negative-stiffness", TOPOLOGY, _set("mesh", "p2", "mean_stiffness", -2.5e8), "mesh.p2.mean_stiffness",
     ["positive finite number", "-250000000.0"]),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_topology(tmp_path, capsys, case):
    _, base, change, field, fragments = case
    if base is None:
        doc = change()
    else:
        doc = raw(base)
        change(doc)
    path = tmp_path / "bad_model.toml"
    path.write_text(dump_toml(doc), encoding="utf-8")
    assert_one_line_error(capsys, path, field, *fragments)


def test_triangle_fails_only_for_its_loop(tmp_path):
    """The loop of meshes is consistent gear by gear: without its third mesh it is a valid chain."""
    doc = _triangle()
    gears = {g["name"]: g for g in doc["gear"]}
    for m in doc["mesh"]:
        a, b = (gears[x] for x in m["gears"])
        assert a["base_radius"] / b["base_radius"] == pytest.approx(a["teeth"] / b["teeth"], rel=1e-12)
    doc["mesh"].pop()
    path = tmp_path / "chain.toml"
    path.write_text(dump_toml(doc), encoding="utf-8")
    model = load_model(path)
    assert model.n_dof == 2
    assert model.reduction.shaft_speeds == (Fraction(1), Fraction(2, 3), Fraction(1, 2))


def test_a_shaft_and_a_gear_may_share_a_name(capsys):
    doc = raw(IDLER)
    assert row(doc, "shaft", "idler") and row(doc, "gear", "idler")
    model = load_model(IDLER)
    assert main(["info", str(IDLER)]) == 0
    capsys.readouterr()
    # and the two are told apart by their table
    heavier = model.with_overrides({"gear.idler.inertia": 2 * 0.0177})
    also = model.with_overrides({"shaft.idler.inertia": 0.0177})
    np.testing.assert_allclose(heavier.reduction.shaft_inertia, also.reduction.shaft_inertia, rtol=1e-15)
    np.testing.assert_allclose(heavier.reduction.shaft_inertia[1], 2 * 0.0177, rtol=1e-15)
    np.testing.assert_array_equal(model.reduction.shaft_inertia[1], 0.0177)


def test_a_free_shaft_named_ground_is_not_a_fixed_shaft(tmp_path, capsys):
    """Fixed shafts share one ground node; a turning shaft that happens to be called "ground" is not one.

    With a fixed "housing" in mesh with it, the error is the fixed shaft that the train would turn,
    not "joins two fixed shafts".
    """
    doc = raw(GEAR_PAIR)
    doc.pop("load")
    doc["shaft"] = [{"name": "ground", "torque": 100.0}, {"name": "housing", "fixed": True}]
    row(doc, "gear", "pinion")["shaft"] = "ground"
    row(doc, "gear", "wheel")["shaft"] = "housing"
    path = tmp_path / "ground.toml"
    path.write_text(dump_toml(doc), encoding="utf-8")
    assert_one_line_error(capsys, path, "shaft.housing", "'housing' is fixed", "0.5 x the speed of shaft 'ground'")
    # and a free "ground" shaft in a train without fixed shafts is just a name
    doc["shaft"][1] = {"name": "housing"}
    path.write_text(dump_toml(doc), encoding="utf-8")
    assert load_model(path).natural_frequencies == pytest.approx([1.0], rel=1e-12)


# ---------------------------------------------------------------------------
# 10. Overrides address the elements by name
# ---------------------------------------------------------------------------

def test_override_mesh_stiffness(topology):
    stiffer = topology.with_overrides({"mesh.p1.mean_stiffness": 1e9})
    a, b = topology.system_parameters, stiffer.system_parameters
    assert stiffer.reduction.element_stiffness.tolist() == [1e9, 2.5e8]
    # omega_c is the file's 9874 rad/s, so only column 1 of W changes, by k'/k = 2
    np.testing.assert_allclose(b.stiffness_matrix[:, 0], 2 * a.stiffness_matrix[:, 0], rtol=1e-12)
    np.testing.assert_allclose(b.stiffness_matrix[:, 1], a.stiffness_matrix[:, 1], rtol=1e-12)
    np.testing.assert_allclose(b.damping_matrix, a.damping_matrix, rtol=1e-12)
    np.testing.assert_allclose(b.element_damping, a.element_damping * [0.5, 1.0], rtol=1e-12)
    assert topology.reduction.element_stiffness.tolist() == [5e8, 2.5e8]  # the original is untouched


def test_override_shaft_torque(baseline, topology):
    # the two-mesh file derives T4 = +r2 r4 T1 / (r1 r3) (the paper's sign); the topology gives T4 itself
    doubled = topology.with_overrides({"shaft.input.torque": 200.0, "shaft.output.torque": 50.0})
    reference = baseline.with_overrides({"load.input_torque": 200.0})
    np.testing.assert_allclose(doubled.system_parameters.force, reference.system_parameters.force, rtol=1e-12)
    np.testing.assert_allclose(doubled.system_parameters.force, 2 * topology.system_parameters.force, rtol=1e-12)
    np.testing.assert_allclose(doubled.static_element_force, reference.static_element_force, rtol=1e-12)
    balanced = load_model(BALANCED).with_overrides({"shaft.input.torque": 200.0})
    np.testing.assert_allclose(balanced.reduction.shaft_torque, [200.0, 0.0, -50.0], rtol=1e-12)
    np.testing.assert_allclose(balanced.static_element_force, [2000.0, 1000.0], rtol=1e-12)


def test_override_coupling_stiffness():
    flexible = load_model(FLEXIBLE)
    stiffer = flexible.with_overrides({"coupling.s23.stiffness": 1e7})
    assert stiffer.reduction.element_kinds == ("mesh", "mesh", "coupling")
    assert stiffer.reduction.element_stiffness[2] == 1e7
    a, b = flexible.system_parameters, stiffer.system_parameters
    np.testing.assert_allclose(b.stiffness_matrix[:, 2], 10 * a.stiffness_matrix[:, 2], rtol=1e-12)
    np.testing.assert_allclose(b.stiffness_matrix[:, :2], a.stiffness_matrix[:, :2], rtol=1e-12)


@pytest.mark.parametrize("path, key, hint", [
    (TOPOLOGY, "mesh.p3.mean_stiffness", "(did you mean 'mesh.p"),
    (TOPOLOGY, "shaft.inptu.torque", "(did you mean 'shaft.input.torque'?)"),
    (FLEXIBLE, "coupling.s32.stiffness", "(did you mean 'coupling.s23.stiffness'?)"),
    (TOPOLOGY, "mesh.p1.mean_stifness", "(did you mean 'mesh.p1.mean_stiffness'?)"),
])
def test_override_of_an_unknown_element(path, key, hint):
    model = load_model(path)
    with pytest.raises(ModelFileError) as info:
        model.with_overrides({key: 1.0})
    exc = info.value
    assert exc.path == str(path)
    assert exc.field == key
    assert hint in exc.detail
    assert "not a field of this topology model" in exc.detail and "expected one of" in exc.detail


def test_override_with_a_bad_value_says_so():
    with pytest.raises(ModelFileError) as info:
        load_model(TOPOLOGY).with_overrides({"mesh.p1.mean_stiffness": -1.0})
    assert info.value.field == "mesh.p1.mean_stiffness"
    assert info.value.detail.endswith("(set by an override)")
    assert "expected a positive finite number" in info.value.detail
