"""Open-loop plant: free-hub frequencies against exact beam theory and a finite-element model,
torque and voltage steps, prescribed hub motion and tip deflection (closed-form statics)."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy.linalg import eigh
from scipy.optimize import brentq

from flexlink.model.open_loop import (
    free_hub_frequencies,
    hub_locked_frequencies,
    hub_motion_ss,
    open_loop_ss,
)
from flexlink.model.physical import PhysicalParameters, physical_modes, physical_platform

# a 1 m aluminium strip, 30 mm x 1 mm: rho = 2700 * 3e-5 kg/m, EI = 70e9 * 0.03 * 1e-9 / 12 N m^2
RHO, EI, L = 0.081, 0.175, 1.0
I_BEAM = RHO * L**3 / 3


def _free_hub_determinant(b: float, j0: float, mu: float, jt: float) -> float:
    """Pinned hub of inertia ``j0 rho L^3`` with a free beam end carrying ``mu rho L``, ``jt rho L^3``.

    Absolute deflection ``y = A cos bx + B sin bx + C cosh bx + D sinh bx`` (``rho = EI = L = 1``,
    ``w^2 = b^4``): ``y(0) = 0``, ``EI y''(0) = -J0 w^2 y'(0)``, ``EI y''(L) = J_tip w^2 y'(L)``,
    ``EI y'''(L) = -m w^2 y(L)``; scaled so that it stays bounded.
    """
    w2 = b**4
    c, s, ch, sh = math.cos(b), math.sin(b), math.cosh(b), math.sinh(b)
    m = np.array(
        [
            [1.0, 0.0, 1.0, 0.0],
            [-b * b, j0 * w2 * b, b * b, j0 * w2 * b],
            [
                -b * b * c + jt * w2 * b * s,
                -b * b * s - jt * w2 * b * c,
                b * b * ch - jt * w2 * b * sh,
                b * b * sh - jt * w2 * b * ch,
            ],
            [b**3 * s + mu * w2 * c, -(b**3) * c + mu * w2 * s, b**3 * sh + mu * w2 * ch, b**3 * ch + mu * w2 * sh],
        ]
    )
    m[:, 2:] /= ch
    return float(np.linalg.det(m)) / ((1 + j0 * b**3) * (1 + mu * b + jt * b**3 + mu * jt * b**4))


def exact_free_hub(J0: float, m: float, J_tip: float, n: int) -> np.ndarray:
    """First ``n`` nonzero free-hub frequencies [rad/s] from the closed-form frequency equation."""
    j0, mu, jt = J0 / (RHO * L**3), m / (RHO * L), J_tip / (RHO * L**3)
    grid = np.arange(0.05, 30.0, 0.005)
    f = np.array([_free_hub_determinant(b, j0, mu, jt) for b in grid])
    roots = [
        brentq(_free_hub_determinant, grid[k], grid[k + 1], args=(j0, mu, jt), xtol=1e-14)
        for k in np.nonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0][:n]
    ]
    return np.array(roots) ** 2 * math.sqrt(EI / (RHO * L**4))


def fe_free_hub(J0: float, m: float, J_tip: float, n: int, elements: int = 200) -> np.ndarray:
    """First ``n`` nonzero free-hub frequencies [rad/s] of a Hermite-cubic finite-element beam on a pinned hub."""
    h = L / elements
    dof = 2 * (elements + 1)
    k = np.zeros((dof, dof))
    mm = np.zeros((dof, dof))
    ke = (
        EI
        / h**3
        * np.array(
            [
                [12, 6 * h, -12, 6 * h],
                [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                [-12, -6 * h, 12, -6 * h],
                [6 * h, 2 * h * h, -6 * h, 4 * h * h],
            ]
        )
    )
    me = (
        RHO
        * h
        / 420
        * np.array(
            [
                [156, 22 * h, 54, -13 * h],
                [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                [54, 13 * h, 156, -22 * h],
                [-13 * h, -3 * h * h, -22 * h, 4 * h * h],
            ]
        )
    )
    for e in range(elements):
        sl = slice(2 * e, 2 * e + 4)
        k[sl, sl] += ke
        mm[sl, sl] += me
    mm[1, 1] += J0
    mm[-2, -2] += m
    mm[-1, -1] += J_tip
    keep = np.arange(1, dof)  # the hub's translation is pinned
    lam = eigh(k[np.ix_(keep, keep)], mm[np.ix_(keep, keep)], eigvals_only=True, subset_by_index=[0, n])
    return np.sqrt(lam[1:])  # lam[0] is the rigid rotation


def _beam(J0: float, m: float = 0.0, J_tip: float = 0.0, n_modes: int = 4) -> PhysicalParameters:
    """Beam-only parameters: no motor drive, no PEA."""
    return PhysicalParameters(
        rho_kg_per_m=RHO, EI_N_m2=EI, length_m=L, tip_mass_kg=m, tip_inertia_kg_m2=J_tip, J0_kg_m2=J0, n_modes=n_modes
    )


def _driven(J0: float, m: float = 0.0, **kw: object) -> PhysicalParameters:
    base = {"nKm_N_m_per_V": 0.05, "nu_N_m_s_per_rad": 0.0, "pea_x2_m": 0.1, "pea_moment_N_m_per_V": 1e-3}
    return _beam(J0, m).replace(**(base | kw))


def test_reference_models_agree():
    # the closed-form frequency equation and the finite-element model are independent
    for J0, m, jt in ((1e-3, 0.0, 0.0), (0.1, 0.05, 1e-5)):
        np.testing.assert_allclose(fe_free_hub(J0, m, jt, 4), exact_free_hub(J0, m, jt, 4), rtol=2e-6)


@pytest.mark.parametrize("m", [0.0, 0.05])
@pytest.mark.parametrize("J0", np.geomspace(1e-3, 10 * I_BEAM, 5).tolist())
def test_free_hub_frequencies_with_residual_inertia(J0, m):
    exact = exact_free_hub(J0, m, 0.0, 4)
    model = free_hub_frequencies(_beam(J0, m))
    # four modes with the static correction: within 1.5e-4 (without it the first mode is 0.3 % off at J0 = 1e-3)
    np.testing.assert_allclose(model, exact, rtol=1.5e-4)
    # more modes converge further
    np.testing.assert_allclose(free_hub_frequencies(_beam(J0, m, n_modes=8))[:4], exact, rtol=2e-5)


def test_truncated_hub_inertia_is_the_beams():
    p = _beam(1e-3, 0.05, 2e-5)
    pm = physical_modes(p)
    inertia = RHO * L**3 / 3 + 0.05 * L**2 + 2e-5
    assert pm.residual_inertia_kg_m2 > 0.01 * p.J0_kg_m2  # 4 modes miss a noticeable part
    assert math.isclose(pm.residual_inertia_kg_m2 + float(np.sum(pm.modes.gamma**2)), inertia, rel_tol=1e-12)
    plant = physical_platform(_driven(1e-3, 0.05, tip_inertia_kg_m2=2e-5))
    assert math.isclose(plant.motor.J0_kg_m2 + float(np.sum(plant.link.gamma**2)), 1e-3 + inertia, rel_tol=1e-12)


def test_hub_locked_frequencies_are_the_cantilever_ones():
    # clamped-free Euler-Bernoulli beam: beta L = 1.8751041, 4.6940911, 7.8547574, 10.9955407
    bl = np.array([1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349])
    np.testing.assert_allclose(hub_locked_frequencies(_beam(1e-3)), bl**2 * math.sqrt(EI / RHO), rtol=1e-8)
    # a tap test on a free hub rings higher than the hub-locked values
    assert np.all(free_hub_frequencies(_beam(1e-3)) > hub_locked_frequencies(_beam(1e-3)))


def test_torque_step_conserves_angular_momentum():
    # a frictionless, viscous-free free hub: d/dt of the total angular momentum is the applied torque
    J0, m, tau = 1e-3, 0.05, 2e-3
    plant = physical_platform(_driven(J0, m, zeta=(0.0,)))
    sys = open_loop_ss(plant)
    t = np.linspace(0.0, 0.5, 2001)
    res = ct.forced_response(sys, t, np.vstack((0 * t, 0 * t, tau + 0 * t)), return_x=True)
    x = res.states
    inertia = J0 + RHO * L**3 / 3 + m * L**2
    # H = (J0 + I_beam) theta_m' + sum gamma_i q_i' (the beam's angular momentum in modal form)
    h = inertia * x[1] + plant.link.gamma @ x[3::2]
    np.testing.assert_allclose(h, tau * t, rtol=1e-6, atol=1e-9 * tau)
    # the same step through the drive: V_m = tau / (n K_m)
    res_v = ct.forced_response(sys, t, np.vstack((tau / 0.05 + 0 * t, 0 * t, 0 * t)))
    np.testing.assert_allclose(res_v.outputs[0], res.outputs[0], rtol=1e-9, atol=1e-15)


def test_voltage_step_reaches_the_viscous_speed():
    plant = physical_platform(_driven(0.01, nu_N_m_s_per_rad=0.02, zeta=(0.02,)))
    sys = open_loop_ss(plant)
    t = np.linspace(0.0, 60.0, 6001)  # 60 s = 30 time constants (J0 + I_beam) / nu
    res = ct.forced_response(sys, t, np.vstack((1.0 + 0 * t, 0 * t, 0 * t)))
    assert math.isclose(float(res.outputs[1][-1]), 0.05 / 0.02, rel_tol=1e-6)  # n K_m V_m / nu


def test_prescribed_hub_acceleration_gives_the_static_tip_deflection():
    # constant alpha: the beam in the rotating frame carries q(x) = -rho alpha x and a tip load -m L alpha;
    # cantilever statics: w(L) = -alpha (11 rho L^5 / (120 EI) + m L^4 / (3 EI))
    m, alpha = 0.05, 1.0
    plant = physical_platform(_driven(0.01, m))
    dc = ct.dcgain(hub_motion_ss(plant))
    w_exact = -alpha * (11 * RHO * L**5 / (120 * EI) + m * L**4 / (3 * EI))
    assert math.isclose(float(dc[1, 0]), w_exact, rel_tol=1e-3)
    assert float(dc[2, 0]) == pytest.approx(0.0, abs=1e-12)  # no tip speed in statics
    # a prescribed hub angle theta_m = A sin(W t) drives the link with alpha = -A W^2 sin(W t):
    # below the first mode the tip deflection follows the static one, in phase with alpha
    w_low = 0.05 * plant.link.omega_rad_s[0]
    g = ct.evalfr(hub_motion_ss(plant)[1, 0], 1j * w_low)
    assert abs(g / w_exact - 1.0) < 5e-3


def test_open_loop_outputs_match_the_plant_outputs():
    plant = physical_platform(_driven(0.01, 0.05, zeta=(0.01,)))
    a = open_loop_ss(plant)
    b = plant.linear_ss()
    w = np.array([3.0, 30.0, 300.0])
    for out_a, out_b in ((0, 0), (2, 1), (3, 2), (4, 3)):
        for k in range(2):
            np.testing.assert_allclose(a[out_a, k](1j * w), b[out_b, k](1j * w), rtol=1e-10)
    # tip deflection w(L) is L (theta_t - theta_m)
    np.testing.assert_allclose(a[5, 0](1j * w), L * (a[3, 0](1j * w) - a[0, 0](1j * w)), rtol=1e-9)


def test_beam_only_parameters():
    p = _beam(1e-3)
    assert not p.has_pea and p.nKm_N_m_per_V is None
    assert np.all(physical_modes(p).pea_gain_per_V == 0.0)
    with pytest.raises(ValueError, match="nKm_N_m_per_V is needed"):
        physical_platform(p)


def _exact_prescribed_tip_deflection(omega: float, m: float) -> float:
    """Tip deflection w(L) per unit hub angle for theta_m = sin(omega t), from the closed-form beam solution.

    Absolute deflection ``y = A cos bx + B sin bx + C cosh bx + D sinh bx`` with ``b^4 = rho omega^2 / EI``,
    ``y(0) = 0``, ``y'(0) = 1`` (the prescribed hub angle), ``EI y''(L) = 0``, ``EI y'''(L) = -m omega^2 y(L)``;
    the deflection from the hub's line is ``w(L) = y(L) - L``.
    """
    b = (RHO * omega**2 / EI) ** 0.25
    c, s, ch, sh = math.cos(b * L), math.sin(b * L), math.cosh(b * L), math.sinh(b * L)
    k = m * omega**2 / EI
    a = np.array(
        [
            [1.0, 0.0, 1.0, 0.0],
            [0.0, b, 0.0, b],
            [-(b**2) * c, -(b**2) * s, b**2 * ch, b**2 * sh],
            [b**3 * s + k * c, -(b**3) * c + k * s, b**3 * sh + k * ch, b**3 * ch + k * sh],
        ]
    )
    coef = np.linalg.solve(a, np.array([0.0, 1.0, 0.0, 0.0]))
    y_tip = coef @ np.array([c, s, ch, sh])
    return float(y_tip - L)


def test_prescribed_hub_angle_response_matches_exact_beam_theory():
    m = 0.05
    plant = physical_platform(_driven(0.01, m, zeta=(0.0,), n_modes=6))
    g = hub_motion_ss(plant)[1, 0]  # w_tip / alpha_m
    w = plant.link.omega_rad_s
    for omega in (0.3 * w[0], 0.5 * (w[0] + w[1]), 0.5 * (w[1] + w[2])):
        model = complex(g(1j * omega)) * -(omega**2)  # theta_m = sin: alpha_m = -omega^2 theta_m
        exact = _exact_prescribed_tip_deflection(omega, m)
        assert abs(model.imag) < 1e-12 * abs(model.real)
        assert model.real == pytest.approx(exact, rel=2e-5)  # six modes: 1e-8 to 3e-6 measured
