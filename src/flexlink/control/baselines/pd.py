"""Rigid-body PD on the motor angle: what a newcomer writes for a flexible link.

The link is ignored; the motor is ``theta_m / V_m = K / (s (s + p))`` (eq. 21) and::

    V_m = K_P (theta_t* - theta_m) - K_D s / (tau s + 1) theta_m

(derivative on the measurement, filtered with ``tau``). ``K_P = w^2 / K`` and
``K_D = (2 w - p) / K`` place the rigid closed loop at ``(s + w)^2`` (critically
damped). The derivative filter is discretised as the scheme's blocks are
(``SecondOrderSection``, Tustin by default).
"""

from __future__ import annotations

from dataclasses import dataclass

from flexlink.control.baselines.base import BaselineController
from flexlink.control.blocks import ZERO_STATE, SecondOrderSection
from flexlink.control.controller import Measurement

DEFAULT_BANDWIDTH_RAD_S = 10.0
DEFAULT_TAU_S = 0.005


@dataclass(frozen=True)
class PDParameters:
    """Gains of the PD law (module docstring)."""

    kp_V_per_rad: float
    kd_V_s_per_rad: float
    tau_s: float = DEFAULT_TAU_S

    @classmethod
    def rigid(cls, motor_gain: float, motor_pole: float, bandwidth_rad_s: float = DEFAULT_BANDWIDTH_RAD_S):
        """Double pole at ``-bandwidth_rad_s`` on the rigid motor ``K / (s (s + p))``."""
        w = float(bandwidth_rad_s)
        if not (w > 0):
            raise ValueError(f"PD bandwidth must be positive in rad/s, got {bandwidth_rad_s!r}")
        kd = (2.0 * w - motor_pole) / motor_gain
        if kd < 0:
            raise ValueError(f"PD bandwidth {w:g} rad/s is below half the motor pole {motor_pole:g}: no damping to add")
        return cls(kp_V_per_rad=w * w / motor_gain, kd_V_s_per_rad=kd)

    def derivative_tf(self) -> tuple[list[float], list[float]]:
        return [self.kd_V_s_per_rad, 0.0], [self.tau_s, 1.0]


class RigidPD(BaselineController):
    """The PD law on ``theta_m`` with ``V_p = 0``."""

    def __init__(self, params: PDParameters, sample_time_s: float, V_m_max: float = 10.0, method: str = "tustin"):
        super().__init__(sample_time_s, V_m_max)
        self.params = params
        self.derivative = SecondOrderSection.from_continuous(*params.derivative_tf(), sample_time_s, method)
        self.state = ZERO_STATE

    def reset_state(self) -> None:
        self.state = ZERO_STATE

    def control(self, m: Measurement) -> tuple[float, float]:
        d, self.state = self.derivative.step(self.state, m.theta_m)
        return self.params.kp_V_per_rad * (self.reference_rad - m.theta_m) - d, 0.0


__all__ = ["DEFAULT_BANDWIDTH_RAD_S", "PDParameters", "RigidPD"]
