"""One harmonic count per branch segment (``harmonics="auto"``, gear_casadi.periodic.segments).

The baseline's 1T branch from Lambda = 1.0 to 2.6 is in contact at both ends (R = 12 puts the
HB orbit within 1e-9 of the shot one) and impacts in between (R = 12 leaves it 2e-3 off).  The
checks: every segment reaches the requested HB-vs-shooting distance, measured again here; the
in-contact stretches keep R = 12; the joins are continuous; the special points are those of a
branch traced at the largest R throughout; storage keeps the per-point R; Ctrl-C keeps the
segments finished.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gear_casadi import load_model
from gear_casadi.errors import ParameterError
from gear_casadi.periodic import segments
from gear_casadi.periodic.analysis import frequency_response
from gear_casadi.periodic.continuation import continue_branch
from gear_casadi.periodic.orbit import embed_coefficients, solve_orbit
from gear_casadi.periodic.options import HarmonicBalanceOptions
from gear_casadi.results import BranchEnd, load_branch, save_branches
from gear_casadi.stability.shooting import orbit_distance

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"
TARGET = 1e-4
AUTO = HarmonicBalanceOptions(harmonics="auto", target_distance=TARGET)


@pytest.fixture(scope="module")
def system():
    return load_model(MODEL).system()


@pytest.fixture(scope="module")
def segmented(system):
    fr = frequency_response(system, start=1.0, stop=2.6, harmonic_balance=AUTO)
    assert fr.success, fr.message
    return fr.branches[0]


def test_plan_cuts_where_the_error_asks():
    raise_R = lambda R, d: 48 if d > 1e-3 else 24  # noqa: E731
    samples = [[0, 1.0, 1e-9], [5, 1.1, 1e-9], [9, 1.2, 5e-4], [14, 1.3, 2e-3], [20, 1.4, None],
               [25, 1.5, 1e-9], [30, 1.6, 1e-9]]
    assert segments.plan(samples, 12, TARGET, raise_R, 31) == [(0, 5, 12), (5, 9, 24), (9, 25, 48), (25, 30, 12)]
    assert segments.plan([[0, 1.0, 1e-9], [7, 2.0, 1e-9]], 12, TARGET, raise_R, 8) == [(0, 7, 12)]
    # end points left unmeasured (a multiplier at +1 there): the segments still reach them
    assert segments.plan(samples[1:], 12, TARGET, raise_R, 34) == [(0, 9, 24), (9, 25, 48), (25, 33, 12)]


def test_every_segment_reaches_the_target(system, segmented):
    br, acc = segmented, segmented.accuracy
    assert acc["reached"] and acc["distance"] <= TARGET and acc["target"] == TARGET
    # one R = 12 is far off (measured 1.9e-3, 19 x the target)
    assert acc["tried"][0][0] == 12 and acc["tried"][0][1] > 2 * TARGET
    segs = acc["segments"]
    Rs = [s["harmonics"] for s in segs]
    # both ends of the branch are in contact (distance ~1e-10 at R = 12): their segments keep R = 12
    assert len(segs) >= 3 and Rs[0] == 12 and Rs[-1] == 12 and max(Rs) > 12 == min(Rs)
    assert br.harmonics == max(Rs) == acc["harmonics"]
    # the segments tile the branch, and point_harmonics is their R
    assert segs[0]["rows"][0] == 0 and segs[-1]["rows"][1] == len(br) - 1
    for a, b in zip(segs, segs[1:]):
        assert b["rows"][0] == a["rows"][1] + 1
    for s in segs:
        i, j = s["rows"]
        assert s["reached"] and s["distance"] <= TARGET
        assert np.all(br.point_harmonics[i:j + 1] == s["harmonics"])
        assert br.harmonics_at(i) == s["harmonics"]
        # each series is padded with exact zeros above its own R
        assert np.all(br.coefficients[i:j + 1, :, 2 * s["harmonics"] + 1:] == 0.0)
    # the in-contact stretches stay cheap: the first leg up to Lambda = 1.25 and the tail above 2.2
    # (measured: no contact loss there, distances 2e-10 - 5e-10 at R = 12; the count of points in
    # them depends on the step control, so it is not asserted)
    lam, ph = br.parameter_values, br.point_harmonics
    assert np.all(ph[:int(np.argmax(lam > 1.25))] == 12) and np.all(ph[lam > 2.2] == 12)
    # the recorded distances, measured again here on each point's own (unpadded) series; every
    # sample was measured (a None would be a point whose shooting failed)
    assert len(acc["samples"]) >= segments.SEGMENT_POINTS // 2
    assert all(d is not None for _, _, d in acc["samples"]), acc["samples"]
    for row, lam, d in acc["samples"][::3]:
        assert br.parameter_values[row] == lam
        C = br.coefficients[row][:, :2 * br.harmonics_at(row) + 1]
        again = orbit_distance(system, C, br.mesh_frequency[row], 1)
        assert again.success and again.absolute <= TARGET
        assert again.absolute == pytest.approx(d, rel=1e-3, abs=1e-9)


def test_joins_are_continuous(segmented):
    br = segmented
    joins = br.accuracy["joins"]
    assert len(joins) == len(br.accuracy["segments"]) - 1
    for j in joins:
        a, b = j["rows"]
        assert b == a + 1 and j["harmonics"] == [br.harmonics_at(a), br.harmonics_at(b)]
        assert j["stability_agrees"]
        # the two points of a join lie on one plane and differ by the smaller R's truncation error
        assert abs(br.parameter_values[a] - br.parameter_values[b]) < 1e-3
        assert np.max(np.abs(br.rms[a] - br.rms[b])) < 1e-3
        assert j["gap"] < 1e-3
    assert np.all(np.diff(br.arclength) >= 0)


def test_special_points_match_one_large_R(system, segmented):
    R = segmented.harmonics
    ref = frequency_response(system, start=1.0, stop=2.6, harmonics=R).branches[0]
    got = [(p.kind, p.value) for p in segmented.special_points]
    want = [(p.kind, p.value) for p in ref.special_points]
    assert [k for k, _ in got] == [k for k, _ in want] == ["fold", "fold", "period-doubling", "period-doubling"]
    for (_, a), (_, b) in zip(got, want):
        assert abs(a - b) < 1e-4
    for p in segmented.special_points:
        assert p.coefficients.shape == (system.n_dof, 2 * R + 1)


def test_storage_keeps_the_harmonics_per_point(segmented, tmp_path):
    paths = save_branches([segmented], tmp_path)
    manifest = json.loads(paths[-1].read_text())
    back = load_branch(paths[0], manifest["branches"][0])
    assert np.array_equal(back.point_harmonics, segmented.point_harmonics)
    assert np.array_equal(back.coefficients, segmented.coefficients)
    assert back.accuracy["segments"][1]["harmonics"] == segmented.accuracy["segments"][1]["harmonics"]
    assert segmented.summary()["point_harmonics"] == segmented.point_harmonics.tolist()
    rev = segmented.reversed()
    assert np.array_equal(rev.point_harmonics, segmented.point_harmonics[::-1])
    with pytest.raises(ParameterError, match="point_harmonics"):
        type(segmented)(**{**segmented.__dict__, "point_harmonics": segmented.point_harmonics[:-1]})


def test_interrupted_segment_keeps_the_finished_ones(system):
    seen = {"n": 0}

    def callback(point):
        if point.coefficients.shape[1] > 2 * 12 + 1:  # in a segment traced again at a larger R
            seen["n"] += 1
            if seen["n"] == 3:
                raise KeyboardInterrupt

    fr = frequency_response(system, start=1.0, stop=2.6, harmonic_balance=AUTO, callback=callback)
    br = fr.branches[0]
    assert not fr.success and br.end == BranchEnd.INTERRUPTED and br.accuracy["interrupted"]
    first = br.accuracy["segments"][0]
    assert first["harmonics"] == 12 and len(br) > first["rows"][1] + 1
    assert br.harmonics_at(len(br) - 1) > 12


def test_stop_plane_ends_on_the_plane(system):
    from gear_casadi.periodic.analysis import _hb

    fns = _hb(system, harmonics=6, period_multiple=1)
    start = solve_orbit(system, 3.0, functions=fns)
    n = fns.n_unknowns + 1
    point = np.zeros(n)
    point[-1] = 3.4
    normal = np.zeros(n)
    normal[-1] = 1.0
    br = continue_branch(system, start, bounds=(2.5, 4.5), functions=fns, stability=None,
                         stop_plane=(point, normal, 1e3))
    assert br.end == BranchEnd.STOPPED and segments.on_plane(br)
    assert br.parameter_values[-1] == pytest.approx(3.4, abs=1e-12) and br.parameter_values[-2] < 3.4
    far = continue_branch(system, start, bounds=(2.5, 4.5), functions=fns, stability=None,
                          stop_plane=(point, normal, 1e-9))  # crossing too far from the point
    assert far.end == BranchEnd.REACHED
    with pytest.raises(ParameterError, match="stop_plane"):
        continue_branch(system, start, bounds=(2.5, 4.5), functions=fns, stop_plane=(point, normal))
    with pytest.raises(ParameterError, match="stop_plane"):
        continue_branch(system, start, bounds=(2.5, 4.5), functions=fns, stop_plane=(point[:-1], normal, 1.0))
    # a series cut to fewer terms and padded back is the same point
    y = segments.point_y(br, 3)
    assert np.array_equal(segments.resized(segments.resized(y, 2, 12), 2, 6), y)
    assert np.array_equal(embed_coefficients(br.coefficients[3], 6), br.coefficients[3])


def test_hbm_reports_the_segments(capsys):
    from gear_casadi.cli import main

    args = ["hbm", str(MODEL), "--from", "1.0", "--to", "2.6", "--harmonics", "auto", "--target-distance", "1e-4"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "harmonics chosen by error per segment" in out and "R =  12 from mesh_frequency = 1.0000" in out
    assert main(args + ["--json"]) == 0
    br = json.loads(capsys.readouterr().out)["branches"][0]
    segs = br["accuracy"]["segments"]
    assert len(br["point_harmonics"]) == br["points"] and len(segs) >= 3
    assert sorted(set(br["point_harmonics"])) == sorted({s["harmonics"] for s in segs})


@pytest.mark.slow
def test_period_doubled_branch_by_segments(system):
    """A 2T branch whose first segment needs more than twice its parent's R starts it with the switch."""
    fr = frequency_response(system, start=2.2, stop=1.6, switch=True, max_period_multiple=2,
                            harmonic_balance=HarmonicBalanceOptions(harmonics="auto", target_distance=4e-5,
                                                                    max_harmonics=96, compiled=True))
    assert fr.success, fr.message
    child = next(b for b in fr.branches if b.period_multiple == 2 and abs(b.mesh_frequency[0] - 2.0523) < 1e-3)
    acc = child.accuracy
    assert acc["reached"] and acc["distance"] <= 4e-5
    segs = acc["segments"]
    assert segs[0]["harmonics"] > acc["tried"][0][0] == 24  # the parent's R there is 12
    assert child.mesh_frequency[0] == pytest.approx(2.0523, abs=1e-3)
    for j in acc["joins"]:
        assert j["gap"] < 1e-4 and j["stability_agrees"]
    # its period-doubling, against the exact one (shooting) and against one R = 24 for the whole branch
    from gear_casadi.periodic.certify import certify_special_point

    ref = frequency_response(system, start=2.2, stop=1.6, switch=True, max_period_multiple=2,
                             harmonic_balance=HarmonicBalanceOptions(harmonics=12, compiled=True))
    one = next(b for b in ref.branches if b.period_multiple == 2 and abs(b.mesh_frequency[0] - 2.0523) < 1e-3)
    (pd,) = child.period_doublings()
    (pd_one,) = one.period_doublings()
    exact = certify_special_point(system, child, pd)
    assert exact.success
    print(f"period-doubling: exact {exact.parameter:.7f}, by segments {pd.value:.7f}, "
          f"one R = 24 {pd_one.value:.7f}")
    # measured: 6e-7 by segments against 1.1e-5 with one R = 24
    assert abs(pd.value - exact.parameter) < 5e-6
    assert 5 * abs(pd.value - exact.parameter) < abs(pd_one.value - exact.parameter)
