"""Each baseline's closed loop against an independent python-control computation."""

from dataclasses import replace

import control as ct
import numpy as np

import flexlink
from flexlink.analysis import loops
from flexlink.analysis.simultaneous import simultaneous_closed_loop
from flexlink.control.baselines import baseline_factories
from flexlink.control.baselines.hybrid import SimultaneousHybrid
from flexlink.control.baselines.lqg import LQGController, design_lqg
from flexlink.control.baselines.pd import PDParameters, RigidPD
from flexlink.control.baselines.shaping import ShapedServo, Shaper, design_shaper, link_modes
from flexlink.control.controller import Measurement, TwoStageController
from flexlink.control.paper import paper_controller_parameters

TS = 1e-3


def _ident():
    return flexlink.paper_identified_link()


def _rigid_motor_d(ident):
    return ct.c2d(ct.ss(ct.tf([ident.motor_gain], [1.0, ident.motor_pole, 0.0])), TS, "zoh")


def _loop_on(controller, sysd, ref, n):
    """The controller's step() against a python-control discrete plant (output theta_m)."""
    A, B, C = (np.asarray(m) for m in (sysd.A, sysd.B, sysd.C))
    x = np.zeros(A.shape[0])
    controller.set_reference(ref)
    out = np.zeros(n)
    for k in range(n):
        out[k] = (C @ x)[0]
        u = controller.step(Measurement(out[k], 0.0)).V_m
        x = A @ x + B[:, 0] * u
    return out


def test_rigid_pd_matches_python_control_closed_loop():
    ident = _ident()
    p = PDParameters.rigid(ident.motor_gain, ident.motor_pole, 10.0)
    G = _rigid_motor_d(ident)
    D = ct.c2d(ct.tf(*p.derivative_tf()), TS, "tustin")
    T = ct.feedback(G, p.kp_V_per_rad + D) * p.kp_V_per_rad
    n = 1500
    expected = ct.forced_response(T, np.arange(n) * TS, np.full(n, 0.01)).outputs
    got = _loop_on(RigidPD(p, TS), G, 0.01, n)
    np.testing.assert_allclose(got, np.ravel(expected), atol=1e-9)
    # the sampled loop's poles are those of the continuous loop mapped by exp(s Ts)
    Gc = ct.tf([ident.motor_gain], [1.0, ident.motor_pole, 0.0])
    pc = ct.poles(ct.feedback(Gc, p.kp_V_per_rad + ct.tf(*p.derivative_tf())))
    z = ct.poles(T)
    for s in pc:
        assert np.min(np.abs(z - np.exp(s * TS))) < 2e-3 * abs(np.exp(s * TS))
    # without the derivative filter the rigid design is the double pole (s + 10)^2
    assert np.allclose(
        np.roots([1.0, ident.motor_pole + ident.motor_gain * p.kd_V_s_per_rad, ident.motor_gain * p.kp_V_per_rad]),
        -10.0,
        atol=1e-6,
    )


def test_shaped_servo_matches_python_control_on_the_shaped_reference():
    ident = _ident()
    params = paper_controller_parameters()
    shaper = design_shaper(ident, "zvd", (1,))
    G = _rigid_motor_d(ident)
    c1 = ct.c2d(ct.tf(*params.servo.c1()), TS, "tustin")
    c2 = ct.c2d(ct.tf(*params.servo.c2()), TS, "tustin")
    T = ct.feedback(G, c1 + c2) * c1
    n = 2500
    t = np.arange(n) * TS
    r = np.zeros(n)
    for tj, aj in zip(shaper.times_s, shaper.amplitudes):
        r[t >= tj - 1e-9] += 0.01 * aj
    expected = np.ravel(ct.forced_response(T, t, r).outputs)
    ctrl = ShapedServo(params.servo, shaper, 0.0, TS)
    got = _loop_on(ctrl, G, 0.01, n)
    np.testing.assert_allclose(got, expected, atol=1e-9)


def test_zv_and_zvd_shapers_cancel_the_residual_vibration_of_their_mode():
    w, zeta = link_modes(_ident())[0]
    osc = ct.tf([w * w], [1.0, 2 * zeta * w, w * w])
    dt = 1e-4
    t = np.arange(0, 2.5, dt)
    unshaped = np.ravel(ct.forced_response(osc, t, np.ones_like(t)).outputs)
    for kind in ("zv", "zvd"):
        s = Shaper.for_mode(kind, w, zeta)
        u = sum(a * (t >= tj - dt / 2) for tj, a in zip(s.times_s, s.amplitudes))
        y = np.ravel(ct.forced_response(osc, t, u).outputs)
        tail = t > s.duration_s + 0.01
        assert np.max(np.abs(y[tail] - 1)) < 0.01 * np.max(np.abs(unshaped[tail] - 1))
    assert abs(sum(Shaper.for_mode("ei", w, zeta).amplitudes) - 1.0) < 1e-12


