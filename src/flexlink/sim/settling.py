"""Tip settling: angle and speed both inside their bands from some instant to the end of the run.

A move to ``theta_t*`` is settled at the first instant ``t_s`` after which, at every
later sample of the record, ``|theta_t - theta_t*| <= tol_rad`` (default 1 mrad) and
``|v_tip| <= v_tol_m_s`` (default 3e-4 m/s). If the last sample is outside either band
the move has not settled (``nan``): the record says nothing about what comes after it.
This is stricter than ``flexlink.sim.metrics.settling_time_s`` (angle only): a tip that
passes through the target band while still swinging is not settled.

``settling_times_s`` does the same for many runs at once (rows of equal length), which
is what the tuner and the comparison use on batches.
"""

from __future__ import annotations

import math

import numpy as np

TIP_TOL_RAD = 1e-3
"""Tip angle band around the set-point [rad]."""
TIP_SPEED_TOL_M_S = 3e-4
"""Tip speed band [m/s]."""


def inside_bands(
    theta_t: np.ndarray, v_tip: np.ndarray, target_rad: float | np.ndarray, tol_rad: float, v_tol_m_s: float
) -> np.ndarray:
    """Boolean mask: the sample is inside both the angle and the speed band."""
    return (np.abs(theta_t - target_rad) <= tol_rad) & (np.abs(v_tip) <= v_tol_m_s)


def tip_settling_time_s(
    t: np.ndarray,
    theta_t: np.ndarray,
    v_tip: np.ndarray,
    target_rad: float,
    start_s: float = 0.0,
    tol_rad: float = TIP_TOL_RAD,
    v_tol_m_s: float = TIP_SPEED_TOL_M_S,
) -> float:
    """Seconds after ``start_s`` from which the tip stays in both bands (``nan`` if it never does).

    Only samples at ``t >= start_s`` count (the move starts there).
    """
    t = np.asarray(t, dtype=float)
    mask = t >= start_s - 1e-12
    ok = inside_bands(np.asarray(theta_t)[mask], np.asarray(v_tip)[mask], target_rad, tol_rad, v_tol_m_s)
    tt = t[mask]
    if ok.size == 0 or not ok[-1]:
        return math.nan
    bad = np.flatnonzero(~ok)
    if bad.size == 0:
        return float(tt[0] - start_s)
    return float(tt[bad[-1] + 1] - start_s)


def settling_times_s(
    t: np.ndarray,
    theta_t: np.ndarray,
    v_tip: np.ndarray,
    target_rad: np.ndarray,
    tol_rad: float = TIP_TOL_RAD,
    v_tol_m_s: float = TIP_SPEED_TOL_M_S,
) -> np.ndarray:
    """``tip_settling_time_s`` of each row of ``theta_t``, ``v_tip`` (shape ``(runs, samples)``), moves at ``t[0]``."""
    theta_t = np.atleast_2d(theta_t)
    v_tip = np.atleast_2d(v_tip)
    target = np.asarray(target_rad, dtype=float).reshape(-1, 1)
    ok = inside_bands(theta_t, v_tip, target, tol_rad, v_tol_m_s)
    n = ok.shape[1]
    # index of the last sample outside the bands (-1 if none)
    last_bad = n - 1 - np.argmax(~ok[:, ::-1], axis=1)
    last_bad = np.where(ok.all(axis=1), -1, last_bad)
    out = np.where(last_bad + 1 < n, t[np.minimum(last_bad + 1, n - 1)] - t[0], math.nan)
    return np.where(ok[:, -1], out, math.nan)


__all__ = ["TIP_SPEED_TOL_M_S", "TIP_TOL_RAD", "inside_bands", "settling_times_s", "tip_settling_time_s"]
