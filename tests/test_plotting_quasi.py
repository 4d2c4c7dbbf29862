"""Figures of quasi-periodic motions (gear_casadi.plotting.quasi): artists, labels and the data they show."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from gear_casadi.errors import ParameterError  # noqa: E402
from gear_casadi.ni.motion import combination_spectrum  # noqa: E402
from gear_casadi.periodic.branch import BranchEnd  # noqa: E402
from gear_casadi.periodic.quasi.balance import Torus  # noqa: E402
from gear_casadi.periodic.quasi.branch import TorusBranch, TorusSpecialPoint  # noqa: E402
from gear_casadi.periodic.quasi.harmonics import HarmonicSet  # noqa: E402
from gear_casadi.plotting import (  # noqa: E402
    plot_frequency_response, plot_torus_response, plot_torus_section, plot_torus_spectrum, section_phases,
    torus_spectrum_lines,
)

HSET = HarmonicSet.box(2, 2)


def _coefficients(scale: float) -> np.ndarray:
    """Two coordinates: p1 = 1 + s cos(th1) + 0.3 s sin(th2) + 0.1 s cos(th1 - th2); p2 = 2 s cos(th2)."""
    C = np.zeros((2, HSET.size))
    C[0, 0] = 1.0
    C[0, HSET.index(1, 0)] = scale
    C[0, HSET.index(0, 1) + 1] = 0.3 * scale
    C[0, HSET.index(1, -1)] = 0.1 * scale
    C[1, HSET.index(0, 1)] = 2.0 * scale
    return C


def _branch(stable, specials=(), free=False) -> TorusBranch:
    lam = np.linspace(0.5, 1.0, 6)
    scale = 1.0 + lam
    C = np.array([_coefficients(s) for s in scale])
    w = np.column_stack([lam, (19 / 67) * lam]) if not free else np.column_stack([lam / 4, 0.06 * lam])
    return TorusBranch(parameter="mesh_frequency", parameter_values=lam, mesh_frequency=lam.copy(),
                       base_frequencies=w, harmonic_set=HSET, coefficients=C, residual_norm=np.zeros(6),
                       arclength=np.arange(6.0), special_points=tuple(specials), success=True, message="",
                       end=BranchEnd.REACHED, free_frequency=free, period_multiple=4 if free else 1,
                       stable=stable, coordinate_names=("stage1", "stage2"))


def _styles(ax):
    return [(ln.get_linestyle(), ln.get_xdata().tolist()) for ln in ax.get_lines() if ln.get_linestyle() != "None"]


def test_torus_response_draws_stable_solid_unstable_dashed_and_marks_the_change():
    stable = np.array([True, True, True, False, False, False], dtype=object)
    sp = TorusSpecialPoint("stability-change", 3, 0.75, 0.75)
    br = _branch(stable, [sp, TorusSpecialPoint("fold", 5, 0.95, 0.95)])
    ax = Figure().add_subplot()
    plot_torus_response(br, ax=ax, coordinate=0)
    styles = _styles(ax)
    assert [s for s, _ in styles] == ["-", "--"]
    # the style changes at the located stability change, not at the next branch point
    assert styles[0][1][-1] == pytest.approx(0.75) and styles[1][1][0] == pytest.approx(0.75)
    line = ax.get_lines()[0]
    assert line.get_ydata()[0] == pytest.approx(br.rms[0, 0])
    assert br.rms[0, 0] == pytest.approx(1.5 * np.sqrt(1 + 0.09 + 0.01))
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert "torus (HB)" in labels and "stability change" in labels and "fold" in labels
    change = next(ln for ln in ax.get_lines() if ln.get_label() == "stability change")
    assert change.get_xdata()[0] == 0.75
    assert min(br.rms[2, 0], br.rms[3, 0]) < change.get_ydata()[0] < max(br.rms[2, 0], br.rms[3, 0])
    assert ax.get_ylabel().startswith("stage1 r.m.s.") and "mesh frequency" in ax.get_xlabel()


def test_torus_response_without_stability_has_a_third_style_and_shares_axes_with_ni_points():
    br = _branch(None, free=True)
    ax = Figure().add_subplot()
    plot_torus_response([br], ax=ax, coordinate=1, quantity="rms", ni_points=[(0.6, 3.0), (0.8, 3.5)])
    lines = ax.get_lines()
    assert lines[0].get_linestyle() == "-." and lines[0].get_label() == "torus from 4T (HB)"
    np.testing.assert_allclose(lines[0].get_ydata(), 2.0 * (1 + br.mesh_frequency))
    ni = next(ln for ln in lines if ln.get_label() == "numerical integration")
    assert ni.get_xdata().tolist() == [0.6, 0.8]
    # partly known stability: the points without a verdict are dash-dotted between the others
    mixed = _branch(np.array([True, True, None, None, False, False], dtype=object))
    ax2 = Figure().add_subplot()
    plot_torus_response(mixed, ax=ax2, quantity="mean", legend=False)
    assert [s for s, _ in _styles(ax2)] == ["-", "-.", "--"]
    assert ax2.get_ylabel() == "mean of stage1"
    with pytest.raises(ParameterError, match="coordinate"):
        plot_torus_response(br, ax=ax, coordinate=2)
    with pytest.raises(ParameterError, match="quantity"):
        plot_torus_response(br, ax=ax, quantity="amplitude")
    with pytest.raises(ParameterError, match="TorusBranch"):
        plot_torus_response([object()], ax=ax)


def test_torus_response_on_the_axes_of_a_periodic_branch():
    import gear_casadi as gc

    fr = gc.frequency_response(gc.load_model("models/al_shyyab_2005.toml").system(), start=1.0, stop=1.2,
                               harmonics=4, stability=None)
    ax = Figure().add_subplot()
    plot_frequency_response(fr.branches, ax=ax, legend=False)
    periodic_label = ax.get_ylabel()
    plot_torus_response(_branch(None), ax=ax)
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert "1T" in labels and "torus (HB)" in labels
    assert ax.get_ylabel() == periodic_label  # the periodic axis label is kept


def test_torus_spectrum_stems_match_the_coefficients_and_label_the_largest_lines():
    lam = 0.8
    torus = Torus((lam, 19 / 67 * lam), HSET, _coefficients(1.0), 0.0, 0)
    pairs, f, amp = torus_spectrum_lines(torus, coordinate=0, mesh_frequency=lam)
    assert np.all(np.diff(f) >= 0)
    k = {tuple(p): (fi, a) for p, fi, a in zip(pairs.tolist(), f, amp)}
    assert k[(1, 0)] == pytest.approx((1.0, 1.0))
    assert k[(0, 1)] == pytest.approx((19 / 67, 0.3))
    assert k[(1, -1)] == pytest.approx((48 / 67, 0.1))
    # an integration record of the same motion: its fitted lines fall on the stems
    t = np.linspace(0, 400 * 2 * np.pi, 40000)
    x = (1 + np.cos(t) + 0.3 * np.sin(19 / 67 * t) + 0.1 * np.cos(48 / 67 * t))[:, None]
    spec = combination_spectrum(t, np.column_stack([x, x]), (1.0, 19 / 67), order=2)
    ax = Figure().add_subplot()
    plot_torus_spectrum(torus, ax=ax, coordinate=0, mesh_frequency=lam, ni_spectrum=spec, labels=3)
    stems = ax.collections[0]
    segs = stems.get_segments()
    tops = sorted((round(s[1, 0], 9), round(s[1, 1], 9)) for s in segs)
    assert tops == sorted((round(fi, 9), round(a, 9)) for fi, a in zip(f, amp) if a > 1e-6)
    texts = sorted(t.get_text() for t in ax.texts)
    assert texts == sorted(["(1, 0)", "(0, 1)", "(1, -1)"])
    ni = next(ln for ln in ax.get_lines() if ln.get_label() == "numerical integration")
    got = dict(zip(np.round(ni.get_xdata(), 6), ni.get_ydata()))
    assert got[round(1.0, 6)] == pytest.approx(1.0, rel=1e-3)
    assert got[round(48 / 67, 6)] == pytest.approx(0.1, rel=1e-2)
    assert ax.get_yscale() == "log" and "mesh frequency" in ax.get_xlabel()
    with pytest.raises(ParameterError, match="mesh_frequency"):
        plot_torus_spectrum(torus, ax=ax, ni_spectrum=spec)
    with pytest.raises(ParameterError, match="coordinate"):
        plot_torus_spectrum(torus, ax=ax, coordinate=5)


def test_torus_section_curves_pass_through_the_states_at_the_section_instants():
    lam = 0.8
    torus = Torus((lam, 19 / 67 * lam), HSET, _coefficients(1.0), 0.0, 0)
    P = 2 * np.pi / lam
    k = np.arange(200)
    p, v = torus.state_at(lam * k * P, 19 / 67 * lam * k * P)
    section = np.concatenate([p, v], axis=0).T  # what integration records at t = k P on this torus
    ax = Figure().add_subplot()
    plot_torus_section(torus, mesh_frequency=lam, ni_section=section, state=(0, 2), ax=ax)
    pts = next(ln for ln in ax.get_lines() if ln.get_label().startswith("numerical integration"))
    np.testing.assert_array_equal(pts.get_xdata(), section[:, 0])
    curves = [ln for ln in ax.get_lines() if ln.get_color() == "tab:red"]
    assert len(curves) == 1
    cx, cy = curves[0].get_xdata(), curves[0].get_ydata()
    # every section point lies on the drawn curve (to its sampling)
    d = np.min(np.hypot(section[:, 0, None] - cx[None], section[:, 2, None] - cy[None]), axis=1)
    assert d.max() < 0.03
    assert ax.get_xlabel() == "$p_{1}$" and ax.get_ylabel() == "$p_{1}'$"


def test_section_of_a_torus_from_a_4T_orbit_has_four_curves():
    lam = 2.39
    torus = Torus((lam / 4, 0.0577 * lam), HSET, _coefficients(1.0), 0.0, 0)
    np.testing.assert_allclose(section_phases(torus, mesh_frequency=lam), 2 * np.pi * np.arange(4) / 4)
    ax = Figure().add_subplot()
    plot_torus_section(torus, mesh_frequency=lam, ax=ax)
    curves = [ln for ln in ax.get_lines() if ln.get_color() == "tab:red"]
    assert len(curves) == 4
    p, v = torus.state_at(np.full(5, np.pi / 2), np.linspace(0, 2 * np.pi, 5))
    assert curves[1].get_xdata()[0] == pytest.approx(p[0, 0]) and curves[1].get_ydata()[0] == pytest.approx(v[0, 0])
    with pytest.raises(ParameterError, match="not a fraction"):
        section_phases(Torus((lam * np.sqrt(2) / 3, 0.1), HSET, _coefficients(1.0), 0.0, 0), mesh_frequency=lam)
    with pytest.raises(ParameterError, match="state"):
        plot_torus_section(torus, mesh_frequency=lam, ax=ax, state=(0, 4))
    with pytest.raises(ParameterError, match="ni_section"):
        plot_torus_section(torus, mesh_frequency=lam, ax=ax, ni_section=np.zeros((5, 3)))