def _one_step_map(ctrl, A, B, C, D):
    """Transition matrix of [plant x, x_e, z, u_prev] for the linear loop (set-point 0, no clipping)."""
    n, m = A.shape[0], B.shape[1]
    size = 2 * n + 1 + m
    M = np.zeros((size, size))
    eps = 1e-6
    for j in range(size):
        s = np.zeros(size)
        s[j] = eps
        x, ctrl.x_e, ctrl.z, ctrl.u_prev = s[:n], s[n : 2 * n].copy(), s[2 * n], s[2 * n + 1 :].copy()
        y = C @ x + D @ ctrl.u_prev
        cmd = ctrl.step(Measurement(y[0], y[1]))
        u = np.array([cmd.V_m, cmd.V_p])[:m]
        x_next = A @ x + B @ u
        M[:, j] = np.concatenate([x_next, ctrl.x_e, [ctrl.z], ctrl.u_prev]) / eps
    return M


def test_lqg_closed_loop_poles_are_the_regulator_and_estimator_poles():
    plant = flexlink.paper_platform()
    sysd = ct.c2d(plant.linear_ss(), TS, "zoh")
    for use_pea in (False, True):
        design = design_lqg(plant, TS, use_pea)
        inputs = [0, 1] if use_pea else [0]
        A = np.asarray(sysd.A)
        B = np.asarray(sysd.B)[:, inputs]
        C = np.asarray(sysd.C)[0:2]
        D = np.asarray(sysd.D)[0:2, inputs]
        ctrl = LQGController(design)
        ctrl.set_reference(0.0)
        got = np.linalg.eigvals(_one_step_map(ctrl, A, B, C, D))
        # separation principle: regulator poles (dlqr), estimator poles (dlqe), and 0 for the held command
        expected = np.concatenate([design.regulator_poles, design.estimator_poles, np.zeros(len(inputs))])
        for z in expected:
            assert np.min(np.abs(got - z)) < 1e-5
        assert np.max(np.abs(design.regulator_poles)) < 1 and np.max(np.abs(design.estimator_poles)) < 1


def _linear_plant():
    p = flexlink.paper_platform(coulomb_friction_N_m=0.0)
    return replace(p, vibrometer_window_rad=10.0)  # the vibrometer sees the tip throughout


def test_simultaneous_hybrid_follows_the_linear_simultaneous_loop():
    plant = _linear_plant()
    params = paper_controller_parameters()
    r = flexlink.simulate(plant, SimultaneousHybrid(params), 0.01, 3.0)
    cl = simultaneous_closed_loop(plant, params)
    expected = ct.forced_response(cl, r.t, np.full(r.t.size, 0.01)).outputs[2]
    assert np.max(np.abs(r.theta_t - expected)) < 0.03 * 0.01


def test_stage1_only_follows_the_linear_stage1_loop_until_the_switch():
    plant = _linear_plant()
    params = paper_controller_parameters()
    r = flexlink.simulate(plant, TwoStageController(params, stage2_enabled=False), 0.01, 2.0)
    cl = loops.stage1_closed_loop_plant(plant, params)
    expected = ct.forced_response(cl, r.t, np.full(r.t.size, 0.01)).outputs[2]
    before = r.stage == flexlink.Stage.STAGE1
    assert before[:1500].all()
    assert np.max(np.abs(r.theta_t[before] - expected[before])) < 0.03 * 0.01


def test_every_baseline_runs_in_simulate_and_moves_toward_the_set_point():
    plant = flexlink.paper_platform()
    params = paper_controller_parameters()
    factories = baseline_factories(_ident(), plant, params, params)
    assert len(factories) == 9
    for name, make in factories.items():
        r = flexlink.simulate(plant, make(), 0.2, 2.0)
        assert abs(r.theta_t[-1] - 0.2) < 0.05, name
        assert np.max(np.abs(r.V_m)) <= params.V_m_max + 1e-12, name
        assert np.max(np.abs(r.V_p)) <= params.V_p_max + 1e-12, name
