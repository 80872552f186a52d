"""The safety supervisor for a host-side loop: no controller step on held readings, and an
encoder plausibility check.

``SafetySupervisor`` (the reference the C export mirrors) steps the controller on
held readings during a ``hold``. Over a network that is wrong for the motor loop:
C2 differentiates theta_m, so stepping it on a held encoder value and then on the
fresh one gives a voltage doublet. ``HostSafetySupervisor`` therefore repeats the
previous command on every ``hold`` sample without stepping the controller; when a
usable reading comes back (within ``hold_max_s``) the controller first catches up on
the held samples, stepped on readings interpolated between the last one it saw and
the new one (their commands are discarded), so that C2's difference sees one sample's
change per step and the integrators keep time.

The encoder plausibility check flags a usable-looking reading as invalid when the
speed it implies since the last plausible reading exceeds ``rate_max_rad_s`` or the
change of that speed exceeds ``accel_max_rad_s2``: a one-sample glitch is then held
over, instead of reaching V_m through C2's high-frequency gain.
"""

from __future__ import annotations

import math

from flexlink.control.controller import Command, Measurement, TwoStageController
from flexlink.control.safety import RigReading, SafetyConfig, SafetyOutput, SafetySupervisor


class HostSafetySupervisor(SafetySupervisor):
    """``SafetySupervisor`` with hold-without-step and the encoder plausibility check."""

    def __init__(
        self,
        controller: TwoStageController,
        config: SafetyConfig | None = None,
        rate_max_rad_s: float = 20.0,
        accel_max_rad_s2: float = 5.0e3,
    ) -> None:
        super().__init__(controller, config)
        self.rate_max_rad_s = float(rate_max_rad_s)
        self.accel_max_rad_s2 = float(accel_max_rad_s2)
        self.implausible = 0
        self.held_samples = 0
        self._prev: tuple[float, float, float] | None = None  # theta, time, rate of the last plausible reading
        self._m_prev: Measurement | None = None  # the last measurement the controller was stepped on
        self._missed = 0  # hold samples since then

    def reset(self) -> None:
        super().reset()
        self._prev = self._m_prev = None
        self._missed = 0

    def plausible(self, theta_m: float, t_s: float) -> bool:
        """Whether ``theta_m`` sampled at ``t_s`` can follow the last plausible reading."""
        prev = self._prev
        if prev is None:
            self._prev = (theta_m, t_s, 0.0)
            return True
        theta0, t0, rate0 = prev
        dt = t_s - t0
        if dt == 0:  # the same sample again: plausible only with the same value
            return theta_m == theta0
        if not dt > 0:  # time going back: the freshness check reports it
            return True
        rate = (theta_m - theta0) / dt
        if abs(rate) > self.rate_max_rad_s or abs(rate - rate0) / max(dt, self.sample_time_s) > self.accel_max_rad_s2:
            return False
        self._prev = (theta_m, t_s, rate)
        return True

    def _abort(self) -> None:
        super()._abort()
        self._m_prev = None
        self._missed = 0

    def step(self, r: RigReading, now_s: float) -> SafetyOutput:
        if (
            r.theta_m_valid
            and math.isfinite(r.theta_m)
            and math.isfinite(r.theta_m_t_s)
            and not self.plausible(r.theta_m, r.theta_m_t_s)
        ):
            self.implausible += 1
            r = r._replace(theta_m_valid=False)
        return super().step(r, now_s)

    def _step_controller(self, m: Measurement, allow_switch: bool) -> Command:
        if self.state.hold_count > 0:  # this sample is a hold: repeat, do not step on held readings
            self.held_samples += 1
            self._missed += 1
            last = self.state.last_command
            return Command(last.V_m, last.V_p, last.brake, self.controller.stage)
        prev, missed = self._m_prev, self._missed
        self._missed = 0
        if prev is not None and 0 < missed <= self.limits.hold_max_samples:
            # catch up on the samples that were held: step on readings interpolated between the last
            # stepped one and this one, so that C2's difference sees one sample's change per step
            for i in range(1, missed + 1):
                f = i / (missed + 1)
                mi = Measurement(
                    prev.theta_m + f * (m.theta_m - prev.theta_m),
                    prev.gamma_coup + f * (m.gamma_coup - prev.gamma_coup),
                    prev.v_tip + f * (m.v_tip - prev.v_tip),
                    bool(prev.v_tip_valid and m.v_tip_valid),
                )
                self.controller.step(mi, allow_switch=False)
        self._m_prev = m
        return super()._step_controller(m, allow_switch)
