"""The shared ``--setpoints`` parser and the per-move metrics of ``flexlink simulate``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexlink.analysis.moves import format_move_table, move_metrics
from flexlink.config.setpoints import join_option_values, parse_setpoints
from flexlink.control.supervisor import Stage
from flexlink.sim.result import SimulationResult


def test_bare_angles_and_pairs():
    assert parse_setpoints("0.5") == [(0.0, 0.5)]
    assert parse_setpoints("-0.3") == [(0.0, -0.3)]
    assert parse_setpoints("0:0.5, 6:-0.2") == [(0.0, 0.5), (6.0, -0.2)]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("0:0.5,0:0.2", "time 0 s appears twice"),
        ("5:0.5,2:0.2", "time 2 s comes after 5 s"),
        ("0:1e9", r"outside \+/-3.14159 rad"),
        ("-1:0.5", "time -1 s is negative"),
        ("0:0.5,6", "'6' is not a time_s:angle_rad pair"),
        ("abc", "angle 'abc' is not a number"),
        ("nan", "must be finite"),
        ("", "empty"),
    ],
)
def test_refused_with_a_reason(text, message):
    with pytest.raises(ValueError, match=message) as info:
        parse_setpoints(text)
    assert str(info.value).startswith("--setpoints: ")


def test_range_message_says_where_the_range_comes_from():
    with pytest.raises(ValueError, match=r"-0.8 rad \(at 2 s\) is outside \+/-0.7 rad, the range of my link"):
        parse_setpoints("0:0.5,2:-0.8", theta_max_rad=0.7, range_source="the range of my link")


def test_negative_values_reach_argparse_as_values():
    assert join_option_values(["simulate", "--setpoints", "-1:0.5", "--out", "x"]) == [
        "simulate",
        "--setpoints=-1:0.5",
        "--out",
        "x",
    ]
    assert join_option_values(["run", "--setpoints", "-.5"]) == ["run", "--setpoints=-.5"]
    # an option after --setpoints is left alone (argparse then reports the missing value)
    assert join_option_values(["--setpoints", "--out"]) == ["--setpoints", "--out"]


def _constructed_run() -> SimulationResult:
    """Two moves built by hand: 0.5 rad settles at 1.0 s, then -0.2 rad never settles."""
    ts = 0.01
    t = np.arange(0, 6, ts)
    theta = np.where(t < 1.0, 0.5 * t, 0.5)
    second = t >= 3.0
    theta = np.where(second, -0.2 + 0.01 * np.cos(5 * t), theta)  # 10 mrad ripple to the end
    stage = np.full(t.size, int(Stage.STAGE1))
    stage[(t >= 0.8) & (t < 0.81)] = int(Stage.BRAKE)  # switch 0.8 s into move 1
    stage[(t >= 0.81) & (t < 3.0)] = int(Stage.STAGE2)
    zeros = np.zeros(t.size)
    V_m = np.where(second, 2.0, 1.0) * np.sin(t)
    return SimulationResult(
        t=t,
        theta_m=theta,
        theta_t=theta,
        gamma_coup=zeros,
        v_tip=zeros,
        v_tip_valid=np.ones(t.size, bool),
        V_m=V_m,
        V_p=zeros,
        brake=np.zeros(t.size, bool),
        stage=stage,
        reference=np.where(second, -0.2, 0.5),
        sample_time_s=ts,
    )


def test_move_metrics_per_move():
    moves = move_metrics(_constructed_run(), [(0.0, 0.5), (3.0, -0.2)])
    assert len(moves) == 2
    first, second = moves
    assert first.switch_time_s == pytest.approx(0.8)
    # |0.5 t - 0.5| <= 1e-3 from t = 0.998 s: the first sample inside is t = 1.00 s
    assert first.settling_time_s == pytest.approx(1.0)
    assert first.final_error_rad == pytest.approx(0.0, abs=1e-12)
    assert first.peak_V_m == pytest.approx(np.max(np.abs(np.sin(np.arange(0, 3, 0.01)))))
    assert math.isnan(second.switch_time_s) and math.isnan(second.settling_time_s)
    assert second.final_error_rad == pytest.approx(0.01 * math.cos(5 * 5.99))
    table = format_move_table(moves)
    assert table.count("\n") == 2  # header + one row per move
    row2 = table.splitlines()[2]
    assert "never settled" in row2 and "no switch" in row2
    assert "nan" not in table and "unbounded" not in table
    assert second.as_dict()["settling_time_s"] is None
