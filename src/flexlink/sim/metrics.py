"""Scalar figures of merit of one run (what sweeps and robustness studies tabulate)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from flexlink.sim.result import SimulationResult

SETTLING_TOL_RAD = 1e-3
RESIDUAL_WINDOW_S = 1.0


@dataclass(frozen=True)
class RunMetrics:
    """Units in the names; ``nan`` where an event did not happen."""

    switch_time_s: float
    settling_time_s: float
    residual_v_tip_m_s: float
    final_error_rad: float
    peak_V_m: float
    peak_V_p: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def settling_time_s(t: np.ndarray, theta_t: np.ndarray, target: float, start_s: float, tol_rad: float) -> float:
    """Time after ``start_s`` from which ``|theta_t - target| <= tol_rad`` to the end (``nan`` if never)."""
    outside = np.flatnonzero(np.abs(theta_t - target) > tol_rad)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == t.size - 1:
        return math.nan
    return float(t[last + 1] - start_s)


def run_metrics(
    result: SimulationResult,
    move_start_s: float = 0.0,
    tol_rad: float = SETTLING_TOL_RAD,
    residual_window_s: float = RESIDUAL_WINDOW_S,
) -> RunMetrics:
    """Metrics of the last move of ``result`` (started at ``move_start_s``).

    ``settling_time_s``: tip angle within ``tol_rad`` of the final set-point for good;
    ``residual_v_tip_m_s``: peak ``|v_tip|`` over the last ``residual_window_s``.
    """
    target = float(result.reference[-1])
    tail = result.t >= result.t[-1] - residual_window_s
    mask = result.t >= move_start_s
    return RunMetrics(
        switch_time_s=result.switch_time_s,
        settling_time_s=settling_time_s(result.t[mask], result.theta_t[mask], target, move_start_s, tol_rad),
        residual_v_tip_m_s=float(np.max(np.abs(result.v_tip[tail]))),
        final_error_rad=float(result.theta_t[-1] - target),
        peak_V_m=float(np.max(np.abs(result.V_m))),
        peak_V_p=float(np.max(np.abs(result.V_p))),
    )
