"""What the studio computes for one setting of its knobs: parameters, poles, the switched response.

No web code here: ``LiveDesigner`` turns ``Knobs`` (the values of the page's controls)
into ``ControllerParameters`` with the design package's own laws, then computes every
view the page shows:

* stage-1 closed-loop poles (Fig. 3) at the knob's servo speed and ``C(s)`` (eq. 17),
  with the design's ``Stage1Poles`` tracker;
* the stage-2 root locus (Fig. 4, eq. 27) over ``K_p`` and the poles at the knob's
  ``K_p``; the loop matrix is affine in ``K_p``, so the locus costs one eigenvalue
  problem per gain and is recomputed only when the filters change;
* the switched, sampled response of the set-point sequence from the compiled kernel
  (``flexlink.simulate_compiled``: the same series as ``flexlink simulate``), per-move
  metrics (``flexlink.studio.moves``) and stability badges for the model and for a
  truth rig with many modes (``flexlink.analysis.robustness.linear_case``);
* a band over payload variants from the batch kernel (``flexlink.simulate_batch``).

The servo follows eq. (15) with poles ``(s + a)^2 (s + b)^2`` (``design.servo``), the
filters eqs. (18)-(19) with their bandwidth ``B_i = f w_i / sqrt(2)`` scaled by the
knob ``f`` (``f = 1`` is the paper's law, ``docs/paper-notes.md``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import (
    ControllerParameters,
    OuterLoopParameters,
    PiezoParameters,
    ReferenceProfile,
)
from flexlink.design.outer import FIRST, Stage1Poles
from flexlink.design.piezo import bandpass_bank, stage2_matrix
from flexlink.design.servo import design_servo
from flexlink.design.tracking import damping_ratio
from flexlink.model.identified import IdentifiedLink
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.studio.moves import MoveMetrics, move_metrics, parse_setpoints

PAYLOAD_BAND = (0.5, 0.75, 1.5, 2.0)
"""Payload scales of the robustness band, around the knob's own scale."""
RULES = ("guarded", "paper")


