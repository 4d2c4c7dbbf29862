"""Limits stated up front: a run that would be meaningless or exhaust the machine is refused at once."""

from __future__ import annotations

import copy
import time
import tomllib
from pathlib import Path

import pytest

from gear_casadi import ParameterError, frequency_response, load_model, parse_model, simulate, solve_orbit
from gear_casadi.cli import main
from gear_casadi.limits import hb_memory_bytes
from gear_casadi.periodic.harmonic_balance import hb_functions

ROOT = Path(__file__).resolve().parents[1]
BASELINE = str(ROOT / "models" / "al_shyyab_2005.toml")


def refused(capsys, argv, fragment):
    t0 = time.perf_counter()
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and fragment in lines[0], lines
    assert time.perf_counter() - t0 < 10  # refused before anything was built or allocated


@pytest.mark.parametrize("argv, fragment", [
    (["hbm", BASELINE, "--harmonics", "10000"], "would need about"),
    (["hbm", BASELINE, "--period-multiple", "1024"], "--period-multiple must be an integer from 1 to 64"),
    (["hbm", BASELINE, "--switch", "--max-period-multiple", "128"], "--max-period-multiple must be an integer"),
    (["hbm", BASELINE, "--from", "1e308", "--to", "4"], "must be in (0, 10000]"),
    (["simulate", BASELINE, "--mesh-frequency", "1e308"], "mesh_frequency must be in (0, 10000]"),
    (["simulate", BASELINE, "--mesh-frequency", "3.8", "--periods", "2000000000"], "expected at most 10000000"),
    (["simulate", BASELINE, "--mesh-frequency", "3.8", "--rtol", "10"], "rtol must be in [1e-14, 0.001]"),
    (["bifurcation", BASELINE, "--from", "1e308", "--to", "2", "--step", "-0.1"], "must be in (0, 10000]"),
])
def test_cli_limits(capsys, argv, fragment):
    refused(capsys, argv, fragment)


def test_memory_estimate_grows_as_the_jacobian():
    small, large = hb_memory_bytes(2, 12, 256), hb_memory_bytes(2, 10_000, 2**17)
    assert small < 2**24 and large > 50 * 2**30  # 4 (N(2R+1))^2 doubles dominate
    system = load_model(BASELINE).system()
    with pytest.raises(ParameterError, match="use fewer harmonics"):
        hb_functions(system, harmonics=10_000)
    with pytest.raises(ParameterError, match="from 1 to 64"):
        hb_functions(system, harmonics=6, period_multiple=1024)


def test_a_model_without_excitation_is_refused_with_the_reason():
    doc = tomllib.loads((ROOT / "models" / "al_shyyab_2005_dimensionless.toml").read_text())
    doc["dimensionless"]["force"] = [0.0, 0.0]
    system = parse_model(doc, source="unloaded.toml").system()
    with pytest.raises(ParameterError, match="every state inside the backlash is an equilibrium"):
        solve_orbit(system, 2.0, harmonics=6)
    with pytest.raises(ParameterError, match="no excitation"):
        frequency_response(system, start=2.0, stop=3.0, harmonics=6)
    # integration is well posed: the train stays at rest
    r = simulate(system, 2.0, transient=8, periods=8)
    assert r.success and r.period_multiple == 1 and max(r.rms) == 0.0
    # a transmission error alone is an excitation: solved (from the static guess inside the
    # backlash Newton may not converge, which is then reported, not refused)
    doc2 = copy.deepcopy(doc)
    doc2["dimensionless"]["transmission_error_harmonics"] = [[[0.1, 0.0]], []]
    orbit = solve_orbit(parse_model(doc2, source="te.toml").system(), 2.0, harmonics=6)
    assert orbit.success or "Newton did not reach" in orbit.message
