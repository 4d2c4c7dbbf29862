"""Two-parameter continuation of special points (gear_casadi.periodic.codim2), charts (gear_casadi.charts)
and ``gear-casadi chart``.

Checks against what is known independently of the harmonic balance:

* the damped Mathieu equation x'' + 2 zeta x' + (1 + kappa cos Lambda t) x = 0 (a gear pair without
  backlash: the 1T orbit is the forced linear response, its period-doubling curves are the
  boundaries of the principal tongue near Lambda = 2): both boundaries at several kappa against a
  Floquet computation with scipy (DOP853 monodromy, root of 1 + tr M + det M), and the tip against
  the classical kappa = 4 zeta;
* the Floquet multiplier of the exact (shot) orbit at the ends and codim-2 points of a curve
  without contact loss is -1 to 1e-6;
* the Jacobian of the minimally augmented system against finite differences;
* a fold curve of the baseline (Lambda, damping_ratio) with its cusp, where the hysteresis of a
  softening resonance closes.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import gear_casadi as gc
from gear_casadi.periodic import hb_functions
from gear_casadi.cli import main
from gear_casadi.errors import ParameterError
from gear_casadi import charts
from gear_casadi.periodic import codim2
from gear_casadi.periodic.codim2.augmented import AugmentedSystem
from gear_casadi.periodic.codim2.testfunctions import CriticalMatrix
from gear_casadi.model.overrides import apply_overrides

ZETA = 0.02


def mathieu_train(zeta=ZETA, kappa=0.3) -> gc.GearTrain:
    """A single pair without backlash (a linear mesh): omega_n = 1, damping ratio zeta."""
    return gc.GearTrain(
        name="mathieu", shafts=[gc.Shaft("input", torque=100.0), gc.Shaft("output")],
        gears=[gc.Gear("pinion", shaft="input", teeth=25, base_radius=0.05, inertia=0.0046),
               gc.Gear("wheel", shaft="output", teeth=50, base_radius=0.10, inertia=0.074)],
        meshes=[gc.Mesh("mesh", gears=("pinion", "wheel"), mean_stiffness=5e8, damping_ratio=zeta,
                        half_backlash=0.0, stiffness_harmonics=[(kappa, 0.0)])],
        length_scale=30e-6, balance="output")


def mathieu_pd_test(lam, kappa, zeta=ZETA) -> float:
    """1 + tr M + det M of the homogeneous damped Mathieu equation over T = 2 pi / Lambda (0 at mu = -1)."""
    T = 2 * np.pi / lam

    def f(t, y):
        return [y[1], -2 * zeta * y[1] - (1 + kappa * np.cos(lam * t)) * y[0]]

    M = np.column_stack([solve_ivp(f, (0.0, T), e, method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
                         for e in ([1.0, 0.0], [0.0, 1.0])])
    return 1.0 + np.trace(M) + np.linalg.det(M)


def reference_boundary(lam_guess, kappa, zeta=ZETA) -> float:
    for half in (1e-3, 4e-3, 1.6e-2):
        a, b = lam_guess - half, lam_guess + half
        if mathieu_pd_test(a, kappa, zeta) * mathieu_pd_test(b, kappa, zeta) < 0:
            return brentq(lambda x: mathieu_pd_test(x, kappa, zeta), a, b, xtol=1e-14)
    raise AssertionError(f"no reference boundary near {lam_guess}")


@pytest.fixture(scope="module")
def mathieu():
    model = mathieu_train().model()
    system = model.system()
    fr = gc.frequency_response(system, start=1.5, stop=2.5, harmonics=8)
    pds = [p for p in fr.special_points if p.kind == "period-doubling"]
    assert len(pds) == 2
    return model, pds


FAST = codim2.CurveOptions(check=False, criticality=0, multipliers=False)


def test_mathieu_tongue_boundaries_match_an_independent_floquet_computation(mathieu):
    model, pds = mathieu
    errors = []
    for kappa in (0.3, 0.2, 0.12, 0.09):
        for sp in pds:
            bounds = (kappa, 0.3) if kappa < 0.3 else (0.0, 0.3)
            c = codim2.continue_special_point(model, sp, "stiffness_amplitude", value=0.3, value_range=bounds,
                                              mesh_frequency_range=(1.0, 3.0), harmonics=8, options=FAST, direction=-1)
            k = -1 if kappa < 0.3 else 0
            assert c.values[k] == pytest.approx(kappa, abs=1e-12)
            lam = c.mesh_frequency[k]
            errors.append(abs(lam - reference_boundary(lam, kappa)))
    assert max(errors) < 1e-6, errors


def test_mathieu_tongue_tip_and_exact_multiplier(mathieu):
    model, pds = mathieu
    c = codim2.continue_special_point(model, pds[0], "stiffness_amplitude", value=0.3, value_range=(0.0, 0.3),
                                      mesh_frequency_range=(1.0, 3.0), harmonics=8,
                                      options=codim2.CurveOptions(criticality=0))
    assert c.end == "boundary" and c.success
    # through the tip onto the other boundary: the curve ends at the other seed
    assert c.mesh_frequency[-1] == pytest.approx(pds[1].mesh_frequency, abs=1e-3)
    tips = c.points_of_kind("tip")
    assert len(tips) == 1
    tip = tips[0]
    # classical first-order estimate: kappa_tip = 4 zeta at Lambda = 2 omega_n
    assert tip.value == pytest.approx(4 * ZETA, rel=1e-3)
    assert tip.mesh_frequency == pytest.approx(2.0, abs=2e-3)
    # the exact orbit's multiplier is -1 at the ends and at the tip (no contact: a linear mesh)
    distances = [ch["distance"] for ch in c.checks] + [q.check["distance"] for q in c.codim2]
    assert max(distances) < 1e-6, distances
    assert not np.any(c.contact_loss)
    d = c.to_dict()
    assert d["type"] == "period-doubling" and d["parameter"] == "stiffness_amplitude"
    assert len(d["mesh_frequency"]) == len(d["values"]) == len(c)
    assert {q["type"] for q in d["codim2_points"]} >= {"tip", "boundary"}
    # a linear system: the 2T branch born at a period-doubling does not bend
    assert c.multipliers is not None and np.all(np.isfinite(c.multipliers))


def test_parameter_map_is_exact_and_checks_the_structure():
    model = gc.load_model("models/al_shyyab_2005.toml")
    pm = codim2.ParameterMap(model, "stiffness_amplitude")
    assert np.array_equal(pm.theta(0.2), apply_overrides(model, {"stiffness_amplitude": 0.2}).theta)
    d = pm.derivative(0.2)
    expected = (apply_overrides(model, {"stiffness_amplitude": 0.3}).theta
                - apply_overrides(model, {"stiffness_amplitude": 0.1}).theta) / 0.2
    assert np.allclose(d, expected, atol=1e-8)
    assert pm.is_affine(0.0, 0.5)
    with pytest.raises(ParameterError):
        codim2.ParameterMap(model, "no_such_parameter").system(1.0)
    s = model.system()
    assert codim2.ParameterMap(s, "force[0]").derivative(0.1)[s.layout.slice("force").start] == 1.0


def test_resolved_jacobian_is_the_hb_jacobian_without_contact_loss():
    model = gc.load_model("models/al_shyyab_2005.toml")
    s = model.system()
    fns = hb_functions(s, harmonics=12)
    o = gc.solve_orbit(s, 3.0, functions=fns)
    _, JU, _ = fns.evaluate(o.coefficients.ravel(), 3.0, s.theta)
    J = np.array(codim2.resolved_jacobian(s, 12, 1, fns.samples)(o.coefficients.ravel(), 3.0, s.theta))
    assert np.max(np.abs(J - JU)) < 1e-10 * np.max(np.abs(JU))


@pytest.mark.parametrize("kind", ["period-doubling", "fold"])
def test_augmented_jacobian_matches_finite_differences(kind):
    model = gc.load_model("models/al_shyyab_2005.toml")
    name = "stiffness_amplitude" if kind == "period-doubling" else "damping_ratio"
    value = 0.3 if kind == "period-doubling" else 0.05
    system = apply_overrides(model, {name: value})
    fr = gc.frequency_response(system, start=4.5, stop=3.0 if kind == "period-doubling" else 1.0, harmonics=12)
    sp = [p for p in fr.special_points if p.kind == kind][0]
    pmap = codim2.ParameterMap(model, name)
    fns = hb_functions(system, harmonics=12)
    aug = AugmentedSystem(CriticalMatrix(kind, system, fns), pmap, fns, 0.5, system.forcing_scale)
    y = np.concatenate([sp.coefficients.ravel(), [sp.mesh_frequency, value / 0.5]])
    aug.init_borders(y)
    aug.accept(y, aug.c, aug.b)
    F, DF, _ = aug.evaluate(y)
    FD = np.zeros_like(DF)
    for j in range(len(y)):
        h = 1e-7 * max(1.0, abs(y[j]))
        e = np.zeros_like(y)
        e[j] = h
        FD[:, j] = (aug.evaluate(y + e)[0] - aug.evaluate(y - e)[0]) / (2 * h)
    scale = np.max(np.abs(DF), axis=1, keepdims=True)
    assert np.max(np.abs(DF - FD) / scale) < 1e-5


def test_fold_curve_with_a_cusp_in_damping():
    """The folds of the baseline's second softening resonance (Lambda ~ 1.24, 1.53 at zeta = 0.05) merge
    at a cusp as the damping grows: one fold curve joins both."""
    model = gc.load_model("models/al_shyyab_2005.toml")
    system = apply_overrides(model, {"damping_ratio": 0.05})
    fr = gc.frequency_response(system, start=4.5, stop=1.0, harmonics=12)
    folds = sorted((p for p in fr.special_points if p.kind == "fold"), key=lambda p: p.mesh_frequency)
    assert len(folds) == 2
    c = codim2.continue_special_point(model, folds[0], "damping_ratio", value=0.05, value_range=(0.05, 0.2),
                                      mesh_frequency_range=(0.5, 4.5), options=codim2.CurveOptions(criticality=0))
    assert c.kind == "fold" and c.end == "boundary"
    assert c.values[-1] == pytest.approx(0.05) and c.mesh_frequency[-1] == pytest.approx(
        folds[1].mesh_frequency, abs=5e-3)
    cusps = c.points_of_kind("cusp")
    assert len(cusps) == 1
    assert 1.5 < cusps[0].mesh_frequency < 1.7 and 0.09 < cusps[0].value < 0.12
    assert np.all(c.contact_loss)  # folds need the non-linearity: every orbit on the curve impacts


def test_period_doubling_does_not_depend_on_the_mean_load():
    """Fig. 22: without contact loss the variational equation does not contain the mean load, so a
    period-doubling curve in (Lambda, input torque) is a vertical line; traced both ways from a seed
    inside the box."""
    model = gc.load_model("models/al_shyyab_2005.toml")
    fr = gc.frequency_response(model.system(), start=4.5, stop=3.3, harmonics=12)
    sp = min((p for p in fr.special_points if p.kind == "period-doubling"), key=lambda p: p.mesh_frequency)
    c = codim2.continue_special_point(model, sp, "load.input_torque", value=100.0, value_range=(50.0, 150.0),
                                      mesh_frequency_range=(0.5, 4.5), options=codim2.CurveOptions(criticality=0))
    assert c.end == "boundary" and c.success
    assert c.values[0] == pytest.approx(50.0) and c.values[-1] == pytest.approx(150.0)
    assert np.all(np.diff(c.values) > 0)  # one curve, both halves joined
    assert np.ptp(c.mesh_frequency) < 1e-9
    assert not np.any(c.contact_loss)
    assert [q.kind for q in c.codim2] == ["boundary", "boundary"]
    assert max(ch["distance"] for ch in c.checks) < 1e-6


def test_neimark_sacker_curve_of_a_combination_tongue():
    """With the two meshes' stiffness in anti-phase the sum-type combination resonance
    omega_n1 + omega_n2 destabilises the 1T orbit through a complex pair (Neimark-Sacker); its
    tongue closes as the damping grows."""
    model = gc.load_model("models/al_shyyab_2005_dimensionless.toml")
    fixed = {"stiffness_harmonics": [[[0.5, 0.0]], [[-0.5, 0.0]]]}
    system = apply_overrides(model, {**fixed, "damping_ratio": 0.05})
    fr = gc.frequency_response(system, start=3.2, stop=2.5, harmonics=12)
    ns = [p for p in fr.special_points if p.kind == "neimark-sacker"]
    assert len(ns) == 2
    c = codim2.continue_special_point(model, ns[0], "damping_ratio", value=0.05, value_range=(0.05, 0.08),
                                      mesh_frequency_range=(2.0, 3.5), overrides=fixed,
                                      options=codim2.CurveOptions(criticality=0))
    assert c.kind == "neimark-sacker" and c.end == "boundary"
    assert c.mesh_frequency[-1] == pytest.approx(ns[1].mesh_frequency, abs=1e-3)
    (tip,) = c.points_of_kind("tip")
    assert 2.7 < tip.mesh_frequency < 2.85 and 0.055 < tip.value < 0.07
    checks = list(c.checks) + [q.check for q in c.codim2]
    assert max(ch["distance"] for ch in checks) < 1e-6  # |mu| = 1 on the exact orbit
    # the angle of the critical pair is the one the curve carries
    ch = tip.check
    assert np.angle(complex(*ch["multiplier"])) == pytest.approx(np.angle(complex(*ch["target"])), abs=1e-6)


def test_neimark_sacker_tongue_of_the_shipped_idler_train():
    """The idler train of models/ with its second mesh in anti-phase (phase 0.5) loses its 1T motion
    to a combination resonance bounded by two Neimark-Sacker points; followed in (Lambda, phase) the
    tongue closes as the meshes come back towards phase.  Against one-parameter frequency responses
    (multipliers along the branch, an independent location) on both sides of the tip."""
    model = gc.load_model("models/idler_train.toml")
    name = "mesh.idler-wheel.phase"
    pmap = codim2.ParameterMap(model, name)
    fr = gc.frequency_response(pmap.system(0.5), start=2.5, stop=0.9, harmonics=12)
    ns = sorted((p for p in fr.special_points if p.kind == "neimark-sacker"), key=lambda p: p.mesh_frequency)
    assert [round(p.mesh_frequency, 3) for p in ns] == [1.582, 1.718]
    c = codim2.continue_special_point(model, ns[1], name, value=0.5, value_range=(0.5, 0.25),
                                      mesh_frequency_range=(0.9, 2.5),
                                      harmonics=12, options=codim2.CurveOptions(criticality=0))
    assert c.kind == "neimark-sacker" and c.end == "boundary"
    assert c.mesh_frequency[-1] == pytest.approx(ns[0].mesh_frequency, abs=1e-4)  # the tongue's other side
    (tip,) = c.points_of_kind("tip")
    assert tip.value == pytest.approx(0.2793, abs=5e-4) and tip.mesh_frequency == pytest.approx(1.6475, abs=1e-3)
    checks = list(c.checks) + [q.check for q in c.codim2]
    assert max(ch["distance"] for ch in checks) < 1e-6  # |mu| = 1 on the exact orbit
    # above the tip the frequency response has its two Neimark-Sacker points on the curve, below none
    crossings = codim2.curve_crossings(c, 0.35, model)
    fr = gc.frequency_response(pmap.system(0.35), start=1.9, stop=1.4, harmonics=12)
    located = sorted(p.mesh_frequency for p in fr.special_points if p.kind == "neimark-sacker")
    assert len(located) == 2 and np.allclose(sorted(crossings), located, atol=2e-4)
    fr = gc.frequency_response(pmap.system(0.27), start=1.9, stop=1.4, harmonics=12)
    assert not [p for p in fr.special_points if p.kind == "neimark-sacker"]


def test_switch_at_a_fold_flip_onto_the_period_doubling_curve():
    """The fold curve of the baseline's second softening resonance in (Lambda, zeta) crosses a
    period-doubling of the unstable middle branch of its hysteresis (a fold-flip), which no
    one-parameter branch at the chart's seed value reaches.  Switched onto there, the
    period-doubling curve passes through the same point, and where it crosses zeta = 0.03 the
    frequency response at zeta = 0.03 (multipliers along the branch, through its folds) locates
    period-doublings."""
    model = gc.load_model("models/al_shyyab_2005.toml")
    pmap = codim2.ParameterMap(model, "damping_ratio")
    fr = gc.frequency_response(pmap.system(0.05), start=1.0, stop=2.0, harmonics=12)
    fold = min((p for p in fr.special_points if p.kind == "fold"), key=lambda p: abs(p.mesh_frequency - 1.2405))
    box = {"value_range": (0.02, 0.2), "mesh_frequency_range": (0.5, 4.5)}
    c = codim2.continue_special_point(model, fold, "damping_ratio", value=0.05, harmonics=12, parameter_map=pmap,
                                      options=codim2.CurveOptions(check=False, criticality=0), **box)
    (ff,) = c.points_of_kind("fold-flip")
    assert ff.mesh_frequency == pytest.approx(1.0582, abs=1e-3) and ff.value == pytest.approx(0.0339, abs=1e-3)
    where = {"mesh_frequency_range": box["mesh_frequency_range"], "value_range": box["value_range"]}
    assert codim2.codim2_switches([c], **where) == [(0, ff)]
    pd = codim2.switch_at_codim2(model, c, ff, parameter_map=pmap,
                                 options=codim2.CurveOptions(check=False, criticality=0), **box)
    assert codim2.codim2_switches([c, pd], **where) == []  # each passes the other's fold-flip
    assert pd.kind == "period-doubling" and pd.end == "boundary"
    (back,) = pd.points_of_kind("fold-flip")
    assert back.mesh_frequency == pytest.approx(ff.mesh_frequency, abs=1e-8)
    assert back.value == pytest.approx(ff.value, abs=1e-8)
    (tip,) = pd.points_of_kind("tip")
    assert tip.value == pytest.approx(0.0403, abs=5e-4)
    crossings = codim2.curve_crossings(pd, 0.03, model)
    assert len(crossings) == 2
    # traced down from above the 2 omega_n1 tongue through the hysteresis (its middle branch, already
    # unstable through a multiplier > 1, calls the second crossing a branch point)
    fr = gc.frequency_response(pmap.system(0.03), start=2.2, stop=0.95, harmonics=12)
    located = [p.mesh_frequency for p in fr.special_points if p.kind in ("period-doubling", "branch-point")]
    for x in crossings:
        assert min(abs(x - y) for y in located) < 1e-3
    with pytest.raises(ParameterError):
        codim2.switch_at_codim2(model, c, c.codim2[0] if c.codim2[0].kind == "boundary" else tip, **box)


def write_mathieu_model(path):
    text = open("models/gear_pair.toml").read()
    text = text.replace("half_backlash = 30e-6", "half_backlash = 0.0")
    text = re.sub(r"damping_ratio = 0\.05", f"damping_ratio = {ZETA}", text)
    path.write_text(text)
    return path


def test_cli_chart_json_out_resume_and_plot(tmp_path, capsys):
    model = write_mathieu_model(tmp_path / "mathieu.toml")
    out, png = tmp_path / "chart", tmp_path / "chart.png"
    argv = [str(model), "--parameter", "stiffness_amplitude", "--from-value", "0.3", "--to-value", "0",
            "--kinds", "period-doubling", "--harmonics", "8", "--from", "1.5", "--to", "2.5", "--criticality", "0"]
    assert main(["chart", *argv, "--json", "--out", str(out), "--plot", str(png)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["curves"]) == 1  # the second period-doubling lies on the first curve
    c = data["curves"][0]
    assert c["type"] == "period-doubling" and c["parameter"] == "stiffness_amplitude"
    assert len(c["mesh_frequency"]) == len(c["values"])
    tips = [q for q in data["codim2_points"] if q["type"] == "tip"]
    assert len(tips) == 1 and tips[0]["parameter"] == pytest.approx(4 * ZETA, rel=1e-3)
    assert {"type", "mesh_frequency", "parameter"} <= set(tips[0])
    assert data["tongue_regions"] and data["tongue_regions"][0]["unstable"] == 1
    # the cells between the curves: outside the tongue the forced response, inside none (a linear train)
    probed = [r for r in data["regions"] if r["probe"] is not None]
    assert len({r["between_curves"] for r in probed}) == 2  # inside and outside the tongue, in 4 bands
    assert len(probed) >= 7 and all(r["band"][0] <= r["probe"][1] <= r["band"][1] for r in probed)
    for r in probed:
        assert {"cell", "area", "probe", "stable_motions", "motions", "attractors", "method"} <= set(r)
        inside = mathieu_pd_test(r["probe"][0], r["probe"][1]) < 0
        assert r["stable_motions"] == (0 if inside else 1) and r["motions"] == ([] if inside else ["1T"])
    assert png.stat().st_size > 1000
    manifest = json.loads((out / "chart.json").read_text())
    assert manifest["complete"] and manifest["format"] == charts.CHART_FORMAT
    loaded = charts.load_chart(out)[1]
    assert len(loaded) == 1
    curve = next(iter(loaded.values()))
    assert np.allclose(curve.mesh_frequency, c["mesh_frequency"])
    # a second run without --resume refuses the directory; with --resume keeps the curve
    assert main(["chart", *argv, "--out", str(out)]) == 2
    capsys.readouterr()
    assert main(["chart", *argv, "--out", str(out), "--resume"]) == 0
    assert "kept from the earlier run" in capsys.readouterr().err
    # a damaged curve file is computed again
    f = out / manifest["curves"][0]["csv"]["file"]
    f.write_text(f.read_text()[:20])
    assert main(["chart", *argv, "--out", str(out), "--resume"]) == 0
    err = capsys.readouterr().err
    assert "damaged" in err and "kept from the earlier run" not in err
    assert charts.load_chart(out)[1]


def test_cli_chart_rejects_bad_arguments(tmp_path, capsys):
    model = write_mathieu_model(tmp_path / "mathieu.toml")
    base = ["chart", str(model), "--parameter", "stiffness_amplitude"]
    assert main([*base, "--from-value", "0.3", "--to-value", "0.3"]) == 2
    assert main([*base, "--from-value", "0.3", "--to-value", "0", "--kinds", "hopf"]) == 2
    assert main([*base, "--from-value", "0.3", "--to-value", "0", "--resume"]) == 2
    assert main([*base, "--from-value", "0.3", "--to-value", "0", "--mark-value", "no-value"]) == 2
    assert main([*base, "--from-value", "0.3", "--to-value", "0", "--count-motions", "guess"]) == 2
    assert "error" in capsys.readouterr().err


def test_plot_chart_draws_every_curve(mathieu):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gear_casadi.plotting.charts import plot_chart

    model, pds = mathieu
    c = codim2.continue_special_point(model, pds[0], "stiffness_amplitude", value=0.3, value_range=(0.0, 0.3),
                                      mesh_frequency_range=(1.0, 3.0), harmonics=8, options=FAST)
    regions = charts.tongue_regions([c], model)
    assert len(regions) == 1 and regions[0]["unstable"] == 1
    fig, ax = plt.subplots()
    assert plot_chart([c], ax, regions=regions, marks={"2": 2.0}) is ax
    assert len(ax.lines) >= 2 and ax.patches
    plt.close(fig)


def test_chart_cells_cut_the_box_along_the_curves():
    from types import SimpleNamespace

    # a parabola from the top edge down to a tip and back, and a vertical line across the box
    lam = np.linspace(1.0, 3.0, 41)
    tongue = SimpleNamespace(mesh_frequency=lam, values=0.1 + 0.4 * (lam - 2.0) ** 2 / 1.0 + 0.0 * lam)
    line = SimpleNamespace(mesh_frequency=np.array([3.5, 3.5]), values=np.array([0.0, 0.5]))
    cells = charts.chart_cells([tongue, line], mesh_frequency_range=(0.5, 4.5), value_range=(0.0, 0.5),
                               resolution=(200, 100))
    assert cells.count == 3
    inside, left, right = cells.cell_at(2.0, 0.3), cells.cell_at(0.7, 0.05), cells.cell_at(4.0, 0.25)
    assert len({inside, left, right}) == 3 and 0 not in (inside, left, right)
    assert cells.cell_at(2.0, 0.05) == left  # below the tip: outside the tongue, left of the line
    # the inside of the parabola: its share of the box against the exact area
    area = 2 * (2 / 3) * 0.4 * (0.4 / 0.4) ** 1.5 * (1.0) / (4.0 * 0.5)  # int (0.5 - y(l)) over |l - 2| < 1
    share = np.mean(cells.labels == inside)
    assert share == pytest.approx(area, rel=0.05)
    filled = cells.filled()
    assert np.all(filled > 0)
    # a curve that ends inside the box does not separate anything
    half = SimpleNamespace(mesh_frequency=np.array([1.0, 2.0]), values=np.array([0.25, 0.25]))
    assert charts.chart_cells([half], mesh_frequency_range=(0.5, 4.5), value_range=(0.0, 0.5)).count == 1
    with pytest.raises(ParameterError):
        charts.chart_cells([half], mesh_frequency_range=(1.0, 1.0), value_range=(0.0, 0.5))


def test_motion_label():
    from gear_casadi.plotting.charts import motion_label

    assert motion_label(["1T", "1T", "2T"]) == "2x1T+2T"
    assert motion_label([]) == "none"
    assert motion_label(["2T", "chaotic"]) == "2T+chaos"


@pytest.mark.slow
def test_baseline_motion_regions_hb_against_integration():
    """The stable motions of every region of the baseline's (Lambda, kappa) chart: HB branches against NI."""
    model = gc.load_model("models/al_shyyab_2005.toml")
    curves, _ = charts.stability_chart(model, "stiffness_amplitude", start_value=0.5, stop_value=0.0,
                                       options=codim2.CurveOptions(check=False, criticality=0))
    box = {"mesh_frequency_range": (0.5, 4.5), "value_range": (0.0, 0.5)}
    hb, cells = charts.motion_regions(curves, model, "stiffness_amplitude", method="hb", **box)
    ni, _ = charts.motion_regions(curves, model, "stiffness_amplitude", method="ni", **box)
    big = [k for k, r in enumerate(hb) if r["probe"] is not None and r["area"] > 0.02]
    assert len(big) >= 6
    for k in big:
        # every stable HB orbit (1T, or 2T of a branch born at a period-doubling) is an attractor of the
        # integration, and the integration finds no other 1T or 2T motion there (it may find longer
        # periods, quasi-periodic or chaotic motions, which the branches do not have)
        short = sorted(m for m in ni[k]["motions"] if m in ("1T", "2T"))
        assert sorted(hb[k]["motions"]) == short, (hb[k], ni[k])
    assert hb[cells.cell_at(2.8, 0.15) - 1]["motions"] == ["1T"]
    # inside the 2 omega_n2 tongue at kappa = 0.3: the stable 2T born at its supercritical flip, alone
    assert ni[cells.cell_at(3.72, 0.31) - 1]["motions"] == ["2T"]


