"""The paper's Sec. 4.1-4.2 harmonic-balance numbers, reproduced with stated tolerances.

The whole frequency response with branch switching takes a few seconds, so this runs by default.
Where our value differs from the paper's by more than the tolerance the test pins our value and
docs/validation.md explains the difference with a second method.
"""

from pathlib import Path

import pytest

from gear_casadi import load_model
from gear_casadi.periodic.analysis import frequency_response

ROOT = Path(__file__).resolve().parents[1]

@pytest.fixture(scope="module")
def response():
    system = load_model(ROOT / "models" / "al_shyyab_2005.toml").system()
    return frequency_response(system, start=0.5, stop=4.5, harmonics=12, switch=True, max_period_multiple=4)


def crossings(branch, lam):
    """Indices i with the branch crossing Lambda = lam between points i and i+1."""
    x = branch.mesh_frequency
    return [i for i in range(len(x) - 1) if (x[i] - lam) * (x[i + 1] - lam) <= 0]


def test_1t_instability_intervals(response):
    one = response.of_period(1)[0]
    pds = sorted(p.mesh_frequency for p in one.period_doublings())
    assert len(pds) == 4
    # paper: (1.76, 2.05) and (3.5, 3.92); the low edge is 1.734 by HB, CVODES Floquet and shooting alike
    assert pds[0] == pytest.approx(1.734, abs=2e-3)
    assert pds[1] == pytest.approx(2.05, abs=0.02)
    assert pds[2] == pytest.approx(3.5, abs=0.02)
    assert pds[3] == pytest.approx(3.92, abs=0.02)


def test_2t_branches_and_their_period_doublings(response):
    twos = response.of_period(2)
    assert len(twos) == 2
    upper = max(twos, key=lambda b: b.mesh_frequency.max())
    # the 2T branch born near 2 omega_n2 spans about (2.2, 3.92) and its stable part ends at 2.57
    assert upper.mesh_frequency.min() == pytest.approx(2.2, abs=0.02)
    assert upper.mesh_frequency.max() == pytest.approx(3.92, abs=0.02)
    assert any(abs(p.mesh_frequency - 2.57) < 0.02 for p in upper.period_doublings())
    lower = min(twos, key=lambda b: b.mesh_frequency.max())
    # the 2T branch between the low 1T period-doublings loses stability at 1.89
    assert any(abs(p.mesh_frequency - 1.89) < 0.02 for p in lower.period_doublings())
    # and 4T branches start or end there (a 4T branch joining two period-doublings is traced once)
    ends = [x for b in response.of_period(4) for x in (b.mesh_frequency[0], b.mesh_frequency[-1])]
    assert any(abs(x - 2.57) < 0.02 for x in ends) and any(abs(x - 1.89) < 0.02 for x in ends)


def test_three_stable_motions_coexist_at_1_35(response):
    stable = []
    for b in response.branches:
        for i in crossings(b, 1.35):
            if b.stable[i] and b.stable[i + 1]:
                stable.append((b.period_multiple, float(b.rms[i, 0])))
    kinds = sorted(k for k, _ in stable)
    assert kinds == [1, 1, 2], stable  # two 1T (one linear, one with contact loss) and one 2T
    one_t = sorted(r for k, r in stable if k == 1)
    assert one_t[1] > 5 * one_t[0]  # the impacting 1T is much larger than the linear one
