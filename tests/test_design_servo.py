"""Servo design law (eq. 15): pole placement checked with python-control, eqs. (22)-(23) reproduced."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from flexlink.control.paper import PAPER_SERVO
from flexlink.design.servo import (
    FAST_POLE_TIMES_TS,
    SETTLING_BT,
    design_servo,
    dominant_pole_for_voltage,
    fit_servo_poles,
    servo_from_poles,
)
from flexlink.design.spec import DesignError

K, P = 39.26, 4.24
PAPER = {"a2": 2.06, "a1": 2801.7, "a0": 950000.0, "g": 1371.8, "b1": 12218.0, "b0": 210000.0}


def closed_loop(servo, gain=K, pole=P):
    """u = C1 (r - y) - C2 y around K/(s(s+p)), assembled from python-control blocks."""
    plant = ct.ss(ct.tf([gain], [1.0, pole, 0.0]), inputs="u", outputs="y")
    c1 = ct.ss(ct.tf([servo.a2, servo.a1, servo.a0], [1.0, servo.g, 0.0]), inputs="e", outputs="u1")
    c2 = ct.ss(ct.tf([servo.b1, servo.b0], [1.0, servo.g]), inputs="y", outputs="u2")
    err = ct.summing_junction(["r", "-y"], "e")
    u = ct.summing_junction(["u1", "-u2"], "u")
    return ct.interconnect([plant, c1, c2, err, u], inputs="r", outputs=["y", "u"])


def matched_relative_error(a, b):
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    cost = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(cost)
    return float(np.max(cost[r, c] / np.abs(b[c])))


@pytest.mark.parametrize(("a", "b"), [(679.0, 8.99), (300.0, 20.0), (50.0, 2.0)])
def test_design_law_places_the_four_poles_and_cancels_the_fast_pair(a, b):
    servo = servo_from_poles(K, P, a, b)
    cl = closed_loop(servo)
    # double poles split by ~sqrt(eps) in floating point: compare as sets
    assert matched_relative_error(np.linalg.eigvals(cl.A), [-a, -a, -b, -b]) < 1e-5
    w = np.array([0.1, 1.0, 3.0, 10.0, 100.0]) * b
    resp = cl.frequency_response(w).complex[0, 0]
    np.testing.assert_allclose(resp, b * b / (1j * w + b) ** 2, rtol=1e-6)


def test_paper_servo_is_the_design_law_within_2_percent():
    a, b, worst = fit_servo_poles(PAPER_SERVO, K, P)
    assert 670 < a < 690 and 8.9 < b < 9.1  # docs/paper-notes.md: a ~ 679, b ~ 8.99
    assert worst < 0.02
    for poles in ((a, b), (679.0, 8.99)):
        servo = servo_from_poles(K, P, *poles)
        for key, printed in PAPER.items():
            assert abs(getattr(servo, key) / printed - 1.0) < 0.02, key


def test_initial_voltage_and_settling_specs():
    b = dominant_pole_for_voltage(K, step_rad=0.5, initial_voltage_V=1.0)
    servo = servo_from_poles(K, P, 680.0, b)
    cl = closed_loop(servo)
    t = np.linspace(0.0, 2.0, 4001)
    res = ct.forced_response(cl, t, 0.5 * np.ones_like(t))
    u = res.outputs[1]
    assert u[0] == pytest.approx(1.0, rel=1e-9)  # V_c(0+) = a2 * step
    assert np.max(np.abs(u)) == pytest.approx(1.0, rel=1e-6)  # ... and it is the largest of the move
    y = res.outputs[0]
    t_s = SETTLING_BT / b
    inside = np.abs(y - 0.5) <= 0.02 * 0.5
    first_for_good = t[np.flatnonzero(~inside)[-1] + 1]
    assert first_for_good == pytest.approx(t_s, abs=2 * (t[1] - t[0]))
    assert (1 + SETTLING_BT) * math.exp(-SETTLING_BT) == pytest.approx(0.02)


def test_defaults_and_spec_variants():
    d = design_servo(K, P, 1e-3, V_m_max=10.0)
    assert d.fast_pole_rad_s == pytest.approx(FAST_POLE_TIMES_TS / 1e-3)
    assert d.parameters.a2 * 0.5 == pytest.approx(1.0)  # default kick: 10 % of V_m_max for 0.5 rad
    d = design_servo(K, P, 1e-3, V_m_max=10.0, settling_time_s=0.5)
    assert d.settling_time_s == pytest.approx(0.5)
    d = design_servo(K, P, 1e-3, V_m_max=10.0, step_rad=0.2, initial_voltage_V=2.0)
    assert d.parameters.a2 * 0.2 == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sample_time_s": 2e-3, "fast_pole_rad_s": 679.0}, "sample time too long for the servo's fast poles"),
        ({"sample_time_s": 1e-3, "fast_pole_rad_s": 15.0, "dominant_pole_rad_s": 9.0}, "not well above"),
        ({"sample_time_s": 1e-3, "dominant_pole_rad_s": 40.0}, "servo too fast for the drive"),
    ],
)
def test_refusals(kwargs, message):
    with pytest.raises(DesignError, match=message):
        design_servo(K, P, V_m_max=10.0, **kwargs)
