"""Every quantitative statement of the paper's Secs. 4.1 and 4.2 against our values.

Run:  python examples/validation_numbers.py [--out DIR] [--fast]

Writes ``DIR/validation_numbers.json`` (every number with how it was obtained) and
``DIR/validation_numbers.md`` (the table of docs/validation.md) and prints the table.
Default DIR: out/validation.  ``--fast`` uses the reduced resolution of the figure gallery
(a quick check, not the documented numbers).

Methods, each independent of the others:

* HB      harmonic balance with pseudo-arclength continuation; Floquet multipliers by the
          product method at every point; special points located to 1e-4 in Lambda
          (gear_casadi.periodic.analysis.frequency_response, branch_from_orbit);
* shoot   Newton shooting on the CVODES flow map (tolerance 1e-11) with CVODES monodromy
          matrices (gear_casadi.stability.shooting.shoot); a bifurcation is bracketed by stepping Lambda
          by 0.0025 along the shot orbit from the stable side and located by linear
          interpolation of |mu_max| - 1;
* sweep   NI bifurcation sweeps on the compiled fixed-step RK4 loop, each step from the previous
          final state (gear_casadi.ni.sweep; the gallery's Figs. 8, 12, 17 and short extra sweeps);
* NI      CVODES integration at rtol 1e-10 with period detection (gear_casadi.ni.integration.simulate);
* Lyap    largest Lyapunov exponent (fixed-step tangent, 4000 periods; CVODES variational
          equations, 1000 periods) (gear_casadi.ni.lyapunov);
* coexist grids of initial states integrated to their attractors (gear_casadi.ni.coexistence).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from gear_casadi import paper as paper_api
from gear_casadi.storage import jsonable
from gear_casadi.periodic.analysis import frequency_response
from gear_casadi.periodic.options import HarmonicBalanceOptions
from gear_casadi.ni.coexistence import coexisting_motions, grid_initial_states
from gear_casadi.fourier import evaluate
from gear_casadi.ni.integration import simulate
from gear_casadi.ni.lyapunov import largest_lyapunov_exponent
from gear_casadi.stability.shooting import shoot
from gear_casadi.ni.sweep import motion_label, sweep

BASELINE = paper_api.BASELINE
GRID_BOUNDS = ((-2.0, 3.0), (-1.0, 3.0), (-1.5, 1.5), (-1.5, 1.5))


# ---------------------------------------------------------------------------
# helpers

def labels(r):
    return r.labels()


def first_run(r, kinds, *, start=None, min_steps=2):
    """First Lambda (in sweep order, after ``start``) of a run of >= min_steps steps whose label is in kinds."""
    lab = labels(r)
    lam = r.mesh_frequency
    k = 0
    if start is not None:
        k = int(np.argmin(np.abs(lam - start)))
    while k < len(lab):
        if lab[k] in kinds:
            j = k
            while j < len(lab) and lab[j] in kinds:
                j += 1
            if j - k >= min_steps:
                return float(lam[k]), float(lam[j - 1])
            k = j
        else:
            k += 1
    return None


def last_before_leaving(r, kind, *, start=None):
    """Last Lambda of the first run of ``kind`` (after ``start``) and the label that follows it."""
    lab = labels(r)
    k = 0 if start is None else int(np.argmin(np.abs(r.mesh_frequency - start)))
    while k < len(lab) and lab[k] != kind:
        k += 1
    while k < len(lab) and lab[k] == kind:
        k += 1
    if k >= len(lab):
        return None, None
    return float(r.mesh_frequency[k - 1]), lab[k]


def runs(r, *, min_steps=1):
    lab = labels(r)
    out, s = [], 0
    for k in range(1, len(lab) + 1):
        if k == len(lab) or lab[k] != lab[s]:
            if k - s >= min_steps:
                out.append((lab[s], float(r.mesh_frequency[s]), float(r.mesh_frequency[k - 1]), k - s))
            s = k
    return out


def shoot_crossing(system, eta, lam0, x0, direction, *, step=0.0025, max_steps=80):
    """March the shot eta-T orbit from lam0 (stable) in ``direction`` until |mu_max| passes 1.

    Returns dict(lambda, kind, modulus_before, modulus_after, steps) or dict(failed=...).
    """
    tol = 1e-8  # 10-100 x the noise of the CVODES flow map over several mesh periods
    r = shoot(system, x0, lam0, period_multiple=eta, tol=tol)
    if not r.success:
        return {"failed": f"shooting did not converge at {lam0:.5g}: {r.message}"}
    lam, f = lam0, r.max_multiplier - 1.0
    if f > 0:
        return {"failed": f"the orbit shot at {lam0:.5g} is not stable (|mu| = {r.max_multiplier:.4f})"}
    x = r.x0
    for k in range(max_steps):
        lam_n = lam + direction * step
        rn = shoot(system, x, lam_n, period_multiple=eta, tol=tol)
        if not rn.success:
            return {"failed": f"shooting lost the orbit at {lam_n:.5g} (last |mu| = {f + 1:.4f} at {lam:.5g}): "
                              f"{rn.message}", "last": lam}
        fn = rn.max_multiplier - 1.0
        if fn > 0:
            # |mu_max| is smooth in Lambda: one secant step, then a bisection step on either side
            a, b, fa, fb, xa = lam, lam_n, f, fn, x
            for _ in range(3):
                m = a - fa * (b - a) / (fb - fa)
                rm = shoot(system, xa, m, period_multiple=eta, tol=tol)
                if not rm.success:
                    break
                fm = rm.max_multiplier - 1.0
                if fm > 0:
                    b, fb = m, fm
                else:
                    a, fa, xa = m, fm, rm.x0
            mu = rn.multipliers[0]
            kind = ("neimark-sacker" if abs(mu.imag) > 1e-6 else "period-doubling" if mu.real < 0 else "fold")
            return {"lambda": float(a - fa * (b - a) / (fb - fa)), "kind": kind, "mu_after": [mu.real, mu.imag],
                    "steps": k + 1}
        lam, f, x = lam_n, fn, rn.x0
    return {"failed": f"no crossing within {max_steps} steps of {step} from {lam0}"}


def shoot_special_point(system, branch, sp):
    """Locate an HB special point again by shooting, starting a little away on the branch's stable side.

    The HB orbit at the special point starts Newton at 0.01 (else 0.005, 0.002) from it; the
    shot orbit is then followed towards it.
    """
    i = sp.index
    st = np.asarray(branch.stable, dtype=bool)
    lam = branch.mesh_frequency
    sides = [j for j in (i - 1, i) if 0 <= j < len(branch) and st[j] and lam[j] != sp.mesh_frequency]
    if not sides:
        return {"failed": "neither side of the special point is stable on the branch"}
    side = float(np.sign(lam[sides[0]] - sp.mesh_frequency))
    result = {"failed": "no start"}
    for offset in (0.01, 0.005, 0.002):
        result = shoot_crossing(system, branch.period_multiple, float(sp.mesh_frequency + side * offset), sp.state,
                                -int(side), step=min(0.0025, offset / 2))
        if "lambda" in result:
            return result
    return result


def hb_motions_at(branches, lam, b=1.0):
    """Stable HB motions at ``lam``: (eta, rms, linear) for every stable crossing of every branch."""
    out = []
    for br in branches:
        L, st = br.mesh_frequency, np.asarray(br.stable, dtype=bool)
        for i in range(len(br) - 1):
            if min(L[i], L[i + 1]) <= lam <= max(L[i], L[i + 1]) and L[i] != L[i + 1] and st[i] and st[i + 1]:
                w = (lam - L[i]) / (L[i + 1] - L[i])
                c = (1 - w) * br.coefficients[i] + w * br.coefficients[i + 1]
                om = lam / br.period_multiple
                t = np.linspace(0, 2 * np.pi / om, 2048, endpoint=False)
                p = evaluate(c, t, om)
                linear = bool(np.all(p > b))  # both teeth stay in contact: g(p) = p - b throughout
                out.append({"period_multiple": br.period_multiple, "rms": np.sqrt(np.sum(c[:, 1:] ** 2, axis=1)),
                            "linear": linear, "min_p": p.min(axis=1)})
    return out


def long_checks(sweep_name, lams, fast, *, transient=4000):
    """CVODES (rtol 1e-10) from the sweep's state at each Lambda: period after a long transient, exponent.

    Near a period-doubling the critical multiplier is close to -1 and the sweep's 300 transient
    periods do not settle the motion; 4000 do.
    """
    _, system = paper_api.model_and_system(BASELINE)
    sw = paper_api.bifurcation_sweep(sweep_name, BASELINE, fast=fast).result
    out = []
    for lam in lams:
        sim = simulate(system, lam, transient=transient, periods=256, initial_state=sw.final_state[sw.at(lam)],
                       rtol=1e-10, atol=1e-12, max_period_multiple=64)
        ly = largest_lyapunov_exponent(system, lam, initial_state=sim.final_state, transient=0, periods=2000)
        out.append({"lambda": lam, "period_multiple": sim.period_multiple, "lyapunov": ly.exponent,
                    "type": motion_label(sim.period_multiple, ly.exponent)})
    return out


def bracket(checks, before, after):
    """(last Lambda of type ``before``, first Lambda of type ``after``) along the checks (in their order).

    ``after="no period"`` matches aperiodic and chaotic motions alike.
    """
    match = (lambda c: c["period_multiple"] is None) if after == "no period" else (lambda c: c["type"] == after)
    last = first = None
    for c in checks:
        if c["type"] == before and first is None:
            last = c["lambda"]
        elif match(c) and first is None and last is not None:
            first = c["lambda"]
    return last, first


def readings(fast):
    """1T and 2T period-doublings and 1T folds under each reading of the paper (docs/model.md)."""
    from gear_casadi import load_model

    res = paper_api.resolution(fast)
    base = load_model(BASELINE)
    cases = {
        f"baseline, R = {res.harmonics}": (base, res.harmonics),
        "baseline, R = 6 (the paper's R)": (base, 6),
        "omega_c = omega_bar_11 = 9862 rad/s (Table 1 inertias)": (base.with_overrides({"scales.frequency": None}),
                                                                   res.harmonics),
        "disk inertias I = m r^2/2, omega_c = 9877 rad/s": (load_model(paper_api.DISK_INERTIA), res.harmonics),
        "f2 < 0 (sign of Eq. 2)": (base.with_overrides({"load.output_torque_sign": "equation-2"}), res.harmonics),
        "all zeta_ij = 0.05": (load_model(BASELINE.parent / "al_shyyab_2005_dimensionless.toml").with_overrides(
            {"dimensionless.zeta": 0.05}), res.harmonics),
    }
    out = {}
    for name, (m, R) in cases.items():
        try:
            fr = frequency_response(m, start=4.5, stop=1.1, harmonics=R, switch=True, max_period_multiple=2)
        except Exception as exc:  # a reading without the structure: report, do not stop
            out[name] = {"failed": str(exc)}
            continue
        one = fr.of_period(1)[0]
        two = [p.mesh_frequency for b in fr.of_period(2) for p in b.period_doublings() if p.mesh_frequency > 1.5]
        out[name] = {"natural_frequencies": [float(w) for w in m.natural_frequencies],
                     "pd_1T": sorted(p.mesh_frequency for p in one.period_doublings()),
                     "folds_1T": sorted(p.mesh_frequency for p in one.folds() if 1.1 < p.mesh_frequency < 1.7),
                     "pd_2T": sorted(two)}
    return out


def orbit_row(n, fast):
    sweep_name, lam, paper = paper_api.ORBIT_FIGURES[n]
    o = paper_api.orbit_study(sweep_name, lam, fast=fast, cvodes_check=True)
    sim = o.simulation
    d = {"figure": n, "lambda": lam, "paper": paper, "ours": o.kind, "period_multiple": sim.period_multiple,
         "lyapunov_fixed_step": o.lyapunov.exponent,
         "lyapunov_cvodes": None if o.lyapunov_cvodes is None else o.lyapunov_cvodes.exponent,
         "rms": sim.rms.tolist(),
         # the largest line of each coordinate's NI spectrum, as an order of the mesh frequency
         "dominant_order": [float(sim.orders[int(np.argmax(sim.amplitudes[j]))]) for j in range(sim.n_dof)]}
    if sim.period_multiple:
        _, system = paper_api.model_and_system(BASELINE)
        # the flow map's noise grows with the period: 1e-8 per 4 mesh periods
        r = shoot(system, sim.final_state, lam, period_multiple=sim.period_multiple,
                  tol=1e-8 * max(1.0, sim.period_multiple / 4))
        if r.success:
            P = 2 * np.pi * sim.period_multiple / lam
            d["shoot_max_multiplier"] = r.max_multiplier
            d["shoot_exponent"] = float(np.log(r.max_multiplier) / P)
        else:
            d["shoot_failed"] = r.message
    return d


def fmt(x, nd=3):
    if x is None:
        return "–"
    if isinstance(x, (list, tuple)):
        return "(" + ", ".join(fmt(v, nd) for v in x) + ")"
    return f"{x:.{nd}f}"


# ---------------------------------------------------------------------------

def compute(fast: bool) -> dict:
    t0 = time.perf_counter()
    model, system = paper_api.model_and_system(BASELINE)
    res = paper_api.resolution(fast)
    out: dict = {"resolution": res.name}

    # S1: natural frequencies, two ways
    wn = model.natural_frequencies
    d = model.dimensional
    r, I = d.base_radius, d.inertia
    M = np.diag([I[0], I[1] + I[2], I[3]])
    a1, a2 = np.array([r[0], r[1], 0.0]), np.array([0.0, r[2], r[3]])
    K = d.mean_stiffness[0] * np.outer(a1, a1) + d.mean_stiffness[1] * np.outer(a2, a2)
    ev = np.sort(np.real(np.linalg.eigvals(np.linalg.solve(M, K))))
    w3 = np.sqrt(np.clip(ev, 0, None))[1:] / d.frequency_scale  # drop the rigid-body mode
    out["natural_frequencies"] = {"reduced_eq5": wn.tolist(), "three_inertia_torsional": w3.tolist()}

    # HB: the gallery's branches (1T, 2T, 3T island) and a deeper switch for 4T, 8T
    hb = paper_api.harmonic_balance_study(BASELINE, fast=fast)
    deep = frequency_response(system, start=4.5, stop=1.5, switch=True, max_period_multiple=8,
                              harmonic_balance=HarmonicBalanceOptions(harmonics=res.harmonics, max_harmonics=48))
    b1 = hb.of_period(1)[0]
    two = hb.of_period(2)
    three = hb.of_period(3)
    out["hb_harmonics_1T"] = res.harmonics
    out["hb_harmonics_2T"] = 2 * res.harmonics
    out["hb_special_points"] = [
        {"period_multiple": b.period_multiple, "origin": b.origin,
         "points": [(p.kind, p.mesh_frequency) for p in b.special_points]} for b in hb.branches]
    out["hb_deep_special_points"] = [
        {"period_multiple": b.period_multiple, "harmonics": b.harmonics, "origin": b.origin,
         "points": [(p.kind, p.mesh_frequency) for p in b.special_points]} for b in deep.branches]

    # shooting at every PD / NS of the HB branches (and of the 4T branches of the deep switch)
    shots = []
    seen = set()
    for b in list(hb.branches) + [b for b in deep.branches if b.period_multiple >= 4]:
        for sp in b.special_points:
            if sp.kind not in ("period-doubling", "neimark-sacker"):
                continue
            key = (b.period_multiple, round(sp.mesh_frequency, 3))
            if key in seen:
                continue
            seen.add(key)
            s = shoot_special_point(system, b, sp)
            shots.append({"period_multiple": b.period_multiple, "hb_kind": sp.kind, "hb": sp.mesh_frequency,
                          "harmonics": b.harmonics, **s})
    out["shooting"] = shots

    # NI sweeps of the gallery
    s8 = paper_api.bifurcation_sweep("fig8", BASELINE, fast=fast).result
    s12 = paper_api.bifurcation_sweep("fig12", BASELINE, fast=fast).result
    s17 = paper_api.bifurcation_sweep("fig17", BASELINE, fast=fast).result
    out["sweep_runs"] = {"fig8": runs(s8, min_steps=2), "fig12": runs(s12, min_steps=2),
                         "fig17": runs(s17, min_steps=2)}
    out["sweep_runs_all"] = {"fig8": runs(s8), "fig12": runs(s12), "fig17": runs(s17)}

    # extra sweeps on the 1T through the lower instability interval, both directions, and the jump at 1.5
    def hb_state(branch, lam):
        L = branch.mesh_frequency
        i = int(np.argmin(np.abs(L - lam)))
        return branch.orbit(i).state(0.0)

    step = res.sweep_step_12
    down = sweep(system, start=2.2, stop=1.9, step=-step, initial_state=hb_state(b1, 2.2),
                 transient=res.sweep_transient, record=res.sweep_record)
    up = sweep(system, start=1.6, stop=1.9, step=step, initial_state=hb_state(b1, 1.6),
               transient=res.sweep_transient, record=res.sweep_record)
    out["sweep_1T_lower_interval"] = {"down_from_2.2": last_before_leaving(down, "1T"),
                                      "up_from_1.6": last_before_leaving(up, "1T")}
    # the linear 1T at 1.30 (the lower one: smallest r.m.s.), swept up to its end
    lin = min((m for m in hb_motions_at([b1], 1.30) if m["linear"]), key=lambda m: m["rms"][1], default=None)
    jump = None
    if lin is not None:
        L = b1.mesh_frequency
        cands = [i for i in range(len(b1)) if abs(L[i] - 1.30) < 0.05 and b1.stable[i]]
        i = min(cands, key=lambda i: b1.rms[i, 1])
        js = sweep(system, start=float(L[i]), stop=1.6, step=step, initial_state=b1.orbit(i).state(0.0),
                   transient=res.sweep_transient, record=res.sweep_record)
        pts = js.poincare[:, -1, :2]
        dist = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        k = int(np.argmax(dist > 0.03))
        jump = {"from": float(js.mesh_frequency[k]), "to": float(js.mesh_frequency[k + 1]),
                "landed_on": labels(js)[k + 1] if k + 1 < len(js.mesh_frequency) else None} if dist.max() > 0.03 else None
    out["jump_up_near_1.5"] = {"hb_folds_1T": [p.mesh_frequency for p in b1.folds()], "sweep": jump}

    # the 3T island: sweep up from 2.2605 on the 3T (its fold), and the coexistence search
    x3 = paper_api.bifurcation_sweep("fig17", BASELINE, fast=fast).initial_state
    up3 = sweep(system, start=paper_api.ISLAND_MESH_FREQUENCY, stop=2.6, step=step, initial_state=x3,
                transient=res.sweep_transient, record=res.sweep_record, prerun=res.prerun_3t)
    isl = hb.island_search
    out["island"] = {
        "hb": {"range": [float(three[0].mesh_frequency.min()), float(three[0].mesh_frequency.max())],
               "message": three[0].message, "stable": three[0].stability_intervals(stable=True)} if three else None,
        "sweep_up_last_3T": last_before_leaving(up3, "3T"),
        "coexistence_2.2605": [(m.kind, m.basin_share, m.rms.tolist()) for m in isl.motions]}

    # coexistence searches: 3.7 (only 2T?), 3.0 (linear 1T and 2T), 1.35 (three stable motions)
    grid = grid_initial_states(GRID_BOUNDS, res.grid_points)
    co = {}
    for lam in (3.7, 3.0, 1.35):
        c = coexisting_motions(system, lam, grid, transient=res.coexistence_transient)
        co[str(lam)] = [{"kind": m.kind, "basin": m.basin_share, "rms": m.rms.tolist(), "mean": m.mean.tolist(),
                         "crossings_per_period": m.switching_crossings, "lyapunov": m.lyapunov} for m in c.motions]
    out["coexistence"] = co
    out["hb_stable_motions"] = {str(lam): [{"period_multiple": m["period_multiple"], "rms": m["rms"].tolist(),
                                            "linear": m["linear"]} for m in hb_motions_at(hb.branches, lam)]
                                for lam in (3.9, 3.7, 3.55, 3.0, 2.6, 1.35)}

    # orbits of the orbit figures, and the disk-inertia reading at 2.35
    out["orbits"] = [orbit_row(n, fast) for n in sorted(paper_api.ORBIT_FIGURES)]
    di = paper_api.orbit_study("fig8", 2.35, paper_api.DISK_INERTIA, fast=fast, cvodes_check=True)
    sdi = paper_api.bifurcation_sweep("fig8", paper_api.DISK_INERTIA, fast=fast).result
    win = [r for r in runs(sdi) if r[0] == "20T"]
    out["disk_inertia_2.35"] = {"type": di.kind, "lyapunov_fixed_step": di.lyapunov.exponent,
                                "lyapunov_cvodes": None if di.lyapunov_cvodes is None else di.lyapunov_cvodes.exponent,
                                "sweep_20T_runs": win,
                                "baseline_sweep_20T_runs": [r for r in runs(s8) if r[0] == "20T"]}

    # dominant harmonics (Figs. 6, 7): the share of stable points where A_{1/eta} is the largest line
    dom = {}
    for eta, bs in ((2, two), (3, three)):
        for j in range(system.n_dof):
            hits = total = 0
            for b in bs:
                st = np.asarray(b.stable, dtype=bool)
                top = np.argmax(b.amplitudes[st, j, :], axis=1)  # amplitudes: (n, N, R), index 0 = order 1/eta
                hits += int(np.sum(top == 0))
                total += int(np.sum(st))
            dom[f"{eta}T p{j + 1}"] = hits / total if total else None
    out["dominant_subharmonic_share"] = dom
    # long NI checks across the bifurcations the sweeps blur
    out["long_checks"] = {
        "2T->4T near 2.57": long_checks("fig8", [2.575, 2.57, 2.565, 2.56, 2.555, 2.55, 2.545], fast),
        "4T Neimark-Sacker near 2.40": long_checks("fig8", [2.42, 2.41, 2.405, 2.40, 2.395, 2.39], fast),
        "2T->4T near 1.89": long_checks("fig12", [1.9, 1.895, 1.89, 1.885, 1.88, 1.875], fast),
        "4T->8T near 1.84": long_checks("fig12", [1.845, 1.84, 1.8375, 1.835, 1.8325, 1.83], fast),
        "3T->6T near 1.96": long_checks("fig17", [2.0, 1.98, 1.96, 1.94, 1.92, 1.9, 1.89, 1.88], fast),
    }
    # clear chaos: no period and an exponent above the few 1e-3 that 64-period averages scatter by
    lab8 = [(float(l), m, float(e)) for l, m, e in zip(s8.mesh_frequency, s8.period_multiples(), s8.lyapunov)]
    clear = [l for k, (l, m, e) in enumerate(lab8[:-1]) if m is None and e > 0.005 and lab8[k + 1][1] is None
             and lab8[k + 1][2] > 0.005 and l < 2.5]
    out["fig8_clear_chaos_from"] = clear[0] if clear else None
    out["readings"] = readings(fast)
    ni = paper_api.ni_points(BASELINE, fast=fast)
    out["hb_vs_ni"] = ni.agreement()
    out["seconds"] = time.perf_counter() - t0
    return out


def table(v: dict) -> str:
    """The markdown comparison table (paper, ours, difference, methods)."""
    sh = {(s["period_multiple"], round(s["hb"], 2)): s for s in v["shooting"]}

    def shot(eta, lam):
        for (e, l), s in sh.items():
            if e == eta and abs(l - lam) < 0.03:
                return s.get("lambda")
        return None

    hbp = {}
    for b in v["hb_special_points"]:
        hbp.setdefault(b["period_multiple"], []).extend(b["points"])

    def hb(eta, kind, near):
        c = [l for k, l in hbp.get(eta, []) if k == kind and abs(l - near) < 0.1]
        return min(c, key=lambda l: abs(l - near)) if c else None

    deep = {}
    for b in v["hb_deep_special_points"]:
        deep.setdefault(b["period_multiple"], []).extend(b["points"])

    def hbd(eta, kind, near):
        c = [l for k, l in deep.get(eta, []) if k == kind and abs(l - near) < 0.1]
        return min(c, key=lambda l: abs(l - near)) if c else None

    sw = v["sweep_runs"]
    lc = v["long_checks"]

    def long_text(name, before, after):
        a, b = bracket(lc[name], before, after)
        return f"long NI: {before} at {fmt(a)}, {after} at {fmt(b)}"

    def sweep_first(name, kind, below=None):
        for k, a, b, n in sw[name]:
            if k == kind and (below is None or a <= below):
                return a
        return None

    rows = []

    def row(statement, paper, ours, diff, methods):
        rows.append(f"| {statement} | {paper} | {ours} | {diff} | {methods} |")

    wn, w3 = v["natural_frequencies"]["reduced_eq5"], v["natural_frequencies"]["three_inertia_torsional"]
    row("ω_n1, ω_n2", "0.96, 1.86", f"{wn[0]:.4f}, {wn[1]:.4f} (3-inertia model: {w3[0]:.4f}, {w3[1]:.4f})",
        f"{wn[0] - 0.96:+.4f}, {wn[1] - 1.86:+.4f}", "eigenvalues of Eq. (5); of the dimensional torsional model")
    pd = [hb(1, "period-doubling", x) for x in (1.76, 2.05, 3.5, 3.92)]
    ps = [shot(1, x) for x in pd]
    s1 = v["sweep_1T_lower_interval"]
    row("1T unstable in (1.76, 2.05)", "(1.76, 2.05)", f"HB ({fmt(pd[0], 4)}, {fmt(pd[1], 4)}); shoot "
        f"({fmt(ps[0], 4)}, {fmt(ps[1], 4)}); sweeps leave 1T below {fmt(s1['down_from_2.2'][0])} (down) and above "
        f"{fmt(s1['up_from_1.6'][0])} (up)", f"{pd[0] - 1.76:+.3f}, {pd[1] - 2.05:+.3f}", "HB, shoot, sweep")
    row("1T unstable in (3.5, 3.92)", "(3.5, 3.92)", f"HB ({fmt(pd[2], 4)}, {fmt(pd[3], 4)}); shoot "
        f"({fmt(ps[2], 4)}, {fmt(ps[3], 4)})", f"{pd[2] - 3.5:+.3f}, {pd[3] - 3.92:+.3f}", "HB, shoot")
    leave = None
    for k, a, b, n in sw["fig8"]:
        if k != "1T":
            leave = a
            break
    big = next((a for k, a, b, n in sw["fig8"] if k == "2T" and n > 20), None)
    row("jump-up 1T → 2T at 3.92 (Λ decreasing)", "3.92", f"HB PD {fmt(pd[3], 4)}, 2T born with a tiny fold; sweep "
        f"leaves 1T at {fmt(leave)}, on the large 2T from {fmt(big)}", f"{pd[3] - 3.92:+.3f}", "HB, sweep")
    s37 = v["coexistence"]["3.7"]
    row("only stable motions in (3.5, 3.92): 2T with single-sided impacts", "2T only",
        "HB at 3.55, 3.7, 3.9: " + "; ".join(",".join(f"{m['period_multiple']}T" for m in v["hb_stable_motions"][k])
                                           for k in ("3.55", "3.7", "3.9"))
        + "; grid at 3.7: " + ", ".join(f"{m['kind']} {100 * m['basin']:.0f} %" for m in s37),
        "none", "HB, coexist")
    s30 = v["hb_stable_motions"]["3.0"]
    c30 = v["coexistence"]["3.0"]
    row("linear 1T and 2T coexist in (2.57, 3.5)", "(2.57, 3.5)",
        "HB stable at 3.0: " + ", ".join(f"{m['period_multiple']}T{' (linear)' if m['linear'] else ''}" for m in s30)
        + f"; 2T stable on ({fmt(hb(2, 'period-doubling', 2.57), 4)}, 3.924), 1T on (2.052, {fmt(pd[2], 4)}); grid "
          f"at 3.0: " + ", ".join(f"{m['kind']} ({m['crossings_per_period']} kink crossings/T)" for m in c30),
        f"{hb(2, 'period-doubling', 2.57) - 2.57:+.3f}", "HB, coexist")
    isl = v["island"]
    row("3T island near 3ω_n1, not connected to 1T", "island",
        f"HB closed loop on ({fmt(isl['hb']['range'][0])}, {fmt(isl['hb']['range'][1])}); sweep up on the 3T keeps it "
        f"to {fmt(isl['sweep_up_last_3T'][0])}; grid at 2.2605: "
        + ", ".join(f"{k} {100 * s:.0f} %" for k, s, _ in isl["coexistence_2.2605"]), "–", "HB, sweep, coexist")
    pd2a, pd2b = hb(2, "period-doubling", 2.57), hb(2, "period-doubling", 1.89)
    row("upper 2T lose stability at 2.57 (→ 4T)", "2.57", f"HB {fmt(pd2a, 4)}; shoot {fmt(shot(2, pd2a), 4)}; sweep: 4T "
        f"from {fmt(sweep_first('fig8', '4T'))}; {long_text('2T->4T near 2.57', '2T', '4T')}", f"{pd2a - 2.57:+.3f}",
        "HB, shoot, sweep, NI")
    row("upper 2T lose stability at 1.89 (→ 4T)", "1.89", f"HB {fmt(pd2b, 4)}; shoot {fmt(shot(2, pd2b), 4)}; sweep: "
        f"4T from {fmt(sweep_first('fig12', '4T'))}; {long_text('2T->4T near 1.89', '2T', '4T')}",
        f"{pd2b - 1.89:+.3f}", "HB, shoot, sweep, NI")
    ns = hbd(4, "neimark-sacker", 2.4)
    chaos8 = v["fig8_clear_chaos_from"]
    aper8 = next((a for k, a, b, n in sw["fig8"] if k in ("aperiodic", "chaotic") and a < 2.5), None)
    row("chaos from 2.4 (after 2T → 4T)", "2.4", f"4T loses stability by a Neimark–Sacker bifurcation: HB (4T, "
        f"R = {2 * v['hb_harmonics_2T']}) {fmt(ns, 4)}, shoot {fmt(shot(4, ns) if ns else None, 4)}, "
        f"{long_text('4T Neimark-Sacker near 2.40', '4T', 'no period')} (λ₁ ≈ 0: quasi-periodic); sweep aperiodic "
        f"from {fmt(aper8)}, λ₁ > 0.005 (clear chaos) from {fmt(chaos8)}",
        f"NS {ns - 2.4:+.3f}; chaos {chaos8 - 2.4:+.2f}" if ns and chaos8 else "–", "HB, shoot, sweep, NI, Lyap")
    for o in v["orbits"]:
        extra = ""
        if "shoot_max_multiplier" in o:
            extra = f", shoot: largest multiplier modulus {o['shoot_max_multiplier']:.3f}"
        row(f"Fig. {o['figure']}: Λ = {o['lambda']}", o["paper"],
            f"{o['ours']}; λ₁ = {o['lyapunov_fixed_step']:+.4f} (fixed step), {fmt(o['lyapunov_cvodes'], 4)} (CVODES)"
            + extra, "same" if o["ours"] == o["paper"] else "differs", "NI, Lyap" + (", shoot" if extra else ""))
    di = v["disk_inertia_2.35"]
    row("Λ = 2.35 under the disk-inertia reading", "chaotic",
        f"{di['type']}; λ₁ = {di['lyapunov_fixed_step']:+.4f} / {fmt(di['lyapunov_cvodes'], 4)}; 20T window of that sweep: "
        + ", ".join(f"{a:.3f}–{b:.3f}" for _, a, b, _ in di["sweep_20T_runs"]) + "; of the baseline: "
        + ", ".join(f"{a:.3f}–{b:.3f}" for _, a, b, _ in di["baseline_sweep_20T_runs"]),
        "same" if di["type"] == "chaotic" else "differs", "sweep, NI, Lyap")
    casc = [sweep_first("fig12", k) for k in ("4T", "8T")]
    casc.append(next((a for k, a, b, n in v["sweep_runs_all"]["fig12"] if k == "16T"), None))
    ch12 = next((a for k, a, b, n in sw["fig12"] if k == "chaotic" and n >= 3), None)
    pd48 = hbd(4, "period-doubling", 1.84)
    row("2^m T cascade to chaos within (1.625, 2.05)", "(1.625, 2.05)",
        f"sweep: 2T from 2.05, 4T from {fmt(casc[0])}, 8T from {fmt(casc[1])}, 16T at {fmt(casc[2], 4)}, chaos from "
        f"{fmt(ch12)}; HB 4T → 8T PD {fmt(pd48, 4)}, shoot {fmt(shot(4, pd48) if pd48 else None, 4)}, "
        f"{long_text('4T->8T near 1.84', '4T', '8T')}",
        "–", "sweep, HB, shoot, Lyap")
    wins = [(k, a, b) for k, a, b, n in sw["fig12"] if k in ("5T", "10T", "20T", "40T")]
    row("5(2^m)T windows between chaotic bands (Fig. 12)", "present",
        "; ".join(f"{k} {a:.4f}–{b:.4f}" for k, a, b in wins), "–", "sweep")
    pd3 = hb(3, "period-doubling", 1.9)
    six = sweep_first("fig17", "6T")
    row("3T lose stability at 1.96 (→ 6T)", "1.96", f"HB (R = {3 * v['hb_harmonics_1T']}) {fmt(pd3, 4)}; shoot "
        f"{fmt(shot(3, pd3), 4)}; {long_text('3T->6T near 1.96', '3T', '6T')}; the sweep flickers from {fmt(six)}",
        f"{pd3 - 1.96:+.3f}", "HB, shoot, NI")
    hb135 = v["hb_stable_motions"]["1.35"]
    c135 = v["coexistence"]["1.35"]
    row("three stable motions at 1.35 (1T linear, 1T impact, 2T)", "3",
        f"HB: {len(hb135)} stable: " + ", ".join(f"{m['period_multiple']}T{' linear' if m['linear'] else ''}"
                                               for m in hb135)
        + f"; grid: {len(c135)} attractors: " + ", ".join(f"{m['kind']} {100 * m['basin']:.0f} %" for m in c135),
        f"{len(hb135) - 3:+d} (HB)", "HB, coexist")
    j = v["jump_up_near_1.5"]
    fold = max((f for f in j["hb_folds_1T"] if 1.3 < f < 1.7), default=None)
    row("jump-up at 1.5 (Λ increasing on the linear 1T)", "1.5",
        f"HB fold of the 1T {fmt(fold, 4)}; sweep jumps between {fmt(j['sweep']['from'] if j['sweep'] else None)} and "
        f"{fmt(j['sweep']['to'] if j['sweep'] else None)} onto {j['sweep']['landed_on'] if j['sweep'] else '–'}",
        f"{fold - 1.5:+.3f}" if fold else "–", "HB, sweep")
    dom = v["dominant_subharmonic_share"]
    row("2T / 3T dominated by A_{1/2} / A_{1/3} (Figs. 6, 7)", "dominated",
        "share of stable HB points where the sub-harmonic is the largest line: "
        f"A_1/2 {100 * dom['2T p1']:.0f} % (p1), {100 * dom['2T p2']:.0f} % (p2) of 2T; "
        f"A_1/3 {100 * dom['3T p1']:.0f} % (p1), {100 * dom['3T p2']:.0f} % (p2) of 3T; largest NI line (p1, p2): "
        + "; ".join(f"Fig. {o['figure']} ({o['ours']}) {fmt(o['dominant_order'], 3)}" for o in v["orbits"]
                    if o["figure"] in (9, 13, 18)),
        "p2 of 3T: A_1 dominates", "HB, NI")
    a = v["hb_vs_ni"]
    row("HB and NI agree (Figs. 3, 4)", "agree well",
        f"{a['matched']} of {a['started']} NI runs started on stable HB orbits keep their period; largest "
        f"difference of r.m.s. (p1, p2) {fmt(a['max_abs_rms_difference'], 4)}, of means "
        f"{fmt(a['max_abs_mean_difference'], 4)}", "–", "HB, NI")
    head = ("| statement (Secs. 4.1, 4.2) | paper | ours | difference | methods |\n"
            "| --- | --- | --- | --- | --- |")
    return head + "\n" + "\n".join(rows)


def readings_table(v: dict) -> str:
    """Period-doublings of the 1T and 2T branches under each reading of the paper."""
    head = ("| reading | ω_n1, ω_n2 | 1T period-doublings | 1T folds in (1.1, 1.7) | 2T period-doublings above 1.5 |\n"
            "| --- | --- | --- | --- | --- |")
    rows = []
    for name, d in v["readings"].items():
        if "failed" in d:
            rows.append(f"| {name} | – | failed: {d['failed']} | – | – |")
            continue
        wn = ", ".join(f"{w:.4f}" for w in d["natural_frequencies"])
        rows.append(f"| {name} | {wn} | {', '.join(f'{x:.4f}' for x in d['pd_1T'])} | "
                    f"{', '.join(f'{x:.4f}' for x in d['folds_1T'])} | {', '.join(f'{x:.4f}' for x in d['pd_2T'])} |")
    return head + "\n" + "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/validation", metavar="DIR")
    ap.add_argument("--fast", action="store_true", help="reduced resolution (a quick check)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    v = compute(args.fast)
    (out / "validation_numbers.json").write_text(json.dumps(jsonable(v), indent=1))
    plain = jsonable(v)
    text = table(plain) + "\n\n" + readings_table(plain)
    (out / "validation_numbers.md").write_text(text + "\n")
    print(text)
    print(f"\n({v['seconds']:.0f} s; wrote {out / 'validation_numbers.json'} and {out / 'validation_numbers.md'})",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
