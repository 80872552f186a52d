"""Tip settling metric on constructed signals with known answers."""

import math

import numpy as np

from flexlink.sim.settling import settling_times_s, tip_settling_time_s

TS = 1e-3


def _t(n):
    return np.arange(n) * TS


def test_exponential_decay_settles_where_closed_form_says():
    t = _t(5001)
    e0, tau = 0.02, 0.4
    theta = 0.5 + e0 * np.exp(-t / tau)
    v = np.zeros_like(t)
    expected = tau * math.log(e0 / 1e-3)  # first instant with e <= 1 mrad
    got = tip_settling_time_s(t, theta, v, 0.5)
    assert expected <= got <= expected + TS


def test_speed_band_keeps_a_tip_on_target_unsettled():
    t = _t(4001)
    theta = np.full_like(t, 0.5)  # on target all along
    v = np.where(t < 2.5, 1e-3 * np.cos(40 * t), 1e-4)  # swinging until 2.5 s
    assert math.isclose(tip_settling_time_s(t, theta, v, 0.5), 2.5, abs_tol=TS)


def test_re_entry_counts_only_the_last_entry():
    t = _t(3001)
    theta = np.full_like(t, 0.3)
    theta[(t > 0.5) & (t < 0.6)] = 0.31  # leaves the band once more
    v = np.zeros_like(t)
    got = tip_settling_time_s(t, theta, v, 0.3)
    assert math.isclose(got, 0.6, abs_tol=TS)


def test_outside_at_the_end_is_not_settled_and_start_is_respected():
    t = _t(1001)
    theta = np.full_like(t, 0.5)
    v = np.zeros_like(t)
    theta[-1] = 0.6
    assert math.isnan(tip_settling_time_s(t, theta, v, 0.5))
    theta[-1] = 0.5
    theta[t < 0.7] = 0.0  # a move that starts at 0.2 s and arrives at 0.7 s
    assert math.isclose(tip_settling_time_s(t, theta, v, 0.5, start_s=0.2), 0.5, abs_tol=TS)


def test_batch_rows_agree_with_the_single_run_metric():
    rng = np.random.default_rng(3)
    t = _t(2001)
    rows_theta, rows_v, expected = [], [], []
    for _ in range(6):
        k = int(rng.integers(0, 1900))
        theta = np.full_like(t, 0.5)
        theta[:k] += 0.01
        v = rng.uniform(-1e-4, 1e-4, t.size)
        rows_theta.append(theta)
        rows_v.append(v)
        expected.append(tip_settling_time_s(t, theta, v, 0.5))
        assert math.isclose(expected[-1], t[k], abs_tol=1e-12)
    got = settling_times_s(t, np.array(rows_theta), np.array(rows_v), np.full(6, 0.5))
    np.testing.assert_allclose(got, expected)
    rows_theta[0][-1] = 0.0
    assert math.isnan(settling_times_s(t, np.array(rows_theta), np.array(rows_v), np.full(6, 0.5))[0])
