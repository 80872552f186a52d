"""What a candidate controller scores: its tip settling times over the robust set, by brute force.

Every candidate runs one ``step_rad`` move (times the case's ``move_factor``) on every plant of the robust set in one
``flexlink.simulate_batch`` call (the compiled kernel), the truth rig's cases with its
sensors (quantised encoder, noisy strain gauge and vibrometer): a switching threshold
below the noise on ``V_m`` never fires there, and the search sees it. The tip settling time is that of
``flexlink.sim.settling`` (1 mrad and 3e-4 m/s from then on); a run that has not
settled by the end of the simulated time counts as ``duration_s (1 + log10(1 + e))``,
with ``e`` the largest excursion over the last ``TAIL_S`` in units of the bands
(``max(|theta_t - theta_t*| / 1 mrad, |v_tip| / 3e-4 m/s)``): longer than any settled
run, and still pointing the search toward runs that come closer.
The score, minimised, is::

    J = max(T_nominal, max_j T_j / ROBUST_RATIO) + TIE_WEIGHT * mean_j T_j

so the nominal settling time is what is minimised as long as every variant settles
within ``ROBUST_RATIO`` times it, and the worst variant drives the search otherwise.
A candidate whose sampled stage-2 loop does not decay on some plant of the set
(``flexlink.tune.spillover``: unmodelled modes destabilised by the filters, the
spillover margin) gets ``SPILLOVER_PENALTY_S`` plus a term growing with the excess.
Voltage limits need no penalty: the controller clips ``V_m`` and ``V_p`` at the drive
limits (``ControllerParameters.V_m_max``, ``V_p_max``) and the simulated amplifiers
saturate, so a candidate that asks for more simply loses time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import ControllerParameters
from flexlink.sim.settling import TIP_SPEED_TOL_M_S, TIP_TOL_RAD, settling_times_s
from flexlink.tune.spillover import BrakedRig, radius_limit, stage2_spectral_radius
from flexlink.tune.variants import RobustCase

TAIL_S = 0.5
ROBUST_RATIO = 1.4
"""Variants may settle up to this many times slower than nominal before they drive the score (target 1.5)."""
TIE_WEIGHT = 0.02
SPILLOVER_PENALTY_S = 10.0


@dataclass(frozen=True)
class Evaluation:
    """Per candidate (rows) and robust case (columns): settling time [s] (``nan``: not settled), peaks [V]
    and the stage-2 loop's spectral radius (``radius_limit`` is the largest acceptable)."""

    settling_time_s: np.ndarray
    peak_V_m: np.ndarray
    peak_V_p: np.ndarray
    stage2_radius: np.ndarray
    radius_limit: float
    tail_excess: np.ndarray
    """Largest excursion over the last ``TAIL_S`` in units of the settling bands."""

    @property
    def n_simulations(self) -> int:
        return int(self.settling_time_s.size)


def braked_rigs(cases: Sequence[RobustCase], sample_time_s: float) -> list[BrakedRig]:
    """The stage-2 rig of every case, discretised once."""
    return [BrakedRig.of(c.plant, sample_time_s) for c in cases]


def evaluate(
    candidates: Sequence[ControllerParameters],
    cases: Sequence[RobustCase],
    step_rad: float,
    duration_s: float,
    n_workers: int = 2,
    progress: Callable[[int], object] | None = None,
    rigs: Sequence[BrakedRig] | None = None,
) -> Evaluation:
    """Simulate every candidate on every case (one batch), measure the tip settling times, check spillover."""
    from flexlink.sim.batch import simulate_batch

    ctrls = [TwoStageController(p) for p in candidates]
    ts = ctrls[0].sample_time_s
    if rigs is None:
        rigs = braked_rigs(cases, ts)
    radius = np.array(
        [
            [stage2_spectral_radius(r, k.stage2, c.command_delay_samples) for r, c in zip(rigs, cases, strict=True)]
            for k in ctrls
        ]
    )
    plants = [c.plant for _ in ctrls for c in cases]
    moves = [float(step_rad) * c.move_factor for _ in ctrls for c in cases]
    delays = [c.command_delay_samples for _ in ctrls for c in cases]
    per_case = [k for k in ctrls for _ in cases]
    res = simulate_batch(
        plants,
        per_case,
        moves,
        duration_s,
        n_workers=n_workers,
        return_series=True,
        command_delay_samples=delays,
        progress=progress,
        sensors=[c.sensors for _ in ctrls for c in cases],
    )
    series = res.series or []
    t = series[0].t
    theta = np.stack([s.theta_t for s in series])
    v_tip = np.stack([s.v_tip for s in series])
    target = np.array([s.reference[-1] for s in series])
    settle = settling_times_s(t, theta, v_tip, target)
    tail = t >= t[-1] - TAIL_S
    err = np.abs(theta[:, tail] - target[:, None]) / TIP_TOL_RAD
    excess = np.maximum(err, np.abs(v_tip[:, tail]) / TIP_SPEED_TOL_M_S).max(axis=1)
    shape = (len(ctrls), len(cases))
    return Evaluation(
        settle.reshape(shape),
        res.peak_V_m.reshape(shape),
        res.peak_V_p.reshape(shape),
        radius,
        radius_limit(ts),
        np.nan_to_num(excess, nan=1e12, posinf=1e12).reshape(shape),
    )


def scores(evaluation: Evaluation, duration_s: float) -> np.ndarray:
    """``J`` of every candidate (module docstring); lower is better."""
    unsettled = duration_s * (1.0 + np.log10(1.0 + evaluation.tail_excess))
    t = np.where(np.isfinite(evaluation.settling_time_s), evaluation.settling_time_s, unsettled)
    nominal = t[:, 0]
    worst = t[:, 1:].max(axis=1) if t.shape[1] > 1 else nominal
    excess = np.max(evaluation.stage2_radius, axis=1) - evaluation.radius_limit
    spill = np.where(excess > 0, SPILLOVER_PENALTY_S + 1e4 * excess, 0.0)
    return np.maximum(nominal, worst / ROBUST_RATIO) + TIE_WEIGHT * t.mean(axis=1) + spill


def worst_ratio(settling_row: np.ndarray) -> float:
    """Worst variant's settling time over the nominal one (``inf`` if any run did not settle)."""
    if not np.all(np.isfinite(settling_row)) or settling_row[0] <= 0:
        return math.inf
    return float(np.max(settling_row[1:]) / settling_row[0]) if settling_row.size > 1 else 1.0


__all__ = ["ROBUST_RATIO", "TAIL_S", "Evaluation", "evaluate", "scores", "worst_ratio"]
