"""Empirical frequency response (Welch H1 estimate) and the modes it shows.

``empirical_frf(u, y, Ts)`` is ``S_uy / S_uu`` with Hann-windowed segments of
``segment_s`` (50 % overlap, ``scipy.signal.csd``/``welch``) and the coherence
``|S_uy|^2 / (S_uu S_yy)``; frequencies where the input has no power (less than
``1e-4`` of its median power in the excited band) are dropped.

``find_modes`` picks the lightly damped modes as the peaks of ``|H|`` that stand out
of the response around them: a peak's prominence (``scipy.signal.find_peaks``, in
decades of ``|H|``) must exceed ``min_prominence_dec``, and the coherence within three
bins of it 0.5 (at the peak itself a lightly damped mode leaks out of a short segment). That
prominence is the noise floor's test: noise on an FRF estimate of ``n`` averages
scatters ``log10 |H|`` by about ``0.43 / sqrt(n)`` decades, far below the default 0.3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import coherence, csd, find_peaks, welch


@dataclass(frozen=True)
class Frf:
    """An empirical frequency response ``y/u``."""

    freq_hz: np.ndarray
    response: np.ndarray
    coherence: np.ndarray

    @property
    def omega_rad_s(self) -> np.ndarray:
        return 2 * np.pi * self.freq_hz

    @property
    def resolution_rad_s(self) -> float:
        return float(2 * np.pi * (self.freq_hz[1] - self.freq_hz[0])) if self.freq_hz.size > 1 else 0.0


def empirical_frf(
    u: np.ndarray,
    y: np.ndarray,
    sample_time_s: float,
    segment_s: float = 20.0,
    band_hz: tuple[float, float] | None = None,
) -> Frf:
    """Welch H1 estimate of ``y/u`` (module docstring)."""
    fs = 1.0 / sample_time_s
    nper = int(min(round(segment_s * fs), u.size // 2))
    f, s_uy = csd(u, y, fs=fs, nperseg=nper)
    _, s_uu = welch(u, fs=fs, nperseg=nper)
    with np.errstate(invalid="ignore", divide="ignore"):
        _, coh = coherence(u, y, fs=fs, nperseg=nper)
    keep = f > 0
    if band_hz is not None:
        keep &= (f >= band_hz[0]) & (f <= band_hz[1])
    if np.any(keep):
        keep &= s_uu > 1e-4 * np.median(s_uu[keep])
    return Frf(f[keep], s_uy[keep] / s_uu[keep], coh[keep])


def find_modes(frf: Frf, min_prominence_dec: float = 0.3, min_coherence: float = 0.5) -> np.ndarray:
    """Frequencies [rad/s] of the FRF's resonance peaks (module docstring), increasing."""
    mag = np.log10(np.abs(frf.response) + 1e-300)
    peaks, _ = find_peaks(mag, prominence=min_prominence_dec)
    coh = np.nan_to_num(frf.coherence)
    near = np.array([np.max(coh[max(0, k - 3) : k + 4]) for k in peaks]) if peaks.size else np.zeros(0)
    good = near >= min_coherence
    peaks = peaks[good]
    w = frf.omega_rad_s
    out = []
    for k in peaks:
        if 0 < k < w.size - 1:  # parabolic interpolation of the peak on the grid
            a, b, c = mag[k - 1], mag[k], mag[k + 1]
            den = a - 2 * b + c
            shift = 0.5 * (a - c) / den if den != 0 else 0.0
            out.append(w[k] + np.clip(shift, -0.5, 0.5) * (w[1] - w[0]))
        else:
            out.append(w[k])
    return np.array(out)
