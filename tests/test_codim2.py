"""Two-parameter continuation of special points (gear_casadi.periodic.codim2) and ``gear-casadi chart``.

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
from gear_casadi.cli import main
from gear_casadi.errors import ParameterError
from gear_casadi.periodic import codim2
from gear_casadi.studies.study import apply_overrides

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
            c = codim2.continue_special_point(model, sp, "stiffness_amplitude", value=0.3, bounds=bounds,
                                              mesh_bounds=(1.0, 3.0), harmonics=8, options=FAST, direction=-1)
            k = -1 if kappa < 0.3 else 0
            assert c.values[k] == pytest.approx(kappa, abs=1e-12)
            lam = c.mesh_frequency[k]
            errors.append(abs(lam - reference_boundary(lam, kappa)))
    assert max(errors) < 1e-6, errors


def test_mathieu_tongue_tip_and_exact_multiplier(mathieu):
    model, pds = mathieu
    c = codim2.continue_special_point(model, pds[0], "stiffness_amplitude", value=0.3, bounds=(0.0, 0.3),
                                      mesh_bounds=(1.0, 3.0), harmonics=8,
                                      options=codim2.CurveOptions(criticality=0))
    assert c.end == "boundary" and c.success
    # through the tip onto the other boundary: the curve ends at the other seed
    assert c.mesh_frequency[-1] == pytest.approx(pds[1].mesh_frequency, abs=1e-3)
    tips = c.points_of_type("tip")
    assert len(tips) == 1
    tip = tips[0]
    # classical first-order estimate: kappa_tip = 4 zeta at Lambda = 2 omega_n
    assert tip.parameter == pytest.approx(4 * ZETA, rel=1e-3)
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
    fns = gc.hb_functions(s, harmonics=12)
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
    fns = gc.hb_functions(system, harmonics=12)
    aug = codim2._Augmented(codim2._Test(kind, system, fns), pmap, fns, 0.5, system.forcing_scale)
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
    c = codim2.continue_special_point(model, folds[0], "damping_ratio", value=0.05, bounds=(0.05, 0.2),
                                      mesh_bounds=(0.5, 4.5), options=codim2.CurveOptions(criticality=0))
    assert c.type == "fold" and c.end == "boundary"
    assert c.values[-1] == pytest.approx(0.05) and c.mesh_frequency[-1] == pytest.approx(
        folds[1].mesh_frequency, abs=5e-3)
    cusps = c.points_of_type("cusp")
    assert len(cusps) == 1
    assert 1.5 < cusps[0].mesh_frequency < 1.7 and 0.09 < cusps[0].parameter < 0.12
    assert np.all(c.contact_loss)  # folds need the non-linearity: every orbit on the curve impacts


def test_period_doubling_does_not_depend_on_the_mean_load():
    """Fig. 22: without contact loss the variational equation does not contain the mean load, so a
    period-doubling curve in (Lambda, input torque) is a vertical line; traced both ways from a seed
    inside the box."""
    model = gc.load_model("models/al_shyyab_2005.toml")
    fr = gc.frequency_response(model.system(), start=4.5, stop=3.3, harmonics=12)
    sp = min((p for p in fr.special_points if p.kind == "period-doubling"), key=lambda p: p.mesh_frequency)
    c = codim2.continue_special_point(model, sp, "load.input_torque", value=100.0, bounds=(50.0, 150.0),
                                      mesh_bounds=(0.5, 4.5), options=codim2.CurveOptions(criticality=0))
    assert c.end == "boundary" and c.success
    assert c.values[0] == pytest.approx(50.0) and c.values[-1] == pytest.approx(150.0)
    assert np.all(np.diff(c.values) > 0)  # one curve, both halves joined
    assert np.ptp(c.mesh_frequency) < 1e-9
    assert not np.any(c.contact_loss)
    assert [q.type for q in c.codim2] == ["boundary", "boundary"]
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
    c = codim2.continue_special_point(model, ns[0], "damping_ratio", value=0.05, bounds=(0.05, 0.08),
                                      mesh_bounds=(2.0, 3.5), overrides=fixed,
                                      options=codim2.CurveOptions(criticality=0))
    assert c.type == "neimark-sacker" and c.end == "boundary"
    assert c.mesh_frequency[-1] == pytest.approx(ns[1].mesh_frequency, abs=1e-3)
    (tip,) = c.points_of_type("tip")
    assert 2.7 < tip.mesh_frequency < 2.85 and 0.055 < tip.parameter < 0.07
    checks = list(c.checks) + [q.check for q in c.codim2]
    assert max(ch["distance"] for ch in checks) < 1e-6  # |mu| = 1 on the exact orbit
    # the angle of the critical pair is the one the curve carries
    ch = tip.check
    assert np.angle(complex(*ch["multiplier"])) == pytest.approx(np.angle(complex(*ch["target"])), abs=1e-6)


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
    assert data["regions"] and data["regions"][0]["unstable"] == 1
    assert png.stat().st_size > 1000
    manifest = json.loads((out / "chart.json").read_text())
    assert manifest["complete"] and manifest["format"] == codim2.CHART_FORMAT
    loaded = codim2.load_chart(out)[1]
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
    assert codim2.load_chart(out)[1]


def test_cli_chart_rejects_bad_arguments(tmp_path, capsys):
    model = write_mathieu_model(tmp_path / "mathieu.toml")
    base = ["chart", str(model), "--parameter", "stiffness_amplitude"]
    assert main([*base, "--from-value", "0.3", "--to-value", "0.3"]) == 2
    assert main([*base, "--from-value", "0.3", "--to-value", "0", "--kinds", "hopf"]) == 2
    assert main([*base, "--from-value", "0.3", "--to-value", "0", "--resume"]) == 2
    assert "error" in capsys.readouterr().err


def test_plot_chart_draws_every_curve(mathieu):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gear_casadi.plotting.charts import plot_chart

    model, pds = mathieu
    c = codim2.continue_special_point(model, pds[0], "stiffness_amplitude", value=0.3, bounds=(0.0, 0.3),
                                      mesh_bounds=(1.0, 3.0), harmonics=8, options=FAST)
    regions = codim2.tongue_regions([c], model)
    assert len(regions) == 1 and regions[0]["unstable"] == 1
    fig, ax = plt.subplots()
    assert plot_chart([c], ax, regions=regions, marks={"2": 2.0}) is ax
    assert len(ax.lines) >= 2 and ax.patches
    plt.close(fig)


@pytest.mark.slow
def test_baseline_kappa_chart_tongues():
    """The baseline's principal tongues at 2 omega_n1 and 2 omega_n2 and their tips (docs/charts.md)."""
    model = gc.load_model("models/al_shyyab_2005.toml")
    curves, seeds = codim2.stability_chart(model, "stiffness_amplitude", start_value=0.5, stop_value=0.0,
                                           kinds=("period-doubling",))
    tips = sorted((q for c in curves for q in c.points_of_type("tip")), key=lambda q: q.mesh_frequency)
    near = lambda x: [q for q in tips if abs(q.mesh_frequency - x) < 0.05]  # noqa: E731
    (t1,), (t2,) = near(1.92), near(3.72)
    assert t1.parameter == pytest.approx(0.1032, abs=5e-4)
    assert t2.parameter == pytest.approx(0.2001, abs=5e-4)
    assert t1.check["distance"] < 1e-6 and t2.check["distance"] < 1e-6
