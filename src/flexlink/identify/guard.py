"""The safety guard of an identification experiment.

The excitation runs under the same checks as a controlled move
(``flexlink.control.safety``): sensor validity, range and age (``sensor_code``),
e-stop and drive trip, lost packets in a row, overruns within a window, an angle envelope around the
starting angle, and ``limit_command`` as the last step before the actuators. Any
violation latches a fault: motor off, brake on, PEA off until the end of the run. The
vibrometer is only checked in the piezo experiment (it is not used with the motor
driven), and there its loss of the tip is tolerated and counted: the tip leaving the
laser's window means the amplitude is too large, which ``flexlink identify`` reports.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from flexlink.control.controller import Command
from flexlink.control.safety import FaultCode, SafetyConfig, limit_command, sensor_code
from flexlink.control.supervisor import Stage
from flexlink.runtime.rig import RigSample


@dataclass(frozen=True)
class GuardLimits:
    """Thresholds of the guard; ``angle_range_rad`` is the allowed excursion from the starting angle."""

    V_m_max: float
    V_p_max: float
    angle_range_rad: float
    config: SafetyConfig = field(default_factory=SafetyConfig)


class ExperimentGuard:
    """Checks one sample and limits one command (module docstring)."""

    def __init__(self, limits: GuardLimits, check_vibrometer: bool, sample_time_s: float = 1e-3) -> None:
        self.limits = limits
        self.sample_time_s = float(sample_time_s)
        self.check_vibrometer = check_vibrometer
        self.latched = FaultCode.NONE
        self.theta_start: float | None = None
        self.lost_in_a_row = 0
        self.overrun_times: deque[float] = deque()
        self.vibrometer_lost = 0
        self.hold_count = 0
        self.holding = False
        """The last sample's readings were unusable: the command is repeated (``hold_max_s`` at most)."""

    def check(self, sample: RigSample, now_s: float, overrun: bool) -> FaultCode:
        """The fault this sample raises (``NONE`` if none); a fault latches."""
        if self.latched:
            return self.latched
        c = self.limits.config
        code = FaultCode.NONE
        th, ga = sample.theta_m, sample.gamma_coup
        th_code = sensor_code(
            th.value, th.time_s, th.valid, now_s, c.theta_m_range_rad, c.theta_m_max_age_s, c.clock_tolerance_s
        )
        ga_code = sensor_code(
            ga.value, ga.time_s, ga.valid, now_s, c.gamma_coup_range_N_m, c.gamma_coup_max_age_s, c.clock_tolerance_s
        )
        self.lost_in_a_row = 0 if sample.fresh else self.lost_in_a_row + 1
        if overrun:
            self.overrun_times.append(now_s)
        while self.overrun_times and self.overrun_times[0] < now_s - c.overrun_window_s:
            self.overrun_times.popleft()
        if sample.estop:
            code = FaultCode.ESTOP
        elif sample.drive_tripped:
            code = FaultCode.DRIVE_TRIPPED
        elif self.lost_in_a_row > c.max_lost:
            code = FaultCode.PACKETS_LOST
        elif len(self.overrun_times) > c.max_overruns:
            code = FaultCode.OVERRUNS
        elif th_code or ga_code:
            self.hold_count += 1
            if self.hold_count * self.sample_time_s > c.hold_max_s + 1e-12:
                if th_code:
                    code = FaultCode.THETA_M_INVALID if th_code == 1 else FaultCode.THETA_M_STALE
                else:
                    code = FaultCode.GAMMA_COUP_INVALID if ga_code == 1 else FaultCode.GAMMA_COUP_STALE
        else:
            self.hold_count = 0
            if self.theta_start is None:
                self.theta_start = th.value
            if abs(th.value - self.theta_start) > self.limits.angle_range_rad:
                code = FaultCode.OUT_OF_ENVELOPE
        if self.check_vibrometer and not sample.v_tip.valid:
            self.vibrometer_lost += 1
        self.holding = self.hold_count > 0 and not code
        if code:
            self.latched = code
        return code

    def limit(self, V_m: float, V_p: float, brake: bool, stage: Stage) -> Command:
        """The command as it goes out: the safe one after a fault, else finite and clipped."""
        if self.latched:
            return Command(0.0, 0.0, True, Stage.FAULT)
        return limit_command(Command(V_m, V_p, brake, stage), self.limits.V_m_max, self.limits.V_p_max)
