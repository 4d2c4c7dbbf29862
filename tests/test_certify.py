"""Certified special points: every fold, period-doubling and Neimark-Sacker point relocated on the
exact orbit (gear_casadi.periodic.certify), checked against references computed here independently:

* a period-doubling by bisection in Lambda on the shot orbit's CVODES multiplier (flow map and
  monodromy at tolerance 1e-12, Newton at fixed Lambda: no augmented system, no arclength);
* a fold as the turning point of the exact branch: one state coordinate fixed, the other states
  and Lambda solved by scipy's hybrid method on this file's own CVODES flow map (1e-12, finite
  differences), and the extreme Lambda found by Brent's bounded minimisation;
* multipliers of certified orbits recomputed with the CVODES monodromy at 1e-12.

The fast part takes the 1T branch of the baseline (Lambda 0.5 -> 4.5, R = 12); the slow part the
2T and 4T branches born at its period-doublings.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import fsolve, minimize_scalar

from gear_casadi import load_model
from gear_casadi.cli import main
from gear_casadi.errors import ParameterError
from gear_casadi.periodic.analysis import FrequencyResponse, frequency_response
from gear_casadi.periodic.certify import (CertifyOptions, branch_distance, certify_special_point,
                                          certify_special_points)
from gear_casadi.periodic.options import HarmonicBalanceOptions
from gear_casadi.results import load_branch, save_branches
from gear_casadi.stability.floquet import monodromy_from_state
from gear_casadi.stability.shooting import flow_jacobian, orbit_distance, shoot

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"


@pytest.fixture(scope="module")
def system():
    return load_model(MODEL).system()


@pytest.fixture(scope="module")
def one_t(system):
    """The baseline's 1T branch at R = 12, its special points certified."""
    fr = frequency_response(system, start=0.5, stop=4.5, harmonics=12, certify=CertifyOptions())
    assert fr.success, fr.message
    return fr.branches[0]


# --------------------------------------------------------------------------- references

def reference_flow(system, eta: int, tol: float = 1e-12):
    """x0, Lambda -> phi_P(x0) by CVODES (Adams) at ``tol``, built here from the system's rhs."""
    x = ca.MX.sym("x", system.n_state)
    tau = ca.MX.sym("tau")
    par = ca.MX.sym("p", 2)
    ode = par[1] * system.rhs(x, par[1] * tau, par[0], ca.DM(system.theta))
    F = ca.integrator("reference_flow", "cvodes", {"x": x, "t": tau, "p": par, "ode": ode}, 0.0, 1.0,
                      {"abstol": tol, "reltol": tol, "max_num_steps": 10**6})

    def flow(x0, lam):
        P = 2 * math.pi * eta * system.excitation_period / lam
        return np.array(F(x0=x0, p=[lam, P])["xf"]).ravel()

    return flow


def exact_multipliers(system, x0, lam, eta):
    res = monodromy_from_state(system, x0, lam, eta, tol=1e-12)
    assert res.success, res.message
    return np.asarray(res.multipliers)


def bisect_period_doubling(system, x_guess, lo, hi, eta=1, tol=1e-9):
    """Lambda where the shot orbit's multiplier nearest -1 is -1, by bisection on [lo, hi]."""
    state = {"x": np.asarray(x_guess, float)}

    def f(lam):
        sh = shoot(system, state["x"], lam, period_multiple=eta, flow_tol=1e-12, tol=1e-8, max_iter=40,
                   multipliers=False)
        assert sh.success, sh.message
        state["x"] = sh.x0
        mu = exact_multipliers(system, sh.x0, lam, eta)
        m = mu[np.argmin(np.abs(mu + 1.0))]
        return abs(m) - 1.0

    fa, fb = f(lo), f(hi)
    assert np.sign(fa) != np.sign(fb), (lo, hi, fa, fb)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        if np.sign(fm) == np.sign(fa):
            lo, fa = mid, fm
        else:
            hi = mid
    return 0.5 * (lo + hi)


