"""Figures of merit per move of a run with several set-points.

A move starts at its set-point's time and lasts until the next set-point (the last one
until the end of the run). Times are relative to the move's start; ``nan`` marks an
event that did not happen within the move (no switch, never settled).

Settled means ``|theta_t - theta_t*| <= tol_rad`` from then on to the end of the move;
with ``v_tip_tol_m_s`` also ``|v_tip| <= v_tip_tol_m_s`` (the tip at rest, not only on
target: ``TIP_REST_M_S`` is the level the studio and the comparison of controllers use).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from flexlink.sim.metrics import SETTLING_TOL_RAD, settling_time_s
from flexlink.sim.result import SimulationResult
from flexlink.sim.settling import TIP_SPEED_TOL_M_S, tip_settling_time_s


@dataclass(frozen=True)
class MoveMetrics:
    """One move; units in the names, ``nan`` where the event did not happen."""

    start_s: float
    target_rad: float
    switch_time_s: float
    settling_time_s: float
    final_error_rad: float
    peak_V_m: float
    peak_V_p: float

    def as_dict(self) -> dict[str, float | None]:
        return {k: (v if math.isfinite(v) else None) for k, v in asdict(self).items()}


TIP_REST_M_S = TIP_SPEED_TOL_M_S
"""``|v_tip|`` below which a settled tip counts as at rest [m/s] (``sim.settling``'s definition)."""


def _settling(
    t: np.ndarray,
    theta_t: np.ndarray,
    target: float,
    start_s: float,
    tol_rad: float,
    v_tip: np.ndarray,
    v_tip_tol_m_s: float | None,
) -> float:
    if v_tip_tol_m_s is None:
        return settling_time_s(t, theta_t, target, start_s, tol_rad)
    return tip_settling_time_s(t, theta_t, v_tip, target, start_s, tol_rad, v_tip_tol_m_s)


def move_metrics(
    result: SimulationResult,
    setpoints: Sequence[tuple[float, float]],
    tol_rad: float = SETTLING_TOL_RAD,
    v_tip_tol_m_s: float | None = None,
) -> list[MoveMetrics]:
    """One ``MoveMetrics`` per set-point of ``setpoints`` (sorted ``(time_s, angle_rad)``)."""
    out = []
    end = float(result.t[-1]) + result.sample_time_s
    switches = result.switch_times_s
    for k, (start, target) in enumerate(setpoints):
        stop = setpoints[k + 1][0] if k + 1 < len(setpoints) else end
        mask = (result.t >= start - 1e-12) & (result.t < stop - 1e-12)
        if not mask.any():
            continue
        t, theta = result.t[mask], result.theta_t[mask]
        inside = switches[(switches >= start - 1e-12) & (switches < stop - 1e-12)]
        out.append(
            MoveMetrics(
                start_s=float(start),
                target_rad=float(target),
                switch_time_s=float(inside[0] - start) if inside.size else math.nan,
                settling_time_s=_settling(t, theta, target, start, tol_rad, result.v_tip[mask], v_tip_tol_m_s),
                final_error_rad=float(theta[-1] - target),
                peak_V_m=float(np.max(np.abs(result.V_m[mask]))),
                peak_V_p=float(np.max(np.abs(result.V_p[mask]))),
            )
        )
    return out


def _cell(value: float, fmt: str, missing: str) -> str:
    return missing if not math.isfinite(value) else format(value, fmt)


def format_move_table(moves: Sequence[MoveMetrics], tol_rad: float = SETTLING_TOL_RAD) -> str:
    """A plain-text table, one row per move ("no switch", "never settled" where so)."""
    header = (
        f"{'move':>4} {'start [s]':>9} {'target [rad]':>12} {'switch after [s]':>16} "
        f"{f'settled ({tol_rad * 1e3:g} mrad) after [s]':>28} {'final error [mrad]':>18} {'peak V_m [V]':>12} "
        f"{'peak V_p [V]':>12}"
    )
    rows = [header]
    for k, m in enumerate(moves):
        rows.append(
            f"{k + 1:>4} {m.start_s:>9.3f} {m.target_rad:>12.4g} {_cell(m.switch_time_s, '.3f', 'no switch'):>16} "
            f"{_cell(m.settling_time_s, '.3f', 'never settled'):>28} {m.final_error_rad * 1e3:>18.3g} "
            f"{m.peak_V_m:>12.3g} {m.peak_V_p:>12.3g}"
        )
    return "\n".join(rows)
