"""Branches of tori: continuation of the hunting reducer's forced tori through the fold of its contact
loss and in a model parameter, and the torus born at the baseline's 4T Neimark-Sacker point."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gear_casadi import load_model, torus_branch, tori_from_neimark_sacker
from gear_casadi.errors import ParameterError
from gear_casadi.periodic.analysis import frequency_response
from gear_casadi.periodic.branch import BranchEnd
from gear_casadi.periodic.quasi import HarmonicSet, TorusContinuationOptions, TorusProblem, solve_torus
from gear_casadi.periodic.quasi.continuation import correct_at_value

MODELS = Path(__file__).parents[1] / "models"


@pytest.fixture(scope="module")
def hunting():
    return load_model(MODELS / "two_stage_hunting.toml").system()


def test_the_problem_jacobian_matches_finite_differences(hunting):
    problem = TorusProblem(hunting, HarmonicSet.box(3, 3))
    C = np.zeros((2, problem.harmonic_set.size))
    C[:, 0] = hunting.static_guess
    y, _, _ = correct_at_value(problem, problem.pack(C, 0.5))
    y = y + 0.05 * np.random.default_rng(2).normal(size=y.size) * np.r_[np.ones(y.size - 1), 0.0]
    G, J = problem.evaluate(y)
    for col in (0, 3, problem.n_coefficients - 1, problem.size - 1):
        h = 1e-7
        yp, ym = y.copy(), y.copy()
        yp[col] += h
        ym[col] -= h
        fd = (problem.evaluate(yp)[0] - problem.evaluate(ym)[0]) / (2 * h)
        assert np.max(np.abs(fd - J[:, col])) < 1e-6 * max(1.0, np.max(np.abs(J[:, col])))


def test_a_forced_torus_branch_passes_the_fold_of_contact_loss(hunting):
    """The stage-2 resonance of the reducer bends to lower frequencies (contact loss): the branch turns."""
    branch = torus_branch(hunting, start=0.45, stop=0.62, harmonic_set=HarmonicSet.box(6, 6), stability=None,
                          continuation=TorusContinuationOptions(max_points=60))
    folds = branch.folds()
    assert folds and 0.555 < folds[0].value < 0.57
    i = folds[0].index
    assert np.all(np.diff(branch.mesh_frequency[:i]) > 0) and branch.mesh_frequency[i + 1] < branch.mesh_frequency[i]
    assert np.all(branch.residual_norm < 1e-9)
    # past the fold the contact-loss branch carries more motion than before it
    assert branch.rms[i + 2, 1] > branch.rms[i - 2, 1]
    np.testing.assert_allclose(branch.base_frequencies[:, 1] / branch.base_frequencies[:, 0], 19 / 67, rtol=1e-14)


def test_solve_torus_and_the_branch_agree_and_refuse_a_periodic_train(hunting):
    hset = HarmonicSet.box(4, 4)
    torus = solve_torus(hunting, 0.3, harmonic_set=hset)
    branch = torus_branch(hunting, start=0.3, stop=0.32, harmonic_set=hset, stability=None)
    np.testing.assert_allclose(branch.coefficients[0], torus.coefficients, atol=1e-10)
    assert branch.end == BranchEnd.REACHED and branch.success and branch.mesh_frequency[-1] == pytest.approx(0.32)
    baseline = load_model(MODELS / "al_shyyab_2005.toml")
    with pytest.raises(ParameterError, match="Neimark-Sacker"):
        torus_branch(baseline, start=1.0, stop=1.1)


@pytest.mark.slow
def test_the_torus_born_at_the_4T_neimark_sacker_point_exists_below_it():
    """From the NS point at 2.4008 (critical multiplier angle 1.4899: w2/w1 = 0.2371) the torus exists below
    it, on the default set (all 48 harmonics of the orbit by 4), down to 2.3 with w2/w1 falling to ~0.08
    (the gallery's examples/baseline_torus.py: 24 tori, 0.2377 -> 0.0825)."""
    system = load_model(MODELS / "al_shyyab_2005.toml").system()
    fr = frequency_response(system, start=0.5, stop=4.5, harmonics=12, switch=True, max_period_multiple=4)
    ns = min((p for b in fr.branches for p in b.neimark_sackers()), key=lambda p: abs(p.mesh_frequency - 2.4008))
    assert abs(ns.mesh_frequency - 2.4008) < 1e-3
    branch = tori_from_neimark_sacker(system, ns, start=2.3, stop=2.41, stability=None)
    rho = branch.base_frequencies[:, 1] / branch.base_frequencies[:, 0]
    assert branch.harmonic_set.orders == (48, 4)
    assert branch.end == BranchEnd.REACHED and branch.success and branch.mesh_frequency[-1] == pytest.approx(2.3)
    assert abs(branch.mesh_frequency[0] - ns.mesh_frequency) < 2.5e-3
    assert abs(rho[0] - abs(np.angle(ns.multiplier)) / (2 * np.pi)) < 2e-3
    # below ~2.36 the branch passes the 1:5 resonance (folds are possible there): only its range is asserted
    assert np.all((branch.mesh_frequency > 2.3 - 1e-9) & (branch.mesh_frequency < ns.mesh_frequency + 2.5e-3))
    assert 0.07 < rho[-1] < 0.1 and np.all(rho < rho[0] + 1e-3)


def test_a_branch_in_a_model_parameter_ends_on_the_torus_of_that_parameter(hunting):
    hset = HarmonicSet.box(4, 4)
    f = hunting.parameter("force")
    branch = torus_branch(hunting, start=f[0], stop=1.3 * f[0], parameter="force[0]", mesh_frequency=0.35,
                          harmonic_set=hset, stability=None)
    assert branch.success and branch.parameter == "force[0]" and np.all(branch.mesh_frequency == 0.35)
    moved = hunting.with_parameters(force=np.array([1.3 * f[0], f[1]]))
    torus = solve_torus(moved, 0.35, harmonic_set=hset, initial_coefficients=branch.coefficients[-1])
    np.testing.assert_allclose(branch.coefficients[-1], torus.coefficients, atol=1e-9)
    assert branch.parameter_values[-1] == pytest.approx(1.3 * f[0])
