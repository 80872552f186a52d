"""The safety supervisor, check by check (issue 6, part 3), without the plant where possible.

Expectations come from the definitions in docs/faults.md: freshness as ``now - t`` against
the limit, windows as plain rolling counts, the latch and its rising-edge reset, and the
bare controller's own output when nothing is wrong.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from flexlink.control.controller import Command, Measurement, TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.control.safety import (
    POLICY,
    FaultCode,
    Reaction,
    RigReading,
    SafetyConfig,
    SafetySupervisor,
    limit_command,
    sensor_code,
)
from flexlink.control.supervisor import Stage
from flexlink.model.platform import paper_platform
from flexlink.sim.simulator import simulate

TS = 1e-3


def supervisor(rule="guarded", config=None, **switching):
    params = paper_controller_parameters()
    params = replace(params, switching=replace(params.switching, rule=rule, **switching))
    return SafetySupervisor(TwoStageController(params), config)


def at_rest(k, **flags):
    return RigReading.at(k * TS, 0.0, 0.0, 0.0, True, **flags)


@pytest.fixture(scope="module")
def move():
    """A closed-loop 0.5 rad move of the bare controller: its readings and commands."""
    res = simulate(paper_platform(), TwoStageController(paper_controller_parameters()), 0.5, 6.0)
    readings = [
        RigReading.at(k * TS, res.theta_m[k], res.gamma_coup[k], res.v_tip[k], bool(res.v_tip_valid[k]))
        for k in range(res.t.size)
    ]
    return res, readings


def test_transparent_without_faults(move):
    res, readings = move
    safety = supervisor()
    safety.set_reference(0.5)
    out = [safety.step(r, k * TS) for k, r in enumerate(readings)]
    assert np.array_equal([o.command.V_m for o in out], res.V_m)
    assert np.array_equal([o.command.V_p for o in out], res.V_p)
    assert np.array_equal([o.command.stage for o in out], res.stage)
    assert all(o.reaction == Reaction.NONE for o in out)
    assert {Stage.STAGE1, Stage.BRAKE, Stage.STAGE2, Stage.DONE} <= set(res.stage.tolist())


def test_limit_command_is_finite_and_clipped():
    rng = np.random.default_rng(0)
    specials = [math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, -0.0]
    values = specials + list(rng.normal(0, 50, 200)) + list(rng.normal(0, 500, 200))
    for V_m, V_p in zip(values, reversed(values)):
        c = limit_command(Command(V_m, V_p, 1, Stage.STAGE1), 10.0, 100.0)
        want_m = 0.0 if not np.isfinite(V_m) else float(np.clip(V_m, -10, 10))
        want_p = 0.0 if not np.isfinite(V_p) else float(np.clip(V_p, -100, 100))
        assert (c.V_m, c.V_p, c.brake) == (want_m, want_p, True)


def test_sensor_code_freshness_range_and_flags():
    limit = 0.0055
    assert sensor_code(0.1, 1.0, True, 1.0 + 0.005, 10.0, limit, 1e-3) == 0
    assert sensor_code(0.1, 1.0, True, 1.0 + 0.006, 10.0, limit, 1e-3) == 2  # too old
    assert sensor_code(0.1, 1.0, True, 1.0 - 0.002, 10.0, limit, 1e-3) == 2  # from the future
    assert sensor_code(0.1, math.nan, True, 1.0, 10.0, limit, 1e-3) == 2  # no timestamp
    assert sensor_code(0.1, 1.0, True, math.nan, 10.0, limit, 1e-3) == 2
    assert sensor_code(math.nan, 1.0, True, 1.0, 10.0, limit, 1e-3) == 1
    assert sensor_code(math.inf, 1.0, True, 1.0, 10.0, limit, 1e-3) == 1
    assert sensor_code(10.5, 1.0, True, 1.0, 10.0, limit, 1e-3) == 1
    assert sensor_code(0.1, 1.0, False, 1.0, 10.0, limit, 1e-3) == 1


def test_estop_latches_and_only_a_rising_edge_of_reset_rearms():
    safety = supervisor()
    k = 0

    def step(**flags):
        nonlocal k
        out = safety.step(at_rest(k, **flags), k * TS)
        k += 1
        return out

    safety.set_reference(0.2)
    assert step().command.stage == Stage.STAGE1
    out = step(estop=True, reset=True)  # reset already held high when the fault comes
    assert (out.fault, out.reaction, out.command) == (
        FaultCode.ESTOP,
        Reaction.FAULT,
        Command(0.0, 0.0, True, Stage.FAULT),
    )
    assert step(reset=True).reaction == Reaction.FAULT  # e-stop released, reset level still high: no re-arm
    assert step(reset=True).fault == FaultCode.ESTOP  # the latched code is reported
    assert step().reaction == Reaction.FAULT
    assert step(estop=True, reset=True).reaction == Reaction.FAULT  # an edge while the e-stop is pressed
    assert step(reset=True).reaction == Reaction.FAULT  # ... is used up: still latched
    step()
    safety.set_reference(0.3)  # given while latched: discarded by the re-arm
    out = step(reset=True)
    assert out.command == Command(0.0, 0.0, True, Stage.IDLE) and not safety.latched
    assert step().command.stage == Stage.IDLE
    safety.set_reference(0.3)
    assert step().command.stage == Stage.STAGE1


def test_trip_latches_from_outside():
    safety = supervisor()
    safety.set_reference(0.2)
    safety.step(at_rest(0), 0.0)
    safety.trip()
    out = safety.step(at_rest(1), TS)
    assert (out.fault, out.command.stage) == (FaultCode.EXTERNAL, Stage.FAULT)


def test_hold_on_a_bad_encoder_in_stage1_then_safe_stop():
    cfg = SafetyConfig()
    safety = supervisor(config=cfg)
    safety.set_reference(0.5)
    out = [safety.step(RigReading.at(k * TS, 0.001 * k, 0.0), k * TS) for k in range(10)]
    assert all(o.reaction == Reaction.NONE for o in out)
    n_hold = round(cfg.hold_max_s / TS)
    held = []
    for k in range(10, 10 + n_hold + 2):
        held.append(safety.step(RigReading.at(k * TS, math.nan, 0.0), k * TS))
    assert all(o.reaction == Reaction.HOLD and o.fault == FaultCode.THETA_M_INVALID for o in held[:n_hold])
    assert all(o.controller_command is not None for o in held[:n_hold])  # stepped on the last usable angle
    assert held[n_hold].reaction == Reaction.SAFE_STOP
    assert held[n_hold].command == Command(0.0, 0.0, True, Stage.IDLE) and safety.controller.stage == Stage.IDLE
    assert held[n_hold + 1].reaction == Reaction.TOLERATE  # at rest the encoder is not used


def test_a_move_does_not_start_on_a_stale_encoder():
    safety = supervisor()
    safety.step(RigReading.at(0.0, 0.0, 0.0), 0.0)
    safety.set_reference(0.5)
    out = safety.step(RigReading.at(0.0, 0.0, 0.0)._replace(gamma_coup_t_s=0.01), 0.01)  # encoder 10 ms old
    assert out.fault == FaultCode.THETA_M_STALE and out.reaction == Reaction.HOLD
    assert out.controller_command is None and out.command.stage == Stage.IDLE
    out = safety.step(RigReading.at(0.011, 0.0, 0.0), 0.011)
    assert out.command.stage == Stage.STAGE1  # the set-point waited


def test_worst_reaction_wins_and_lowest_code_on_ties():
    safety = supervisor()
    safety.set_reference(0.5)
    r = RigReading.at(0.0, math.nan, math.nan, estop=True, packet_lost=True, overrun=True)
    out = safety.step(r, 0.0)
    assert out.fault == FaultCode.ESTOP and out.reaction == Reaction.FAULT
    for code in (FaultCode.ESTOP, FaultCode.THETA_M_INVALID, FaultCode.GAMMA_COUP_INVALID, FaultCode.PACKET_LOST):
        assert out.active >> code & 1
    safety = supervisor()
    safety.set_reference(0.5)
    out = safety.step(RigReading.at(0.0, math.nan, math.nan), 0.0)
    assert out.fault == FaultCode.THETA_M_INVALID  # both hold in stage 1: the lower code is reported
    assert [r for r in Reaction] == sorted(Reaction) and Reaction.HOLD < Reaction.SAFE_STOP < Reaction.FAULT


def test_lost_packets_are_counted_over_a_window():
    cfg = SafetyConfig(lost_window_s=0.05, max_lost=3)
    rng = np.random.default_rng(1)
    lost = rng.random(600) < 0.06
    safety = supervisor(config=cfg)
    faulted_at = None
    for k, event in enumerate(lost):
        out = safety.step(at_rest(k, packet_lost=bool(event)), k * TS)
        if out.reaction == Reaction.FAULT:
            faulted_at = k
            break
    counts = np.convolve(lost.astype(int), np.ones(50, int))[: lost.size]
    expected = int(np.flatnonzero(counts > 3)[0]) if (counts > 3).any() else None
    assert expected is not None and faulted_at == expected
    assert out.fault == FaultCode.PACKETS_LOST


def test_overruns_are_counted_over_a_window():
    cfg = SafetyConfig(overrun_window_s=0.1, max_overruns=2)
    safety = supervisor(config=cfg)
    events = {5, 60, 106}  # at most 2 in any 100 samples: 5 has left the window when 106 comes
    for k in range(200):
        assert safety.step(at_rest(k, overrun=k in events), k * TS).reaction <= Reaction.TOLERATE
    out = safety.step(at_rest(200, overrun=True), 200 * TS)  # window 101..200: 106, 200
    assert out.reaction <= Reaction.TOLERATE
    out = safety.step(at_rest(201, overrun=True), 201 * TS)  # 106, 200, 201: three in 100 samples
    assert out.fault == FaultCode.OVERRUNS and out.reaction == Reaction.FAULT


def test_stage2_switch_refused_with_a_stale_vibrometer_paper_rule(move):
    res, readings = move
    paper = supervisor(rule="paper")
    paper.set_reference(0.5)
    bare = TwoStageController(paper.controller.params)
    bare.set_reference(0.5)
    switched_bare = switched_safe = None
    for k, r in enumerate(readings[:3000]):
        c = bare.step(Measurement(r.theta_m, r.gamma_coup, r.v_tip, r.v_tip_valid))
        if c.stage == Stage.BRAKE and switched_bare is None:
            switched_bare = k
        stale = r._replace(v_tip_valid=True, v_tip_t_s=r.v_tip_t_s - 0.01)  # flagged valid, 10 ms old
        o = paper.step(stale, k * TS)
        if o.command.stage == Stage.BRAKE:
            switched_safe = k
    assert switched_bare is not None and switched_bare < 1500  # the paper rule fires early (docs/paper-notes.md)
    assert switched_safe is None


def test_saturation_beyond_its_time_limit_faults():
    cfg = SafetyConfig(saturation_s=0.03, stall_s=1.0)
    safety = supervisor(config=cfg)
    safety.set_reference(8.0)  # a2 * 8 rad > V_m_max: the first samples saturate
    out = []
    for k in range(40):
        out.append(safety.step(RigReading.at(k * TS, 0.0, 0.0), k * TS))
    raw = [o.controller_command for o in out]
    at_clip = [c is not None and abs(c.V_m) >= 10.0 for c in raw]
    first = next(i for i in range(len(at_clip)) if all(at_clip[i - 29 : i + 1]) and i >= 29)
    assert out[first].fault == FaultCode.V_M_SATURATED and out[first].reaction == Reaction.FAULT
    assert all(o.reaction == Reaction.NONE for o in out[:first])


def test_motor_stall_faults():
    cfg = SafetyConfig(stall_s=0.02)
    safety = supervisor(config=cfg)
    safety.set_reference(0.5)
    out = [safety.step(RigReading.at(k * TS, 0.0, 0.0), k * TS) for k in range(30)]
    assert out[19].fault == FaultCode.MOTOR_STALL and out[18].reaction == Reaction.NONE
    assert abs(out[18].controller_command.V_m) >= cfg.stall_V


def test_out_of_envelope_faults():
    safety = supervisor()
    safety.set_reference(0.5)
    out = [safety.step(RigReading.at(k * TS, theta, 0.0), k * TS) for k, theta in enumerate([0.0, 0.3, 0.6, 0.61])]
    assert [o.reaction for o in out[:3]] == [Reaction.NONE] * 3  # 0.6 = 0.5 + margin is inside
    assert out[3].fault == FaultCode.OUT_OF_ENVELOPE


def test_a_non_finite_controller_command_faults_and_never_reaches_an_actuator(monkeypatch):
    safety = supervisor()
    safety.set_reference(0.5)
    monkeypatch.setattr(
        safety.controller, "step", lambda m, allow_switch=True: Command(math.nan, math.inf, False, Stage.STAGE1)
    )
    out = safety.step(RigReading.at(0.0, 0.0, 0.0), 0.0)
    assert out.fault == FaultCode.COMMAND_NON_FINITE and out.command == Command(0.0, 0.0, True, Stage.FAULT)


def test_policy_covers_every_code_and_stage():
    assert set(POLICY) == set(FaultCode) - {FaultCode.NONE}
    assert all(len(row) == 5 for row in POLICY.values())
    for code in (FaultCode.ESTOP, FaultCode.PACKETS_LOST, FaultCode.OVERRUNS, FaultCode.OUT_OF_ENVELOPE):
        assert set(POLICY[code]) == {Reaction.FAULT}


@pytest.mark.parametrize(
    "field, value", [("max_lost", -1), ("hold_max_s", 0.0), ("saturation_s", math.nan), ("max_overruns", 2.5)]
)
def test_config_errors_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"safety.{field}"):
        SafetyConfig(**{field: value})


def test_skipped_deadlines_advance_stage1_on_the_last_readings():
    """advance_missed(n) steps the controller n times on the last good readings, sending nothing."""
    params = paper_controller_parameters()
    safety = SafetySupervisor(TwoStageController(params))
    bare = TwoStageController(params)
    safety.set_reference(0.5)
    bare.set_reference(0.5)
    readings = [(0.001 * k, 0.05 * np.sin(k / 7)) for k in range(30)]
    for k, (th, ga) in enumerate(readings):
        out = safety.step(RigReading.at(k * 1e-3, th, ga), k * 1e-3)
        ref = bare.step(Measurement(th, ga, 0.0, False), allow_switch=False)
        assert out.command.V_m == ref.V_m
    safety.advance_missed(3)
    for _ in range(3):
        bare.step(Measurement(readings[-1][0], readings[-1][1], 0.0, False), allow_switch=False)
    assert safety.controller.snapshot().stage1 == bare.snapshot().stage1
    # outside stage 1 nothing is advanced
    safety.trip()
    before = safety.controller.snapshot().stage1
    safety.advance_missed(5)
    assert safety.controller.snapshot().stage1 == before
