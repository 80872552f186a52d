"""Exact inter-sample stepping: ZOH linear part, stick-slip and brake, against scipy."""

from dataclasses import replace

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexlink import paper_platform
from flexlink.sim.stepper import STUCK, HybridStepper

TS = 1e-3


def test_frictionless_step_is_the_zoh_discretisation():
    plant = paper_platform(coulomb_friction_N_m=0.0)
    stepper = HybridStepper(plant, TS)
    sysd = ct.c2d(plant.linear_ss(), TS, "zoh")
    rng = np.random.default_rng(0)
    x = rng.normal(size=plant.n_states) * 1e-2
    xd = x.copy()
    regime = STUCK
    for _ in range(300):
        u = rng.normal(size=2)
        x, regime = stepper.advance(x, regime, u[0], u[1], braked=False)
        xd = sysd.A @ xd + sysd.B @ u
    np.testing.assert_allclose(x, xd, rtol=1e-9, atol=1e-12)


def test_brake_holds_the_motor_and_the_link_rings_as_clamped():
    plant = paper_platform()
    stepper = HybridStepper(plant, TS)
    a, b = plant.matrices(locked=True)
    x = np.zeros(plant.n_states)
    x[0], x[1], x[2] = 0.3, 0.7, 1e-3  # even a moving motor is stopped by the brake
    regime = 1
    traj = []
    for k in range(200):
        x, regime = stepper.advance(x, regime, 5.0, 0.1 * np.sin(k / 10), braked=True)
        traj.append(x.copy())
        assert regime == STUCK
    traj = np.array(traj)
    assert np.all(traj[:, 0] == 0.3) and np.all(traj[:, 1] == 0.0)

    # link states: the clamped dynamics integrated independently
    def rhs(t, z):
        k = min(int(t / TS), 199)
        return a @ z + b[:, 1] * 0.1 * np.sin(k / 10)

    z0 = np.zeros(plant.n_states)
    z0[0], z0[2] = 0.3, 1e-3
    sol = solve_ivp(rhs, (0, 200 * TS), z0, t_eval=np.arange(1, 201) * TS, rtol=1e-11, atol=1e-14, max_step=TS / 4)
    np.testing.assert_allclose(traj[:, 2:], sol.y.T[:, 2:], atol=1e-9)


def _rigid_plant(friction: float, static: float | None = None):
    """The paper platform with its link decoupled from the motor (gamma = 0): a rigid motor."""
    plant = paper_platform(coulomb_friction_N_m=friction)
    link = replace(plant.link, gamma=np.zeros(plant.link.n_modes), coupling_N_m=np.zeros(plant.link.n_modes))
    motor = replace(plant.motor, static_friction_N_m=static)
    return replace(plant, link=link, motor=motor)


def test_motor_stuck_below_breakaway_moves_above():
    plant = _rigid_plant(friction=0.05, static=0.08)
    stepper = HybridStepper(plant, TS)
    nkm = plant.motor.nKm_N_m_per_V
    x = np.zeros(plant.n_states)
    regime = STUCK
    for _ in range(100):  # drive torque 0.07 N m < static 0.08 N m
        x, regime = stepper.advance(x, regime, 0.07 / nkm, 0.0, braked=False)
    assert regime == STUCK and x[0] == 0.0 and x[1] == 0.0
    x, regime = stepper.advance(x, regime, 0.09 / nkm, 0.0, braked=False)
    assert regime == 1 and x[1] > 0
    # slipping, the Coulomb level (0.05) applies: omega' = (0.09 - 0.05)/J0 - nu/J0 omega
    acc = (0.09 - 0.05) / plant.motor.J0_kg_m2
    nu = plant.motor.viscous_per_s
    assert x[1] == pytest.approx(acc / nu * (1 - np.exp(-nu * TS)), rel=1e-9)


def test_coulomb_stop_time_and_position_match_closed_form():
    fc = 0.05
    plant = _rigid_plant(friction=fc)
    stepper = HybridStepper(plant, TS)
    J0, nu = plant.motor.J0_kg_m2, plant.motor.viscous_per_s
    a = fc / J0
    omega0 = 0.5
    t_stop = np.log((omega0 + a / nu) / (a / nu)) / nu
    theta_stop = (omega0 + a / nu) / nu * (1 - np.exp(-nu * t_stop)) - a / nu * t_stop
    x = np.zeros(plant.n_states)
    x[1] = omega0
    regime = 1
    for _ in range(int(t_stop / TS) + 5):
        x, regime = stepper.advance(x, regime, 0.0, 0.0, braked=False)
    assert regime == STUCK and x[1] == 0.0
    assert x[0] == pytest.approx(theta_stop, abs=1e-9)


def test_stick_slip_with_the_link_matches_an_event_driven_integration():
    """Motor + 4 modes under a slowly varying voltage, against solve_ivp with events."""
    plant = paper_platform(coulomb_friction_N_m=0.3)
    stepper = HybridStepper(plant, TS)
    a_slip, b_slip = plant.matrices(locked=False)
    a_lock, b_lock = plant.matrices(locked=True)
    fc = plant.motor.coulomb_friction_N_m
    n_samples = 400
    volts = 0.12 * np.sin(np.arange(n_samples) * TS * 2 * np.pi * 3.0)

    x = np.zeros(plant.n_states)
    regime = STUCK
    ours = []
    for v in volts:
        x, regime = stepper.advance(x, regime, float(v), 0.0, braked=False)
        ours.append(x.copy())

    def torque(z, v):
        return plant.motor.nKm_N_m_per_V * v - plant.link.coupling_N_m @ z[2::2]

    z = np.zeros(plant.n_states)
    mode = STUCK
    ref = []
    for v in volts:
        t, t_end = 0.0, TS
        while t < t_end - 1e-15:
            if mode == STUCK and abs(torque(z, v)) > fc:
                mode = 1 if torque(z, v) > 0 else -1
            if mode == STUCK:
                f = lambda s, y: a_lock @ y + b_lock[:, 0] * v  # noqa: E731
                ev = lambda s, y: abs(torque(y, v)) - fc  # noqa: E731
                ev.direction = 1.0
            else:
                d = mode
                f = lambda s, y: a_slip @ y + b_slip[:, 0] * v + b_slip[:, 2] * d * fc  # noqa: E731
                ev = lambda s, y: y[1]  # noqa: E731
                ev.direction = -float(d)
            ev.terminal = True
            sol = solve_ivp(f, (t, t_end), z, events=ev, rtol=1e-12, atol=1e-15, method="DOP853")
            z = sol.y[:, -1].copy()
            t = sol.t[-1]
            if sol.status == 1:
                if mode == STUCK:
                    mode = 1 if torque(z, v) > 0 else -1
                else:
                    z[1] = 0.0
                    mode = STUCK if abs(torque(z, v)) <= fc else (1 if torque(z, v) > 0 else -1)
                if t_end - t < 1e-12:
                    break
        ref.append(z.copy())
    ours, ref = np.array(ours), np.array(ref)
    moved = np.ptp(ours[:, 0])
    assert moved > 1e-3  # the motor really slipped and stuck several times
    assert np.sum(np.diff((np.abs(ours[:, 1]) > 0).astype(int)) != 0) >= 2
    np.testing.assert_allclose(ours[:, 0], ref[:, 0], atol=1e-6 * moved)
    np.testing.assert_allclose(ours[:, 2:], ref[:, 2:], atol=1e-6 * np.max(np.abs(ref[:, 2:])))
