"""The switching supervisor (Fig. 6, eq. 20) as a block with explicit state.

Lifecycle: ``IDLE -> STAGE1 -> BRAKE -> STAGE2 -> DONE``; a new set-point from
``IDLE``, ``DONE``, ``BRAKE`` or ``STAGE2`` starts ``STAGE1`` again.
``FAULT`` is latched by the runtime (safe state: motor off, brake on, PEA off).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

from flexlink.control.parameters import SwitchingParameters


class Stage(IntEnum):
    IDLE = 0
    STAGE1 = 1
    BRAKE = 2
    STAGE2 = 3
    DONE = 4
    FAULT = 5


@dataclass(slots=True)
class SupervisorState:
    """What the supervisor remembers between samples."""

    stage: Stage = Stage.IDLE
    samples_in_stage: int = 0
    abs_V_m: list[float] = field(default_factory=list)
    hold_count: int = 0
    quiet_count: int = 0

    def enter(self, stage: Stage) -> None:
        self.stage = stage
        self.samples_in_stage = 0
        self.abs_V_m.clear()
        self.hold_count = 0
        self.quiet_count = 0

    def copy(self) -> SupervisorState:
        return SupervisorState(self.stage, self.samples_in_stage, list(self.abs_V_m), self.hold_count, self.quiet_count)


@dataclass(frozen=True)
class Supervisor:
    """Switching decisions in samples, from ``SwitchingParameters`` and the sample time."""

    N: int
    mu: float
    guarded: bool
    position_tol_rad: float
    hold_samples: int
    brake_samples: int
    done_v_tip_m_s: float
    done_hold_samples: int
    stage2_timeout_samples: int

    @classmethod
    def from_parameters(cls, p: SwitchingParameters, sample_time_s: float) -> Supervisor:
        def samples(seconds: float) -> int:
            return max(1, round(seconds / sample_time_s))

        return cls(
            N=int(p.N),
            mu=p.mu,
            guarded=p.rule == "guarded",
            position_tol_rad=p.position_tol_rad,
            hold_samples=samples(p.hold_s),
            brake_samples=samples(p.brake_s),
            done_v_tip_m_s=p.done_v_tip_m_s,
            done_hold_samples=samples(p.done_hold_s),
            stage2_timeout_samples=samples(p.stage2_timeout_s),
        )

    def motor_settled(self, state: SupervisorState, V_m: float) -> bool:
        """Eq. (20): the mean of ``|V_m|`` over the last ``N`` stage-1 samples is ``<= mu``."""
        window = state.abs_V_m
        window.append(abs(V_m))
        if len(window) > self.N:
            del window[0]
        return len(window) == self.N and sum(window) <= self.mu * self.N

    def should_switch(self, state: SupervisorState, V_m: float, position_error_rad: float, v_tip_valid: bool) -> bool:
        """Called once per stage-1 sample with the motor voltage of that sample."""
        settled = self.motor_settled(state, V_m)
        if not self.guarded:
            return settled
        if settled and abs(position_error_rad) <= self.position_tol_rad and v_tip_valid:
            state.hold_count += 1
        else:
            state.hold_count = 0
        return state.hold_count >= self.hold_samples

    def vibration_gone(self, state: SupervisorState, v_tip: float, v_tip_valid: bool) -> bool:
        """Called once per stage-2 sample: quiet for long enough, or out of time.

        Only a valid reading counts as quiet: a vibrometer that cannot see the tip says
        nothing about the vibration, so stage 2 then ends on its timeout.
        """
        quiet = v_tip_valid and abs(v_tip) <= self.done_v_tip_m_s
        state.quiet_count = state.quiet_count + 1 if quiet else 0
        return state.quiet_count >= self.done_hold_samples or state.samples_in_stage >= self.stage2_timeout_samples
