"""The options of a frequency response apart from its problem, and the old keywords that map into them."""

import dataclasses
import pickle
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

import gear_casadi as gc
from gear_casadi.errors import ParameterError
from gear_casadi.periodic.analysis import (branch_from_orbit, branch_from_state, frequency_response,
                                           switch_at_period_doubling)
from gear_casadi.periodic.branch import BranchEnd
from gear_casadi.periodic.certify import CertifyOptions
from gear_casadi.periodic.continuation import ContinuationOptions
from gear_casadi.periodic.keywords import take_certify, take_harmonic_balance, take_range
from gear_casadi.periodic.options import HarmonicBalanceOptions, StabilityOptions
from gear_casadi.studies.islands import IslandSearch, search_isolated_branches
from gear_casadi.studies.study import run_study

MODEL = gc.shipped_model_path("al_shyyab_2005")
FAST = ContinuationOptions(cross_check=False)
VM = HarmonicBalanceOptions(harmonics=6, compiled=False)


@pytest.fixture(scope="module")
def system():
    return gc.load_model(MODEL).system()


@pytest.fixture(scope="module")
def response(system):
    return frequency_response(system, start=4.2, stop=3.6, harmonic_balance=VM, continuation=FAST)


def _same(a, b):
    assert len(a.branches) == len(b.branches)
    for x, y in zip(a.branches, b.branches):
        np.testing.assert_array_equal(x.coefficients, y.coefficients)
        np.testing.assert_array_equal(x.multipliers, y.multipliers)
        assert [p.kind for p in x.special_points] == [p.kind for p in y.special_points]


def _messages(record):
    return " ".join(str(w.message) for w in record if issubclass(w.category, DeprecationWarning))


@pytest.mark.parametrize("make, field", [
    (lambda: HarmonicBalanceOptions(harmonics=0), "harmonics"),
    (lambda: HarmonicBalanceOptions(harmonics="many"), "harmonics"),
    (lambda: HarmonicBalanceOptions(samples=0), "samples"),
    (lambda: HarmonicBalanceOptions(max_harmonics=True), "max_harmonics"),
    (lambda: HarmonicBalanceOptions(target_distance=-1), "target_distance"),
    (lambda: HarmonicBalanceOptions(compiled="yes"), "compiled"),
    (lambda: HarmonicBalanceOptions(start_on="middle"), "start_on"),
    (lambda: HarmonicBalanceOptions(start_on=[0.0, np.nan]), "start_on"),
    (lambda: StabilityOptions(method="magnus"), "stability"),
])
def test_options_name_the_bad_field(make, field):
    with pytest.raises(ParameterError, match=field):
        make()