@dataclass(frozen=True)
class Knobs:
    """The page's controls, with units in the names."""

    servo_dominant_pole_rad_s: float
    outer_Kc: float
    outer_lambda: float
    kp: float
    bandwidth_factor: float = 1.0
    rule: str = "guarded"
    mu_V: float = 0.01
    N: int = 10
    position_tol_rad: float = 5e-4
    hold_s: float = 0.1
    move_time_s: float = 0.0
    """Duration of the minimum-jerk reference move (0: a step, as in the paper)."""
    setpoints: str = "0:0.5"
    payload_scale: float = 1.0
    truth_modes: int = 12
    sample_time_s: float = 1e-3
    duration_s: float = 10.0

    def __post_init__(self) -> None:
        for name in (
            "servo_dominant_pole_rad_s",
            "outer_Kc",
            "outer_lambda",
            "kp",
            "bandwidth_factor",
            "mu_V",
            "position_tol_rad",
            "sample_time_s",
            "duration_s",
        ):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {getattr(self, name)!r}")
        if not (math.isfinite(self.payload_scale) and self.payload_scale > 0):
            raise ValueError(f"payload_scale must be a positive number, got {self.payload_scale!r}")
        if self.rule not in RULES:
            raise ValueError(f"rule must be one of {RULES}, got {self.rule!r}")
        if int(self.N) != self.N or self.N < 1:
            raise ValueError(f"N must be a positive number of samples, got {self.N!r}")
        if int(self.truth_modes) != self.truth_modes or not 1 <= self.truth_modes <= 30:
            raise ValueError(f"truth_modes must be an integer from 1 to 30, got {self.truth_modes!r}")
        for name in ("hold_s", "move_time_s"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be >= 0 seconds, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class Locus:
    """Stage-2 root locus: poles (rows: gains) and the gains, plus the poles at the knob's ``K_p``."""

    kp: np.ndarray
    poles: np.ndarray
    at_kp: np.ndarray
    stable_kp_max: float


@dataclass(frozen=True)
class Badges:
    """Stability of both stages on the model and on the truth rig (continuous loops)."""

    model_stage1: bool
    model_stage2: bool
    truth_stage1: bool | None
    truth_stage2: bool | None
    truth_modes: int
    truth_stage2_min_damping: float | None


@dataclass(frozen=True)
class LiveResult:
    """Every view of one knob setting."""

    knobs: Knobs
    parameters: ControllerParameters
    stage1_poles: np.ndarray
    stage1_first_mode: np.ndarray
    locus: Locus
    response: object  # flexlink.sim.result.SimulationResult
    moves: tuple[MoveMetrics, ...]
    badges: Badges
    min_damping_stage1: float
    min_damping_stage2: float
    peaks: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Band:
    """Envelope of ``theta_t`` [rad] over payload variants (``scales``) on a common time grid."""

    t: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    scales: tuple[float, ...]
    settling_s: tuple[float, ...]
    truth: Badges | None = None


def filter_parameters(ident: IdentifiedLink, factor: float, kp: float) -> PiezoParameters:
    """One band-pass per mode, signs from the piezo gains (eq. 18), bandwidth scaled by ``factor``."""
    return bandpass_bank(ident, kp, factor)


class LiveDesigner:
    """The studio's model: a link, its plant and the defaults of ``flexlink design``."""

    def __init__(
        self,
        ident: IdentifiedLink,
        plant: FlexibleLinkPlant,
        defaults: ControllerParameters,
        physical: object | None = None,
        name: str = "model",
    ) -> None:
        self.ident, self.plant, self.defaults, self.name = ident, plant, defaults, name
        self.physical = physical
        self.theta_max_rad: float | None = None  # the model's set-point range (None: the default)
        self.extras: object | None = None  # the model file's extras (config.model_file.ModelExtras)
        self._stage1: dict[tuple[float, float], Stage1Poles] = {}
        self._locus: dict[tuple, tuple[np.ndarray, ...]] = {}
        self._truth: dict[tuple[float, int], FlexibleLinkPlant | None] = {}
        self._plants: dict[float, FlexibleLinkPlant] = {}
        self._steppers: dict[tuple[int, float], object] = {}
        self._default_knobs = self.default_knobs()

    def with_defaults(self, defaults: ControllerParameters) -> LiveDesigner:
        """The same link with another starting controller (after Tune, or a loaded controller)."""
        new = LiveDesigner(self.ident, self.plant, defaults, physical=self.physical, name=self.name)
        new.theta_max_rad, new.extras = self.theta_max_rad, self.extras
        new._truth, new._plants, new._steppers = self._truth, self._plants, self._steppers
        return new

    # ---- knobs <-> parameters -------------------------------------------------------------
    def default_knobs(self) -> Knobs:
        """The knobs that reproduce ``self.defaults`` (the design's parameters)."""
        p = self.defaults
        servo_b = _dominant_pole(p, self.ident)
        sw = p.switching
        return Knobs(
            servo_dominant_pole_rad_s=servo_b,
            outer_Kc=p.outer.Kc,
            outer_lambda=p.outer.lam,
            kp=p.piezo.kp,
            bandwidth_factor=_bandwidth_factor(p.piezo, self.ident),
            rule=sw.rule,
            mu_V=sw.mu,
            N=sw.N,
            position_tol_rad=sw.position_tol_rad,
            hold_s=sw.hold_s,
            move_time_s=p.reference.move_time_s,
            sample_time_s=p.sample_time_s,
        )

    def parameters(self, knobs: Knobs) -> ControllerParameters:
        """``ControllerParameters`` for ``knobs`` (raises ``ValueError`` naming the knob that cannot work)."""
        ts = knobs.sample_time_s
        base = getattr(self, "_default_knobs", None)
        same_servo = base is not None and (base.servo_dominant_pole_rad_s, base.sample_time_s) == (
            knobs.servo_dominant_pole_rad_s,
            ts,
        )
        if same_servo:
            servo = self.defaults.servo
        else:
            servo = design_servo(
                self.ident.motor_gain,
                self.ident.motor_pole,
                ts,
                self.plant.motor.V_m_max,
                dominant_pole_rad_s=knobs.servo_dominant_pole_rad_s,
            ).parameters
        if base is not None and base.bandwidth_factor == knobs.bandwidth_factor:
            piezo = replace(self.defaults.piezo, kp=knobs.kp)
        else:
            piezo = filter_parameters(self.ident, knobs.bandwidth_factor, knobs.kp)
        switching = replace(
            self.defaults.switching,
            rule=knobs.rule,
            mu=knobs.mu_V,
            N=int(knobs.N),
            position_tol_rad=knobs.position_tol_rad,
            hold_s=knobs.hold_s,
        )
        return replace(
            self.defaults,
            servo=servo,
            outer=OuterLoopParameters(Kc=knobs.outer_Kc, lam=knobs.outer_lambda),
            piezo=piezo,
            switching=switching,
            sample_time_s=ts,
            reference=ReferenceProfile(knobs.move_time_s),
        )

    # ---- views ------------------------------------------------------------------------------
    def stage1(self, params: ControllerParameters) -> tuple[np.ndarray, np.ndarray]:
        """Stage-1 closed-loop poles and the mask of the first-mode group."""
        key = (params.servo.a0, params.servo.g)
        tracker = self._stage1.get(key)
        if tracker is None:
            tracker = self._stage1[key] = Stage1Poles(self.ident, params.servo)
            if len(self._stage1) > 64:
                self._stage1.pop(next(iter(self._stage1)))
        return tracker(params.outer.Kc, params.outer.lam), tracker.labels == FIRST

    def locus(self, knobs: Knobs, params: ControllerParameters) -> Locus:
        """Stage-2 root locus over ``K_p`` and the poles at ``knobs.kp``."""
        key = params.piezo.filters
        cached = self._locus.get(key)
        if cached is None:
            unit = replace(params.piezo, kp=0.0)
            m0 = stage2_matrix(self.ident, unit, 0.0)
            m1 = stage2_matrix(self.ident, unit, 1.0) - m0
            scale = float(np.min(self.ident.omega_rad_s / np.abs([m.piezo_gain for m in self.ident.modes])))
            gains = scale * np.geomspace(1e-3, 30.0, 160)
            poles = np.array([np.linalg.eigvals(m0 + k * m1) for k in gains])
            cached = self._locus[key] = (m0, m1, gains, poles)
        m0, m1, gains, poles = cached
        at = np.linalg.eigvals(m0 + knobs.kp * m1)
        unstable = np.flatnonzero(np.max(poles.real, axis=1) >= 0.0)
        kmax = float(gains[unstable[0]]) if unstable.size else math.inf
        return Locus(kp=gains, poles=poles, at_kp=at, stable_kp_max=kmax)

    def plant_at(self, payload_scale: float) -> FlexibleLinkPlant:
        """The model's plant with its tip payload scaled (Euler-Bernoulli ratios, as sweeps do)."""
        key = float(payload_scale)
        if key not in self._plants:
            self._plants[key] = _payload_plant(self.plant, key)
        return self._plants[key]

    def truth_plant(self, payload_scale: float, n_modes: int) -> FlexibleLinkPlant | None:
        """A truth-rig plant with ``n_modes`` beam modes (ideal sensors), or None without a physical model."""
        key = (float(payload_scale), int(n_modes))
        if key not in self._truth:
            self._truth[key] = _truth_plant(self.physical, payload_scale, n_modes)
        return self._truth[key]

    def stepper(self, plant: FlexibleLinkPlant, sample_time_s: float) -> object:
        """The plant's propagators at ``sample_time_s`` (``HybridStepper``), computed once per plant."""
        from flexlink.sim.stepper import HybridStepper

        key = (id(plant), float(sample_time_s))
        if key not in self._steppers:
            self._steppers[key] = HybridStepper(plant, float(sample_time_s))
        return self._steppers[key]

    def evaluate(self, knobs: Knobs) -> LiveResult:
        """Every view but the band (``band``), for ``knobs``."""
        from flexlink.sim.batch import simulate_compiled

        params = self.parameters(knobs)
        s1, first = self.stage1(params)
        locus = self.locus(knobs, params)
        setpoints = parse_setpoints(knobs.setpoints, knobs.duration_s, self.theta_max_rad)
        plant = self.plant_at(knobs.payload_scale)
        stepper = self.stepper(plant, knobs.sample_time_s)
        result = simulate_compiled(plant, TwoStageController(params), setpoints, knobs.duration_s, stepper=stepper)
        moves = move_metrics(result, setpoints)
        badges = Badges(
            model_stage1=bool(np.max(s1.real) < 0),
            model_stage2=bool(np.max(locus.at_kp.real) < 0),
            truth_stage1=None,
            truth_stage2=None,
            truth_modes=int(knobs.truth_modes),
            truth_stage2_min_damping=None,
        )
        osc1 = s1[np.abs(s1.imag) > 1e-6]
        osc2 = locus.at_kp[np.abs(locus.at_kp.imag) > 1e-6]
        return LiveResult(
            knobs=knobs,
            parameters=params,
            stage1_poles=s1,
            stage1_first_mode=first,
            locus=locus,
            response=result,
            moves=moves,
            badges=badges,
            min_damping_stage1=float(np.min(damping_ratio(osc1))) if osc1.size else 1.0,
            min_damping_stage2=float(np.min(damping_ratio(osc2))) if osc2.size else 1.0,
            peaks={
                "V_m": float(np.max(np.abs(result.V_m))),
                "V_p": float(np.max(np.abs(result.V_p))),
            },
        )

    def band(self, knobs: Knobs, scales: Sequence[float] = PAYLOAD_BAND) -> Band:
        """``theta_t`` envelope over payload variants ``knobs.payload_scale * scales`` (batch kernel)."""
        from flexlink.sim.batch import simulate_batch

        params = self.parameters(knobs)
        setpoints = parse_setpoints(knobs.setpoints, knobs.duration_s, self.theta_max_rad)
        all_scales = tuple(float(knobs.payload_scale * s) for s in scales)
        plants = [self.plant_at(s) for s in all_scales]
        batch = simulate_batch(
            plants, params, [setpoints] * len(plants), knobs.duration_s, return_series=True, n_workers=2
        )
        series = batch.series or []
        theta = np.vstack([r.theta_t for r in series])
        settling = []
        for r in series:
            moves = move_metrics(r, setpoints)
            settling.append(max((m.settling_time_s for m in moves), default=math.nan))
        return Band(
            t=series[0].t,
            lower=theta.min(axis=0),
            upper=theta.max(axis=0),
            scales=all_scales,
            settling_s=tuple(settling),
            truth=self.truth_badges(knobs, params),
        )

    def truth_badges(self, knobs: Knobs, params: ControllerParameters) -> Badges | None:
        """Stability of both continuous loops on the truth rig with ``knobs.truth_modes`` modes."""
        from flexlink.analysis.robustness import linear_case

        truth = self.truth_plant(knobs.payload_scale, knobs.truth_modes)
        if truth is None:
            return None
        lin = linear_case(truth, params)
        return Badges(
            model_stage1=True,
            model_stage2=True,
            truth_stage1=bool(lin["stage1_stable"]),
            truth_stage2=bool(lin["stage2_stable"]),
            truth_modes=int(knobs.truth_modes),
            truth_stage2_min_damping=float(lin["stage2_min_damping"]),
        )


def _dominant_pole(params: ControllerParameters, ident: IdentifiedLink) -> float:
    """The servo's dominant pole ``b`` from its coefficients: ``a2 = b^2 / K`` (eq. 15 design law)."""
    return math.sqrt(max(params.servo.a2 * ident.motor_gain, 1e-12))


def _bandwidth_factor(piezo: PiezoParameters, ident: IdentifiedLink) -> float:
    """``B_1 / (w_1 / sqrt(2))`` of the first filter (1 for eq. 19)."""
    (_, den), mode = piezo.filters[0], ident.modes[0]
    return float(den[1] / (math.sqrt(mode.piezo_den[2]) / math.sqrt(2.0)))


def _payload_plant(plant: FlexibleLinkPlant, scale: float) -> FlexibleLinkPlant:
    if scale == 1.0:
        return plant
    from flexlink.sweep.evaluate import payload_scaled

    mu = float(plant.notes.get("tip_mass_ratio", 0.0))
    if mu <= 0.0:
        raise ValueError("payload_scale needs a link with a tip payload (this model implies none); keep it at 1")
    return replace(
        plant, link=payload_scaled(plant.link, mu, scale), notes={**plant.notes, "tip_mass_ratio": mu * scale}
    )


def _truth_plant(physical: object | None, payload_scale: float, n_modes: int) -> FlexibleLinkPlant | None:
    if physical is None:
        return None
    from flexlink.model.truth import TruthRig, truth_rig

    mu = physical.tip_mass_ratio * payload_scale
    return truth_rig(TruthRig.ideal(physical=physical.replace(n_modes=int(n_modes)), tip_mass_ratio=mu)).plant