def bisect_neimark_sacker(system, x_guess, lo, hi, eta, tol=1e-8):
    """Lambda where the shot orbit's complex pair has modulus 1, by bisection on [lo, hi]."""
    state = {"x": np.asarray(x_guess, float)}

    def f(lam):
        sh = shoot(system, state["x"], lam, period_multiple=eta, flow_tol=1e-12, tol=1e-8, max_iter=40,
                   multipliers=False)
        assert sh.success, sh.message
        state["x"] = sh.x0
        mu = exact_multipliers(system, sh.x0, lam, eta)
        pair = mu[np.abs(mu.imag) > 1e-6]
        return float(np.max(np.abs(pair))) - 1.0

    fa, fb = f(lo), f(hi)
    assert np.sign(fa) != np.sign(fb), (lo, hi, fa, fb)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        if np.sign(fm) == np.sign(fa):
            lo, fa = mid, fm
        else:
            hi = mid
    return 0.5 * (lo + hi)


def turning_point(system, x_guess, lam_guess, eta, *, half_width=0.01):
    """The extreme Lambda of the exact branch near a fold, with the state coordinate k fixed.

    k is the largest component of the fold's null vector (so the coordinate parametrises the
    branch through the fold); for each value c the other states and Lambda solve
    phi_P(x; Lambda) = x (scipy hybr, finite differences) and Brent's method finds the extreme.
    Returns (Lambda, x0).
    """
    flow = reference_flow(system, eta)
    n = system.n_state
    sh_M = flow_jacobian(system, x_guess, lam_guess, period_multiple=eta).monodromy
    w, V = np.linalg.eig(sh_M)
    k = int(np.argmax(np.abs(V[:, int(np.argmin(np.abs(w - 1.0)))].real)))
    rest = [i for i in range(n) if i != k]
    seen = {}
    start = np.concatenate([np.asarray(x_guess, float)[rest], [lam_guess]])

    def solve(c):
        near = min(seen, key=lambda a: abs(a - c)) if seen else None
        z0 = start if near is None else seen[near][1]

        def full(z):
            x = np.empty(n)
            x[k], x[rest] = c, z[:-1]
            return x

        z, info, ier, _ = fsolve(lambda z: flow(full(z), z[-1]) - full(z), z0, xtol=1e-13, full_output=True)
        assert np.max(np.abs(info["fvec"])) < 1e-8
        seen[c] = (full(z), z)
        return z[-1]

    c0 = float(x_guess[k])
    mid = solve(c0)
    left, right = solve(c0 - half_width / 4), solve(c0 + half_width / 4)
    sign = 1.0 if mid < 0.5 * (left + right) else -1.0  # a minimum or a maximum of Lambda
    r = minimize_scalar(lambda c: sign * solve(c), bounds=(c0 - half_width, c0 + half_width), method="bounded",
                        options={"xatol": 1e-7})
    return sign * r.fun, seen[r.x][0]


def point_near(branch, kind, lam, tol=0.01):
    pts = [p for p in branch.special_points if p.kind == kind and abs(p.mesh_frequency - lam) < tol]
    assert len(pts) == 1, [(p.kind, p.mesh_frequency) for p in branch.special_points]
    return pts[0]


def assert_on_orbit(system, p, tol=1e-7):
    """The certified state is periodic at the certified Lambda (this file's own flow at 1e-12)."""
    flow = reference_flow(system, p.period_multiple)
    x = np.asarray(p.exact_state)
    assert np.max(np.abs(flow(x, p.certified_mesh_frequency) - x)) < tol


# --------------------------------------------------------------------------- fast

def test_flow_jacobian_matches_the_monodromy_and_finite_differences(system):
    from gear_casadi.periodic.orbit import solve_orbit

    sh = shoot(system, solve_orbit(system, 0.8, harmonics=12).state(0.0), 0.8)  # 1T with contact loss
    assert sh.success
    fj = flow_jacobian(system, sh.x0, 0.8)
    assert fj.success and np.max(np.abs(fj.xf - sh.x0)) < 1e-8
    ref = monodromy_from_state(system, sh.x0, 0.8, 1, tol=1e-12).monodromy
    assert np.max(np.abs(fj.monodromy - ref)) < 1e-6
    h = 1e-6
    for index in (None, 14):
        def phi(d):
            if index is None:
                return flow_jacobian(system, sh.x0, 0.8 + d, flow_tol=1e-12).xf
            th = system.theta.copy()
            th[index] += d
            return flow_jacobian(system, sh.x0, 0.8, theta=th, flow_tol=1e-12).xf

        got = flow_jacobian(system, sh.x0, 0.8, parameter_index=index, flow_tol=1e-12).parameter_derivative
        np.testing.assert_allclose(got, (phi(h) - phi(-h)) / (2 * h), atol=1e-5, rtol=1e-5)
    with pytest.raises(ParameterError, match="parameter_index"):
        flow_jacobian(system, sh.x0, 0.8, parameter_index=system.layout.size)


