"""Period detection that measures the integration noise and waits for the transient to die.

Never a wrong period: a settled motion whose Poincaré samples scatter above the requested
tolerance is still found with its own period (not a long shift that matched by chance), a
transient that spirals in is "not settled" (not the shift that happens to cancel it), and
a chaotic record is "aperiodic".
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import gear_casadi as gc
from gear_casadi.cli import main
from gear_casadi.ni.periodicity import PeriodStatus, detect_period_multiple
from gear_casadi.stability.shooting import shoot

ROOT = Path(__file__).resolve().parents[1]
BASELINE = str(ROOT / "models" / "al_shyyab_2005.toml")


def _mismatch(x, m):
    return float(np.max(np.linalg.norm(x[m:] - x[:-m], axis=1)))


def _rectangular(dk: float, harmonics: int = 15, contact_ratio: float = 1.6) -> str:
    """kappa - 1 of a rectangular wave: harmonic n = 2 dk sin(n pi (eps - 1)) / (n pi), cosine terms."""
    pairs = (2 * dk * math.sin(n * math.pi * (contact_ratio - 1)) / (n * math.pi) for n in range(1, harmonics + 1))
    return "[" + ", ".join(f"[{a:.10f}, 0.0]" for a in pairs) + "]"


def _model(tmp_path, shipped: str, dk: float) -> Path:
    text = (ROOT / "models" / shipped).read_text()
    assert text.count("stiffness_harmonics = [[0.3, 0.0]]") >= 1
    path = tmp_path / f"rect_{shipped}"
    path.write_text(text.replace("stiffness_harmonics = [[0.3, 0.0]]", f"stiffness_harmonics = {_rectangular(dk)}"))
    return path


# --- the detection on sequences whose answer is known ---------------------------------------

def test_noise_above_the_tolerance_is_still_period_one():
    # a fixed point scattered by 2e-6, twenty times the requested tolerance: the plain rule
    # finds no period 1 and some long shift (fewer pairs, a smaller maximum) may pass by chance
    rng = np.random.default_rng(1)
    x = np.array([1.1, 0.3]) + 2e-6 * rng.standard_normal((65, 2))
    tol = 1e-7 + 1e-5 * np.max(np.ptp(x, axis=0))
    assert _mismatch(x, 1) > 10 * tol
    det = detect_period_multiple(x)
    assert det.status == PeriodStatus.PERIODIC and det.period_multiple == 1
    assert det.mismatch <= det.tolerance and det.noise <= det.mismatch


def test_a_spiralling_transient_is_not_settled_rather_than_twice_the_period():
    # a 2T motion approached along a spiral that turns by a quarter per section: shift 4
    # nearly cancels it (|rho^4 - 1| small) before shift 2 repeats
    k = np.arange(65)
    rho, amp = 0.97, 5e-6
    orbit = np.where(k % 2 == 0, 0.1, -0.1)[:, None] * np.array([1.0, 1.0]) + np.array([1.0, 0.5])
    spiral = amp * (rho**k)[:, None] * np.stack([np.cos(np.pi * k / 2), np.sin(np.pi * k / 2)], axis=1)
    x = orbit + spiral
    tol = 1e-7 + 1e-5 * np.max(np.ptp(x, axis=0))
    assert _mismatch(x, 4) <= tol < _mismatch(x, 2)  # the plain rule would call it 4T
    det = detect_period_multiple(x)
    assert det.status == PeriodStatus.NOT_SETTLED and det.period_multiple is None
    assert det.best_shift == 2 and det.decay == pytest.approx(rho, rel=1e-6)
    # once the spiral has died the same orbit is 2T
    settled = detect_period_multiple(orbit + 1e-9 * np.random.default_rng(0).standard_normal(orbit.shape))
    assert settled.status == PeriodStatus.PERIODIC and settled.period_multiple == 2


@pytest.mark.parametrize("seed", range(6))
def test_a_chaotic_record_is_aperiodic_not_unsettled(seed):
    # the logistic map at r = 4: chaotic, no trend in any shifted distance
    x = np.empty(129)
    x[0] = 0.1234 + 0.137 * seed  # not 0.25, 0.5 or 0.75, which reach a fixed point at once
    for i in range(128):
        x[i + 1] = 4.0 * x[i] * (1.0 - x[i])
    det = detect_period_multiple(x[:, None])
    assert det.status == PeriodStatus.APERIODIC and det.period_multiple is None


# --- integrated motions ---------------------------------------------------------------------

def test_baseline_2t_still_settling_is_never_called_4t():
    # Lambda = 3.8 from rest after 296 mesh periods: the samples repeat every 4 periods within
    # the tolerance, every 2 not yet (the transient spirals in)
    system = gc.load_model(BASELINE).system()
    short = gc.simulate(system, 3.8, transient=296, max_transient=296)
    assert short.success and short.period_status == "not settled" and short.period_multiple is None
    assert _mismatch(short.poincare, 4) <= short.period_tolerance < _mismatch(short.poincare, 2)
    assert short.period_decay < 1
    waited = gc.simulate(system, 3.8, transient=296)  # waits up to 4 x 296 mesh periods
    assert waited.period_status == "periodic" and waited.period_multiple == 2
    assert 296 < waited.transient <= 4 * 296


def test_rectangular_waveform_gear_pair_is_1t(tmp_path):
    # the rectangular stiffness scatters the Poincaré samples by a few 1e-6 at rtol 1e-8,
    # above the automatic tolerance of the sinusoidal models: it used to come out "45T"
    system = gc.load_model(_model(tmp_path, "gear_pair.toml", 0.9)).system()
    r = gc.simulate(system, 0.9)
    assert r.period_status == "periodic" and r.period_multiple == 1
    # a 1T motion: at tighter CVODES tolerances the scatter falls with them
    tight = gc.simulate(system, 0.9, transient=16, periods=16, initial_state=r.final_state, rtol=1e-11, atol=1e-13)
    assert tight.period_multiple == 1
    assert _mismatch(tight.poincare, 1) < 0.1 * _mismatch(r.poincare, 1)


@pytest.mark.slow
def test_rectangular_waveform_baseline_5t_is_5t(tmp_path):
    system = gc.load_model(_model(tmp_path, "al_shyyab_2005_topology.toml", 0.6)).system()
    r = gc.simulate(system, 1.17)
    assert r.period_status == "periodic" and r.period_multiple == 5
    # shooting on the 5T flow map from the last Poincaré sample: a stable 5T orbit through it
    sh = shoot(system, r.poincare[-1], 1.17, period_multiple=5, tol=1e-7)  # the waveform's CVODES noise is ~1e-9
    assert sh.success and np.max(np.abs(sh.multipliers)) < 1
    assert np.max(np.abs(sh.x0 - r.poincare[-1])) < 1e-4
    # ... and no shorter one: its five sections are distinct
    assert min(_mismatch(r.poincare, m) for m in range(1, 5)) > 1e-3


def test_cli_not_settled_exits_1_and_says_so(capsys):
    code = main(["simulate", BASELINE, "-L", "3.8", "--transient", "0", "--max-transient", "0", "--periods", "32"])
    out, err = capsys.readouterr()
    assert code == 1
    assert "NOT SETTLED" in out and "not settled" in err
    code = main(["simulate", BASELINE, "-L", "3.8", "--transient", "0", "--max-transient", "0", "--periods", "32",
                 "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 1 and doc["period_status"] == "not settled" and doc["period_multiple"] is None
    assert doc["dynamic_factor"] is None and doc["period_decay"] < 1


def test_max_transient_below_transient_is_bad_input(capsys):
    code = main(["simulate", BASELINE, "-L", "3.8", "--transient", "100", "--max-transient", "50"])
    assert code == 2 and "max_transient" in capsys.readouterr().err



def test_two_slow_spirals_are_not_settled_rather_than_aperiodic():
    # two modes dying at 0.985 and 0.975 per section and turning at different rates: the
    # distance to the 2T orbit beats about its trend (the plain rule had no word for it
    # but "aperiodic or not settled")
    k = np.arange(65)
    orbit = np.where(k % 2 == 0, 0.1, -0.1)[:, None] * np.array([1.0, 1.0]) + np.array([1.0, 0.5])

    def spiral(amp, rho, turn):
        return amp * (rho**k)[:, None] * np.stack([np.cos(turn * k), np.sin(turn * k)], axis=1)

    x = orbit + spiral(1e-4, 0.985, 0.37 * np.pi) + spiral(0.8e-4, 0.975, 0.81 * np.pi)
    det = detect_period_multiple(x)
    assert det.status == PeriodStatus.NOT_SETTLED and det.period_multiple is None
    assert 0.97 < det.decay < 0.99
