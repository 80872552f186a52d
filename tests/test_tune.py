"""flexlink tune: reproducible search, the spillover check against python-control, the parameter map."""

import math
from dataclasses import replace

import numpy as np
import pytest

from flexlink.analysis.robustness import stage2_sampled_spectral_radius
from flexlink.config.model_file import motor_from_model, resolve_model
from flexlink.control.paper import paper_controller_parameters
from flexlink.tune.objective import evaluate
from flexlink.tune.optimize import TuneSettings, tune
from flexlink.tune.space import TuneSpace, scale_bandwidths
from flexlink.tune.spillover import BrakedRig, stage2_spectral_radius
from flexlink.tune.variants import robust_set


@pytest.fixture(scope="module")
def setup():
    ident, extras = resolve_model("paper")
    ref = paper_controller_parameters(motor_from_model(ident, extras))
    cases = robust_set(ident, extras)
    return TuneSpace(ref, ident.motor_gain, ident.motor_pole), cases


def test_tune_is_reproducible_with_a_fixed_seed(setup):
    space, cases = setup
    small = [cases[0], next(c for c in cases if c.truth)]
    settings = TuneSettings(duration_s=3.0, popsize=3, generations=2, seed=7)
    a = tune(space, small, settings)
    b = tune(space, small, settings)
    assert a.best_values == b.best_values
    assert a.history == b.history
    assert a.generation_scores == b.generation_scores
    np.testing.assert_array_equal(a.best_evaluation.settling_time_s, b.best_evaluation.settling_time_s)
    assert a.n_simulations == 2 + 2 + 3 * 2 * 2 + 2  # reference, start, 2 generations of 3, best
    c = tune(space, small, TuneSettings(duration_s=3.0, popsize=3, generations=2, seed=8))
    assert c.generation_scores != a.generation_scores  # another seed visits other candidates


def test_spillover_radius_matches_python_control_sampled_loop(setup):
    space, cases = setup
    ref = space.reference
    truth = next(c for c in cases if c.truth)
    for case in (cases[0], truth):
        rig = BrakedRig.of(case.plant, ref.sample_time_s)
        ours = stage2_spectral_radius(rig, ref, case.command_delay_samples)
        theirs = stage2_sampled_spectral_radius(case.plant, ref, case.command_delay_samples)
        assert math.isclose(ours, theirs, rel_tol=1e-9)
    # the paper's K_p destabilises the truth rig's unmodelled modes with one sample of delay
    assert stage2_spectral_radius(BrakedRig.of(truth.plant, 1e-3), ref, 1) > 1.0


def test_space_maps_the_reference_onto_itself_and_keeps_filter_centres(setup):
    space, _ = setup
    vals = space.reference_values()
    rebuilt = space.parameters(vals)
    assert math.isclose(rebuilt.outer.Kc, space.reference.outer.Kc)
    # eqs. (22)-(23) are printed rounded: the pole-placement law reproduces them to about 0.5 %
    for k in ("a2", "a1", "a0", "g", "b1", "b0"):
        assert math.isclose(getattr(rebuilt.servo, k), getattr(space.reference.servo, k), rel_tol=5e-3)
    u = space.reference_point()
    assert np.all((u >= 0) & (u <= 1))
    assert math.isclose(space.values(u)["outer_lambda"], vals["outer_lambda"], rel_tol=1e-12)
    scaled = scale_bandwidths(space.reference.piezo, 0.5, (2.0, 1.0, 1.0, 1.0))
    for (n0, d0), (n1, d1) in zip(space.reference.piezo.filters, scaled.filters):
        # centre w^2 = den[2] + B^2/4 is kept, the width halves
        assert math.isclose(d0[2] + d0[1] ** 2 / 4, d1[2] + d1[1] ** 2 / 4, rel_tol=1e-12)
        assert math.isclose(d1[1], 0.5 * d0[1], rel_tol=1e-12)
    assert math.isclose(scaled.filters[0][0][0], 2.0 * 0.5 * space.reference.piezo.filters[0][0][0], rel_tol=1e-12)


def test_settings_refuse_bad_budgets():
    with pytest.raises(ValueError, match="popsize"):
        TuneSettings(popsize=1)
    with pytest.raises(ValueError, match="seed"):
        TuneSettings(seed=-1)


# a candidate found by a search that ran the truth rig with exact sensors: its switching
# threshold mu (1.1 mV) lies below the noise the strain gauge and the encoder put on V_m
NOISE_BLIND = {
    "servo_dominant_pole_rad_s": 22.93,
    "servo_fast_pole_rad_s": 922.9,
    "servo_a2_share": 0.331,
    "servo_a1_share": 0.9777,
    "outer_Kc": 0.1969,
    "outer_lambda": 11.93,
    "kp": 11.13,
    "filter_bandwidth_scale": 0.6944,
    "switch_mu_V": 0.001115,
    "switch_N": 2.0,
    "switch_position_tol_rad": 0.0004126,
    "switch_hold_s": 0.08622,
    "reference_move_time_s": 0.4998,
    "filter_gain_1": 2.112,
    "filter_gain_2": 0.2287,
    "filter_gain_3": 1.118,
    "filter_gain_4": 0.2081,
}


def test_robust_set_holds_moves_payloads_between_the_extremes_and_noisy_truth_rigs(setup):
    _, cases = setup
    names = [c.name for c in cases]
    assert names[:3] == ["nominal", "move x0.4", "move x2"]
    assert {c.payload_factor for c in cases if not c.truth} == {1.0, 0.5, 0.75, 1.5, 2.0}
    truth = [c for c in cases if c.truth]
    assert sorted(c.payload_factor for c in truth) == [0.5, 1.0, 2.0]
    assert all(c.sensors is not None and c.command_delay_samples == 1 for c in truth)


def test_truth_cases_are_scored_with_their_sensors(setup):
    space, cases = setup
    truth = next(c for c in cases if c.truth)
    blind = space.parameters(NOISE_BLIND)
    noisy = evaluate([blind], [truth], 0.5, 10.0).settling_time_s[0, 0]
    exact = evaluate([blind], [replace(truth, sensors=None)], 0.5, 10.0).settling_time_s[0, 0]
    assert exact < 2.35
    assert not noisy < 2 * exact  # nan (never settles) or far slower: the search now sees it
