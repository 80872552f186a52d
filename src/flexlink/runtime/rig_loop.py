"""The rig-side fast loop: the controller and its safety supervisor inside the rig process.

With ``LoopMode.RIG`` the emulator (or a real rig's front end) closes the 1 kHz loop
itself: every sample it reads its sensors, steps ``SafetySupervisor`` around the
``TwoStageController`` and applies the limited command. The host only streams
set-points, arms and disarms, and receives decimated telemetry, so a stalled host
costs telemetry, never control: the sensors are local, always fresh, and a sample
is never late for the controller.
"""

from __future__ import annotations

from collections.abc import Callable

from flexlink.control.controller import Measurement, TwoStageController
from flexlink.control.parameters import ControllerParameters
from flexlink.control.safety import RigReading, SafetyConfig, SafetySupervisor
from flexlink.control.supervisor import Stage
from flexlink.runtime.adapters import CycleOutput


class RigLoop:
    """One session's controller and safety supervisor, stepped on the rig's own samples."""

    fault_stage = int(Stage.FAULT)

    def __init__(self, params: ControllerParameters, config: SafetyConfig | None = None, name: str = "") -> None:
        self.params = params
        self.config = config
        self.name = name
        self.sample_time_s = params.sample_time_s
        self.supervisor = SafetySupervisor(TwoStageController(params), config)

    def reset(self) -> None:
        """Power-on state (at ARM): controller idle, every counter and latch cleared."""
        self.supervisor.reset()

    def set_reference(self, theta_t_ref_rad: float) -> None:
        self.supervisor.set_reference(theta_t_ref_rad)

    def step(self, m: Measurement, t_s: float) -> CycleOutput:
        """One sample on the readings ``m`` sampled at ``t_s`` (the rig's clock)."""
        reading = RigReading.at(t_s, m.theta_m, m.gamma_coup, m.v_tip, bool(m.v_tip_valid))
        out = self.supervisor.step(reading, t_s)
        c = out.command
        return CycleOutput(c.V_m, c.V_p, c.brake, int(c.stage), int(out.fault), int(out.reaction))


RigLoopFactory = Callable[[], RigLoop]