def test_options_are_frozen_keyword_only_and_picklable():
    hb = HarmonicBalanceOptions(harmonics="auto", start_on=[0.1, 0.0, 0.0, 0.0])
    assert hb.auto and hb.start_on == (0.1, 0.0, 0.0, 0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        hb.harmonics = 3
    with pytest.raises(TypeError):
        HarmonicBalanceOptions(12)  # keyword only
    for obj in (hb, StabilityOptions(method="cvodes"), StabilityOptions(method=None)):
        assert pickle.loads(pickle.dumps(obj)) == obj
    assert StabilityOptions.of("cvodes") == StabilityOptions(method="cvodes")
    assert not StabilityOptions.of(None).computed


def test_the_defaults_are_those_of_the_keywords_before():
    hb = HarmonicBalanceOptions()
    assert (hb.harmonics, hb.samples, hb.max_harmonics, hb.target_distance, hb.compiled, hb.start_on) == \
        (None, None, 48, 1e-4, "auto", "auto")
    assert StabilityOptions().method == "product"


def test_harmonics_is_a_shorthand_given_once():
    assert take_harmonic_balance("f", None, 8, {}).harmonics == 8
    assert take_harmonic_balance("f", HarmonicBalanceOptions(samples=64), 8, {}) == \
        HarmonicBalanceOptions(harmonics=8, samples=64)
    with pytest.raises(ParameterError, match="give it once"):
        take_harmonic_balance("f", HarmonicBalanceOptions(harmonics=6), 8, {})
    with pytest.raises(ParameterError, match="in harmonic_balance only"):
        take_harmonic_balance("f", HarmonicBalanceOptions(), None, {"samples": 64})
    with pytest.raises(ParameterError, match="HarmonicBalanceOptions"):
        take_harmonic_balance("f", {"harmonics": 6}, None, {})


def test_certify_true_and_certify_options_map_to_certify_options():
    with pytest.warns(DeprecationWarning, match="certify=CertifyOptions"):
        assert take_certify("f", True, {}) == CertifyOptions()
    with pytest.warns(DeprecationWarning, match="certify=None"):
        assert take_certify("f", False, {}) is None
    mine = CertifyOptions(max_orbits=5)
    with warnings.catch_warnings(record=True) as caught:  # both old forms at once: two warnings
        warnings.simplefilter("always")
        assert take_certify("f", True, {"certify_options": mine}) is mine
    said = " ".join(str(w.message) for w in caught)
    assert all(w.category is DeprecationWarning for w in caught) and "certify_options" in said and "certify=True" in said
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert take_certify("f", mine, {}) is mine and take_certify("f", None, {}) is None
    with pytest.raises(ParameterError, match="CertifyOptions"):
        take_certify("f", "yes", {})


def test_bounds_maps_to_start_and_stop():
    with pytest.warns(DeprecationWarning, match="'bounds' is deprecated, use 'start, stop'"):
        assert take_range("f", None, None, {"bounds": (2.0, 1.0)}) == (1.0, 2.0)
    assert take_range("f", 3.0, 1.0, {}) == (1.0, 3.0)
    assert take_range("f", None, None, {}, required=False) is None
    with pytest.raises(ParameterError, match="start and stop"):
        take_range("f", 1.0, None, {})
    with pytest.raises(ParameterError, match="not also"):
        take_range("f", 1.0, 2.0, {"bounds": (1.0, 2.0)})


def test_frequency_response_old_keywords_warn_and_give_the_same_branches(system, response):
    with pytest.warns(DeprecationWarning) as record:
        old = frequency_response(system, start=4.2, stop=3.6, harmonics=6, compiled=False, samples=None,
                                 max_harmonics=48, target_distance=1e-4, start_on="auto", options=FAST)
    text = _messages(record)
    for name in ("compiled", "samples", "max_harmonics", "target_distance", "start_on", "'options'"):
        assert name in text
    _same(old, response)
    # the simple call keeps its shorthand (no warning): harmonics and a stability method
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        simple = frequency_response(system, start=4.2, stop=3.6, harmonics=6, stability="product",
                                    harmonic_balance=HarmonicBalanceOptions(compiled=False), continuation=FAST)
    _same(simple, response)


def test_frequency_response_initial_is_initial_coefficients(system, response):
    guess = response.branches[0].coefficients[0]
    new = frequency_response(system, start=4.2, stop=4.0, harmonic_balance=VM, continuation=FAST,
                             initial_coefficients=guess)
    with pytest.warns(DeprecationWarning, match="'initial' is deprecated, use 'initial_coefficients'"):
        old = frequency_response(system, start=4.2, stop=4.0, harmonic_balance=VM, continuation=FAST, initial=guess)
    _same(old, new)
    with pytest.raises(ParameterError, match="not also"):
        frequency_response(system, start=4.2, stop=4.0, initial=guess, initial_coefficients=guess)
    with pytest.raises(TypeError, match="unexpected keyword argument 'bogus'"):
        frequency_response(system, start=4.2, stop=4.0, bogus=1)


def test_branch_from_orbit_old_keywords(system, response):
    br = response.branches[0]
    kw = dict(period_multiple=1, harmonics=6, compiled=False, stability=None)
    opts = dataclasses.replace(FAST, max_points=6)
    new = branch_from_orbit(system, br.coefficients[3], br.mesh_frequency[3], start=3.6, stop=4.2,
                            continuation=opts, **kw)
    with pytest.warns(DeprecationWarning) as record:
        old = branch_from_orbit(system, br.coefficients[3], br.mesh_frequency[3], bounds=(3.6, 4.2), options=opts,
                                certify=False, **kw)
    assert "bounds" in _messages(record) and "'options'" in _messages(record) and "certify" in _messages(record)
    np.testing.assert_array_equal(old.coefficients, new.coefficients)


def test_branch_from_state_and_switch_take_the_old_keywords(system, response):
    with pytest.warns(DeprecationWarning) as record:
        with pytest.raises(ParameterError, match="period-doubling"):
            switch_at_period_doubling(system, response.branches[0], SimpleNamespace(kind="fold"), bounds=(3.6, 4.2),
                                      options=FAST)
    assert "bounds" in _messages(record) and "'options'" in _messages(record)
    with pytest.warns(DeprecationWarning) as record:
        with pytest.raises(TypeError, match="bogus"):
            branch_from_state(system, [0.0] * 4, 4.0, period_multiple=1, bounds=(3.6, 4.2), options=FAST,
                              certify=True, bogus=1)
    assert "bounds" in _messages(record) and "'options'" in _messages(record) and "certify" in _messages(record)
    with pytest.warns(DeprecationWarning, match="'state' is deprecated, use 'initial_state'"):
        with pytest.raises(TypeError, match="bogus"):
            branch_from_state(system, state=[0.0] * 4, mesh_frequency=4.0, period_multiple=1, start=3.6, stop=4.2,
                              bogus=1)


def test_search_isolated_branches_takes_bounds_and_options(system):
    search = IslandSearch(period_multiple=2, mesh_frequencies=(5.0,))
    with pytest.warns(DeprecationWarning) as record:
        with pytest.raises(ParameterError, match="mesh_frequencies must lie within"):
            search_isolated_branches(system, search, bounds=(3.0, 4.0), options=FAST)
    assert "bounds" in _messages(record) and "'options'" in _messages(record)


def test_run_study_old_keywords_map_into_the_options():
    with pytest.warns(DeprecationWarning) as record:
        with pytest.raises(ParameterError, match="workers"):
            run_study(MODEL, parameter="load.input_torque", values=[50.0], start=4.0, stop=3.9, options=FAST,
                      samples=64, max_harmonics=24, workers=0)
    text = _messages(record)
    assert "'options'" in text and "samples" in text and "max_harmonics" in text


def test_branch_end_complete_is_the_exit_policy():
    done = {e for e in BranchEnd if e.complete}
    assert done == {BranchEnd.REACHED, BranchEnd.RETURNED_TO_PARENT, BranchEnd.SYMMETRIC_COPY,
                    BranchEnd.CLOSED_LOOP, BranchEnd.LOCKED}
