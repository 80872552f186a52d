"""The whole design pipeline: identified link -> ``ControllerParameters`` + ``DesignReport``.

Block by block (``docs/design.md``)::

    servo C1, C2 (eq. 15)    servo.design_servo      poles (s+a)^2 (s+b)^2
    outer loop C (eq. 17)    outer.design_outer      first-mode poles far left
    filters F_i (eqs. 18-19) piezo.filter_bank       sign from the piezo gains
    gain K_p                 piezo.design_kp         root locus, min damping
    decoupling (eq. 12)      1 / (n K_m)
    switching (eq. 20)       switching.design_switching   simulation of the rig

then the checks that refuse what cannot work (``DesignError``): every loop stable,
``Kc, lambda > 0`` and positive coupling gains (passivity), stage 2 damping every mode,
the sampled loops stable, the move ending on target.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from flexlink.control.parameters import ControllerParameters, OuterLoopParameters
from flexlink.design import margins as mg
from flexlink.design.outer import FIRST, OuterDesign, design_outer, stage1_poles
from flexlink.design.outer_constraint import MoveConstraint, MoveMetrics
from flexlink.design.piezo import PiezoDesign, Stage2Poles, bandpass_bank, design_kp, filter_bank
from flexlink.design.sampled import SampledLoop, fast_pole_damping, sampled_loops
from flexlink.design.servo import ServoDesign, design_servo
from flexlink.design.spec import DesignError, DesignSpec
from flexlink.design.spillover import RobustStage2, extrapolated_plant, robust_stage2, spillover_report
from flexlink.design.stage2_loops import SampledStage2
from flexlink.design.switching import SwitchingDesign, design_switching
from flexlink.design.tracking import damping_ratio
from flexlink.design.verify import Verification, verify
from flexlink.model.identified import IdentifiedLink
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.model.platform import plant_from_identified

Progress = Callable[[str, int, int], None]
"""``progress(stage, done, total)``: the design's progress callback."""


@dataclass(frozen=True)
class ModeDamping:
    """Damping ratio of one mode: braked open loop (eq. 26), in stage 1 and in stage 2.

    Stage 1's value for mode 1 is the least damped of the four first-mode poles.
    """

    mode: int
    omega_rad_s: float
    open_loop: float
    stage1: float
    stage2: float


@dataclass(frozen=True)
class DesignReport:
    """Everything the design computed, the controller parameters first."""

    name: str
    parameters: ControllerParameters
    spec: DesignSpec
    ident: IdentifiedLink
    plant: FlexibleLinkPlant
    servo: ServoDesign
    outer: OuterDesign
    piezo: PiezoDesign
    switching: SwitchingDesign | None
    stage1_poles: np.ndarray
    stage1_labels: np.ndarray
    stage2_poles: np.ndarray
    mode_damping: tuple[ModeDamping, ...]
    margins: tuple[mg.LoopMargins, ...]
    sampled: tuple[SampledLoop, SampledLoop]
    spillover: RobustStage2 | None = None
    spillover_note: str = "off"
    verification: Verification | None = None
    verification_note: str = ""
    move: tuple[MoveMetrics, MoveConstraint] | None = None

    @property
    def first_mode_poles(self) -> np.ndarray:
        return self.stage1_poles[self.stage1_labels == FIRST]


def _mode_damping(
    ident: IdentifiedLink, s1: np.ndarray, labels: np.ndarray, s2_tracker: Stage2Poles, kp: float
) -> tuple[ModeDamping, ...]:
    s2 = s2_tracker.mode_damping(kp)
    out = []
    for i, m in enumerate(ident.modes):
        group = FIRST if i == 0 else 10 + i
        stage1 = float(np.min(damping_ratio(s1[labels == group])))
        out.append(ModeDamping(i + 1, m.omega_rad_s, m.damping_ratio, stage1, float(s2[i])))
    return tuple(out)


MARGINAL_RADIUS = 1.0 + 1e-6
"""Before the search the probe's gains are ~0, so an undamped mode (zeta = 0) sits on |z| = 1 (to ~1e-7 per
sample, an e-fold in hours): allowed there; the designed loops are checked strictly afterwards."""


