"""The assembled two-stage controller (Fig. 6): one ``step(measurement) -> command`` per sample.

This object is what the simulator calls, what a real-time loop calls against a rig, and
what the C export translates. Its state lives in ``ControllerState`` (``snapshot`` /
``restore`` give replay); its behaviour lives in the frozen blocks ``Stage1``,
``Stage2`` and ``Supervisor``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple

from flexlink.control.blocks import ZERO_STATE, State2
from flexlink.control.parameters import ControllerParameters
from flexlink.control.reference import profiled_reference
from flexlink.control.stages import STAGE1_ZERO, Stage1, Stage1State, Stage2
from flexlink.control.supervisor import Stage, Supervisor, SupervisorState


class Measurement(NamedTuple):
    """One sample of the rig's sensors."""

    theta_m: float
    """Motor angle from the encoder [rad]."""
    gamma_coup: float
    """Coupling torque from the strain gauge [N m]."""
    v_tip: float = 0.0
    """Tip speed from the laser vibrometer [m/s]; meaningful only when ``v_tip_valid``."""
    v_tip_valid: bool = False
    """The vibrometer sees the tip (the link is at the target angle)."""


class Command(NamedTuple):
    """What the controller drives in one sample."""

    V_m: float
    """Motor voltage [V], within +/- ``V_m_max``."""
    V_p: float
    """PEA voltage [V], within +/- ``V_p_max``."""
    brake: bool
    """Brake engaged."""
    stage: Stage
    """Stage after this sample's decisions (the switch sample is ``BRAKE``)."""


@dataclass(slots=True)
class ControllerState:
    """Everything the controller remembers between samples."""

    stage1: Stage1State = STAGE1_ZERO
    stage2: tuple[State2, ...] = ()
    supervisor: SupervisorState = field(default_factory=SupervisorState)
    reference_rad: float = 0.0
    """The tip set-point [rad]: where the move ends."""
    new_reference: bool = False
    reference_start_rad: float = 0.0
    """Where the reference profile of the current move started [rad]."""
    profile_samples: int = 0
    """Stage-1 samples into the reference profile (stops counting at its end)."""

    def copy(self) -> ControllerState:
        """Every field kept; the supervisor's mutable state copied (the block states are tuples)."""
        return replace(self, supervisor=self.supervisor.copy())


def _clip(value: float, limit: float) -> float:
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value


class TwoStageController:
    """Stage 1, stage 2 and the supervisor of Fig. 6, advanced once per sample."""

    def __init__(self, params: ControllerParameters, stage2_enabled: bool = True) -> None:
        self.params = params
        self.sample_time_s = params.sample_time_s
        self.stage1 = Stage1.from_continuous(
            params.servo, params.outer, params.decoupling_V_per_N_m, params.sample_time_s, params.method
        )
        self.stage2 = Stage2.from_continuous(params.piezo, params.sample_time_s, params.method)
        self.supervisor = Supervisor.from_parameters(params.switching, params.sample_time_s)
        self.profile_length_samples = params.reference.move_time_s / params.sample_time_s
        """Samples the reference profile takes (``flexlink.control.reference``; 0: a step)."""
        self.stage2_enabled = stage2_enabled
        self.state = ControllerState(stage2=self.stage2.zero_state)

    @property
    def stage(self) -> Stage:
        return self.state.supervisor.stage

    def reset(self) -> None:
        """Back to ``IDLE`` with every block at rest."""
        self.state = ControllerState(stage2=self.stage2.zero_state)

    def snapshot(self) -> ControllerState:
        return self.state.copy()

    def restore(self, state: ControllerState) -> None:
        self.state = state.copy()

    @property
    def profiled_reference_rad(self) -> float:
        """The tip reference stage 1 follows at the next sample [rad]."""
        st = self.state
        return profiled_reference(
            st.reference_start_rad, st.reference_rad, st.profile_samples, self.profile_length_samples
        )

    def set_reference(self, theta_t_ref_rad: float) -> None:
        """New tip set-point [rad]; a move starts at the next ``step``.

        The reference profile of the new move starts where the reference is now, so a
        set-point changed during stage 1 retargets the move in progress.
        """
        theta_t_ref_rad = float(theta_t_ref_rad)
        if not math.isfinite(theta_t_ref_rad):
            raise ValueError(f"set-point must be a finite angle in rad, got {theta_t_ref_rad!r}")
        st = self.state
        if st.supervisor.stage == Stage.STAGE1 and not st.new_reference:
            if theta_t_ref_rad != st.reference_rad:  # retarget the move in progress
                st.reference_start_rad = self.profiled_reference_rad
                st.profile_samples = 0
                st.reference_rad = theta_t_ref_rad
            return
        if theta_t_ref_rad != st.reference_rad or st.supervisor.stage == Stage.IDLE:
            st.reference_start_rad = self.profiled_reference_rad
            st.profile_samples = 0
            st.reference_rad = theta_t_ref_rad
            st.new_reference = True

    def step(self, m: Measurement, allow_switch: bool = True) -> Command:
        """One sample: sensors in, limited actuator commands out.

        ``allow_switch=False`` keeps eq. (20)'s window running but refuses the switch to
        stage 2 this sample (the safety layer's veto while the vibrometer is unusable).
        """
        st = self.state
        sup = st.supervisor
        if st.new_reference:
            st.new_reference = False
            if sup.stage != Stage.STAGE1:
                # a new move restarts C(s)'s integrator: frozen since the switch, it holds the
                # integral of the still-vibrating link's Gamma_coup, an offset nothing removes
                st.stage1 = (ZERO_STATE, st.stage1[1], st.stage1[2])
            sup.enter(Stage.STAGE1)
        elif sup.stage == Stage.BRAKE and sup.samples_in_stage >= self.supervisor.brake_samples:
            sup.enter(Stage.STAGE2 if self.stage2_enabled else Stage.DONE)
            st.stage2 = self.stage2.zero_state

        V_m = 0.0
        V_p = 0.0
        brake = True
        stage = sup.stage
        if stage == Stage.STAGE1:
            brake = False
            reference_rad = self.profiled_reference_rad
            if st.profile_samples < self.profile_length_samples:
                st.profile_samples += 1
            V_m, st.stage1 = self.stage1.step(st.stage1, reference_rad, m.theta_m, m.gamma_coup)
            V_m = _clip(V_m, self.params.V_m_max)
            settled = self.supervisor.should_switch(sup, V_m, st.reference_rad - m.theta_m, m.v_tip_valid)
            if settled and allow_switch:
                sup.enter(Stage.BRAKE)
                V_m = 0.0
                brake = True
        elif stage == Stage.STAGE2:
            if m.v_tip_valid:
                V_p, st.stage2 = self.stage2.step(st.stage2, m.v_tip)
            if self.supervisor.vibration_gone(sup, m.v_tip, m.v_tip_valid):
                sup.enter(Stage.DONE)
                V_p = 0.0
        sup.samples_in_stage += 1
        return Command(V_m, _clip(V_p, self.params.V_p_max), brake, sup.stage)
