"""A harmonic balance sees the model's whole excitation, or is refused; its memory estimate holds.

A train whose excitation repeats every b > 1 mesh periods has its mesh frequencies at harmonic
b n_e of the HB fundamental Lambda/b: twelve harmonics of Lambda/62 never reach the 23/62 reducer's
mesh frequencies, and the balance used to return the static orbit (r.m.s. 0) as converged.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gear_casadi import ParameterError, frequency_response, load_model, simulate, solve_orbit
from gear_casadi.cli import main
from gear_casadi.codegen import describe
from gear_casadi.limits import (
    DEFAULT_HARMONICS, check_harmonics, default_harmonics, excitation_harmonics, hb_memory_bytes, resolve_harmonics,
)
from gear_casadi.periodic.harmonic_balance import hb_functions

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"
REDUCER = str(DATA / "reducer_23_62_19_71.toml")  # 23/62, 19/71: excitation period 62
SMALL = str(DATA / "reducer_20_26_30_40.toml")  # 20/26, 30/40: excitation period 13, meshes at 13 and 15
BASELINE = str(ROOT / "models" / "al_shyyab_2005.toml")


def test_excitation_harmonics_name_every_mesh_in_units_of_the_fundamental():
    reducer = load_model(REDUCER).system()
    assert reducer.excitation_period == 62
    assert excitation_harmonics(reducer) == (("mesh stage1", 62), ("mesh stage2", 19))
    assert excitation_harmonics(reducer, 2) == (("mesh stage1", 124), ("mesh stage2", 38))
    small = load_model(SMALL).system()
    assert excitation_harmonics(small) == (("mesh stage1", 13), ("mesh stage2", 15))
    # a train whose excitation repeats every mesh period keeps the count it always had
    baseline = load_model(BASELINE).system()
    assert default_harmonics(baseline) == DEFAULT_HARMONICS == 12
    assert resolve_harmonics(baseline, None) == (12, None)
    assert default_harmonics(small) == 60 and default_harmonics(reducer) == 248


def test_a_count_below_an_excitation_frequency_is_refused_with_what_is_needed():
    reducer = load_model(REDUCER).system()
    with pytest.raises(ParameterError) as exc:
        check_harmonics(reducer, 12)
    text = str(exc.value)
    for fragment in ("harmonics = 12 of Lambda/62 cannot represent the excitation", "stage1 at harmonic 62",
                     "stage2 at harmonic 19", "expected harmonics >= 62", "the default for this model is 248"):
        assert fragment in text
    assert check_harmonics(reducer, 62) == 62  # represented: the caller's choice stands
    R, note = resolve_harmonics(reducer, None)
    assert R == 248 and "harmonics raised from 12 to 248" in note
    small = load_model(SMALL).system()
    for call in (lambda: hb_functions(small, harmonics=12), lambda: solve_orbit(small, 0.3, harmonics=14),
                 lambda: frequency_response(small, start=0.3, stop=0.4, harmonics=12, stability=None)):
        with pytest.raises(ParameterError, match="stage2 at harmonic 15; expected harmonics >= 15"):
            call()


def test_the_default_count_sees_the_excitation_and_matches_integration():
    """Twelve harmonics of Lambda/13 reach neither mesh (the balance used to return r.m.s. 0); the
    raised default (60) matches a long integration, on an orbit in contact (error ~1e-7)."""
    system = load_model(SMALL).system()
    orbit = solve_orbit(system, 0.3)
    assert orbit.success and orbit.harmonics == 60
    ni = simulate(system, 0.3, transient=13 * 60, periods=13 * 4, rtol=1e-10, atol=1e-12)
    assert ni.success and ni.period_multiple == 1
    assert np.min(ni.rms) > 0.05  # excited: nowhere near the static orbit
    np.testing.assert_allclose(orbit.rms, ni.rms, atol=1e-3)
    fr = frequency_response(system, start=0.3, stop=0.32, stability=None)
    assert fr.success and fr.branches[0].harmonics == 60
    assert len(fr.notes) == 1 and "harmonics raised from 12 to 60 of Lambda/13" in fr.notes[0]
    np.testing.assert_allclose(fr.branches[0].rms[0], ni.rms, atol=1e-3)


@pytest.mark.slow
def test_the_reducer_at_its_default_count_matches_integration():
    """The 23/62 reducer at Lambda = 0.6 (the default R = 248, about a minute).

    Integration from rest settles on a contact-loss motion; the balance seeded by it converges at
    R = 248 within 1e-3 of its r.m.s. (measured 1.3e-4, 5e-4; R = 186 was 3.3e-3, 3.8e-3 off).  From
    the static configuration the balance finds another orbit, in contact and unstable, excited as well.
    """
    system = load_model(REDUCER).system()
    ni = simulate(system, 0.6, transient=62 * 20, periods=62 * 2, rtol=1e-10, atol=1e-12)
    assert ni.success and ni.period_multiple == 1
    R = default_harmonics(system)
    seeded = solve_orbit(system, 0.6, initial_coefficients=ni.coefficients[:, : 2 * R + 1])
    assert seeded.success and seeded.harmonics == R == 248
    np.testing.assert_allclose(seeded.rms, ni.rms, atol=1e-3)
    static = solve_orbit(system, 0.6, functions=hb_functions(system, harmonics=R))
    assert static.success and np.min(static.rms) > 0.1


def test_cli_hbm_raises_the_default_and_says_so(capsys):
    assert main(["hbm", SMALL, "--from", "0.3", "--to", "0.32", "--stability", "none"]) == 0
    out = capsys.readouterr().out
    assert "note: harmonics raised from 12 to 60 of Lambda/13 to represent the excitation" in out
    assert main(["hbm", SMALL, "--from", "0.3", "--to", "0.32", "--stability", "none", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["options"]["harmonics"] == 60 and "harmonics raised from 12 to 60" in doc["notes"][0]
    assert min(doc["branches"][0]["rms"][0]) > 0.05


@pytest.mark.parametrize("argv", [
    ["hbm", SMALL, "--from", "0.3", "--to", "0.32", "--harmonics", "12"],
    ["codegen", SMALL, "--out", "OUT", "--harmonics", "12"],
    ["study", SMALL, "--parameter", "backlash", "--values", "1", "--harmonics", "12"],
    ["chart", SMALL, "--parameter", "backlash", "--from-value", "1", "--to-value", "2", "--harmonics", "12"],
])
def test_cli_refuses_an_explicit_count_below_the_excitation(capsys, tmp_path, argv):
    argv = [str(tmp_path / "c") if a == "OUT" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --harmonics = 12 of Lambda/13 cannot represent"), err
    assert "expected --harmonics >= 15" in err[0]
    assert not (tmp_path / "c").exists()


def test_codegen_exports_the_raised_default_and_refuses_too_few(tmp_path, capsys):
    system = load_model(SMALL).system()
    with pytest.raises(ParameterError, match="expected harmonics >= 15"):
        describe(system, harmonics=12)
    assert describe(system).harmonics == 60
    assert main(["codegen", SMALL, "--out", str(tmp_path / "c")]) == 0
    captured = capsys.readouterr()
    assert "note: harmonics raised from 12 to 60" in captured.err
    assert json.loads((tmp_path / "c" / "manifest.json").read_text())["harmonics"] == 60


def test_cli_simulate_default_record_spans_whole_excitation_periods(capsys):
    assert main(["simulate", SMALL, "-L", "0.3", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["periods"] == 13 * 8 and doc["transient"] == 13 * 31  # 64 and 400 rounded up
    assert doc["success"] and min(doc["rms"]) > 0.05
    assert main(["simulate", BASELINE, "-L", "1.0", "--json"]) == 0  # excitation period 1: as before
    doc = json.loads(capsys.readouterr().out)
    assert (doc["periods"], doc["transient"]) == (64, 400)


# The peak resident growth of the set-up and solve.  /proc's VmHWM, not getrusage's ru_maxrss: a
# child's ru_maxrss starts at its parent's size (it survives exec), and pytest's process is large.
_PEAK = r"""
import json, sys
from pathlib import Path
import gear_casadi as gc
from gear_casadi.periodic.harmonic_balance import hb_functions
from gear_casadi.periodic.orbit import solve_orbit