def _check_sampled(
    sampled: tuple[SampledLoop, SampledLoop], ts: float, fast_pole_rad_s: float, marginal_ok: bool = False
) -> None:
    for loop in sampled:
        if not (loop.stable or (marginal_ok and loop.spectral_radius <= MARGINAL_RADIUS)):
            raise DesignError(
                f"the sampled {loop.name} loop is unstable at Ts = {ts:g} s (spectral radius "
                f"{loop.spectral_radius:.6f}): sample faster or ask for slower poles"
            )
    fast = fast_pole_damping(sampled[0], fast_pole_rad_s)
    if not fast >= 0.5:
        raise DesignError(
            f"sample time too long for the servo's fast poles: at Ts = {ts:g} s the sampled fast pair has damping "
            f"{fast:.3g} < 0.5; sample faster or lower servo_fast_pole_rad_s"
        )


MOVE_HORIZON_BT = 60.0
"""The move checked by the outer-loop constraint lasts ``MOVE_HORIZON_BT / b`` (6.7 s on the paper's link)."""
MIN_MODE_TO_SERVO = 1e-3
"""Refuse a first mode slower than ``MIN_MODE_TO_SERVO`` times the servo's dominant pole."""


def _check_mode_scale(ident: IdentifiedLink, dominant_pole_rad_s: float) -> None:
    w1 = float(np.min(ident.omega_rad_s))
    if w1 < MIN_MODE_TO_SERVO * dominant_pole_rad_s:
        period_h = 2.0 * np.pi / w1 / 3600.0
        raise DesignError(
            f"the first mode (w = {w1:.3g} rad/s, a period of {period_h:.3g} h) is more than 1000 times slower than "
            f"the servo's dominant pole b = {dominant_pole_rad_s:.4g} rad/s: no move is long enough for either stage "
            "to act on it; check the model's values and units (lengths in m, EI in N m^2, frequencies in rad/s)"
        )


