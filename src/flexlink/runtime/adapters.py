"""What the real-time loop steps once per cycle: the safety supervisor behind ``CycleController``.

``SafetyController`` turns a ``RigSample`` into the safety supervisor's ``RigReading``
(``flexlink.control.safety``: every check, reaction and fault code is documented
there and in ``docs/faults.md``) and its output into a ``CycleOutput``. It uses the
host-loop variant ``flexlink.control.safety_host.HostSafetySupervisor``: a held
reading repeats the last command without a controller step, and an implausible
encoder jump is treated as an invalid reading. A rig sample
that is not new is a lost packet; the loop's overrun flag is passed on as is.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

from flexlink.control.controller import TwoStageController
from flexlink.control.safety import FaultCode, RigReading, SafetyConfig
from flexlink.control.safety_host import HostSafetySupervisor
from flexlink.runtime.rig import RigSample

SAFE_V_m = 0.0
SAFE_V_p = 0.0
SAFE_BRAKE = True


class CycleOutput(NamedTuple):
    """One cycle's decision: actuator commands, stage, fault code (0: none) and its reaction."""

    V_m: float
    V_p: float
    brake: bool
    stage: int
    fault: int
    reaction: int


class CycleController(Protocol):
    sample_time_s: float

    def set_reference(self, theta_t_ref_rad: float) -> None: ...

    def step(self, sample: RigSample, now_s: float, overrun: bool) -> CycleOutput: ...

    def advance_missed(self, n_samples: int) -> None:
        """Keep the controller's discrete time base over deadlines the loop skipped."""
        ...

    def trip(self) -> None:
        """Latch a fault from outside (the loop's ``fault`` overrun policy)."""
        ...

    def fault_name(self, fault: int) -> str: ...


class SafetyController:
    """``SafetySupervisor`` around a ``TwoStageController``, fed from a ``Rig``."""

    def __init__(
        self,
        controller: TwoStageController,
        config: SafetyConfig | None = None,
        rate_max_rad_s: float = 20.0,
        accel_max_rad_s2: float = 5.0e3,
    ) -> None:
        self.safety = HostSafetySupervisor(controller, config, rate_max_rad_s, accel_max_rad_s2)
        self.sample_time_s = controller.sample_time_s

    def set_reference(self, theta_t_ref_rad: float) -> None:
        self.safety.set_reference(theta_t_ref_rad)

    def trip(self) -> None:
        self.safety.trip(FaultCode.EXTERNAL)

    def advance_missed(self, n_samples: int) -> None:
        self.safety.advance_missed(n_samples)

    @staticmethod
    def fault_name(fault: int) -> str:
        return FaultCode(fault).name.lower()

    def step(self, sample: RigSample, now_s: float, overrun: bool) -> CycleOutput:
        th, ga, vt = sample.theta_m, sample.gamma_coup, sample.v_tip
        reading = RigReading(
            theta_m=th.value,
            theta_m_t_s=th.time_s,
            gamma_coup=ga.value,
            gamma_coup_t_s=ga.time_s,
            v_tip=vt.value,
            v_tip_t_s=vt.time_s,
            v_tip_valid=vt.valid,
            theta_m_valid=th.valid,
            gamma_coup_valid=ga.valid,
            estop=sample.estop,
            drive_tripped=sample.drive_tripped,
            packet_lost=not sample.fresh,
            overrun=overrun,
        )
        out = self.safety.step(reading, now_s)
        cmd = out.command
        return CycleOutput(cmd.V_m, cmd.V_p, cmd.brake, int(cmd.stage), int(out.fault), int(out.reaction))
