"""The safety supervisor: fault handling around the two-stage controller.

Per sample, as a block diagram (``docs/faults.md`` has the tables)::

    RigReading, now_s
      -> sensor checks: valid flag, finite, within range, fresh     -> fault codes
      -> link checks: e-stop, drive trip, lost packets, overruns (counts over a window)
      -> motion check: motor angle inside the move's envelope
      -> reaction = worst POLICY[code][stage] over the active codes
           FAULT      latch; motor off, brake on, PEA off until a reset rising edge
           SAFE_STOP  motor off, brake on, PEA off; the move is aborted (controller to IDLE)
           HOLD       controller stepped on held readings (an unusable one replaced by its last
                      usable value); in the brake or at a move's start not stepped, last command
                      repeated; SAFE_STOP after hold_max_s of holding
           TOLERATE   controller stepped; unusable readings of unused sensors masked, event reported
      -> controller step; the switch to stage 2 is refused without a usable vibrometer
      -> output checks: non-finite command, V_m or V_p at its clip too long, motor stall
      -> limit_command: finite and clipped to V_m_max / V_p_max                 LAST

``stage`` in ``POLICY`` is the controller's stage at the start of the sample; a sample
that starts a move (a new set-point is pending) counts as ``STAGE1``. The checks are
plain float logic in a fixed order, mirrored line by line by the C export
(``flexlink.export``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

from flexlink.control.controller import Command, ControllerState, Measurement, TwoStageController
from flexlink.control.safety_policy import (
    CONDITIONS,
    POLICY,
    POLICY_STAGES,
    FaultCode,
    Reaction,
    SafetyConfig,
    SafetyLimits,
    reaction_of,
)
from flexlink.control.supervisor import Stage

__all__ = [
    "CONDITIONS",
    "POLICY",
    "POLICY_STAGES",
    "FaultCode",
    "Reaction",
    "RigReading",
    "SafetyConfig",
    "SafetyLimits",
    "SafetyOutput",
    "SafetyState",
    "SafetySupervisor",
    "limit_command",
    "reaction_of",
    "safe_command",
    "sensor_code",
]


class RigReading(NamedTuple):
    """One sample of the rig: each sensor's value, timestamp [s, the loop's clock] and validity."""

    theta_m: float
    theta_m_t_s: float
    gamma_coup: float
    gamma_coup_t_s: float
    v_tip: float
    v_tip_t_s: float
    v_tip_valid: bool
    theta_m_valid: bool = True
    gamma_coup_valid: bool = True
    estop: bool = False
    drive_tripped: bool = False
    packet_lost: bool = False
    """No new sensor packet arrived this sample (the values are the previous ones)."""
    overrun: bool = False
    """The previous cycle missed its deadline."""
    reset: bool = False
    """Level of the fault-reset button; a FAULT re-arms on its rising edge only."""

    @classmethod
    def at(
        cls, t_s: float, theta_m: float, gamma_coup: float, v_tip: float = 0.0, v_tip_valid: bool = False, **flags: bool
    ) -> RigReading:
        """Every sensor sampled at ``t_s``."""
        return cls(theta_m, t_s, gamma_coup, t_s, v_tip, t_s, v_tip_valid, **flags)


class SafetyOutput(NamedTuple):
    """One sample's decision."""

    command: Command
    """What goes to the actuators: finite and within the limits."""
    fault: FaultCode
    """The reported code (the latched one while in FAULT)."""
    reaction: Reaction
    active: int
    """Bit ``1 << code`` for every condition detected this sample."""
    policy_stage: Stage
    """Column of ``POLICY`` this sample was judged in."""
    controller_command: Command | None
    """The controller's own output, ``None`` when it was not stepped."""


def _finite(x: float) -> bool:
    return x == x and -1.7976931348623157e308 <= x <= 1.7976931348623157e308


def _clip(x: float, limit: float) -> float:
    return limit if x > limit else (-limit if x < -limit else x)


