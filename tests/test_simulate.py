"""The sampled-data loop against the continuous-time linear prediction, and the paper's step."""

from dataclasses import replace

import control as ct
import numpy as np
import pytest

from flexlink import TwoStageController, paper_controller_parameters, paper_platform, simulate
from flexlink.control.supervisor import Stage
from flexlink.sim.metrics import run_metrics


def continuous_stage1(plant, params) -> ct.StateSpace:
    """Independent continuous loop: rig matrices + eqs. (12), (15), (17) assembled with ct.feedback."""
    a, b = plant.matrices(locked=False)
    c, _ = plant.output_matrices()
    rig = ct.ss(a, b[:, :1], c[:2], np.zeros((2, 1)))  # V_m -> [theta_m, gamma_coup]
    s = params.servo
    c1 = ct.tf([s.a2, s.a1, s.a0], [1, s.g, 0])
    c2 = ct.tf([s.b1, s.b0], [1, s.g])
    cc = ct.tf([params.outer.Kc, params.outer.Kc * params.outer.lam], [1, 0])
    # V_m = C1 (r - C gamma - theta) - C2 theta + gamma / nKm  =  C1 r - K [theta; gamma]
    k1, k2 = ct.ss(c1 + c2), ct.ss(c1 * cc - params.decoupling_V_per_N_m)
    n1, n2 = k1.nstates, k2.nstates
    a_k = np.block([[k1.A, np.zeros((n1, n2))], [np.zeros((n2, n1)), k2.A]])
    b_k = np.block([[k1.B, np.zeros((n1, 1))], [np.zeros((n2, 1)), k2.B]])
    k_fb = ct.ss(a_k, b_k, np.hstack([k1.C, k2.C]), np.hstack([k1.D, k2.D]))
    loop = ct.feedback(rig, k_fb, sign=-1)
    return ct.series(ct.ss(c1), loop)


@pytest.fixture(scope="module")
def frictionless():
    plant = paper_platform(coulomb_friction_N_m=0.0)
    params = paper_controller_parameters(plant.motor)
    no_switch = replace(params, switching=replace(params.switching, rule="paper", mu=1e-12))
    return plant, params, simulate(plant, TwoStageController(no_switch), 0.5, 3.0)


def test_step_reaches_the_setpoint_by_3s(frictionless):
    _, _, res = frictionless
    assert abs(res.at("theta_m", 3.0) - 0.5) < 1e-3


def test_discrete_loop_follows_the_continuous_prediction(frictionless):
    plant, params, res = frictionless
    cl = continuous_stage1(plant, params)
    resp = ct.forced_response(cl, res.t, 0.5 * np.ones_like(res.t))
    theta_c = resp.outputs[0]
    assert theta_c[-1] == pytest.approx(0.5, abs=2e-3)
    assert np.max(np.abs(res.theta_m - theta_c)) < 0.01 * 0.5


def test_zero_friction_is_exactly_linear():
    """Without friction the hybrid plant is one ZOH step per sample: superposition holds exactly."""
    plant = paper_platform(coulomb_friction_N_m=0.0)
    params = paper_controller_parameters(plant.motor)
    params = replace(params, switching=replace(params.switching, rule="paper", mu=1e-12))
    r1 = simulate(plant, TwoStageController(params), 0.2, 1.0)
    r2 = simulate(plant, TwoStageController(params), 0.4, 1.0)
    np.testing.assert_allclose(2 * r1.theta_m, r2.theta_m, rtol=1e-12, atol=1e-15)


def test_default_switch_after_settling_and_stage2_is_10x_better():
    plant = paper_platform()
    params = paper_controller_parameters(plant.motor)
    on = simulate(plant, TwoStageController(params), 0.5, 7.0)
    off = simulate(plant, TwoStageController(params, stage2_enabled=False), 0.5, 7.0)
    t_sw = on.switch_time_s
    assert 2.0 < t_sw < 5.0
    assert abs(on.at("theta_m", t_sw) - 0.5) < 2e-3
    assert off.switch_time_s == t_sw
    peak_on = np.max(np.abs(on.window("v_tip", t_sw + 1.5, t_sw + 2.0)))
    peak_off = np.max(np.abs(off.window("v_tip", t_sw + 1.5, t_sw + 2.0)))
    assert peak_off > 10 * peak_on
    assert np.max(np.abs(on.V_p)) <= plant.V_p_max


def test_sequence_of_setpoints():
    plant = paper_platform()
    res = simulate(plant, TwoStageController(paper_controller_parameters()), [(0.0, 0.5), (8.0, 0.2)], 15.0)
    assert res.switch_times_s.size == 2
    assert 8.0 < res.switch_times_s[1] < 13.0
    assert abs(res.at("theta_m", 7.9) - 0.5) < 2e-3
    assert abs(res.theta_m[-1] - 0.2) < 2e-3
    stages = res.stage[(res.t > 8.0) & (res.t < 8.5)]
    assert np.all(stages == Stage.STAGE1)
    m = run_metrics(res, move_start_s=8.0)
    assert m.final_error_rad == pytest.approx(res.theta_t[-1] - 0.2)
    assert m.settling_time_s < 7.0


def test_stick_slip_keeps_zero_steady_error():
    plant = paper_platform(coulomb_friction_N_m=0.1)
    res = simulate(plant, TwoStageController(paper_controller_parameters(plant.motor)), 0.5, 6.0)
    assert abs(res.theta_m[-1] - 0.5) < 2e-3
    # the motor sticks at times: exactly zero velocity over whole samples while not braked
    dtheta = np.diff(res.theta_m)
    assert np.any((dtheta == 0.0) & ~res.brake[:-1])


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"duration_s": -1.0}, "duration_s"),
        ({"reference": "half"}, "reference"),
        ({"reference": [(float("nan"), 0.1)]}, "set-point"),
        ({"x0": np.zeros(3)}, "x0"),
        ({"command_delay_samples": -1}, "command_delay_samples"),
    ],
)
def test_bad_simulation_input(kwargs, match):
    plant = paper_platform()
    args = {"reference": 0.5, "duration_s": 1.0} | kwargs
    with pytest.raises(ValueError, match=match):
        simulate(plant, TwoStageController(paper_controller_parameters()), **args)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"coulomb_friction_N_m": -0.1}, "coulomb_friction_N_m"),
        ({"J0_kg_m2": 0.0}, "J0_kg_m2"),
        ({"V_p_max": float("nan")}, "V_p_max"),
        ({"length_m": -1.0}, "length_m"),
    ],
)
def test_bad_platform_parameters_name_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        paper_platform(**kwargs)
