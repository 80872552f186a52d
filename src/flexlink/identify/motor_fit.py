"""Prediction-error fit of the decoupled motor, eq. (21): ``theta_m / V_m^c = gain / (s (s + pole))``.

The motor angle of the experiment is an integrator's output, so the output error is
taken on its per-sample increment ``theta_k - theta_k-1``, the response of the stable
``(1 - z^-1) ZOH{1 / (s (s + pole))}`` (``discrete.motor_increment``). Besides
``gain V_m^c`` the hub sees, through the same dynamics:

* Coulomb friction, ``-f sign(theta_m')`` (the truth rig's stick-slip; a constant
  regressor takes any torque bias);
* what the decoupling of eq. (12) leaves of the coupling torque when ``n K_m`` is not
  exact or the command is late: ``c_0 Gamma_k + c_d Gamma_k-d`` with the measured
  strain ``Gamma`` (on an exact, undelayed rig both are 0).

Given ``pole`` and the rig's delay ``d`` the model is linear in ``gain, f, c_0, c_d``
and the bias; ``pole`` is found by ``scipy.optimize.least_squares`` with those
eliminated, ``d`` by trying 0-3 samples (the smallest cost wins). The covariance comes
from the full Jacobian (``uncertainty.sandwich_covariance``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.optimize import least_squares

from flexlink.identify.discrete import delayed, motor_increment
from flexlink.identify.uncertainty import sandwich_covariance

DELAYS = (0, 1, 2, 3)
NAMES = ("gain", "pole", "friction_rad_s2", "coupling_now", "coupling_delayed", "bias_rad_s2")


@dataclass(frozen=True)
class MotorFit:
    """Eq. (21) estimate with friction and residual-coupling terms (module docstring)."""

    gain: float
    pole: float
    delay_samples: int
    coefficients: dict[str, float]
    covariance: np.ndarray
    names: tuple[str, ...]
    prediction: np.ndarray
    """Predicted ``theta_m`` (relative to its start)."""
    increment_residual_std: float

    def std(self, name: str) -> float:
        i = self.names.index(name)
        return float(np.sqrt(self.covariance[i, i]))


def _velocity_sign(theta: np.ndarray, sample_time_s: float, step_rad: float) -> np.ndarray:
    v = np.gradient(uniform_filter1d(theta, 5), sample_time_s)
    dead = max(3.0 * step_rad / sample_time_s, 1e-6)
    return np.where(np.abs(v) > dead, np.sign(v), 0.0)


def fit_motor(
    V_c: np.ndarray, theta_m: np.ndarray, gamma: np.ndarray, sample_time_s: float, mask: np.ndarray | None = None
) -> MotorFit:
    """Fit eq. (21) to a motor experiment (module docstring); ``V_c`` is the decoupled command ``V_m^c``.

    ``mask`` selects the samples whose output error is minimised (default: all).
    """
    ts = sample_time_s
    mask = np.ones(theta_m.size, bool) if mask is None else np.asarray(mask, bool)
    theta = theta_m - theta_m[0]
    dy = np.diff(theta, prepend=theta[0])
    steps = np.diff(np.unique(theta[: min(theta.size, 20000)]))
    step = float(np.min(steps)) if steps.size else 0.0
    sgn = _velocity_sign(theta, ts, step)
    ones = np.ones_like(theta)

    def inputs(d: int) -> np.ndarray:
        return np.array([delayed(V_c, d), -sgn, gamma, delayed(gamma, d), ones])

    def columns(pole: float, d: int) -> np.ndarray:
        return np.array([motor_increment(pole, ts, u) for u in inputs(d)])

    def solve(pole: float, d: int) -> tuple[np.ndarray, np.ndarray]:
        cols = columns(pole, d)
        if d == 0:
            cols = np.delete(cols, 3, axis=0)  # Gamma_k twice
        scale = np.linalg.norm(cols, axis=1)
        scale[scale == 0] = 1.0
        coef, *_ = np.linalg.lstsq((cols[:, mask] / scale[:, None]).T, dy[mask], rcond=None)
        coef = coef / scale
        if d == 0:
            coef = np.insert(coef, 3, 0.0)
            cols = np.insert(cols, 3, 0.0, axis=0)
        return coef, dy - coef @ cols

    best = None
    for d in DELAYS:
        grid = np.geomspace(0.05, 200.0, 15)
        costs = [float(np.sum(solve(p, d)[1][mask] ** 2)) for p in grid]
        p0 = float(grid[int(np.argmin(costs))])
        sol = least_squares(lambda x, d=d: solve(float(np.exp(x[0])), d)[1][mask], [np.log(p0)], method="lm")
        pole = float(np.exp(sol.x[0]))
        cost = float(np.sum(solve(pole, d)[1][mask] ** 2))
        if best is None or cost < best[0] * (1 - 1e-6):
            best = (cost, pole, d)
    _, pole, d = best
    coef, r = solve(pole, d)
    cols = columns(pole, d)
    h = 1e-6 * pole
    dpole = (coef @ columns(pole + h, d) - coef @ columns(pole - h, d)) / (2 * h)
    J = np.vstack((cols[0], dpole, cols[1:])).T
    keep = [0, 1, 2, 3, 5] if d == 0 else [0, 1, 2, 3, 4, 5]
    J = J[:, keep][mask]
    rm = r[mask]
    s2 = float(rm @ rm) / max(1, rm.size - len(keep))
    cov_k = sandwich_covariance(J, rm)
    cov = np.zeros((6, 6))
    cov[np.ix_(keep, keep)] = cov_k
    values = dict(zip(NAMES, [coef[0], pole, coef[1], coef[2], coef[3], coef[4]], strict=True))
    prediction = np.cumsum(dy - r)
    return MotorFit(
        gain=float(coef[0]),
        pole=pole,
        delay_samples=d,
        coefficients={k: float(v) for k, v in values.items()},
        covariance=cov,
        names=NAMES,
        prediction=prediction,
        increment_residual_std=float(np.sqrt(s2)),
    )
