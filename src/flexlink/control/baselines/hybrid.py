"""Simultaneous hybrid: stage 1 (Fig. 3) and stage 2 (Fig. 4, eq. 27) both active, no switch, no brake.

The motor runs the outer loop, the servo and the decoupling on the strain reading
while the PEA damps the tip speed whenever the vibrometer sees the tip. The paper rules
this out because the PEA's moment distorts the strain reading that stage 1 feeds back
(``flexlink.analysis.simultaneous`` has the linear loop); this baseline measures what
that costs in a move.
"""

from __future__ import annotations

from flexlink.control.baselines.base import BaselineController
from flexlink.control.controller import Measurement
from flexlink.control.parameters import ControllerParameters
from flexlink.control.stages import STAGE1_ZERO, Stage1, Stage2


class SimultaneousHybrid(BaselineController):
    """``V_m`` from stage 1 and ``V_p`` from stage 2 at every sample."""

    def __init__(self, params: ControllerParameters) -> None:
        super().__init__(params.sample_time_s, params.V_m_max, params.V_p_max)
        self.params = params
        self.stage1 = Stage1.from_continuous(
            params.servo, params.outer, params.decoupling_V_per_N_m, params.sample_time_s, params.method
        )
        self.stage2 = Stage2.from_continuous(params.piezo, params.sample_time_s, params.method)
        self.reset_state()

    def reset_state(self) -> None:
        self.s1 = STAGE1_ZERO
        self.s2 = self.stage2.zero_state

    def control(self, m: Measurement) -> tuple[float, float]:
        V_m, self.s1 = self.stage1.step(self.s1, self.reference_rad, m.theta_m, m.gamma_coup)
        V_p = 0.0
        if m.v_tip_valid:
            V_p, self.s2 = self.stage2.step(self.s2, m.v_tip)
        return V_m, V_p


__all__ = ["SimultaneousHybrid"]
