"""Switching parameters (Fig. 6, eq. 20, the guard) chosen from a simulation of the designed loop.

Procedure (``docs/design.md``):

1. Simulate a ``step_rad`` move with stage 1 only (the supervisor never switches) on the
   rig model, friction included.
2. ``position_tol_rad = POSITION_TOL_FRACTION * vibrometer_window_rad``: after the brake
   the tip vibrates about the braked motor angle and must stay inside the vibrometer's
   window, with room for the vibration left.
3. *Ready* time: from then on the motor is within the tolerance and the vibrometer sees
   the tip, to the end of the run. Switching earlier would brake the motor off target.
4. For each window ``N`` in ``N_CANDIDATES``, ``mu_N = MU_MARGIN *`` the largest mean
   ``|V_m|`` over ``N`` samples after the ready time (the voltage the settled loop still
   uses: friction, the decoupling term of the high modes). Eq. (20) alone with
   ``(N, mu_N)`` fires at the first sample where the mean falls below ``mu_N``; the ``N``
   whose firing time is latest (closest to ready: the most telling motor-quiet test) is
   kept, the smallest on ties.
5. ``hold_s``: the guarded rule needs all conditions for ``hold_s`` without a break. It is
   ``HOLD_MARGIN`` times the longest spell, before the ready time, during which all
   conditions held (a transient pass through the tolerance band), at least ``MIN_HOLD_S``.
6. The switch sample is predicted by replaying the recorded stage-1 signals through the
   real ``Supervisor`` (the supervisor cannot change stage 1 before it switches, so the
   replay is exact), and the full two-stage run is simulated to check the result.
7. Stage 2 ends when ``|v_tip| <= done_v_tip_m_s`` for ``done_hold_s``: at least
   ``DONE_HOLD_PERIODS`` periods of mode 1 (a shorter quiet spell can be a zero crossing
   of the slowest mode); ``stage2_timeout_s`` is three times the time the slowest stage-2
   pole needs to bring the tip speed left at the ready time down to ``done_v_tip_m_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import ControllerParameters, SwitchingParameters
from flexlink.control.supervisor import Stage, Supervisor, SupervisorState
from flexlink.design.spec import DesignError
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.sim.metrics import RunMetrics, run_metrics
from flexlink.sim.result import SimulationResult
from flexlink.sim.simulator import simulate
from flexlink.sim.stepper import HybridStepper

POSITION_TOL_FRACTION = 0.1
MU_MARGIN = 1.5
HOLD_MARGIN = 1.5
MIN_HOLD_S = 0.05
DONE_HOLD_PERIODS = 1.5
N_CANDIDATES = (5, 10, 20, 50, 100, 200)
MAX_STAGE1_S = 40.0
PAPER_N, PAPER_MU = 10, 0.01


@dataclass(frozen=True)
class NCandidate:
    N: int
    mu: float
    eq20_fires_s: float


@dataclass(frozen=True)
class SwitchingDesign:
    """The chosen parameters, the evidence behind them and the checking run."""

    parameters: SwitchingParameters
    ready_time_s: float
    predicted_switch_s: float
    candidates: tuple[NCandidate, ...]
    longest_false_spell_s: float
    paper_eq20_fires_s: float
    stage1_run: SimulationResult
    check_run: SimulationResult
    check_metrics: RunMetrics
    reasoning: tuple[str, ...] = field(default_factory=tuple)


def moving_mean_abs(v: np.ndarray, n: int) -> np.ndarray:
    """Mean of ``|v|`` over the last ``n`` samples (``inf`` before ``n`` samples exist), as eq. (20)."""
    c = np.concatenate([[0.0], np.cumsum(np.abs(v))])
    out = np.full(v.size, math.inf)
    out[n - 1 :] = (c[n:] - c[:-n]) / n
    return out


def first_true(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def replay_switch(run: SimulationResult, p: SwitchingParameters) -> int | None:
    """Sample at which ``Supervisor`` with ``p`` would switch on the recorded stage-1 run."""
    sup = Supervisor.from_parameters(p, run.sample_time_s)
    state = SupervisorState()
    state.enter(Stage.STAGE1)
    for k in range(run.t.size):
        if sup.should_switch(
            state, float(run.V_m[k]), float(run.reference[k] - run.theta_m[k]), bool(run.v_tip_valid[k])
        ):
            return k
        state.samples_in_stage += 1
    return None


def stage1_only_run(
    plant: FlexibleLinkPlant,
    params: ControllerParameters,
    step_rad: float,
    duration_s: float,
    stepper: HybridStepper | None = None,
) -> SimulationResult:
    """A ``step_rad`` move with stage 1 only: the supervisor never switches."""
    never = replace(params, switching=SwitchingParameters(hold_s=1e9))
    return simulate(plant, TwoStageController(never), step_rad, duration_s, stepper=stepper)


def _ready_index(run: SimulationResult, tol: float) -> int | None:
    ok = (np.abs(run.reference - run.theta_m) <= tol) & run.v_tip_valid
    bad = np.flatnonzero(~ok)
    if bad.size == 0:
        return 0
    return None if bad[-1] >= ok.size - 1 - round(0.2 / run.sample_time_s) else int(bad[-1] + 1)


def _longest_spell(mask: np.ndarray) -> int:
    best = run = 0
    for v in mask:
        run = run + 1 if v else 0
        best = max(best, run)
    return best


def design_switching(
    plant: FlexibleLinkPlant,
    params: ControllerParameters,
    step_rad: float,
    stage1_decay_per_s: float,
    stage2_decay_per_s: float,
) -> SwitchingDesign:
    """Choose ``N, mu, position_tol_rad, hold_s`` and the end of stage 2 (module docstring)."""
    ts = params.sample_time_s
    stepper = HybridStepper(plant, ts)
    tol = POSITION_TOL_FRACTION * plant.vibrometer_window_rad
    duration = min(max(3.0, 12.0 / stage1_decay_per_s), MAX_STAGE1_S)
    while True:
        run = stage1_only_run(plant, params, step_rad, duration, stepper)
        k_ready = _ready_index(run, tol)
        if k_ready is not None or duration >= MAX_STAGE1_S:
            break
        duration = min(2.0 * duration, MAX_STAGE1_S)
    if k_ready is None:
        raise DesignError(
            f"stage 1 does not bring the motor within {tol:g} rad of a {step_rad:g} rad set-point (with the tip "
            f"inside the vibrometer window) in {duration:g} s of simulation: the switch to stage 2 would never happen"
        )
    t_ready = float(run.t[k_ready])
    reasons = [
        f"position_tol_rad = {POSITION_TOL_FRACTION:g} x vibrometer window {plant.vibrometer_window_rad:g} rad "
        f"= {tol:g} rad (the braked tip must stay in the window)",
        f"stage 1 alone: motor within tolerance and tip in the window for good from t = {t_ready:.3f} s",
    ]
    candidates = []
    err = np.abs(run.reference - run.theta_m)
    for n in N_CANDIDATES:
        if n * ts > 0.5 * (run.t[-1] - t_ready) and candidates:
            break
        mean = moving_mean_abs(run.V_m, n)
        quiet = float(np.max(mean[max(k_ready, n - 1) :]))
        mu = max(MU_MARGIN * quiet, 1e-6)
        fire = first_true(mean <= mu)
        candidates.append(NCandidate(n, mu, math.nan if fire is None else float(run.t[fire])))
    best = max(candidates, key=lambda c: (np.nan_to_num(c.eq20_fires_s, nan=-1.0), -c.N))
    reasons.append(
        "eq. (20) alone, mu = "
        f"{MU_MARGIN:g} x the settled mean |V_m|: "
        + ", ".join(f"N = {c.N}: mu = {c.mu:.3g} V fires at {c.eq20_fires_s:.3f} s" for c in candidates)
        + f"; N = {best.N} fires closest to the ready time"
    )
    mean = moving_mean_abs(run.V_m, best.N)
    cond = (mean <= best.mu) & (err <= tol) & run.v_tip_valid
    spell = _longest_spell(cond[:k_ready])
    hold_s = max(MIN_HOLD_S, math.ceil(HOLD_MARGIN * spell * ts * 100.0) / 100.0)
    reasons.append(
        f"longest spell with every condition true before the ready time: {spell * ts:.3f} s -> "
        f"hold_s = max({MIN_HOLD_S:g}, {HOLD_MARGIN:g} x spell) = {hold_s:g} s"
    )
    paper = SwitchingParameters(N=PAPER_N, mu=PAPER_MU, rule="paper")
    k_paper = replay_switch(run, paper)
    paper_fires = math.nan if k_paper is None else float(run.t[k_paper])
    reasons.append(
        f"for comparison the paper's eq. (20) alone (N = {PAPER_N}, mu = {PAPER_MU:g}) fires at {paper_fires:.3f} s"
    )
    v_ready = float(np.max(np.abs(run.v_tip[k_ready:]))) if k_ready < run.t.size else 0.0
    base = SwitchingParameters()
    decay_s = math.log(max(v_ready, base.done_v_tip_m_s) / base.done_v_tip_m_s) / stage2_decay_per_s
    timeout = max(base.stage2_timeout_s, math.ceil(3.0 * decay_s))
    period_s = 2.0 * math.pi / float(np.min(plant.link.omega_rad_s))
    done_hold = max(base.done_hold_s, math.ceil(DONE_HOLD_PERIODS * period_s * 10.0) / 10.0)
    reasons.append(
        f"stage 2 decays at >= {stage2_decay_per_s:.3g} 1/s from |v_tip| <= {v_ready:.3g} m/s: "
        f"{decay_s:.2f} s to {base.done_v_tip_m_s:g} m/s, stage2_timeout_s = {timeout:g} s; "
        f"done_hold_s = {DONE_HOLD_PERIODS:g} periods of mode 1 ({period_s:.3g} s) = {done_hold:g} s, so that a "
        "zero crossing of the slowest mode's tip speed is not taken for the end of the vibration"
    )
    chosen = SwitchingParameters(
        N=best.N,
        mu=best.mu,
        rule="guarded",
        position_tol_rad=tol,
        hold_s=hold_s,
        done_hold_s=done_hold,
        stage2_timeout_s=float(timeout),
    )
    k_switch = replay_switch(run, chosen)
    if k_switch is None:
        raise DesignError(f"the chosen switching rule never fires on the {duration:g} s stage-1 run")
    t_switch = float(run.t[k_switch])
    final = replace(params, switching=chosen)
    check = simulate(plant, TwoStageController(final), step_rad, t_switch + max(3.0, decay_s + 2.0), stepper=stepper)
    metrics = run_metrics(check)
    if not math.isfinite(metrics.switch_time_s) or abs(metrics.final_error_rad) > plant.vibrometer_window_rad:
        raise DesignError(
            f"the two-stage run does not end on target: switch at {metrics.switch_time_s} s, "
            f"final tip error {metrics.final_error_rad:.3g} rad"
        )
    reasons.append(
        f"check run: switch at {metrics.switch_time_s:.3f} s (predicted {t_switch:.3f} s), final tip error "
        f"{metrics.final_error_rad:.2e} rad, residual |v_tip| {metrics.residual_v_tip_m_s:.2e} m/s"
    )
    return SwitchingDesign(
        parameters=chosen,
        ready_time_s=t_ready,
        predicted_switch_s=t_switch,
        candidates=tuple(candidates),
        longest_false_spell_s=spell * ts,
        paper_eq20_fires_s=paper_fires,
        stage1_run=run,
        check_run=check,
        check_metrics=metrics,
        reasoning=tuple(reasons),
    )
