"""simulate_batch against run_metrics(simulate(...)), case by case; backends and broadcasting."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller, paper_controller_parameters
from flexlink.control.parameters import SwitchingParameters
from flexlink.model.platform import paper_platform
from flexlink.sim.batch import METRIC_NAMES, simulate_batch
from flexlink.sim.metrics import run_metrics
from flexlink.sim.simulator import simulate

DURATION_S = 6.0
TIMES = ("switch_time_s", "settling_time_s")


def _two_mode(plant):
    link = plant.link
    fields = ("omega_rad_s", "zeta", "gamma", "coupling_N_m", "pea_gain_per_V", "phi_tip_m")
    return replace(plant, link=replace(link, **{f: getattr(link, f)[:2] for f in fields}))


def _cases():
    base = paper_platform()
    heavy = replace(base, link=replace(base.link, omega_rad_s=base.link.omega_rad_s * 0.9))
    sticky = replace(base, motor=replace(base.motor, coulomb_friction_N_m=0.03, static_friction_N_m=0.05))
    plants = [base, paper_platform(coulomb_friction_N_m=0.0), heavy, sticky, _two_mode(base), base]
    params = paper_controller_parameters()
    controllers = [
        paper_controller(),
        paper_controller(),
        TwoStageController(replace(params, switching=SwitchingParameters(rule="paper"))),
        paper_controller(),
        paper_controller(),
        TwoStageController(params, stage2_enabled=False),
    ]
    references = [0.5, 0.5, 0.4, [(0.0, 0.3)], 0.5, [(0.0, 0.5), (4.0, 0.2)]]
    return plants, controllers, references


@pytest.fixture(scope="module")
def batch_and_reference():
    plants, controllers, references = _cases()
    ref = [simulate(p, c, r, DURATION_S) for p, c, r in zip(plants, _cases()[1], references, strict=True)]
    states_before = [c.snapshot() for c in controllers]
    batch = simulate_batch(plants, controllers, references, DURATION_S, return_series=True)
    assert [c.state for c in controllers] == states_before  # controllers are templates, not modified
    return batch, ref


def _assert_metrics_match(batch, i, ref_metrics):
    for name in METRIC_NAMES:
        a, b = getattr(ref_metrics, name), float(getattr(batch, name)[i])
        if math.isnan(a):
            assert math.isnan(b), (i, name)
        elif name in TIMES:
            assert a == b, (i, name, a, b)  # sample instants: identical decisions
        else:
            assert abs(a - b) <= 1e-8 * max(1.0, abs(a)), (i, name, a, b)


def test_batch_metrics_equal_run_metrics_of_the_reference(batch_and_reference):
    batch, ref = batch_and_reference
    assert batch.n_cases == len(ref)
    for i, r in enumerate(ref):
        _assert_metrics_match(batch, i, run_metrics(r))


def test_in_kernel_metrics_are_run_metrics_of_the_batch_series(batch_and_reference):
    """Bit for bit: the streaming metrics equal run_metrics applied to the same run's series."""
    batch, _ = batch_and_reference
    for i, series in enumerate(batch.series):
        got, want = batch.metrics(i).as_dict(), run_metrics(series).as_dict()
        for name in METRIC_NAMES:
            assert got[name] == want[name] or (math.isnan(got[name]) and math.isnan(want[name])), (i, name)


def test_batch_series_follow_the_reference(batch_and_reference):
    batch, ref = batch_and_reference
    for series, r in zip(batch.series, ref, strict=True):
        np.testing.assert_array_equal(series.stage, r.stage)
        np.testing.assert_array_equal(series.v_tip_valid, r.v_tip_valid)
        np.testing.assert_allclose(series.theta_t, r.theta_t, rtol=0, atol=1e-10)
        np.testing.assert_allclose(series.V_m, r.V_m, rtol=0, atol=1e-8)
        np.testing.assert_allclose(series.t, r.t, rtol=0, atol=0)


def test_cases_exercise_the_features(batch_and_reference):
    batch, ref = batch_and_reference
    assert np.isnan(batch.switch_time_s).sum() < len(ref)  # some switch
    assert 3 in ref[0].stage and 3 not in ref[5].stage  # stage 2 on / off
    assert batch.series[4].theta_m.shape == ref[4].theta_m.shape  # padded two-mode plant


@pytest.mark.parametrize("backend", ["processes"])
def test_backends_agree_bit_for_bit(backend):
    plants, _, _ = _cases()
    args = (plants * 3, paper_controller(), 0.5, 2.0)
    serial = simulate_batch(*args, n_workers=1)
    other = simulate_batch(*args, n_workers=2, backend=backend, chunk_size=4)
    threads = simulate_batch(*args, n_workers=2, backend="threads", chunk_size=4)
    for name in METRIC_NAMES:
        np.testing.assert_array_equal(getattr(serial, name), getattr(other, name))
        np.testing.assert_array_equal(getattr(serial, name), getattr(threads, name))


def test_progress_counts_every_case_and_broadcasting():
    plants, _, _ = _cases()
    seen = []
    result = simulate_batch(plants, paper_controller(), 0.5, 0.5, progress=seen.append, chunk_size=2)
    assert sum(seen) == len(plants) and result.n_cases == len(plants)
    one = simulate_batch(plants[0], paper_controller(), [0.5, 0.2, [(0.0, 0.1), (0.2, 0.3)]], 0.5)
    assert one.n_cases == 3
    assert set(result.as_columns()) == set(METRIC_NAMES)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"plants": [paper_platform()] * 2, "references": [0.1, 0.2, 0.3]}, "one entry or one per case \\(3\\)"),
        ({"plants": ["not a plant"]}, "plants\\[0\\]"),
        ({"references": [[(-1.0, 0.5)], 0.2]}, "references\\[0\\]"),
        ({"backend": "gpu"}, "backend"),
        ({"duration_s": 0.0}, "duration_s"),
        ({"n_workers": 0}, "n_workers"),
    ],
)
def test_bad_batches_raise_value_errors_naming_the_field(kwargs, match):
    args = {"plants": paper_platform(), "controllers": paper_controller(), "references": 0.5, "duration_s": 0.5}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        simulate_batch(
            args.pop("plants"), args.pop("controllers"), args.pop("references"), args.pop("duration_s"), **args
        )