def test_every_1T_special_point_is_certified_by_shooting(one_t):
    kinds = [p.kind for p in one_t.special_points]
    assert kinds.count("fold") == 4 and kinds.count("period-doubling") == 4, kinds
    for p in one_t.special_points:
        assert p.certified and p.certification == "shooting", p.certification_message
        assert p.certified_kind == p.kind
        assert p.distance == pytest.approx(abs(p.mesh_frequency - p.certified_mesh_frequency), abs=1e-15)
        assert p.certified_value == p.certified_mesh_frequency
        target = 1.0 if p.kind == "fold" else -1.0
        assert abs(p.exact_multiplier - target) < 1e-4, (p.kind, p.mesh_frequency, p.exact_multiplier)
        assert np.max(np.abs(np.asarray(p.exact_state) - p.state)) < 0.05  # the same orbit as the HB one


def test_certified_fold_is_the_turning_point_of_the_exact_branch(system, one_t):
    # the example: HB R = 12 puts the fold at 0.5606, the true orbit at 0.5595
    p = point_near(one_t, "fold", 0.5606)
    assert p.mesh_frequency == pytest.approx(0.5606, abs=1e-4)
    lam, x = turning_point(system, p.exact_state, p.certified_mesh_frequency, 1)
    assert lam == pytest.approx(0.55947, abs=1e-5)
    assert abs(p.certified_mesh_frequency - lam) < 1e-6
    assert p.distance > 1e-3  # the HB location is off by more than a thousandth
    mu = exact_multipliers(system, x, lam, 1)
    assert np.min(np.abs(mu - 1.0)) < 1e-3  # the turning point has a multiplier +1 (to its own c tolerance)


def test_fold_multiplier_is_plus_one_on_the_exact_orbit(system, one_t):
    for p in one_t.folds():
        assert_on_orbit(system, p)
        mu = exact_multipliers(system, p.exact_state, p.certified_mesh_frequency, 1)
        assert np.min(np.abs(mu - 1.0)) < 1e-4, (p.certified_mesh_frequency, mu)
        # the HB series' own multiplier at the HB fold is far from +1 at R = 12
    assert max(abs(abs(p.multiplier) - 1.0) for p in one_t.folds()) > 1e-2


@pytest.mark.parametrize("near", [1.7337, 3.5087])  # with contact loss, in contact
def test_certified_period_doubling_matches_bisection(system, one_t, near):
    p = point_near(one_t, "period-doubling", near)
    ref = bisect_period_doubling(system, p.state, p.mesh_frequency - 3e-3, p.mesh_frequency + 3e-3)
    assert abs(p.certified_mesh_frequency - ref) < 1e-6, (p.certified_mesh_frequency, ref)
    assert_on_orbit(system, p)
    mu = exact_multipliers(system, p.exact_state, p.certified_mesh_frequency, 1)
    assert np.min(np.abs(mu + 1.0)) < 1e-4


def test_certification_is_stored_in_branch_json_and_summary(one_t, tmp_path):
    paths = save_branches([one_t], tmp_path)
    meta = json.loads(paths[-1].read_text())
    rec = meta["branches"][0]
    sp = rec["special_points"][1]
    assert sp["certification"] == "shooting" and sp["distance"] > 0
    assert {"certified_mesh_frequency", "certified_parameter", "certified_type", "exact_multiplier",
            "exact_multiplier_modulus", "exact_state", "certification_message"} <= set(sp)
    back = load_branch(paths[0], rec)
    for a, b in zip(one_t.special_points, back.special_points):
        assert b.certified_mesh_frequency == a.certified_mesh_frequency
        assert b.exact_multiplier == a.exact_multiplier and b.distance == a.distance
        assert b.certification == a.certification and b.certified_kind == a.certified_kind
        np.testing.assert_array_equal(b.exact_state, a.exact_state)
    summary = one_t.summary()["special_points"][0]
    assert summary["certification"] == "shooting" and "exact_multiplier" in summary
    # stability intervals on the exact locations
    exact = one_t.stability_intervals(stable=False, exact=True)
    assert any(abs(a - 0.559471) < 1e-5 or abs(b - 0.559471) < 1e-5 for a, b in exact), exact


