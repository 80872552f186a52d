"""Discrete band-pass filters that keep their designed centre, bandwidth and peak gain.

The stage-2 filters (eqs. 18-19) ``F(s) = k s / (s^2 + B s + w0^2)`` have their peak
at ``w0`` (gain ``k / B``) and their -3 dB edges ``B`` apart. Discretised naively, every
method moves them: at ``w Ts = 0.71`` plain Tustin puts the centre 3.5 % low and the
bandwidth 11 % narrow, ZOH and pole-zero matching move the bandwidth by 2-4 %
(``docs/design.md`` has the table). What the loop needs is the filter's response around
the mode, so each method is corrected per filter:

* ``"tustin"``: Tustin with the centre and the bandwidth prewarped, which is the
  direct digital design of a resonator with zeros at ``z = +-1`` (the same filter as
  ``scipy.signal.iirpeak``)::

      beta = tan(B Ts / 2),  g = 1 / (1 + beta)
      F(z) = (k / B) (1 - g) (1 - z^-2) / (1 - 2 g cos(w0 Ts) z^-1 + (2 g - 1) z^-2)

* ``"zoh"`` and ``"matched"``: the method applied to a predistorted prototype
  ``k' s / (s^2 + B' s + w0'^2)``, with ``w0'`` and ``B'`` iterated until the discrete
  filter's measured peak and -3 dB bandwidth are the designed ones, and the gain scaled
  to the designed peak gain. The method's own character (ZOH's half-sample lag,
  matched poles) is kept.

Reach: the band's upper -3 dB edge ``B/2 + sqrt(B^2/4 + w0^2)`` must lie below
``EDGE_LIMIT[method]`` times the Nyquist frequency ``pi / Ts``: 0.9 for Tustin and
matched, 0.7 for ZOH. For the filters of eq. 19 (edge ``1.354 w``) that is a mode at
``w`` up to ``0.665 pi / Ts`` (2089 rad/s at 1 ms), or ``0.517 pi / Ts`` (1624 rad/s) with
ZOH. Beyond it ``check_reach`` refuses, naming the limit and the method.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import expm

from flexlink.control.blocks import METHODS, SecondOrderSection

EDGE_LIMIT = {"tustin": 0.9, "matched": 0.9, "zoh": 0.7}
"""Per method, the band's upper -3 dB edge must lie below ``EDGE_LIMIT[method] * pi / Ts``
(ZOH's predistortion stops converging near 0.74 for the filters of eq. 19)."""
BAND_TOL = 1e-6
"""Relative tolerance of the predistortion on centre and bandwidth."""
ACCEPT_TOL = 1e-3
"""Largest relative band error accepted when the iteration stalls (rounding at tiny ``w Ts``)."""
_MAX_ITER = 60


@dataclass(frozen=True)
class Band:
    """Peak frequency, -3 dB bandwidth (both rad/s) and signed peak gain of a band-pass."""

    centre_rad_s: float
    bandwidth_rad_s: float
    peak_gain: float


def is_bandpass(num: Sequence[float], den: Sequence[float]) -> bool:
    """``num = (k, 0)``, ``den = (1, B, w0^2)`` with ``k != 0``, ``B, w0^2 > 0``."""
    num = [float(x) for x in num]
    den = [float(x) for x in den]
    return (
        len(num) == 2 and len(den) == 3 and num[1] == 0.0 and num[0] != 0.0 and den[0] > 0 and den[1] > 0 and den[2] > 0
    )


def continuous_band(num: Sequence[float], den: Sequence[float]) -> Band:
    """The designed band of ``k s / (s^2 + B s + w0^2)``."""
    d0, d1, d2 = (float(x) for x in den)
    return Band(math.sqrt(d2 / d0), d1 / d0, float(num[0]) / d1)


def upper_edge_rad_s(band: Band) -> float:
    """Upper -3 dB edge of the continuous band-pass."""
    half = 0.5 * band.bandwidth_rad_s
    return half + math.sqrt(half * half + band.centre_rad_s**2)


def reach_limit_rad_s(sample_time_s: float, method: str = "tustin") -> float:
    """Highest upper band edge the discrete filters accept: ``EDGE_LIMIT[method] * pi / Ts``."""
    return EDGE_LIMIT[method] * math.pi / sample_time_s


def check_reach(num: Sequence[float], den: Sequence[float], sample_time_s: float, method: str) -> None:
    """Refuse (``ValueError``) a band-pass whose band does not fit below Nyquist."""
    band = continuous_band(num, den)
    edge, limit = upper_edge_rad_s(band), reach_limit_rad_s(sample_time_s, method)
    if edge >= limit:
        raise ValueError(
            f"band-pass centred at {band.centre_rad_s:.4g} rad/s is out of reach at Ts = {sample_time_s:g} s "
            f"with method {method}: its upper -3 dB edge {edge:.4g} rad/s must lie below "
            f"{EDGE_LIMIT[method]:g} x Nyquist "
            f"= {limit:.4g} rad/s; sample faster (Ts < {sample_time_s * limit / edge:.3g} s)"
        )


def _power_coefficients(p: Sequence[float]) -> np.ndarray:
    """``|p0 + p1 z^-1 + p2 z^-2|^2`` on ``z = e^{j theta}`` as ``[c^0, c^1, c^2]`` in ``c = cos theta``."""
    p0, p1, p2 = p
    return np.array([p0 * p0 + p1 * p1 + p2 * p2 - 2.0 * p0 * p2, 2.0 * (p0 * p1 + p1 * p2), 4.0 * p0 * p2])


def _real_roots_in_unit(q: np.ndarray) -> np.ndarray:
    """Real roots in ``[-1, 1]`` of ``q[0] + q[1] c + q[2] c^2``."""
    r = np.roots(q[::-1]) if np.any(q[1:] != 0) else np.array([])
    r = r[np.abs(np.imag(r)) < 1e-9].real
    return r[(r >= -1.0) & (r <= 1.0)]


def discrete_band(sec: SecondOrderSection, sample_time_s: float) -> Band:
    """Peak, -3 dB bandwidth and signed peak gain of a discrete band-pass section (closed form).

    ``|H|^2 = N(c) / D(c)`` is a ratio of quadratics in ``c = cos(w Ts)``: the peak solves
    ``N' D - N D' = 0`` and each edge ``N = |H|_peak^2 D / 2``, both quadratics.
    ``nan`` bandwidth when an edge does not exist below Nyquist.
    """
    n, d = _power_coefficients(sec.num), _power_coefficients(sec.den)
    stationary = np.array([n[1] * d[0] - n[0] * d[1], 2.0 * (n[2] * d[0] - n[0] * d[2]), n[2] * d[1] - n[1] * d[2]])
    cands = np.concatenate([_real_roots_in_unit(stationary), [-1.0, 1.0]])
    power = np.polyval(n[::-1], cands) / np.polyval(d[::-1], cands)
    c0 = float(cands[int(np.argmax(power))])
    peak2 = float(np.max(power))
    th0 = math.acos(c0)
    edges = np.arccos(_real_roots_in_unit(n - 0.5 * peak2 * d))
    lo, hi = edges[edges < th0], edges[edges > th0]
    width = (hi.min() - lo.max()) if lo.size and hi.size else math.nan
    z1 = complex(math.cos(th0), -math.sin(th0))
    h0 = np.polyval(sec.num[::-1], z1) / np.polyval(sec.den[::-1], z1)
    sign = 1.0 if h0.real >= 0 else -1.0
    return Band(th0 / sample_time_s, float(width) / sample_time_s, sign * math.sqrt(peak2))


def _tustin(band: Band, ts: float) -> SecondOrderSection:
    beta = math.tan(0.5 * band.bandwidth_rad_s * ts)
    g = 1.0 / (1.0 + beta)
    scale = band.peak_gain * (1.0 - g)
    return SecondOrderSection(scale, 0.0, -scale, -2.0 * g * math.cos(band.centre_rad_s * ts), 2.0 * g - 1.0)


def _zoh_prototype(bw: float, w0: float, ts: float) -> SecondOrderSection:
    """ZOH equivalent of ``bw s / (s^2 + bw s + w0^2)`` (what ``from_continuous(..., "zoh")`` gives, faster)."""
    a = np.array([[0.0, 1.0], [-w0 * w0, -bw]])
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[1, 2] = a * ts, ts
    e = expm(aug)
    phi, gam = e[:2, :2], e[:2, 2]
    c = np.array([0.0, bw])
    adj_const = np.array([[-phi[1, 1], phi[0, 1]], [phi[1, 0], -phi[0, 0]]])
    return SecondOrderSection(
        0.0, float(c @ gam), float(c @ adj_const @ gam), -float(np.trace(phi)), float(np.linalg.det(phi))
    )


def _prototype(bw: float, w0: float, ts: float, method: str) -> SecondOrderSection:
    if method == "zoh":
        return _zoh_prototype(bw, w0, ts)
    return SecondOrderSection.from_continuous([bw, 0.0], [1.0, bw, w0 * w0], ts, method)


def _predistorted(band: Band, ts: float, method: str) -> SecondOrderSection:
    """Iterate the prototype's ``w0'``, ``B'`` until the discrete band is the designed one.

    At very low ``w Ts`` the closed-form measurement is limited by rounding (``cos`` near 1);
    the best iterate is accepted when within ``ACCEPT_TOL``.
    """
    w0, bw = band.centre_rad_s, band.bandwidth_rad_s
    best: tuple[float, SecondOrderSection, Band] | None = None
    for _ in range(_MAX_ITER):
        sec = _prototype(bw, w0, ts, method)
        got = discrete_band(sec, ts)
        err_c = band.centre_rad_s / got.centre_rad_s
        err_b = band.bandwidth_rad_s / got.bandwidth_rad_s
        if not (math.isfinite(err_c) and math.isfinite(err_b)):
            break
        err = max(abs(err_c - 1.0), abs(err_b - 1.0))
        if best is None or err < best[0]:
            best = (err, sec, got)
        if err < BAND_TOL:
            break
        w0, bw = w0 * err_c, bw * err_b
        if math.sqrt(max(w0 * w0 - bw * bw / 4.0, 0.0)) * ts >= math.pi:
            break
    if best is not None and best[0] < ACCEPT_TOL:
        _, sec, got = best
        f = band.peak_gain / got.peak_gain
        return SecondOrderSection(sec.b0 * f, sec.b1 * f, sec.b2 * f, sec.a1, sec.a2)
    raise ValueError(
        f"band-pass centred at {band.centre_rad_s:.4g} rad/s cannot be discretised with method {method} at "
        f"Ts = {ts:g} s (the predistortion does not converge); use method tustin or sample faster"
    )


def bandpass_section(
    num: Sequence[float], den: Sequence[float], sample_time_s: float, method: str = "tustin"
) -> SecondOrderSection:
    """The discrete band-pass of ``num/den`` by ``method`` with its band kept (module docstring)."""
    return _bandpass_section(tuple(map(float, num)), tuple(map(float, den)), float(sample_time_s), method)


@lru_cache(maxsize=512)
def _bandpass_section(
    num: tuple[float, ...], den: tuple[float, ...], sample_time_s: float, method: str
) -> SecondOrderSection:
    if method not in METHODS:
        raise ValueError(f"discretisation method must be one of {METHODS}, got {method!r}")
    if not sample_time_s > 0:
        raise ValueError(f"sample_time_s must be positive, got {sample_time_s!r}")
    if not is_bandpass(num, den):
        raise ValueError(f"expected a band-pass k s / (s^2 + B s + w0^2), got {list(num)}/{list(den)}")
    check_reach(num, den, sample_time_s, method)
    band = continuous_band(num, den)
    if method == "tustin":
        return _tustin(band, sample_time_s)
    return _predistorted(band, sample_time_s, method)


def filter_section(
    num: Sequence[float], den: Sequence[float], sample_time_s: float, method: str = "tustin"
) -> SecondOrderSection:
    """A stage-2 filter: ``bandpass_section`` for band-passes, ``from_continuous`` for anything else."""
    if is_bandpass(num, den):
        return bandpass_section(num, den, sample_time_s, method)
    return SecondOrderSection.from_continuous(num, den, sample_time_s, method)