def limit_command(cmd: Command, V_m_max: float, V_p_max: float) -> Command:
    """Non-finite voltages become 0, then both are clipped; the last step before an actuator."""
    V_m = _clip(cmd.V_m, V_m_max) if _finite(cmd.V_m) else 0.0
    V_p = _clip(cmd.V_p, V_p_max) if _finite(cmd.V_p) else 0.0
    return Command(V_m, V_p, bool(cmd.brake), cmd.stage)


def sensor_code(
    value: float, t_s: float, valid: bool, now_s: float, range_: float, max_age_s: float, clock_tol_s: float
) -> int:
    """0 usable, 1 invalid (flag, non-finite, out of range), 2 stale (too old or ahead of ``now_s``)."""
    if not valid or not _finite(value) or abs(value) > range_:
        return 1
    age_s = now_s - t_s
    if not (age_s <= max_age_s and age_s >= -clock_tol_s):
        return 2
    return 0


def safe_command(stage: Stage) -> Command:
    return Command(0.0, 0.0, True, stage)


@dataclass(slots=True)
class SafetyState:
    """What the safety supervisor remembers between samples."""

    latched: bool = False
    latched_code: FaultCode = FaultCode.NONE
    reset_prev: bool = False
    hold_count: int = 0
    last_command: Command = field(default_factory=lambda: safe_command(Stage.IDLE))
    lost_ring: list[int] = field(default_factory=list)
    lost_index: int = 0
    lost_count: int = 0
    overrun_ring: list[int] = field(default_factory=list)
    overrun_index: int = 0
    overrun_count: int = 0
    sat_m_count: int = 0
    sat_p_count: int = 0
    stall_count: int = 0
    stall_ring: list[float] = field(default_factory=list)
    stall_index: int = 0
    envelope_active: bool = False
    envelope_lo_rad: float = 0.0
    envelope_hi_rad: float = 0.0
    theta_m_last: float = 0.0
    gamma_coup_last: float = 0.0

    def copy(self) -> SafetyState:
        return replace(
            self, lost_ring=list(self.lost_ring), overrun_ring=list(self.overrun_ring), stall_ring=list(self.stall_ring)
        )


def _push(ring: list[int], index: int, count: int, event: bool) -> tuple[int, int]:
    """Sliding-window event count: returns the next index and the count including ``event``."""
    value = 1 if event else 0
    count += value - ring[index]
    ring[index] = value
    index += 1
    return (0 if index == len(ring) else index), count


