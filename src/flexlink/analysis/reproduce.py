"""Everything ``flexlink reproduce`` computes: the paper's claims on its platform.

Pure computation: returns numbers and simulation results; writing them is
``flexlink.analysis.report``'s job.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import control as ct
import numpy as np

from flexlink.analysis import loops
from flexlink.analysis.rootlocus import RootLocus, root_locus
from flexlink.control.controller import TwoStageController
from flexlink.control.paper import PAPER_OUTER, PAPER_PIEZO, PAPER_SERVO, paper_controller_parameters
from flexlink.control.parameters import ControllerParameters, PiezoParameters
from flexlink.design.piezo import bandpass_bank
from flexlink.model.identified import IdentifiedLink, paper_identified_link
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.model.platform import paper_platform
from flexlink.sim.result import SimulationResult
from flexlink.sim.simulator import simulate

STEP_RAD = 0.5
DURATION_S = 8.0
THETA_TIMES_S = (0.5, 1.0, 2.0, 3.0)


@dataclass(frozen=True)
class Reproduction:
    sample_time_s: float
    servo_poles: np.ndarray
    stage1_poles: np.ndarray
    stage1_open_loop_modes: np.ndarray
    theta_m_at: dict[str, float]
    switch_time_s: float
    switch_time_paper_rule_s: float
    theta_m_at_paper_switch: float
    filters_paper: PiezoParameters
    filters_computed: PiezoParameters
    filters_max_rel_error: float
    kp: float
    stage2_open_loop_poles: np.ndarray
    stage2_closed_loop_poles: np.ndarray
    min_damping_open: float
    min_damping_closed: float
    stable_kp_range: tuple[float, float]
    stable_kp_range_no_filters: tuple[float, float]
    tip_speed_peak_with_stage2: float
    tip_speed_peak_without_stage2: float
    locus_filters: RootLocus
    locus_no_filters: RootLocus
    with_stage2: SimulationResult
    without_stage2: SimulationResult
    paper_rule: SimulationResult


def servo_closed_loop(ident: IdentifiedLink) -> ct.StateSpace:
    """Eqs. (21)-(23): ``theta_m* -> theta_m`` of the decoupled motor under the 2DOF servo."""
    motor = ct.ss(ident.motor_tf(), inputs="V_c", outputs="theta_m")
    err = ct.summing_junction(inputs=["theta_m_ref", "-theta_m"], output="e")
    return ct.interconnect([motor, loops.servo_ss(PAPER_SERVO), err], inputs="theta_m_ref", outputs="theta_m")


def _filters_rel_error(a: PiezoParameters, b: PiezoParameters) -> float:
    worst = 0.0
    for (na, da), (nb, db) in zip(a.filters, b.filters, strict=True):
        ca = np.array([*na, *da], dtype=float)
        cb = np.array([*nb, *db], dtype=float)
        nz = np.abs(ca) > 0
        worst = max(worst, float(np.max(np.abs(cb[nz] - ca[nz]) / np.abs(ca[nz]))))
    return worst


def tip_speed_peak_after_switch(result: SimulationResult, start_s: float = 1.5, stop_s: float = 2.0) -> float:
    """Peak ``|v_tip|`` between ``start_s`` and ``stop_s`` after the first switch [m/s]."""
    t_sw = result.switch_time_s
    return float(np.max(np.abs(result.window("v_tip", t_sw + start_s, t_sw + stop_s))))


def reproduce_paper(
    plant: FlexibleLinkPlant | None = None,
    params: ControllerParameters | None = None,
    n_locus: int = 300,
) -> Reproduction:
    """Compute every claim of the paper on its identified platform."""
    ident = paper_identified_link()
    plant = plant or paper_platform()
    params = params or paper_controller_parameters(plant.motor)

    servo_p = loops.poles(servo_closed_loop(ident))
    s1 = loops.stage1_closed_loop_identified(ident, PAPER_SERVO, PAPER_OUTER)
    s1_poles = loops.hidden_origin_mode_removed(loops.poles(s1))

    computed = bandpass_bank(ident, kp=PAPER_PIEZO.kp)
    p2 = loops.stage2_plant_identified(ident)
    p2_open = loops.poles(p2)
    s2_poles = loops.poles(loops.stage2_closed_loop(p2, PAPER_PIEZO))
    kp_range = loops.stable_gain_range(lambda k: loops.stage2_closed_loop(p2, PAPER_PIEZO, k), PAPER_PIEZO.kp)
    kp_range_nf = loops.stable_gain_range(lambda k: loops.stage2_closed_loop_unfiltered(p2, k), 1e-6)

    with_s2 = simulate(plant, TwoStageController(params), STEP_RAD, DURATION_S)
    without_s2 = simulate(plant, TwoStageController(params, stage2_enabled=False), STEP_RAD, DURATION_S)
    paper_params = replace(params, switching=replace(params.switching, rule="paper"))
    paper_rule = simulate(plant, TwoStageController(paper_params), STEP_RAD, DURATION_S)

    locus_f = root_locus(
        lambda k: loops.stage2_closed_loop(p2, PAPER_PIEZO, k), np.linspace(0.0, 1.3 * kp_range[1], n_locus)
    )
    hi_nf = max(kp_range_nf[1], 1.0)
    locus_nf = root_locus(lambda k: loops.stage2_closed_loop_unfiltered(p2, k), np.linspace(0.0, 20 * hi_nf, n_locus))
    return Reproduction(
        sample_time_s=params.sample_time_s,
        servo_poles=servo_p,
        stage1_poles=s1_poles,
        stage1_open_loop_modes=np.concatenate([np.roots(m.coupling_den) for m in ident.modes]),
        theta_m_at={f"{t:.1f}": with_s2.at("theta_m", t) for t in THETA_TIMES_S},
        switch_time_s=with_s2.switch_time_s,
        switch_time_paper_rule_s=paper_rule.switch_time_s,
        theta_m_at_paper_switch=paper_rule.at("theta_m", paper_rule.switch_time_s),
        filters_paper=PAPER_PIEZO,
        filters_computed=computed,
        filters_max_rel_error=_filters_rel_error(PAPER_PIEZO, computed),
        kp=PAPER_PIEZO.kp,
        stage2_open_loop_poles=p2_open,
        stage2_closed_loop_poles=s2_poles,
        min_damping_open=loops.min_modal_damping(p2_open),
        min_damping_closed=loops.min_modal_damping(s2_poles),
        stable_kp_range=kp_range,
        stable_kp_range_no_filters=kp_range_nf,
        tip_speed_peak_with_stage2=tip_speed_peak_after_switch(with_s2),
        tip_speed_peak_without_stage2=tip_speed_peak_after_switch(without_s2),
        locus_filters=locus_f,
        locus_no_filters=locus_nf,
        with_stage2=with_s2,
        without_stage2=without_s2,
        paper_rule=paper_rule,
    )
