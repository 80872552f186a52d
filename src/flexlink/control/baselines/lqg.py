"""LQR with a Kalman filter (LQG) from the encoder and the strain gauge, with or without the PEA.

The design model is the rig model without friction (``FlexibleLinkPlant.linear_ss``:
motor, the link's modes, the strain reading and the tip), sampled with a zero-order
hold at ``Ts``. The regulator acts on the deviation from the set-point equilibrium
(``theta_m = theta_t* ``, every mode at rest) plus the integral of the motor angle
error (friction), and minimises::

    sum  q_t (theta_t - theta_t*)^2 + q_v v_tip^2 + q_i z^2 + (V_m / V_m_max)^2 [+ (V_p / V_p_max)^2] / rho

(``python-control``'s ``dlqr`` on the augmented model). The estimator is the stationary
Kalman filter of ``dlqe`` in predictor form,
``x_e+ = A x_e + B u + L (y - C x_e - D u)``, ``y = [theta_m, Gamma_coup]``, with an
input disturbance on ``V_m`` (friction, model error) and the sensors' noise levels.
The commands are clipped at the drive limits; the integrator holds while ``V_m`` is
clipped (anti-windup) and the estimator is fed the clipped commands.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from flexlink.control.baselines.base import BaselineController, clip
from flexlink.control.controller import Measurement
from flexlink.model.plant import FlexibleLinkPlant


@dataclass(frozen=True)
class LQGWeights:
    """Cost weights and noise levels (module docstring)."""

    q_tip_per_rad2: float = 2000.0
    q_v_tip_per_m2_s2: float = 400.0
    q_integral: float = 0.1
    rho: float = 1e-3
    V_m_disturbance_V: float = 0.2
    encoder_noise_rad: float = 1e-4
    strain_noise_N_m: float = 1e-3


@dataclass(frozen=True)
class LQGDesign:
    """Discrete model and gains."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    K: np.ndarray
    """``u = -K [x - x_ref; z]``, one row per input."""
    L: np.ndarray
    sample_time_s: float
    use_pea: bool
    regulator_poles: np.ndarray
    estimator_poles: np.ndarray


def design_lqg(
    plant: FlexibleLinkPlant, sample_time_s: float, use_pea: bool = False, weights: LQGWeights | None = None
) -> LQGDesign:
    """Gains of the LQG controller for ``plant`` (module docstring)."""
    w = weights or LQGWeights()
    sys_c = plant.linear_ss(locked=False)
    sys_d = ct.c2d(sys_c, sample_time_s, "zoh")
    inputs = [0, 1] if use_pea else [0]
    A = np.asarray(sys_d.A)
    B = np.asarray(sys_d.B)[:, inputs]
    C = np.asarray(sys_d.C)
    D = np.asarray(sys_d.D)[:, inputs]
    n = A.shape[0]
    # augmented with z+ = z + Ts (theta_m - theta_m*)
    Aa = np.block([[A, np.zeros((n, 1))], [sample_time_s * C[0:1, :], np.ones((1, 1))]])
    Ba = np.vstack([B, np.zeros((1, len(inputs)))])
    tip, vtip = C[2:3, :], C[3:4, :]
    Q = np.zeros((n + 1, n + 1))
    Q[:n, :n] = w.q_tip_per_rad2 * tip.T @ tip + w.q_v_tip_per_m2_s2 * vtip.T @ vtip
    Q[n, n] = w.q_integral
    Q = 0.5 * (Q + Q.T) + 1e-9 * np.eye(n + 1)  # symmetric to rounding; every state weighted a little
    limits = [plant.motor.V_m_max, plant.V_p_max][: len(inputs)]
    R = np.diag([1.0 / (lim * lim) for lim in limits]) / w.rho
    K, _, e_reg = ct.dlqr(Aa, Ba, Q, R)
    Cy = C[0:2, :]
    G = B[:, 0:1]
    QN = np.array([[w.V_m_disturbance_V**2]])
    RN = np.diag([w.encoder_noise_rad**2, w.strain_noise_N_m**2])
    L, _, e_est = ct.dlqe(A, G, Cy, QN, RN)
    return LQGDesign(A, B, Cy, D[0:2, :], np.asarray(K), np.asarray(L), sample_time_s, use_pea, e_reg, e_est)


class LQGController(BaselineController):
    """The LQG law (module docstring); ``V_p = 0`` unless the design uses the PEA."""

    def __init__(self, design: LQGDesign, V_m_max: float = 10.0, V_p_max: float = 100.0) -> None:
        super().__init__(design.sample_time_s, V_m_max, V_p_max)
        self.design = design
        self.reset_state()

    def reset_state(self) -> None:
        n = self.design.A.shape[0]
        self.x_e = np.zeros(n)
        self.z = 0.0
        self.u_prev = np.zeros(self.design.B.shape[1])

    def control(self, m: Measurement) -> tuple[float, float]:
        d = self.design
        ref = np.zeros_like(self.x_e)
        ref[0] = self.reference_rad
        u = -d.K @ np.concatenate([self.x_e - ref, [self.z]])
        limits = (self.V_m_max, self.V_p_max)
        u_applied = np.array([clip(float(v), lim) for v, lim in zip(u, limits, strict=False)])
        y = np.array([m.theta_m, m.gamma_coup])
        # the strain reading sees the PEA voltage in force when it was sampled (the previous command)
        innovation = y - d.C @ self.x_e - d.D @ self.u_prev
        self.x_e = d.A @ self.x_e + d.B @ u_applied + d.L @ innovation
        if abs(u[0]) < self.V_m_max:
            self.z += d.sample_time_s * (m.theta_m - self.reference_rad)
        self.u_prev = u_applied
        V_p = float(u_applied[1]) if d.use_pea else 0.0
        return float(u_applied[0]), V_p


__all__ = ["LQGController", "LQGDesign", "LQGWeights", "design_lqg"]
