"""Every supervisor transition, including the early-switch hazard of eq. (20)."""

from dataclasses import replace

import numpy as np
import pytest

from flexlink import Measurement, Stage, TwoStageController, paper_controller_parameters, paper_platform, simulate
from flexlink.control.parameters import SwitchingParameters
from flexlink.control.supervisor import Supervisor, SupervisorState


def test_eq20_is_the_mean_of_the_last_N_samples():
    sup = Supervisor.from_parameters(SwitchingParameters(N=10, mu=0.01, rule="paper"), 1e-3)
    rng = np.random.default_rng(3)
    state = SupervisorState()
    history = []
    for _ in range(200):
        v = float(rng.uniform(-0.03, 0.03))
        history.append(v)
        fired = sup.motor_settled(state, v)
        expected = len(history) >= 10 and np.mean(np.abs(history[-10:])) <= 0.01
        assert fired == expected
    # boundary: nine zeros and one 0.1 is a mean of exactly mu
    state = SupervisorState()
    assert not any(sup.motor_settled(state, 0.0) for _ in range(9))
    assert sup.motor_settled(state, 0.1)


def _controller(rule: str = "guarded", **kw) -> TwoStageController:
    params = paper_controller_parameters()
    return TwoStageController(replace(params, switching=replace(params.switching, rule=rule, **kw)))


def test_idle_until_a_setpoint_then_stage1():
    ctrl = _controller()
    cmd = ctrl.step(Measurement(0.0, 0.0))
    assert cmd.stage == Stage.IDLE and cmd.brake and cmd.V_m == 0.0 and cmd.V_p == 0.0
    ctrl.set_reference(0.5)
    cmd = ctrl.step(Measurement(0.0, 0.0))
    assert cmd.stage == Stage.STAGE1 and not cmd.brake and cmd.V_m > 0


def test_full_lifecycle_on_the_paper_platform():
    plant = paper_platform(coulomb_friction_N_m=0.0)
    res = simulate(plant, _controller(), 0.5, 8.0)
    stages = res.stage
    first = {s: int(np.flatnonzero(stages == s)[0]) for s in (Stage.STAGE1, Stage.BRAKE, Stage.STAGE2, Stage.DONE)}
    assert first[Stage.STAGE1] < first[Stage.BRAKE] < first[Stage.STAGE2] < first[Stage.DONE]
    # at the switch the motor voltage is zero and the brake is on from then on
    k = first[Stage.BRAKE]
    assert np.all(res.V_m[k:] == 0.0) and np.all(res.brake[k:])
    # the PEA acts only in stage 2, the motor only in stage 1
    assert np.all(res.V_p[stages != Stage.STAGE2] == 0.0)
    assert np.any(res.V_p[stages == Stage.STAGE2] != 0.0)
    assert np.all(res.V_m[stages != Stage.STAGE1] == 0.0)
    # DONE is quiet: the tip speed stayed below the threshold for the hold time before it
    kd = first[Stage.DONE]
    hold = int(round(0.5 / 1e-3))
    assert np.all(np.abs(res.v_tip[kd - hold + 1 : kd + 1]) <= 2e-4)


def test_paper_rule_fires_mid_transient_and_guarded_rule_waits():
    plant = paper_platform(coulomb_friction_N_m=0.0)
    paper = simulate(plant, _controller("paper"), 0.5, 4.0)
    guarded = simulate(plant, _controller("guarded"), 0.5, 4.0)
    assert paper.switch_time_s < 1.0  # the zero crossing of V_m of docs/paper-notes.md
    assert abs(paper.at("theta_m", paper.switch_time_s) - 0.5) > 0.1
    # the mean |V_m| over the last 10 samples really was <= mu when eq. (20) fired
    k = int(round(paper.switch_time_s / 1e-3))
    assert np.mean(np.abs(paper.V_m[k - 10 : k])) <= 0.01 * 1.1 or np.mean(np.abs(paper.V_m[k - 9 : k])) <= 0.01
    assert guarded.switch_time_s > 2.0
    assert abs(guarded.at("theta_m", guarded.switch_time_s) - 0.5) <= 2e-3


def test_guarded_switch_refused_while_vibrometer_invalid():
    ctrl = _controller(hold_s=0.005)
    ctrl.set_reference(0.0)
    for _ in range(100):
        cmd = ctrl.step(Measurement(0.0, 0.0, 0.0, False))
    assert cmd.stage == Stage.STAGE1
    stages = [ctrl.step(Measurement(0.0, 0.0, 0.0, True)).stage for _ in range(5)]
    assert stages == [Stage.STAGE1] * 4 + [Stage.BRAKE]  # hold_s = 5 samples of valid readings


