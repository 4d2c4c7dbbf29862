"""Brute-force sweeps: grid, classification, storage, interrupt and resume, chunked runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gear_casadi import load_model
from gear_casadi.errors import ParameterError
from gear_casadi.ni.lyapunov import cvodes_poincare_samples
from gear_casadi.ni.periodicity import detect_period_multiple
from gear_casadi.ni.sweep import classify_poincare, load_sweep, mesh_frequency_grid, sweep

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"
SHORT = dict(transient=40, record=16)


@pytest.fixture(scope="module")
def gear():
    return load_model(MODEL).system()


def assert_same(a, b):
    for name in ("mesh_frequency", "period_multiple", "lyapunov", "mismatch", "poincare", "final_state",
                 "final_tangent"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


# -- grid ----------------------------------------------------------------------------

def test_grid_includes_both_ends_without_accumulated_rounding():
    g = mesh_frequency_grid(4.0, 2.0, -0.005)
    assert len(g) == 401 and g[0] == 4.0 and g[-1] == 2.0
    assert g[200] == 3.0 and g[123] == pytest.approx(4.0 - 123 * 0.005, abs=1e-12)
    assert list(mesh_frequency_grid(1.0, 1.25, 0.1)) == [1.0, 1.1, 1.2]
    assert list(mesh_frequency_grid(2.0, 2.0, 0.1)) == [2.0]


@pytest.mark.parametrize("start, stop, step, match", [
    (4.0, 2.0, 0.005, "step must be negative"),
    (2.0, 4.0, -0.005, "step must be positive"),
    (2.0, 4.0, 0.0, "step must be nonzero"),
    (-1.0, 4.0, 0.1, r"start must be in \(0, 10000\]"),
    (1.0, 1e308, 0.1, r"stop must be in \(0, 10000\]"),
    (1.0, float("nan"), 0.1, "stop"),
])
def test_grid_rejects_bad_steps(start, stop, step, match):
    with pytest.raises(ParameterError, match=match):
        mesh_frequency_grid(start, stop, step)


# -- classification of constructed Poincare series -------------------------------------

@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_constructed_periodic_series_are_classified(m):
    rng = np.random.default_rng(m)
    orbit = rng.normal(size=(m, 4))
    if m > 1:
        orbit[1] = orbit[0] + 1e-3  # a near-repeat inside the orbit must not fool the test
    series = np.vstack([orbit] * (64 // m + 1))[:64]
    assert classify_poincare(series) == (m, f"{m}T")
    # Noise far below the tolerance keeps the class; noise above it removes it.
    assert classify_poincare(series + 1e-9 * rng.normal(size=series.shape))[0] == m
    assert classify_poincare(series + 1e-2 * rng.normal(size=series.shape))[0] is None


def test_aperiodic_series_labels_follow_the_exponent():
    x = np.empty((64, 1))
    x[0] = 0.3
    for k in range(63):  # logistic map at r = 4: chaotic
        x[k + 1] = 4 * x[k] * (1 - x[k])
    assert classify_poincare(x, 0.5) == (None, "chaotic")
    assert classify_poincare(x, -0.1) == (None, "aperiodic")
    assert classify_poincare(x) == (None, "aperiodic")


# -- a real sweep on the model ------------------------------------------------------------

def test_short_sweep_finds_the_2T_motion_and_matches_cvodes(gear):
    res = sweep(gear, start=3.85, stop=3.75, step=-0.05, initial_state=[1.0, 1.0, 0.0, 0.0], transient=300,
                record=32)
    assert res.success and res.complete
    np.testing.assert_allclose(res.mesh_frequency, [3.85, 3.8, 3.75])
    assert list(res.period_multiple) == [2, 2, 2]
    assert np.all(res.lyapunov < -0.01)
    assert res.poincare.shape == (3, 32, 4) and res.final_state.shape == (3, 4)
    # The last step continued from the previous final state: check it against CVODES from there.
    ref = cvodes_poincare_samples(gear, res.final_state[1], 3.75, 300 + 32)
    np.testing.assert_allclose(res.poincare[2], ref[-32:], atol=3e-6)
    assert res.to_dict()["period_multiple"] == [2, 2, 2]


def test_sweep_rejects_bad_options(gear, tmp_path):
    with pytest.raises(ParameterError, match="initial_state"):
        sweep(gear, start=3.0, stop=2.9, step=-0.05, initial_state=[1.0, 2.0])
    with pytest.raises(ParameterError, match="record"):
        sweep(gear, start=3.0, stop=2.9, step=-0.05, record=1)
    with pytest.raises(ParameterError, match="workers"):
        sweep(gear, start=3.0, stop=2.9, step=-0.05, workers=0)
    with pytest.raises(ParameterError, match="progress"):
        sweep(gear, start=3.0, stop=2.9, step=-0.05, progress=42)
    with pytest.raises(ParameterError, match="max_period_multiple"):
        sweep(gear, start=3.0, stop=2.9, step=-0.05, max_period_multiple=0)


def test_sweep_takes_the_old_keyword_max_period_with_a_warning(gear):
    kw = dict(start=3.85, stop=3.8, step=-0.05, initial_state=[1.0, 1.0, 0.0, 0.0], transient=20, record=8,
              lyapunov=False)
    with pytest.warns(DeprecationWarning, match="max_period_multiple"):
        old = sweep(gear, max_period=2, **kw)
    new = sweep(gear, max_period_multiple=2, **kw)
    np.testing.assert_array_equal(old.poincare, new.poincare)
    assert old.to_dict()["options"] == new.to_dict()["options"]


def test_generic_fraction_meters_plug_in(gear):
    class Meter:
        def __init__(self):
            self.calls, self.closed = [], False

        def update(self, fraction, text=""):
            self.calls.append((fraction, text))

        def close(self):
            self.closed = True

    m = Meter()
    sweep(gear, start=3.0, stop=2.95, step=-0.025, progress=m, **SHORT)
    assert [round(f, 6) for f, _ in m.calls] == [round(1 / 3, 6), round(2 / 3, 6), 1.0]
    assert "Lambda = 2.95" in m.calls[-1][1]
    assert not m.closed  # the caller that made the meter closes it


# -- storage, interruption, resume ------------------------------------------------------

class Interrupt:
    def __init__(self, after):
        self.after, self.seen = after, 0

    def __call__(self, point):
        self.seen += 1
        if self.seen == self.after:
            raise KeyboardInterrupt


def test_interrupted_sweep_resumes_to_the_uninterrupted_result(gear, tmp_path):
    args = dict(start=3.0, stop=2.8, step=-0.025, initial_state=[1.0, 1.0, 0.0, 0.0], **SHORT)
    full = sweep(gear, **args)
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        sweep(gear, out_dir=out, callback=Interrupt(3), **args)
    partial = load_sweep(out)
    assert not partial.complete and list(partial.indices) == [0, 1, 2]
    assert_same(partial, _prefix(full, 3))
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["options"]["transient"] == 40 and "casadi" in meta["versions"]
    seen = []
    resumed = sweep(gear, out_dir=out, resume=True, callback=lambda p: seen.append(p.index), **args)
    assert seen == list(range(3, 9))  # only the missing steps were computed
    assert resumed.complete
    assert_same(resumed, full)
    assert_same(load_sweep(out), full)
    # A second resume has nothing left to do and returns the same.
    assert_same(sweep(gear, out_dir=out, resume=True, **args), full)


def test_resume_refuses_different_options_and_existing_dirs(gear, tmp_path):
    args = dict(start=3.0, stop=2.95, step=-0.025, **SHORT)
    out = tmp_path / "run"
    sweep(gear, out_dir=out, **args)
    with pytest.raises(ParameterError, match="already holds a sweep"):
        sweep(gear, out_dir=out, **args)
    with pytest.raises(ParameterError, match="differs in options"):
        sweep(gear, out_dir=out, resume=True, start=3.0, stop=2.95, step=-0.025, transient=41, record=16)
    with pytest.raises(ParameterError, match="holds no sweep"):
        load_sweep(tmp_path / "nothing")


def test_chunked_run_equals_independent_sequential_chunks(gear, tmp_path):
    """workers=2: each chunk is a sequential sweep from the initial state (with its pre-run)."""
    args = dict(initial_state=[1.0, 1.0, 0.0, 0.0], prerun=20, **SHORT)
    par = sweep(gear, start=3.0, stop=2.85, step=-0.025, workers=2, out_dir=tmp_path / "par", **args)
    assert par.chunks == ((0, 4), (4, 7))
    first = sweep(gear, start=3.0, stop=2.925, step=-0.025, **args)
    second = sweep(gear, start=2.9, stop=2.85, step=-0.025, **args)
    for name in ("poincare", "final_state", "lyapunov", "period_multiple"):
        np.testing.assert_array_equal(getattr(par, name), np.concatenate([getattr(first, name),
                                                                          getattr(second, name)]), err_msg=name)
    assert_same(load_sweep(tmp_path / "par"), par)


def _prefix(res, k):
    class View:
        pass

    v = View()
    for name in ("mesh_frequency", "period_multiple", "lyapunov", "mismatch", "poincare", "final_state",
                 "final_tangent"):
        setattr(v, name, getattr(res, name)[:k])
    return v


# -- the paper's Fig. 8 (slow) -------------------------------------------------------------

@pytest.mark.slow
def test_fig8_sweep_down_from_4(gear):
    """Sweeping down from 4.0 (docs/ni_studies.md lists every number)."""
    res = sweep(gear, start=4.0, stop=2.0, step=-0.005, initial_state=[1.0, 1.0, 0.0, 0.0])
    pm = dict(zip(np.round(res.mesh_frequency, 4), res.period_multiples()))
    ly = dict(zip(np.round(res.mesh_frequency, 4), res.lyapunov))
    assert pm[3.8] == 2 and pm[2.6] == 2 and pm[2.475] == 4 and pm[2.5] == 4
    assert all(pm[L] == 2 for L in (3.8, 3.5, 3.0, 2.6))
    # The period doubling 2T -> 4T sits between 2.565 and 2.55 (paper: 2.57).
    assert pm[2.57] == 2 and pm[2.545] == 4
    # Chaos sets in below 2.4 (paper: "at 2.4"); here a 20T window interrupts it at 2.35.
    assert ly[2.3] > 0.005 and pm[2.3] is None
    assert pm[2.35] == 20
    assert pm[2.0] == 2


def test_period_detection_takes_the_old_keyword_max_period_with_a_warning():
    series = np.tile(np.array([[0.0, 1.0], [1.0, 0.0]]), (12, 1))
    with pytest.warns(DeprecationWarning, match="max_period_multiple"):
        assert classify_poincare(series, max_period=4) == classify_poincare(series, max_period_multiple=4) == (2, "2T")
    with pytest.warns(DeprecationWarning, match="max_period_multiple"):
        old = detect_period_multiple(series, max_period=4)
    new = detect_period_multiple(series, max_period_multiple=4)
    assert old == new and new.max_period_multiple == 4
    with pytest.warns(DeprecationWarning, match="max_period_multiple"):
        assert new.max_period == 4