def design_controller(
    ident: IdentifiedLink,
    plant: FlexibleLinkPlant | None = None,
    spec: DesignSpec | None = None,
    name: str = "identified",
    with_switching: bool = True,
    progress: Progress | None = None,
) -> DesignReport:
    """Design the complete two-stage controller for ``ident`` (module docstring).

    ``plant`` is the rig model used for the sampled-loop checks and the switching
    simulation (default ``plant_from_identified(ident)``); its limits bound the servo.
    ``with_switching=False`` skips the simulation (default switching parameters).

    Every check that needs no search runs first (passivity, the servo's sample-time
    limits, the filters' reach, the sampled servo's fast poles), so a design that cannot
    work is refused in well under a second; then the outer-loop search (bounded: a
    17 x 17 grid and two Nelder-Mead runs of at most 300 evaluations), ``K_p`` and the
    switching simulation. ``progress(stage, done, total)`` is called along the way.
    """
    spec = spec or DesignSpec()
    plant = plant or plant_from_identified(ident)
    ts = spec.sample_time_s
    if any(m.coupling_gain <= 0 for m in ident.modes):
        raise DesignError("passivity condition violated: every coupling_gain k_i must be positive")
    servo = design_servo(
        ident.motor_gain,
        ident.motor_pole,
        ts,
        plant.motor.V_m_max,
        step_rad=spec.step_rad,
        fast_pole_rad_s=spec.servo_fast_pole_rad_s,
        dominant_pole_rad_s=spec.servo_dominant_pole_rad_s,
        settling_time_s=spec.servo_settling_time_s,
        initial_voltage_V=spec.initial_voltage_V,
    )
    _check_mode_scale(ident, servo.dominant_pole_rad_s)
    bank = filter_bank(ident, ts, spec.method)
    probe = ControllerParameters(
        servo=servo.parameters,
        outer=OuterLoopParameters(Kc=1e-9, lam=1.0),
        piezo=bandpass_bank(ident, kp=1e-9),
        decoupling_V_per_N_m=1.0 / plant.motor.nKm_N_m_per_V,
        sample_time_s=ts,
        method=spec.method,
        V_m_max=plant.motor.V_m_max,
        V_p_max=plant.V_p_max,
    )
    _check_sampled(sampled_loops(plant, probe), ts, servo.fast_pole_rad_s, marginal_ok=True)
    fixed_outer = None if spec.outer_Kc is None else (spec.outer_Kc, spec.outer_lambda)
    move = None
    if fixed_outer is None and spec.outer_constraint == "paper":
        move = MoveConstraint(plant, probe, spec.step_rad, MOVE_HORIZON_BT / servo.dominant_pole_rad_s)
    outer = design_outer(
        ident, servo.parameters, fixed_outer, progress=progress, admissible=None if move is None else move.admissible
    )
    try:
        ext = extrapolated_plant(ident, spec.spillover_modes, spec.spillover_damping)
        ext_note = ""
    except ValueError as exc:
        ext, ext_note = None, f"beam-theory extrapolation unavailable: {exc}"
    robust, spill_loop, spill_note = bank, None, "off"
    if spec.spillover == "robust":
        if ext is None:
            spill_note = f"{ext_note}; stage 2 designed on the identified modes only"
        else:
            robust, spill_loop = robust_stage2(ident, bank, ext, ts, spec.method)
            spill_note = "robust"
    sampled2 = SampledStage2(ident.piezo_ss(), robust, ts, spec.method)
    admissible = None if spill_loop is None or spec.kp is not None else spill_loop.admissible
    piezo = design_kp(ident, robust, spec.kp_objective, spec.kp, poles_at=sampled2.poles, admissible=admissible)
    params = ControllerParameters(
        servo=servo.parameters,
        outer=outer.parameters,
        piezo=piezo.parameters,
        decoupling_V_per_N_m=1.0 / plant.motor.nKm_N_m_per_V,
        sample_time_s=ts,
        method=spec.method,
        V_m_max=plant.motor.V_m_max,
        V_p_max=plant.V_p_max,
    )
    s1, labels = stage1_poles(ident, servo.parameters, outer.parameters)
    tracker2 = Stage2Poles(ident, piezo.parameters)
    s2 = tracker2(piezo.parameters.kp)
    modes = _mode_damping(ident, s1, labels, tracker2, piezo.parameters.kp)
    for md in modes:
        if md.stage2 <= md.open_loop:
            raise DesignError(
                f"mode {md.mode} (w = {md.omega_rad_s:.4g} rad/s) is outside the filters' reach: stage 2 leaves its "
                f"damping at {md.stage2:.3g} (open loop {md.open_loop:.3g}); check the sign of its piezo_gain and "
                "whether neighbouring modes are too close in frequency"
            )
    loop_margins = (
        mg.margins("servo (at V_c)", mg.servo_loop(servo.parameters, ident.motor_gain, ident.motor_pole)),
        mg.margins("outer (at theta_m*)", mg.outer_loop(ident, servo.parameters, outer.parameters)),
        mg.margins("stage 2 (at V_p)", mg.stage2_loop(ident, piezo.parameters)),
    )
    sampled = sampled_loops(plant, params)
    _check_sampled(sampled, ts, servo.fast_pole_rad_s)
    spillover = None
    if spill_loop is not None:
        spillover = spillover_report(spill_loop, piezo.parameters, bank, ts, spec.method, spec.spillover_damping)
    verification = verify(ext, params) if ext is not None else None
    switching = None
    if with_switching:
        if progress:
            progress("switching", 0, 1)
        switching = design_switching(plant, params, spec.step_rad, outer.criterion_per_s, float(np.min(-s2.real)))
        if progress:
            progress("switching", 1, 1)
        params = replace(params, switching=switching.parameters)
    return DesignReport(
        name=name,
        parameters=params,
        spec=spec,
        ident=ident,
        plant=plant,
        servo=servo,
        outer=outer,
        piezo=piezo,
        switching=switching,
        stage1_poles=s1,
        stage1_labels=labels,
        stage2_poles=s2,
        mode_damping=modes,
        margins=loop_margins,
        sampled=sampled,
        spillover=spillover,
        spillover_note=spill_note,
        verification=verification,
        verification_note=ext_note,
        move=None if move is None else (move.metrics(outer.parameters.Kc, outer.parameters.lam), move),
    )


__all__ = ["DesignError", "DesignReport", "DesignSpec", "ModeDamping", "design_controller"]
