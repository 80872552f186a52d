"""Sampled responses of the model terms of eqs. (21), (24) and (26) to a logged input.

Each term is a low-order transfer function discretised exactly for how its input
behaves between samples, then run over the whole record with ``scipy.signal.lfilter``
from rest (the experiments start at rest):

* a drive voltage (``V_m^c`` for eq. 21, ``V_p`` for eq. 26) is held over the sample
  by the drive: zero-order hold (``cont2discrete(..., "zoh")``), delayed by the rig's
  ``delay`` samples (the command computed at ``t_k`` acts from ``t_k+delay``);
* the motor angle driving eq. (24) is a smooth measured signal: first-order hold
  (``"foh"``, linear between samples), no delay (both readings are taken together).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import cont2discrete, lfilter


def delayed(u: np.ndarray, delay: int) -> np.ndarray:
    """``u`` shifted right by ``delay`` samples (zeros before the start)."""
    if delay <= 0:
        return u
    out = np.zeros_like(u)
    out[delay:] = u[:-delay]
    return out


def response(num: list[float], den: list[float], sample_time_s: float, u: np.ndarray, hold: str) -> np.ndarray:
    """Response from rest of ``num/den`` (descending powers of s) to ``u`` with ``hold`` in ``("zoh", "foh")``."""
    b, a, _ = cont2discrete((num, den), sample_time_s, method=hold)
    b = np.atleast_1d(np.squeeze(b))
    return lfilter(b, a, u)


def mode_den(omega: float, zeta: float) -> list[float]:
    """``s^2 + 2 zeta w s + w^2``."""
    return [1.0, 2.0 * zeta * omega, omega * omega]


def _mode_filter(omega: float, zeta: float, ts: float, c: tuple[float, float], d: float, foh: bool):
    """``(b, a)`` of ``C (sI - A)^-1 B + D`` for ``A = [[0, 1], [-w^2, -2 z w]]``, ``B = [0, 1]``, exactly.

    Closed forms of ``Phi = e^{A Ts}``, ``G0 = int_0^Ts e^{As} ds B`` and, for a first-order
    hold, ``G1 = (1/Ts) int_0^Ts e^{As} (Ts - s) ds B``; then
    ``x_k+1 = Phi x_k + G0 u_k + G1 (u_k+1 - u_k)`` as a second-order transfer function
    (the same numbers as ``cont2discrete``, hundreds of times faster, which matters
    inside the fit's loops).
    """
    a0, a1 = omega * omega, 2.0 * zeta * omega
    sigma = zeta * omega
    wd2 = a0 - sigma * sigma
    if wd2 > 0:
        wd = np.sqrt(wd2)
        s_over = np.sin(wd * ts) / wd
        cosv = np.cos(wd * ts)
    else:  # over- or critically damped: the same formulas with hyperbolic functions
        wd = np.sqrt(-wd2)
        s_over = np.sinh(wd * ts) / wd if wd > 0 else ts
        cosv = np.cosh(wd * ts)
    e = np.exp(-sigma * ts)
    A = np.array([[0.0, 1.0], [-a0, -a1]])
    phi = e * (cosv * np.eye(2) + s_over * (A + sigma * np.eye(2)))
    a_inv = np.array([[-a1 / a0, -1.0 / a0], [1.0, 0.0]])
    m0 = a_inv @ (phi - np.eye(2))
    bvec = np.array([0.0, 1.0])
    g0 = m0 @ bvec
    g1 = (m0 - a_inv @ (phi - m0 / ts)) @ bvec if foh else np.zeros(2)
    cv = np.asarray(c, dtype=float)
    k = np.array([[-phi[1, 1], phi[0, 1]], [phi[1, 0], -phi[0, 0]]])
    g2 = g0 - g1
    den = np.array([1.0, -np.trace(phi), np.linalg.det(phi)])
    num = np.array([cv @ g1, cv @ g2 + cv @ k @ g1, cv @ k @ g2]) + d * den
    return num, den


def coupling_term(
    omega: float, zeta: float, sample_time_s: float, theta_m: np.ndarray, smooth: np.ndarray | None = None
) -> np.ndarray:
    """Eq. (24) term with unit gain, ``s^2 / den``, driven by the measured ``theta_m`` (relative to its start).

    ``s^2 / den = 1 - (2 z w s + w^2) / den``: the feedthrough acts on the samples
    themselves, the strictly proper part on ``smooth`` (default ``theta_m``; pass
    ``interpolation_compensated(theta_m)``) with a first-order hold.
    """
    b, a = _mode_filter(omega, zeta, sample_time_s, (omega * omega, 2.0 * zeta * omega), 0.0, foh=True)
    return theta_m - lfilter(b, a, theta_m if smooth is None else smooth)


def piezo_term(omega: float, zeta: float, sample_time_s: float, V_p: np.ndarray) -> np.ndarray:
    """Eq. (26) term with unit gain, ``s / den``, driven by the (already delayed) held ``V_p``: ``C = [0, 1]``, ZOH."""
    b, a = _mode_filter(omega, zeta, sample_time_s, (0.0, 1.0), 0.0, foh=False)
    return lfilter(b, a, V_p)


def band_limited_derivative(order: int, corner_rad_s: float, sample_time_s: float, u: np.ndarray) -> np.ndarray:
    """``(s w_c / (s + w_c))^order u``: the residual of modes above the band (``s^2`` or ``s`` times a constant)."""
    num = [corner_rad_s**order] + [0.0] * order
    den = np.poly(np.full(order, -corner_rad_s)).tolist()
    return response(num, den, sample_time_s, u, "foh")


def motor_increment(pole: float, sample_time_s: float, u: np.ndarray) -> np.ndarray:
    """``theta_k - theta_k-1`` of ``1 / (s (s + pole))`` driven by the held ``u`` (stable: the integrator cancels)."""
    b, a, _ = cont2discrete(([1.0], [1.0, pole, 0.0]), sample_time_s, method="zoh")
    b = np.atleast_1d(np.squeeze(b))
    # (1 - z^-1) cancels the pole at z = 1: divide it out of the denominator
    a_red = np.polydiv(a, [1.0, -1.0])[0]
    return lfilter(b, a_red, u)


def free_response(omega: float, zeta: float, sample_time_s: float, n: int) -> np.ndarray:
    """The two shapes ``e^{-z w t} (cos, sin)(w_d t)`` of a mode's response to an initial state (2 x n).

    A log that does not start at rest (the link still rings from a previous
    experiment) is fitted with these as nuisance regressors per mode.
    """
    t = np.arange(n) * sample_time_s
    wd = omega * np.sqrt(max(1.0 - zeta * zeta, 1e-12))
    decay = np.exp(-zeta * omega * t)
    return np.vstack((decay * np.cos(wd * t), decay * np.sin(wd * t)))


def interpolation_compensated(x: np.ndarray) -> np.ndarray:
    """``x - (x_k+1 - 2 x_k + x_k-1) / 12``: samples whose first-order hold matches the smooth signal.

    Linear interpolation between samples attenuates a component at ``w`` by
    ``sinc^2(w Ts / 2) ~ 1 - (w Ts)^2 / 12`` (1.2 % at 378 rad/s and 1 ms), which would
    inflate the fitted eq. (24) gains of the upper modes by as much. The second
    difference undoes it to ``O((w Ts)^4)``. The ends are left as they are.
    """
    out = np.array(x, dtype=float)
    out[1:-1] -= (x[2:] - 2.0 * x[1:-1] + x[:-2]) / 12.0
    return out