def test_certify_special_points_takes_a_branch_a_response_or_a_sequence(system, one_t):
    plain = frequency_response(system, start=4.2, stop=3.6, harmonics=6)
    assert all(p.certification is None and not p.certified for p in plain.special_points)
    br = plain.branches[0]
    got = certify_special_points(br, system)
    assert [p.certification for p in got.special_points] == ["shooting"] * len(br.special_points)
    fr = certify_special_points(plain, system)
    assert isinstance(fr, FrequencyResponse) and fr.special_points[0].certified
    (b,) = certify_special_points([br], system)
    assert b.special_points[0].certified_mesh_frequency == pytest.approx(3.9243416, abs=1e-6)
    with pytest.raises(ParameterError, match="Branch"):
        certify_special_points("branch", system)
    with pytest.raises(ParameterError, match="multiplier_tol"):
        CertifyOptions(multiplier_tol=0)


def test_where_shooting_fails_the_point_is_located_at_growing_R(system, monkeypatch):
    import gear_casadi.periodic.certify as certify
    from gear_casadi.stability.shooting import FlowJacobian

    br = frequency_response(system, start=4.2, stop=3.6, harmonics=6).branches[0]
    (pd,) = br.period_doublings()
    nan = np.full(4, np.nan)
    # every flow map fails (as CVODES does on a very unstable orbit): growing R takes over
    monkeypatch.setattr(certify, "flow_jacobian",
                        lambda *a, **k: FlowJacobian(nan, np.full((4, 4), np.nan), nan, False, "CVODES failed"))
    cert = certify_special_point(system, br, pd)
    assert cert.method.startswith("harmonics R="), cert.message
    assert int(cert.method.split("=")[1]) in (12, 24, 48)
    assert abs(cert.mesh_frequency - 3.9243416) < 1e-5  # settled on the exact value
    assert "shooting" in cert.message and "growing R" in cert.message
    (p,) = certify_special_points(br, system).period_doublings()
    assert p.certification == cert.method and p.certified and p.exact_multiplier == cert.multiplier
    none = certify_special_point(system, br, pd, options=CertifyOptions(harmonics=False))
    assert none.method == "failed" and not none.success and "shooting" in none.message
    (p,) = certify_special_points(br, system, options=CertifyOptions(harmonics=False)).period_doublings()
    assert p.certification == "failed" and not p.certified and p.certified_mesh_frequency is None


def test_a_branch_in_a_model_parameter_is_certified_in_that_parameter(system):
    from gear_casadi.model.system import theta_index
    from gear_casadi.periodic.continuation import continue_branch
    from gear_casadi.periodic.orbit import solve_orbit

    par = "stiffness_harmonics[1,0,0]"  # the second mesh's stiffness amplitude, at Lambda = 3.7
    k = theta_index(system, par)
    br = continue_branch(system, solve_orbit(system, 3.7, harmonics=12), bounds=(0.09, 0.3), parameter=par,
                         direction=-1)
    (pd,) = certify_special_points(br, system).period_doublings()
    assert pd.certification == "shooting" and pd.certified_mesh_frequency == 3.7
    assert abs(pd.exact_multiplier + 1) < 1e-4

    def f(value):  # bisection reference in the parameter, orbits shot at fixed theta
        th = system.theta.copy()
        th[k] = value
        sh = shoot(system, pd.state, 3.7, theta=th, flow_tol=1e-12, tol=1e-10)
        assert sh.success
        mu = np.asarray(monodromy_from_state(system, sh.x0, 3.7, 1, theta=th, tol=1e-12).multipliers)
        return abs(mu[np.argmin(np.abs(mu + 1))]) - 1

    lo, hi = pd.value - 5e-3, pd.value + 5e-3
    flo = f(lo)
    assert np.sign(flo) != np.sign(f(hi))
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        if np.sign(f(mid)) == np.sign(flo):
            lo = mid
        else:
            hi = mid
    assert abs(pd.certified_value - 0.5 * (lo + hi)) < 1e-6
    assert pd.distance == pytest.approx(abs(pd.value - pd.certified_value))


