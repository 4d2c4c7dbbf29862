"""One result vocabulary (docs/results.md): the same names and values across the API and the JSON.

One test (or one parametrised family) per class of problem: an aperiodic motion's period
multiple, the r.m.s. name, the largest multiplier's name, branch end statuses, stability that
was not computed, equality of result objects, and the progress protocol.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from gear_casadi import load_model  # noqa: E402
from gear_casadi.errors import ParameterError  # noqa: E402
from gear_casadi.ni.coexistence import coexisting_motions  # noqa: E402
from gear_casadi.ni.integration import simulate  # noqa: E402
from gear_casadi.ni.lyapunov import largest_lyapunov_exponent  # noqa: E402
from gear_casadi.ni.sweep import load_sweep, motion_label, sweep  # noqa: E402
from gear_casadi.periodic.analysis import frequency_response  # noqa: E402
from gear_casadi.periodic.continuation import ContinuationOptions, continue_branch  # noqa: E402
from gear_casadi.periodic.orbit import solve_orbit
from gear_casadi.progress import TextProgress  # noqa: E402
from gear_casadi.results import BranchEnd, load_branch, save_branches  # noqa: E402
from gear_casadi.stability.floquet import FloquetSolver  # noqa: E402
from gear_casadi.stability.shooting import shoot  # noqa: E402
from gear_casadi.studies.study import run_study  # noqa: E402

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"
# At Lambda = 3.8 the motion settles on a 2T (paper Fig. 9); with max_period_multiple = 1 the period
# detection cannot find it, so every NI entry point reports the same motion as aperiodic.
APERIODIC = dict(max_period_multiple=1)
STUDY = dict(parameter="load.input_torque", values=[50.0], start=4.0, stop=3.9, harmonics=4,
             continuation=ContinuationOptions(step=0.04, max_step=0.1, max_points=40, cross_check=False),
             executor="serial")


@pytest.fixture(scope="module")
def system():
    return load_model(MODEL).system()


@pytest.fixture(scope="module")
def start_orbit(system):
    return solve_orbit(system, 3.0, harmonics=6)


class Meter:
    """A meter of gear_casadi.progress that records what it is told."""

    def __init__(self):
        self.calls, self.closed = [], False

    def update(self, fraction, text=""):
        self.calls.append((float(fraction), text))

    def close(self):
        self.closed = True


# ---------------------------------------------------------------------------
# 1. an aperiodic motion's period multiple is None, null in JSON


def test_aperiodic_motion_is_none_everywhere_and_null_in_json(system, tmp_path):
    sim = simulate(system, 3.8, transient=100, periods=16, **APERIODIC)
    assert sim.period_multiple is None and sim.period is None
    assert json.loads(json.dumps(sim.to_dict()))["period_multiple"] is None

    out = tmp_path / "sweep"
    res = sweep(system, start=3.8, stop=3.75, step=-0.05, transient=100, record=16, initial_state=[1, 1, 0, 0],
                out_dir=out, **APERIODIC)
    assert res.period_multiples() == [None, None]
    assert np.all(np.isnan(res.period_multiple))
    assert res.labels() == ["aperiodic", "aperiodic"]  # negative exponents: not chaotic
    assert json.loads(json.dumps(res.to_dict()))["period_multiple"] == [None, None]
    # on disk the record keeps its integer 0 (an npz of None would need pickle); read back as None
    with np.load(out / "records" / "000000.npz") as z:
        assert int(z["period_multiple"]) == 0
    back = load_sweep(out)
    assert back.period_multiples() == [None, None]
    assert dataclasses.replace(back, seconds=res.seconds) == res  # seconds: summed per step vs wall time
    seen = []
    sweep(system, start=3.8, stop=3.8, step=-0.05, transient=100, record=16, initial_state=[1, 1, 0, 0],
          callback=seen.append, **APERIODIC)
    assert seen[0].period_multiple is None and seen[0].label() == "aperiodic"

    co = coexisting_motions(system, 3.8, [[1, 1, 0, 0]], transient=100, record=16, **APERIODIC)
    (motion,) = co.motions
    assert motion.kind == "aperiodic" and motion.period_multiple is None and motion.fourier is None
    assert json.loads(json.dumps(co.summary()))[0]["period_multiple"] is None

    assert motion_label(None) == "aperiodic" and motion_label(None, 0.3) == "chaotic"
    assert motion_label(float("nan")) == "aperiodic" and motion_label(2) == "2T"
    with pytest.raises(ParameterError, match="period_multiple: expected a positive integer or None"):
        motion_label(0)


# ---------------------------------------------------------------------------
# 2. the Eq. (14a) r.m.s. is called rms


def test_rms_is_the_one_name_of_the_eq14a_rms(system, start_orbit):
    br = continue_branch(system, start_orbit, bounds=(3.0, 3.1), stability=None)
    d = br.summary()
    assert d["coordinates"] == ["p1", "p2"]
    assert d["rms"] == br.rms.T.tolist()
    # the per-coordinate keys of the first releases stay, equal to the list entries
    assert d["rms_p1"] == d["rms"][0] and d["rms_p2"] == d["rms"][1] and d["mean_p1"] == d["mean"][0]
    np.testing.assert_allclose(br.rms[0], start_orbit.rms, rtol=1e-9)

    sim = simulate(system, 1.0, transient=100, periods=8)
    assert sim.to_dict()["rms"] == sim.rms.tolist()
    co = coexisting_motions(system, 1.0, [[1, 1, 0, 0]], transient=100, record=16)
    entry = co.summary()[0]
    assert entry["rms"] == co.motions[0].rms.tolist() and "rms_eq14" not in entry


# ---------------------------------------------------------------------------
# 3. the largest multiplier modulus is max_multiplier


def test_max_multiplier_is_the_one_name(system, start_orbit):
    fl = FloquetSolver(system, period_multiple=1, harmonics=6).compute(start_orbit.coefficients, 3.0)
    sh = shoot(system, start_orbit.state(0.0), 3.0)
    br = continue_branch(system, start_orbit, bounds=(3.0, 3.05))
    for result in (fl, sh):
        assert result.max_multiplier == pytest.approx(float(np.max(np.abs(result.multipliers))), rel=1e-15)
        assert not hasattr(result, "max_modulus")
    np.testing.assert_allclose(br.max_multiplier, np.max(np.abs(br.multipliers), axis=1), rtol=1e-15)
    assert br.summary()["max_multiplier"] == br.max_multiplier.tolist()
    assert fl.max_multiplier == pytest.approx(br.max_multiplier[0], abs=1e-6)


# ---------------------------------------------------------------------------
# 4. a branch's end is a status


def test_every_ending_of_a_continuation_has_its_status(system, start_orbit):
    def run(**kw):
        return continue_branch(system, start_orbit, bounds=kw.pop("bounds", (3.0, 3.1)), stability=None, **kw)

    reached = run()
    assert reached.end == BranchEnd.REACHED == "reached" and reached.success
    assert run(options=ContinuationOptions(max_points=3)).end == "max-points"
    failed = run(options=ContinuationOptions(tol=1e-30, step=0.02, min_step=0.01))  # no step can converge
    assert failed.end == "min-step" and not failed.success
    assert run(callback=lambda pt: pt.index >= 2).end == "callback"

    def ctrl_c(pt):
        if pt.index == 2:
            raise KeyboardInterrupt

    interrupted = run(callback=ctrl_c)
    assert interrupted.end == "interrupted" and not interrupted.success and len(interrupted) == 3
    said = run(stop_condition=lambda y, y_prev: "far enough" if y[-1] > 3.04 else None)
    assert said.end == "stopped" and said.message == "far enough"
    paired = run(stop_condition=lambda y, y_prev: (BranchEnd.CLOSED_LOOP, "back at the start"))
    assert paired.end == "closed-loop" and paired.message == "back at the start"
    with pytest.raises(ParameterError, match="stop_condition's end: expected one of 'reached'"):
        run(stop_condition=lambda y, y_prev: ("finished", "done"))
    # the status, not the text: a caller may word the message as it likes
    assert dataclasses.replace(reached, message="interrupted by nobody").end == "reached"
    with pytest.raises(ParameterError, match="end: expected one of"):
        dataclasses.replace(reached, end="done")
    assert BranchEnd.REACHED.worse("interrupted") == "interrupted"
    assert BranchEnd.MIN_STEP.worse(BranchEnd.REACHED) == "min-step"


def test_frequency_response_reads_the_status_of_an_interrupted_child(system):
    def interrupt_in_the_2t_branch(pt):
        if pt.coefficients.shape[1] > 2 * 6 + 1 and pt.index == 3:  # a 2T point (twice the harmonics)
            raise KeyboardInterrupt

    fr = frequency_response(system, start=4.2, stop=3.4, harmonics=6, switch=True, max_period_multiple=2,
                            callback=interrupt_in_the_2t_branch,
                            continuation=ContinuationOptions(cross_check=False))
    assert [b.end for b in fr.branches] == ["reached", "interrupted"] and not fr.success


def test_branch_end_is_stored_and_old_files_get_it_from_their_message(system, start_orbit, tmp_path):
    br = continue_branch(system, start_orbit, bounds=(3.0, 3.1), stability=None,
                         options=ContinuationOptions(max_points=4))
    save_branches([br], tmp_path)
    record = json.loads((tmp_path / "branch.json").read_text())["branches"][0]
    assert record["end"] == "max-points"
    assert load_branch(tmp_path / record["file"], record).end == "max-points"
    old = {k: v for k, v in record.items() if k != "end"}
    for message, end in [
        ("reached mesh_frequency = 3.3", "reached"),
        ("stopped at max_points = 4", "max-points"),
        ("step fell below min_step = 1e-06 at mesh_frequency = 2", "min-step"),
        ("stopped by callback", "callback"),
        ("stopped where the Eq. (14a) r.m.s. exceeded max_rms = 2", "max-rms"),
        ("interrupted after 5 points", "interrupted"),
        ("returned to the 1T branch at mesh_frequency = 3.5", "returned-to-parent"),
        ("passed a symmetric orbit near mesh_frequency = 1.2 onto the copy shifted by one 1T period",
         "symmetric-copy"),
        ("closed loop: returned to the starting orbit", "closed-loop"),
        ("reached mesh_frequency = 4.5; interrupted after 4 points", "interrupted"),
        ("step fell below min_step = 1e-06 at mesh_frequency = 2; reached mesh_frequency = 4.5", "min-step"),
        ("a caller's own stop condition", "stopped"),
    ]:
        assert load_branch(tmp_path / record["file"], {**old, "message": message}).end == end, message


def test_a_study_branch_stopped_by_max_rms_ends_there(tmp_path):
    res = run_study(MODEL, stability=None, max_rms=1e-6, **STUDY)
    (br,) = res.branches()
    assert br.end == "max-rms" and "max_rms = 1e-06" in br.message
    assert res.summary()["responses"][0]["branches"][0]["end"] == "max-rms"


# ---------------------------------------------------------------------------
# 5. stability not computed: stable is None, null and empty


def test_stability_not_computed_is_none_null_and_empty(system, start_orbit, tmp_path):
    from gear_casadi.plotting.branches import plot_frequency_response

    br = continue_branch(system, start_orbit, bounds=(3.0, 3.1), stability=None)
    assert br.stable is None and br.stability_method == "none" and np.all(np.isnan(br.max_multiplier))
    assert br.reversed().stable is None
    assert br.summary()["stable"] is None and br.summary()["max_multiplier"][0] is None
    with pytest.raises(ParameterError, match="stability_intervals: this branch has no stability"):
        br.stability_intervals()
    paths = save_branches([br], tmp_path)
    rows = paths[0].read_text().splitlines()
    col = rows[0].split(",").index("stable")
    assert all(row.split(",")[col] == "" for row in rows[1:])
    record = json.loads((tmp_path / "branch.json").read_text())["branches"][0]
    assert load_branch(paths[0], record) == br  # the empty cells read back as None, all else exactly
    # a file of the releases before None: 0 in every cell, recognised by its stability_method
    # (and written before the record held the CSV's size and digest)
    record = {k: v for k, v in record.items() if k not in ("bytes", "sha256")}
    paths[0].write_text("\n".join([rows[0]] + [",".join("0" if i == col else c for i, c in enumerate(r.split(",")))
                                               for r in rows[1:]]) + "\n")
    assert load_branch(paths[0], record).stable is None
    ax = plot_frequency_response([br], legend=False)
    assert ax.lines and all(line.get_linestyle() == "-" for line in ax.lines)  # drawn solid, not "unstable"
    assert continue_branch(system, start_orbit, bounds=(3.0, 3.05)).stable.dtype == bool


# ---------------------------------------------------------------------------
# 6. result objects compare without raising


@pytest.fixture(scope="module")
def results(system, start_orbit):
    br = frequency_response(system, start=4.2, stop=3.6, harmonics=6,
                            continuation=ContinuationOptions(cross_check=False))
    branch = br.branches[0]
    sw = sweep(system, start=3.8, stop=3.75, step=-0.05, transient=50, record=8, initial_state=[1, 1, 0, 0])
    co = coexisting_motions(system, 1.0, [[1, 1, 0, 0], [0, 0, 0, 0]], transient=50, record=16)
    study = run_study(MODEL, stability=None, **STUDY)
    points = []
    sweep(system, start=3.8, stop=3.8, step=-0.05, transient=10, record=4, callback=points.append)
    return {
        "Branch": branch,
        "Branch without stability": continue_branch(system, start_orbit, bounds=(3.0, 3.05), stability=None),
        "SpecialPoint": branch.special_points[0],
        "FrequencyResponse": br,
        "PeriodicOrbit": start_orbit,
        "SimulationResult": simulate(system, 3.8, transient=50, periods=8),
        "SweepResult": sw,
        "SweepPoint": points[0],
        "SteadyMotion": co.motions[0],
        "CoexistenceResult": co,
        "StudyResult": study,
        "FloquetResult": FloquetSolver(system, period_multiple=1, harmonics=6).compute(start_orbit.coefficients, 3.0),
        "ShootingResult": shoot(system, start_orbit.state(0.0), 3.0),
        "LyapunovResult": largest_lyapunov_exponent(system, 3.8, initial_state=[1, 1, 0, 0], transient=10, periods=8),
    }


def _modified(obj):
    """A copy of ``obj`` with one field changed: its first numeric array, else its message."""
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray) and v.size and v.dtype.kind in "fc":
            return dataclasses.replace(obj, **{f.name: v + 1.0})
    return dataclasses.replace(obj, message=obj.message + " (changed)")


@pytest.mark.parametrize("name", [
    "Branch", "Branch without stability", "SpecialPoint", "FrequencyResponse", "PeriodicOrbit",
    "SimulationResult", "SweepResult", "SweepPoint", "SteadyMotion", "CoexistenceResult", "StudyResult",
    "FloquetResult", "ShootingResult", "LyapunovResult"])
def test_results_compare_without_raising(results, name):
    a = results[name]
    assert a == a
    assert a == copy.deepcopy(a)  # NaN fields (multipliers not computed, ...) equal their copies
    assert a != _modified(a)
    assert not (a == 3) and a != 3 and a != "a"


# ---------------------------------------------------------------------------
# 7. one progress protocol


def test_every_long_run_speaks_the_one_progress_protocol(system, start_orbit):
    runs = {
        "continue_branch": lambda p: continue_branch(system, start_orbit, bounds=(3.0, 3.1), stability=None,
                                                     progress=p),
        "frequency_response": lambda p: frequency_response(system, start=3.0, stop=3.1, harmonics=6,
                                                           stability=None, progress=p),
        "sweep": lambda p: sweep(system, start=3.8, stop=3.7, step=-0.05, transient=10, record=4, progress=p),
        "coexisting_motions": lambda p: coexisting_motions(system, 3.8, np.zeros((3, 4)), transient=10, record=4,
                                                           progress=p),
        "simulate": lambda p: simulate(system, 3.8, transient=50, periods=50, progress=p),
        "run_study": lambda p: run_study(MODEL, stability=None, progress=p, **STUDY),
    }
    for name, run in runs.items():
        meter = Meter()
        run(meter)
        fractions = [f for f, _ in meter.calls]
        assert fractions and all(0.0 <= f <= 1.0 for f in fractions), name
        assert fractions[-1] == pytest.approx(1.0), name
        assert all(isinstance(t, str) and t for _, t in meter.calls), name
        assert not meter.closed, name  # the caller that made the meter closes it
        with pytest.raises(ParameterError, match="progress: expected None or a meter"):
            run(lambda fraction, text="": None)  # a plain callable is not a meter


def test_text_progress_draws_the_end_and_logs_lines():
    import io

    stream = io.StringIO()
    meter = TextProgress(stream, interval=3600.0)
    meter.update(0.1, "first")
    meter.update(0.5, "throttled")
    meter.update(1.0, "last")
    meter.close()
    text = stream.getvalue()
    assert "first" in text and "throttled" not in text and "100.0% last" in text and text.endswith("\n")
    log = io.StringIO()
    lines = TextProgress(log, lines=True)
    lines.update(0.5, "Lambda = 3.8: 2T")
    lines.update(1.0, "Lambda = 3.75: 2T")
    assert log.getvalue().splitlines() == [" 50.0% Lambda = 3.8: 2T", "100.0% Lambda = 3.75: 2T"]
