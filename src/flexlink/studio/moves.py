"""Set-point text and per-move metrics of a switched run (what the studio's table shows).

A move is the interval from one set-point time to the next (or to the end of the run).
Per move: the time of the switch from stage 1 to the brake (Fig. 6), the tip settling
time, the final tip error and the peak voltages. Settled means
``|theta_t - theta_t*| <= SETTLE_TOL_RAD`` and ``|v_tip| <= SETTLE_V_TIP_M_S`` from
then on, to the end of the move; a move that is never settled has ``nan``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from flexlink.control.supervisor import Stage

SETTLE_TOL_RAD = 1e-3
SETTLE_V_TIP_M_S = 3e-4


def parse_setpoints(text: str, duration_s: float) -> list[tuple[float, float]]:
    """``"0.5"`` or ``"0:0.5, 8:0.2"`` -> ``[(time_s, angle_rad), ...]``, strictly increasing times in the run."""
    text = text.strip()
    if not text:
        raise ValueError("set-points: give an angle in rad (0.5) or time_s:angle_rad pairs (0:0.5, 8:0.2)")
    pairs: list[tuple[float, float]] = []
    for item in text.split(","):
        parts = item.split(":")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"set-points: {item.strip()!r} is not a number or a time_s:angle_rad pair") from None
        if len(values) == 1 and len(text.split(",")) == 1:
            values = [0.0, values[0]]
        if len(values) != 2 or not all(math.isfinite(v) for v in values):
            raise ValueError(f"set-points: {item.strip()!r} must be time_s:angle_rad with finite numbers")
        pairs.append((values[0], values[1]))
    times = [t for t, _ in pairs]
    if any(b <= a for a, b in itertools.pairwise(times)):
        raise ValueError("set-points: times must increase strictly (one move per time)")
    if times[0] < 0 or times[-1] >= duration_s:
        raise ValueError(f"set-points: every time must lie in [0, {duration_s:g}) s, the simulated duration")
    if any(abs(a) > 2 * math.pi for _, a in pairs):
        raise ValueError("set-points: angles must lie within +/- 2 pi rad")
    return pairs


@dataclass(frozen=True)
class MoveMetrics:
    """One move; times relative to its start [s], ``nan`` where the event did not happen."""

    start_s: float
    target_rad: float
    switch_time_s: float
    settling_time_s: float
    final_error_rad: float
    peak_V_m: float
    peak_V_p: float


def settled_from(t: np.ndarray, theta_t: np.ndarray, v_tip: np.ndarray, target_rad: float) -> float:
    """First time from which the tip stays settled to the end of ``t`` (``nan`` if it never does)."""
    bad = (np.abs(theta_t - target_rad) > SETTLE_TOL_RAD) | (np.abs(v_tip) > SETTLE_V_TIP_M_S)
    outside = np.flatnonzero(bad)
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    if last == t.size - 1:
        return math.nan
    return float(t[last + 1])


def move_metrics(result, setpoints: list[tuple[float, float]]) -> tuple[MoveMetrics, ...]:
    """Per-move metrics of ``result`` (a ``SimulationResult``) for its ``setpoints``."""
    t = result.t
    out = []
    for i, (start, target) in enumerate(setpoints):
        stop = setpoints[i + 1][0] if i + 1 < len(setpoints) else t[-1] + result.sample_time_s
        mask = (t >= start) & (t < stop)
        if not np.any(mask):
            continue
        idx = np.flatnonzero(mask)
        stage = result.stage[idx]
        entered = np.flatnonzero((stage[1:] == Stage.BRAKE) & (stage[:-1] == Stage.STAGE1))
        switch = float(t[idx[entered[0] + 1]] - start) if entered.size else math.nan
        settled = settled_from(t[idx], result.theta_t[idx], result.v_tip[idx], target)
        out.append(
            MoveMetrics(
                start_s=float(start),
                target_rad=float(target),
                switch_time_s=switch,
                settling_time_s=settled - start if math.isfinite(settled) else math.nan,
                final_error_rad=float(result.theta_t[idx[-1]] - target),
                peak_V_m=float(np.max(np.abs(result.V_m[idx]))),
                peak_V_p=float(np.max(np.abs(result.V_p[idx]))),
            )
        )
    return tuple(out)