def test_adaptive_harmonics_reach_the_requested_distance(system):
    target = 5e-5
    fr = frequency_response(system, start=0.7, stop=0.95, harmonics="auto",
                            harmonic_balance=HarmonicBalanceOptions(target_distance=target))
    br = fr.branches[0]
    acc = br.accuracy
    assert acc["reached"] and acc["distance"] <= target and acc["target"] == target
    assert br.harmonics == acc["harmonics"] > 12  # R = 12 is not enough here
    assert acc["tried"][0][0] == 12 and acc["tried"][0][1] > target
    # every sample was measured (a point whose shooting failed would leave a None there: on a
    # grazing orbit CVODES's error test can fail at a kink, and Newton stagnate at the flow noise)
    assert acc["samples"] and all(d is not None for _, _, d in acc["samples"]), acc["samples"]
    # measured again here, at the recorded sample points
    for i, lam, d in acc["samples"]:
        assert br.parameter_values[i] == lam
        again = orbit_distance(system, br.coefficients[i], br.mesh_frequency[i], 1)
        assert again.success and again.absolute <= target
        assert again.absolute == pytest.approx(d, rel=1e-3, abs=1e-9)
    assert branch_distance(system, br, points=3)["distance"] <= target
    with pytest.raises(ParameterError, match="harmonics"):
        frequency_response(system, start=0.7, stop=0.95, harmonics="many")
    with pytest.raises(ParameterError, match="target_distance"):
        frequency_response(system, start=0.7, stop=0.95, harmonics="auto",
                           harmonic_balance=HarmonicBalanceOptions(target_distance=-1))


def run_cli(capsys, *args):
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


def test_hbm_certify_in_text_and_json(capsys, tmp_path):
    base = ["hbm", MODEL, "--from", "4.2", "--to", "3.6", "--harmonics", "6"]
    status, out, err = run_cli(capsys, *base, "--certify")
    assert status == 0, err
    line = next(ln for ln in out.splitlines() if "period-doubling" in ln)
    assert "Lambda = 3.924342" in line and "mu = -1.000000" in line and "exact, shooting" in line, line
    assert "distance" in line and "HB 3.92" in line
    status, out, err = run_cli(capsys, *base, "--json", "--certify")
    (sp,) = json.loads(out)["branches"][0]["special_points"]
    assert sp["certification"] == "shooting" and abs(sp["exact_multiplier"][0] + 1) < 1e-4
    assert json.loads(out)["options"]["certify"] is True
    status, out, err = run_cli(capsys, *base)  # plain text: not certified by default
    assert "not certified" in out
    # --out certifies by default; --no-certify turns it off
    run_cli(capsys, *base, "--out", tmp_path / "a")
    rec = json.loads((tmp_path / "a" / "branch.json").read_text())
    assert rec["options"]["certify"] is True
    assert rec["branches"][0]["special_points"][0]["certification"] == "shooting"
    run_cli(capsys, *base, "--out", tmp_path / "b", "--no-certify")
    rec = json.loads((tmp_path / "b" / "branch.json").read_text())
    assert rec["options"]["certify"] is False
    assert rec["branches"][0]["special_points"][0]["certification"] is None


def test_hbm_harmonics_auto(capsys):
    status, out, err = run_cli(capsys, "hbm", MODEL, "--from", "4.2", "--to", "3.6", "--harmonics", "auto",
                               "--target-distance", "1e-6", "--json")
    assert status == 0, err
    d = json.loads(out)
    br = d["branches"][0]
    assert br["accuracy"]["reached"] and br["accuracy"]["distance"] <= 1e-6 and br["harmonics"] == 12
    assert d["options"]["harmonics"] == "auto" and d["options"]["target_distance"] == 1e-6
    status, out, err = run_cli(capsys, "hbm", MODEL, "--harmonics", "lots")
    assert status == 2 and "--harmonics" in err


# --------------------------------------------------------------------------- slow

@pytest.fixture(scope="module")
def baseline_response(system):
    """1T from 0.5 to 4.5 at R = 12 with the 2T and 4T branches born at its period-doublings, certified."""
    return frequency_response(system, start=0.5, stop=4.5, harmonics=12, switch=True, max_period_multiple=4,
                              certify=CertifyOptions())