class SafetySupervisor:
    """``TwoStageController`` behind the checks and reactions of the module docstring."""

    def __init__(self, controller: TwoStageController, config: SafetyConfig | None = None) -> None:
        self.controller = controller
        self.config = config or SafetyConfig()
        self.limits = SafetyLimits.from_config(self.config, controller.params)
        self.sample_time_s = controller.sample_time_s
        self.state = self._fresh_state()

    def _fresh_state(self) -> SafetyState:
        lim = self.limits
        return SafetyState(
            lost_ring=[0] * lim.lost_window, overrun_ring=[0] * lim.overrun_window, stall_ring=[0.0] * lim.stall_samples
        )

    @property
    def latched(self) -> bool:
        return self.state.latched

    def set_reference(self, theta_t_ref_rad: float) -> None:
        """New tip set-point [rad]; discarded if a safe stop, a fault or a re-arm comes first."""
        self.controller.set_reference(theta_t_ref_rad)

    def advance_missed(self, n_samples: int) -> None:
        """Advance stage 1 over ``n_samples`` skipped deadlines on the last good readings.

        No command goes out for them. The discrete blocks assume one step per sample:
        a dropped sample of ``C(s)``'s integral of ``Gamma_coup`` (up to ``0.4 N m x Ts``
        mid-move) never comes back and at rest leaves the motor off its set-point by
        ``Kc lambda`` times it. The switch to stage 2 is not taken on these steps.
        """
        if self.state.latched or self.controller.stage != Stage.STAGE1:
            return
        m = Measurement(self.state.theta_m_last, self.state.gamma_coup_last, 0.0, False)
        for _ in range(n_samples):
            self.controller.step(m, allow_switch=False)

    def trip(self, code: FaultCode = FaultCode.EXTERNAL) -> None:
        """Latch a FAULT from outside; the next ``step`` outputs the safe command."""
        if not self.state.latched:
            self._latch(FaultCode(code))

    def reset(self) -> None:
        """Power-on state: controller at rest in IDLE, every counter cleared."""
        self.controller.reset()
        self.state = self._fresh_state()

    def snapshot(self) -> tuple[ControllerState, SafetyState]:
        return self.controller.snapshot(), self.state.copy()

    def restore(self, snap: tuple[ControllerState, SafetyState]) -> None:
        self.controller.restore(snap[0])
        self.state = snap[1].copy()

    def _abort(self) -> None:
        s = self.state
        self.controller.reset()
        s.hold_count = s.sat_m_count = s.sat_p_count = s.stall_count = 0
        s.envelope_active = False

    def _latch(self, code: FaultCode) -> None:
        self.state.latched = True
        self.state.latched_code = code
        self._abort()

    def step(self, r: RigReading, now_s: float) -> SafetyOutput:
        """One sample: the rig's reading in, the limited actuator command and fault code out."""
        s, lim, ctrl = self.state, self.limits, self.controller
        reset_edge = bool(r.reset) and not s.reset_prev
        s.reset_prev = bool(r.reset)
        starting = ctrl.state.new_reference
        stage_in = Stage.STAGE1 if starting else ctrl.state.supervisor.stage

        th = sensor_code(
            r.theta_m, r.theta_m_t_s, r.theta_m_valid, now_s, lim.theta_m_range_rad, lim.theta_m_max_age_s,
            lim.clock_tolerance_s,
        )  # fmt: skip
        ga = sensor_code(
            r.gamma_coup, r.gamma_coup_t_s, r.gamma_coup_valid, now_s, lim.gamma_coup_range_N_m,
            lim.gamma_coup_max_age_s, lim.clock_tolerance_s,
        )  # fmt: skip
        vt = sensor_code(
            r.v_tip, r.v_tip_t_s, True, now_s, lim.v_tip_range_m_s, lim.v_tip_max_age_s, lim.clock_tolerance_s
        )
        s.lost_index, s.lost_count = _push(s.lost_ring, s.lost_index, s.lost_count, bool(r.packet_lost))
        s.overrun_index, s.overrun_count = _push(s.overrun_ring, s.overrun_index, s.overrun_count, bool(r.overrun))
        if th == 0:
            s.theta_m_last = r.theta_m
        if ga == 0:
            s.gamma_coup_last = r.gamma_coup

        active = 0
        if r.estop:
            active |= 1 << FaultCode.ESTOP
        if r.drive_tripped:
            active |= 1 << FaultCode.DRIVE_TRIPPED
        if s.lost_count > lim.max_lost:
            active |= 1 << FaultCode.PACKETS_LOST
        if s.overrun_count > lim.max_overruns:
            active |= 1 << FaultCode.OVERRUNS
        if s.envelope_active and th == 0:
            margin = lim.envelope_margin_rad
            if r.theta_m < s.envelope_lo_rad - margin or r.theta_m > s.envelope_hi_rad + margin:
                active |= 1 << FaultCode.OUT_OF_ENVELOPE
        if th:
            active |= 1 << (FaultCode.THETA_M_INVALID if th == 1 else FaultCode.THETA_M_STALE)
        if ga:
            active |= 1 << (FaultCode.GAMMA_COUP_INVALID if ga == 1 else FaultCode.GAMMA_COUP_STALE)
        if not r.v_tip_valid:
            active |= 1 << FaultCode.V_TIP_UNAVAILABLE
        elif vt:
            active |= 1 << (FaultCode.V_TIP_INVALID if vt == 1 else FaultCode.V_TIP_STALE)
        if r.packet_lost:
            active |= 1 << FaultCode.PACKET_LOST
        if r.overrun:
            active |= 1 << FaultCode.OVERRUN
        code, reaction = _worst(active, stage_in)

        raw = None
        if s.latched:
            if reset_edge and reaction < Reaction.FAULT:
                s.latched = False
                s.latched_code = FaultCode.NONE
                self._abort()
                cmd = safe_command(Stage.IDLE)
            else:
                code, reaction = s.latched_code, Reaction.FAULT
                cmd = safe_command(Stage.FAULT)
        elif reaction == Reaction.FAULT:
            self._latch(code)
            cmd = safe_command(Stage.FAULT)
        elif reaction == Reaction.HOLD and s.hold_count >= lim.hold_max_samples:
            reaction = Reaction.SAFE_STOP
            self._abort()
            cmd = safe_command(Stage.IDLE)
        elif reaction == Reaction.HOLD and (starting or stage_in == Stage.BRAKE):
            s.hold_count += 1  # a move does not start, nor stage 2, on held readings
            cmd = s.last_command
        else:
            s.hold_count = s.hold_count + 1 if reaction == Reaction.HOLD else 0
            v_ok = r.v_tip_valid and vt == 0
            m = Measurement(
                r.theta_m if th == 0 else s.theta_m_last,
                r.gamma_coup if ga == 0 else s.gamma_coup_last,
                r.v_tip if v_ok else 0.0,
                bool(v_ok),
            )
            raw = self._step_controller(m, allow_switch=bool(v_ok))
            post = self._output_checks(raw, stage_in, m.theta_m)
            if post != FaultCode.NONE:
                active |= 1 << post
                code, reaction = post, Reaction.FAULT
                self._latch(post)
                cmd = safe_command(Stage.FAULT)
            else:
                if starting:
                    s.envelope_active = True
                    s.envelope_lo_rad = s.envelope_hi_rad = m.theta_m
                if stage_in == Stage.STAGE1:
                    ref = ctrl.state.reference_rad
                    s.envelope_lo_rad = min(s.envelope_lo_rad, ref)
                    s.envelope_hi_rad = max(s.envelope_hi_rad, ref)
                cmd = raw
        cmd = limit_command(cmd, lim.V_m_max, lim.V_p_max)
        s.last_command = cmd
        return SafetyOutput(cmd, code, reaction, active, stage_in, raw)

    def _step_controller(self, m: Measurement, allow_switch: bool) -> Command:
        return self.controller.step(m, allow_switch)

    def _output_checks(self, raw: Command, stage_in: Stage, theta_m: float) -> FaultCode:
        """Non-finite output, saturation timers and the stall detector on the controller's command."""
        s, lim = self.state, self.limits
        if not (_finite(raw.V_m) and _finite(raw.V_p)):
            return FaultCode.COMMAND_NON_FINITE
        s.sat_m_count = s.sat_m_count + 1 if abs(raw.V_m) >= lim.V_m_max else 0
        s.sat_p_count = s.sat_p_count + 1 if abs(raw.V_p) >= lim.V_p_max else 0
        stalled = False
        if stage_in == Stage.STAGE1 and raw.stage == Stage.STAGE1 and abs(raw.V_m) >= lim.stall_V:
            s.stall_ring[s.stall_index] = theta_m
            s.stall_index = 0 if s.stall_index + 1 == lim.stall_samples else s.stall_index + 1
            s.stall_count = min(s.stall_count + 1, lim.stall_samples)
            if s.stall_count == lim.stall_samples:
                stalled = max(s.stall_ring) - min(s.stall_ring) <= lim.stall_tol_rad
        else:
            s.stall_count = 0
        if s.sat_m_count >= lim.saturation_samples:
            return FaultCode.V_M_SATURATED
        if s.sat_p_count >= lim.saturation_samples:
            return FaultCode.V_P_SATURATED
        if stalled:
            return FaultCode.MOTOR_STALL
        return FaultCode.NONE


_CODES = tuple(FaultCode)[1:]


def _worst(active: int, stage: Stage) -> tuple[FaultCode, Reaction]:
    """The active code with the highest reaction in ``stage`` (lowest code on ties)."""
    code, reaction = FaultCode.NONE, Reaction.NONE
    column = int(stage)
    for c in _CODES:
        if active >> c & 1:
            r = POLICY[c][column]
            if r > reaction:
                code, reaction = c, r
    return code, reaction