@pytest.mark.slow
def test_baseline_kappa_chart_tongues():
    """The baseline's principal tongues at 2 omega_n1 and 2 omega_n2 and their tips (docs/charts.md)."""
    model = gc.load_model("models/al_shyyab_2005.toml")
    curves, seeds = charts.stability_chart(model, "stiffness_amplitude", start_value=0.5, stop_value=0.0,
                                           kinds=("period-doubling",))
    tips = sorted((q for c in curves for q in c.points_of_kind("tip")), key=lambda q: q.mesh_frequency)
    near = lambda x: [q for q in tips if abs(q.mesh_frequency - x) < 0.05]  # noqa: E731
    (t1,), (t2,) = near(1.92), near(3.72)
    assert t1.value == pytest.approx(0.1032, abs=5e-4)
    assert t2.value == pytest.approx(0.2001, abs=5e-4)
    assert t1.check["distance"] < 1e-6 and t2.check["distance"] < 1e-6


def test_certified_checks_put_impacting_curve_points_on_the_exact_orbit():
    """On the 2 omega_n1 tongue the orbit impacts: at R = 12 the exact orbit's multiplier at the curve's
    ends is 1e-6 .. 1e-4 from -1; relocated in the mesh frequency on the exact orbit it is -1 to 1e-6."""
    import gear_casadi as gc

    model = gc.load_model("models/al_shyyab_2005.toml")
    curves, _ = charts.stability_chart(model, "stiffness_amplitude", start_value=0.3, stop_value=0.25,
                                       kinds=("period-doubling",), mesh_frequency_range=(1.7, 2.3),
                                       options=codim2.CurveOptions(certify=True, criticality=0))
    checks = [ch for c in curves for ch in c.checks]
    assert len(checks) == 4 and all(ch["contact_loss"] for ch in checks)
    relocated = [ch for ch in checks if ch["distance"] > codim2.CERTIFY_ABOVE]
    assert relocated, "no check needed relocation: the test would not exercise it"
    for ch in relocated:
        assert ch["certification"] == "shooting", ch
        assert ch["exact_distance"] < 1e-6
        assert 0 < ch["certified_distance"] < 1e-3  # the HB curve's error in the mesh frequency at R = 12
    print("\ncertified tongue ends: " + ", ".join(
        f"{ch['mesh_frequency']:.6f} -> {ch['certified_mesh_frequency']:.6f} (|mu + 1| {ch['distance']:.1e} -> "
        f"{ch['exact_distance']:.1e})" for ch in relocated))