def status(key):
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return 1024 * int(line.split()[1])

system = gc.load_model(sys.argv[1]).system()
R, lam = int(sys.argv[2]), float(sys.argv[3])
try:
    Path("/proc/self/clear_refs").write_text("5")  # the high-water mark from here
except OSError:
    pass
before = status("VmRSS")
fns = hb_functions(system, harmonics=R)
orbit = solve_orbit(system, lam, functions=fns)
print(json.dumps({"n_dof": system.n_dof, "samples": fns.samples, "ok": orbit.success,
                  "instructions": system.acceleration.n_instructions(), "peak": status("VmHWM") - before}))
"""


@pytest.mark.parametrize("model, harmonics, lam", [(SMALL, 60, 0.3), (REDUCER, 96, 0.6)])
@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="measures the peak in /proc (Linux)")
def test_memory_estimate_holds_against_the_measured_peak(model, harmonics, lam):
    """Set-up and solve in a fresh process: the estimate is above the peak resident growth, and
    not far above it (calibrated within about 2x)."""
    run = subprocess.run([sys.executable, "-c", _PEAK, model, str(harmonics), str(lam)], capture_output=True,
                         text=True, timeout=300, check=True)
    m = json.loads(run.stdout.strip().splitlines()[-1])
    assert m["ok"]
    estimate = hb_memory_bytes(m["n_dof"], harmonics, m["samples"], model_instructions=m["instructions"])
    assert m["peak"] <= estimate <= 4.0 * m["peak"], (m, estimate)


def test_high_orders_of_a_waveform_are_not_excitation_frequencies(tmp_path):
    # A rectangular stiffness wave (contact ratio 1.6) carries 20 orders of the mesh frequency; a
    # series of 12 harmonics reaches the mesh frequency itself and sees the wave whole through the
    # sampled product kappa g, so it is neither refused nor raised.
    n = np.arange(1, 21)
    wave = ", ".join(f"[{0.4 * np.sin(k * np.pi * 0.6) / (k * np.pi):.12g}, 0.0]" for k in n)
    text = (ROOT / "models" / "gear_pair.toml").read_text()
    lines = [f"stiffness_harmonics = [{wave}]" if ln.strip().startswith("stiffness_harmonics") else ln
             for ln in text.splitlines()]
    path = tmp_path / "square.toml"
    path.write_text("\n".join(lines) + "\n")
    square = load_model(str(path)).system()
    assert square.layout.shape("stiffness_harmonics")[1] == 20
    assert [r for _, r in excitation_harmonics(square)] == [1]
    assert check_harmonics(square, 12) == 12 and default_harmonics(square) == 12
    # a source whose first live order is the third sits at harmonic 3 of the fundamental
    third = np.zeros(square.layout.shape("stiffness_harmonics"))
    third[0, 2, 0] = 0.1
    assert excitation_harmonics(square.with_parameters(stiffness_harmonics=third)) == (("mesh " + square.element_names[0], 3),)


def test_the_integration_defaults_fit_a_long_excitation_period():
    # simulate's own defaults (64 recorded, 400 transient mesh periods) are rounded up to whole
    # excitation periods, the record at least 8 of them, instead of refused
    from gear_casadi.ni.integration import default_record

    assert default_record(1) == (64, 400)
    assert default_record(2) == (64, 400)
    assert default_record(13) == (13 * 8, 13 * 31)
    assert default_record(62) == (496, 434)
    small = load_model(SMALL).system()
    r = simulate(small, 0.3, periods=None, transient=None, max_transient=None)
    assert r.periods == 104 and r.transient >= 403 and r.transient % 13 == 0