@pytest.mark.slow
def test_every_special_point_of_1T_2T_4T_is_certified_on_the_exact_orbit(system, baseline_response):
    fr = baseline_response
    assert sorted(b.period_multiple for b in fr.branches) == [1, 2, 2, 4, 4]
    for b in fr.branches:
        for p in b.special_points:
            assert p.certification == "shooting", (b.period_multiple, p.kind, p.mesh_frequency,
                                                   p.certification_message)
            mu = exact_multipliers(system, p.exact_state, p.certified_mesh_frequency, b.period_multiple)
            if p.certified_kind in ("fold", "branch-point"):
                off = np.min(np.abs(mu - 1.0))
            elif p.certified_kind == "period-doubling":
                off = np.min(np.abs(mu + 1.0))
            else:
                off = np.min(np.abs(np.abs(mu[np.abs(mu.imag) > 1e-6]) - 1.0))
            assert off < 1e-4, (b.period_multiple, p.kind, p.certified_mesh_frequency, mu)
            assert_on_orbit(system, p, tol=1e-6)


@pytest.mark.slow
def test_2T_and_4T_points_match_independent_references(system, baseline_response):
    two = [b for b in baseline_response.branches if b.period_multiple == 2]
    four = [b for b in baseline_response.branches if b.period_multiple == 4]
    upper = next(b for b in two if b.mesh_frequency.max() > 3)
    lower = next(b for b in two if b.mesh_frequency.max() < 3)
    # period-doubling of the upper 2T branch (to the 4T branch with the NS points)
    pd = point_near(upper, "period-doubling", 2.558)
    ref = bisect_period_doubling(system, pd.state, pd.mesh_frequency - 3e-3, pd.mesh_frequency + 3e-3, eta=2)
    assert abs(pd.certified_mesh_frequency - ref) < 1e-6
    # the HB "branch point" of the lower 2T branch near 1.2058 is a period-doubling on the exact orbit
    bp = point_near(lower, "branch-point", 1.2058)
    assert bp.certified_kind == "period-doubling" and abs(bp.exact_multiplier + 1) < 1e-4
    ref = bisect_period_doubling(system, bp.state, 1.2050, 1.2066, eta=2)
    assert abs(bp.certified_mesh_frequency - ref) < 1e-6
    # the HB "branch point" near 2.2022 (CVODES check 0.2) is the fold at 2.2015 seen off the HB fold
    ghost = point_near(upper, "branch-point", 2.2022)
    fold = point_near(upper, "fold", 2.2015)
    assert ghost.certified_kind == "fold"
    assert abs(ghost.certified_mesh_frequency - fold.certified_mesh_frequency) < 1e-6
    lam, _ = turning_point(system, fold.exact_state, fold.certified_mesh_frequency, 2, half_width=0.005)
    assert abs(fold.certified_mesh_frequency - lam) < 1e-6
    # a fold of the lower 2T branch
    f2 = point_near(lower, "fold", 1.4158)
    lam, _ = turning_point(system, f2.exact_state, f2.certified_mesh_frequency, 2)
    assert abs(f2.certified_mesh_frequency - lam) < 1e-6
    # a Neimark-Sacker point of a 4T branch
    ns_branch = next(b for b in four if b.neimark_sackers())
    ns = point_near(ns_branch, "neimark-sacker", 2.4008)
    ref = bisect_neimark_sacker(system, ns.exact_state, ns.certified_mesh_frequency - 1e-3,
                                ns.certified_mesh_frequency + 1e-3, eta=4)
    assert abs(ns.certified_mesh_frequency - ref) < 1e-6
    assert abs(abs(ns.exact_multiplier) - 1.0) < 1e-4 and abs(ns.exact_multiplier.imag) > 0.1


@pytest.mark.slow
def test_hb_locations_converge_to_the_certified_ones(system, one_t):
    # R -> infinity: the HB fold near 0.56 approaches the certified value 0.559471
    p = point_near(one_t, "fold", 0.5606)
    fine = frequency_response(system, start=0.5, stop=0.9, harmonics=48).branches[0]
    q = min(fine.folds(), key=lambda f: abs(f.mesh_frequency - 0.56))
    assert abs(q.mesh_frequency - p.certified_mesh_frequency) < 0.25 * p.distance
