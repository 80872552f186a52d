"""Fault codes, reactions and the policy table of the safety supervisor (``docs/faults.md``).

``POLICY[code][stage]`` is the documented reaction to each detected condition in each
stage; ``SafetyConfig`` holds the thresholds of the checks in seconds and physical
units, ``SafetyLimits`` the same in samples at one sample time. The checks themselves
are in ``flexlink.control.safety``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from flexlink.control.parameters import ControllerParameters
from flexlink.control.supervisor import Stage


class Reaction(IntEnum):
    """Ordered severities: a sample takes the worst reaction of its active fault codes."""

    NONE = 0
    TOLERATE = 1
    HOLD = 2
    SAFE_STOP = 3
    FAULT = 4


class FaultCode(IntEnum):
    """What was detected. On equal reactions the lower code is reported."""

    NONE = 0
    ESTOP = 1
    DRIVE_TRIPPED = 2
    EXTERNAL = 3
    COMMAND_NON_FINITE = 4
    V_M_SATURATED = 5
    V_P_SATURATED = 6
    MOTOR_STALL = 7
    OUT_OF_ENVELOPE = 8
    PACKETS_LOST = 9
    OVERRUNS = 10
    THETA_M_INVALID = 11
    THETA_M_STALE = 12
    GAMMA_COUP_INVALID = 13
    GAMMA_COUP_STALE = 14
    V_TIP_INVALID = 15
    V_TIP_STALE = 16
    V_TIP_UNAVAILABLE = 17
    PACKET_LOST = 18
    OVERRUN = 19


POLICY_STAGES = (Stage.IDLE, Stage.STAGE1, Stage.BRAKE, Stage.STAGE2, Stage.DONE)
"""Columns of ``POLICY`` (indexed by the ``Stage`` value)."""

_N, _T, _H, _F = Reaction.NONE, Reaction.TOLERATE, Reaction.HOLD, Reaction.FAULT
_STAGE1_SENSOR = (_T, _H, _T, _T, _T)
_VIBROMETER = (_T, _T, _H, _T, _T)

POLICY: dict[FaultCode, tuple[Reaction, ...]] = {
    FaultCode.ESTOP: (_F,) * 5,
    FaultCode.DRIVE_TRIPPED: (_F,) * 5,
    FaultCode.EXTERNAL: (_F,) * 5,
    FaultCode.COMMAND_NON_FINITE: (_F,) * 5,
    FaultCode.V_M_SATURATED: (_F,) * 5,
    FaultCode.V_P_SATURATED: (_F,) * 5,
    FaultCode.MOTOR_STALL: (_F,) * 5,
    FaultCode.OUT_OF_ENVELOPE: (_F,) * 5,
    FaultCode.PACKETS_LOST: (_F,) * 5,
    FaultCode.OVERRUNS: (_F,) * 5,
    FaultCode.THETA_M_INVALID: _STAGE1_SENSOR,
    FaultCode.THETA_M_STALE: _STAGE1_SENSOR,
    FaultCode.GAMMA_COUP_INVALID: _STAGE1_SENSOR,
    FaultCode.GAMMA_COUP_STALE: _STAGE1_SENSOR,
    FaultCode.V_TIP_INVALID: _VIBROMETER,
    FaultCode.V_TIP_STALE: _VIBROMETER,
    FaultCode.V_TIP_UNAVAILABLE: (_N, _N, _H, _N, _N),
    FaultCode.PACKET_LOST: (_T, _H, _H, _H, _T),
    FaultCode.OVERRUN: (_T,) * 5,
}
"""Documented reaction of each fault code in each stage (``POLICY_STAGES``)."""

CONDITIONS: dict[FaultCode, str] = {
    FaultCode.ESTOP: "e-stop input high",
    FaultCode.DRIVE_TRIPPED: "the rig reports its drive watchdog has braked",
    FaultCode.EXTERNAL: "`trip()` called from outside (e.g. the loop's `fault` overrun policy)",
    FaultCode.COMMAND_NON_FINITE: "the controller produced a non-finite V_m or V_p",
    FaultCode.V_M_SATURATED: "controller's V_m at +/-V_m_max for `saturation_s`",
    FaultCode.V_P_SATURATED: "controller's V_p at +/-V_p_max for `saturation_s`",
    FaultCode.MOTOR_STALL: "stage 1, abs(V_m) >= `stall_V` for `stall_s` while theta_m spans <= `stall_tol_rad`",
    FaultCode.OUT_OF_ENVELOPE: "theta_m outside the move's start and set-points +/- `envelope_margin_rad`",
    FaultCode.PACKETS_LOST: "more than `max_lost` lost packets in the last `lost_window_s`",
    FaultCode.OVERRUNS: "more than `max_overruns` deadline overruns in the last `overrun_window_s`",
    FaultCode.THETA_M_INVALID: "encoder flag invalid, non-finite, or abs(theta_m) > `theta_m_range_rad`",
    FaultCode.THETA_M_STALE: "encoder timestamp older than `theta_m_max_age_s` (or ahead of now)",
    FaultCode.GAMMA_COUP_INVALID: "strain flag invalid, non-finite, or abs(gamma_coup) > `gamma_coup_range_N_m`",
    FaultCode.GAMMA_COUP_STALE: "strain timestamp older than `gamma_coup_max_age_s` (or ahead of now)",
    FaultCode.V_TIP_INVALID: "vibrometer flagged valid but non-finite or abs(v_tip) > `v_tip_range_m_s`",
    FaultCode.V_TIP_STALE: "vibrometer flagged valid but older than `v_tip_max_age_s` (or ahead of now)",
    FaultCode.V_TIP_UNAVAILABLE: "vibrometer flag low (the tip is outside its window)",
    FaultCode.PACKET_LOST: "no new sensor packet this sample",
    FaultCode.OVERRUN: "the previous cycle missed its deadline",
}


def reaction_of(code: FaultCode, stage: Stage) -> Reaction:
    """``POLICY[code]`` in the column of ``stage``; ``NONE`` for ``FaultCode.NONE``."""
    return Reaction.NONE if code == FaultCode.NONE else POLICY[code][int(stage)]


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of the checks, in seconds and physical units (defaults for a 1 kHz rig)."""

    theta_m_max_age_s: float = 0.0055
    gamma_coup_max_age_s: float = 0.0055
    v_tip_max_age_s: float = 0.0055
    clock_tolerance_s: float = 0.001
    theta_m_range_rad: float = 10.0
    gamma_coup_range_N_m: float = 10.0
    v_tip_range_m_s: float = 5.0
    hold_max_s: float = 0.005
    saturation_s: float = 0.25
    stall_V: float = 0.5
    stall_s: float = 0.05
    stall_tol_rad: float = 1e-3
    envelope_margin_rad: float = 0.1
    lost_window_s: float = 0.1
    max_lost: int = 10
    overrun_window_s: float = 1.0
    max_overruns: int = 10

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"safety.{name} must be a finite number, got {value!r}")
            if value < 0 or (value == 0 and name not in ("clock_tolerance_s", "max_lost", "max_overruns")):
                raise ValueError(f"safety.{name} must be positive, got {value!r}")
        for name in ("max_lost", "max_overruns"):
            if int(getattr(self, name)) != getattr(self, name):
                raise ValueError(f"safety.{name} must be a whole number of events, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class SafetyLimits:
    """``SafetyConfig`` in samples at one sample time, plus the actuator limits."""

    theta_m_max_age_s: float
    gamma_coup_max_age_s: float
    v_tip_max_age_s: float
    clock_tolerance_s: float
    theta_m_range_rad: float
    gamma_coup_range_N_m: float
    v_tip_range_m_s: float
    hold_max_samples: int
    saturation_samples: int
    stall_V: float
    stall_samples: int
    stall_tol_rad: float
    envelope_margin_rad: float
    lost_window: int
    max_lost: int
    overrun_window: int
    max_overruns: int
    V_m_max: float
    V_p_max: float

    @classmethod
    def from_config(cls, c: SafetyConfig, params: ControllerParameters) -> SafetyLimits:
        def samples(seconds: float) -> int:
            return max(1, round(seconds / params.sample_time_s))

        return cls(
            theta_m_max_age_s=float(c.theta_m_max_age_s),
            gamma_coup_max_age_s=float(c.gamma_coup_max_age_s),
            v_tip_max_age_s=float(c.v_tip_max_age_s),
            clock_tolerance_s=float(c.clock_tolerance_s),
            theta_m_range_rad=float(c.theta_m_range_rad),
            gamma_coup_range_N_m=float(c.gamma_coup_range_N_m),
            v_tip_range_m_s=float(c.v_tip_range_m_s),
            hold_max_samples=samples(c.hold_max_s),
            saturation_samples=samples(c.saturation_s),
            stall_V=float(c.stall_V),
            stall_samples=samples(c.stall_s),
            stall_tol_rad=float(c.stall_tol_rad),
            envelope_margin_rad=float(c.envelope_margin_rad),
            lost_window=samples(c.lost_window_s),
            max_lost=int(c.max_lost),
            overrun_window=samples(c.overrun_window_s),
            max_overruns=int(c.max_overruns),
            V_m_max=float(params.V_m_max),
            V_p_max=float(params.V_p_max),
        )