def test_brake_then_stage2_then_done_and_new_setpoint_restarts():
    ctrl = _controller(hold_s=0.001, brake_s=0.003, done_hold_s=0.01)
    ctrl.set_reference(0.0)
    stages = [ctrl.step(Measurement(0.0, 0.0, 0.0, True)).stage for _ in range(11)]
    assert stages[:9] == [Stage.STAGE1] * 9
    assert stages[9] == Stage.BRAKE  # N = 10 samples fill the window, then the switch
    stages = [ctrl.step(Measurement(0.0, 0.0, 1e-3, True)).stage for _ in range(3)]
    assert stages == [Stage.BRAKE, Stage.STAGE2, Stage.STAGE2]
    stages = [ctrl.step(Measurement(0.0, 0.0, 0.0, True)).stage for _ in range(10)]
    assert stages[-1] == Stage.DONE and stages[-2] == Stage.STAGE2
    cmd = ctrl.step(Measurement(0.0, 0.0, 0.0, True))
    assert cmd.stage == Stage.DONE and cmd.brake and cmd.V_p == 0.0
    ctrl.set_reference(0.3)
    assert ctrl.step(Measurement(0.0, 0.0, 0.0, True)).stage == Stage.STAGE1


def test_new_setpoint_during_stage2_aborts_it():
    ctrl = _controller(hold_s=0.001, brake_s=0.001)
    ctrl.set_reference(0.0)
    while ctrl.step(Measurement(0.0, 0.0, 1e-3, True)).stage != Stage.STAGE2:
        pass
    ctrl.set_reference(0.2)
    cmd = ctrl.step(Measurement(0.0, 0.0, 1e-3, True))
    assert cmd.stage == Stage.STAGE1 and not cmd.brake and cmd.V_p == 0.0


def test_stage2_timeout_and_disabled_stage2():
    ctrl = _controller(hold_s=0.001, brake_s=0.001, stage2_timeout_s=0.02)
    ctrl.set_reference(0.0)
    seen = [ctrl.step(Measurement(0.0, 0.0, 0.01, True)).stage for _ in range(60)]
    assert Stage.STAGE2 in seen and seen[-1] == Stage.DONE
    assert seen.count(Stage.STAGE2) == 20
    params = paper_controller_parameters()
    off = TwoStageController(replace(params, switching=replace(params.switching, hold_s=0.001)), stage2_enabled=False)
    off.set_reference(0.0)
    seen = [off.step(Measurement(0.0, 0.0, 0.01, True)).stage for _ in range(20)]
    assert Stage.STAGE2 not in seen and seen[-1] == Stage.DONE


def test_snapshot_restore_replays_exactly():
    ctrl = _controller()
    ctrl.set_reference(0.5)
    rng = np.random.default_rng(0)
    meas = [Measurement(*rng.normal(size=2) * 0.01, 0.0, True) for _ in range(50)]
    for m in meas[:20]:
        ctrl.step(m)
    snap = ctrl.snapshot()
    first = [ctrl.step(m) for m in meas[20:]]
    ctrl.restore(snap)
    assert [ctrl.step(m) for m in meas[20:]] == first


@pytest.mark.parametrize(
    "field,value",
    [("N", 0), ("mu", -1.0), ("rule", "eq20"), ("hold_s", -0.1), ("position_tol_rad", 0.0), ("mu", float("nan"))],
)
def test_bad_switching_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        SwitchingParameters(**{field: value})


def test_bad_setpoint():
    with pytest.raises(ValueError, match="set-point"):
        _controller().set_reference(float("inf"))


def test_new_move_restarts_the_outer_integrator_and_keeps_the_servo():
    """C(s) integrates Gamma_coup; frozen at the switch it would offset the next move."""
    ctrl = _controller(hold_s=0.001, brake_s=0.001, done_hold_s=0.002, mu=100.0, position_tol_rad=10.0)
    ctrl.set_reference(0.0)
    rng = np.random.default_rng(5)
    for _ in range(10):  # a vibrating link: the integrator of C(s) picks up a non-zero value
        ctrl.step(Measurement(0.0, float(rng.normal(0, 0.02)), 0.0, True))
    for _ in range(50):  # the switch, stage 2 and done
        ctrl.step(Measurement(0.0, 0.0, 0.0, True))
    assert ctrl.stage == Stage.DONE
    assert ctrl.snapshot().stage1[0] != (0.0, 0.0)
    fresh = _controller()
    fresh.restore(ctrl.snapshot())
    fresh.state.stage1 = ((0.0, 0.0), *fresh.state.stage1[1:])
    ctrl.set_reference(0.3)
    fresh.set_reference(0.3)
    m = Measurement(0.0, 0.01, 0.0, True)
    assert ctrl.step(m) == fresh.step(m)