def test_curve_options_extend_the_continuation_options_with_the_defaults_of_a_curve():
    from gear_casadi.periodic.continuation import ContinuationOptions

    opts = codim2.CurveOptions()
    assert isinstance(opts, ContinuationOptions)
    assert (opts.max_points, opts.locate_tol, opts.max_step, opts.min_cos_angle, opts.corner_step) == (
        2000, 1e-8, 0.1, 0.9, 1e-4)
    assert (opts.step, opts.min_step, opts.tol, opts.max_iter, opts.growth, opts.shrink, opts.max_drift) == (
        0.02, 1e-6, 1e-10, 8, 1.5, 0.5, 0.5)
    assert (opts.max_jump, opts.multipliers, opts.check, opts.criticality, opts.certify) == (0.02, True, True, 5, False)
    for bad in ({"locate_tol": 0.0}, {"criticality": -1}, {"step": 1.0}, {"corner_step": -1.0}, {"max_points": 1}):
        with pytest.raises(ParameterError, match="Options"):
            codim2.CurveOptions(**bad)


def test_old_names_of_the_chart_vocabulary_still_work_and_warn(mathieu):
    from types import SimpleNamespace

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gear_casadi.plotting.charts import plot_chart

    model, pds = mathieu
    hopf = SimpleNamespace(kind="hopf")
    # keywords: bounds -> value_range, mesh_bounds -> mesh_frequency_range, value_bounds -> value_range
    with pytest.warns(DeprecationWarning, match="bounds"), pytest.raises(ParameterError, match="point must be"):
        codim2.continue_special_point(model, hopf, "stiffness_amplitude", value=0.3, bounds=(0.0, 0.3),
                                      mesh_bounds=(1.0, 3.0))
    with pytest.warns(DeprecationWarning, match="bounds"), pytest.raises(ParameterError, match="no curve to switch"):
        codim2.switch_at_codim2(model, SimpleNamespace(kind="fold"), SimpleNamespace(kind="tip"),
                                bounds=(0.0, 0.3), mesh_bounds=(1.0, 3.0))
    with pytest.warns(DeprecationWarning, match="bounds"):
        assert codim2.codim2_switches([], mesh_bounds=(1.0, 3.0), value_bounds=(0.0, 0.3)) == []
    line = SimpleNamespace(mesh_frequency=np.array([2.0, 2.0]), values=np.array([0.0, 0.5]))
    with pytest.warns(DeprecationWarning, match="bounds"):
        cells = charts.chart_cells([line], mesh_bounds=(1.0, 3.0), value_bounds=(0.0, 0.5), resolution=(40, 20))
    assert cells.count == 2 and cells.mesh_frequency_range == (1.0, 3.0) and cells.value_range == (0.0, 0.5)
    with pytest.warns(DeprecationWarning, match="mesh_bounds"):
        assert cells.mesh_bounds == (1.0, 3.0)
    with pytest.warns(DeprecationWarning, match="value_bounds"):
        assert cells.value_bounds == (0.0, 0.5)
    with pytest.warns(DeprecationWarning, match="bounds"):
        again = charts.ChartCells(labels=cells.labels, mesh_frequency=cells.mesh_frequency, values=cells.values,
                                  mesh_bounds=(1.0, 3.0), value_bounds=(0.0, 0.5))
    assert again.mesh_frequency_range == (1.0, 3.0)
    with pytest.warns(DeprecationWarning, match="bounds"), pytest.raises(ParameterError, match="method"):
        charts.motion_regions([line], model, "stiffness_amplitude", mesh_bounds=(1.0, 3.0), value_bounds=(0.0, 0.5),
                              method="guess")
    with pytest.warns(DeprecationWarning, match="mesh_bounds"), pytest.raises(ParameterError, match="kinds"):
        charts.stability_chart(model, "stiffness_amplitude", start_value=0.3, stop_value=0.0, kinds=("hopf",),
                               mesh_bounds=(1.0, 3.0))
    with pytest.warns(DeprecationWarning, match="mesh_bounds"):
        seeds = charts.chart_seeds(model.system(), kinds=("period-doubling",), harmonics=8, mesh_bounds=(1.5, 2.5))
    assert [s.mesh_frequency for s in seeds] == pytest.approx([p.mesh_frequency for p in pds], abs=1e-6)
    fig, ax = plt.subplots()
    with pytest.warns(DeprecationWarning, match="bounds"):
        plot_chart([], ax, mesh_bounds=(1.0, 3.0), value_bounds=(0.0, 0.5), legend=False)
    assert ax.get_xlim() == (1.0, 3.0)
    plt.close(fig)
    # the result types: type -> kind, and the number of a point parameter -> value
    with pytest.warns(DeprecationWarning, match="type"):
        q = codim2.Codim2Point(type="tip", mesh_frequency=2.0, value=0.1, index=1, coefficients=np.zeros((1, 3)))
    with pytest.warns(DeprecationWarning, match="parameter"):
        assert codim2.Codim2Point(kind="tip", mesh_frequency=2.0, parameter=0.1, index=1,
                                  coefficients=np.zeros((1, 3))) == q
    with pytest.warns(DeprecationWarning, match="type"):
        assert q.type == "tip"
    with pytest.warns(DeprecationWarning, match="parameter"):
        assert q.parameter == 0.1
    assert q.to_dict()["type"] == "tip" and q.to_dict()["parameter"] == 0.1  # the JSON keys are unchanged
    with pytest.warns(DeprecationWarning, match="type"):
        c = codim2.SpecialPointCurve(
            type="period-doubling", parameter="stiffness_amplitude", mesh_frequency=np.array([2.0]),
            values=np.array([0.1]), period_multiple=1, harmonics=1, coefficients=np.zeros((1, 1, 3)), multipliers=None,
            beta_T=None, codim2=(q,), checks=(), criticality=(), seed=(2.0, 0.1), success=True, message="", end="")
    assert c.kind == "period-doubling"
    with pytest.warns(DeprecationWarning, match="type"):
        assert c.type == "period-doubling"
    with pytest.warns(DeprecationWarning, match="points_of_type"):
        assert c.points_of_type("tip") == (q,)
    with pytest.warns(DeprecationWarning, match="CODIM2_TYPES"):
        assert codim2.CODIM2_TYPES == codim2.CODIM2_KINDS
