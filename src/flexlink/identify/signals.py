"""Excitation signals for identification experiments: periodic random-phase multisines.

A multisine ``u(t) = sum_l A_l cos(2 pi l t / T + phi_l)`` over the lines ``l`` of a
band excites every frequency of the grid ``1/T`` with a chosen amplitude and no
leakage when whole periods are analysed. Random phases (seeded) keep the crest factor
near 3; the signal is scaled to a given peak so that it stays inside the drive's
voltage limit. ``amplitude_slope`` shapes the line amplitudes as ``(f / f_lo)^slope``:
``+1`` puts more voltage at high frequency, where the motor's response ``1/w^2``
(eq. 21) is small.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Multisine:
    """One period of a multisine (module docstring); ``values`` is sampled at ``sample_time_s``."""

    values: np.ndarray
    sample_time_s: float
    band_hz: tuple[float, float]
    lines_hz: np.ndarray

    @property
    def period_s(self) -> float:
        return self.values.size * self.sample_time_s

    def at(self, k: int) -> float:
        """The signal at sample ``k`` (periodic)."""
        return float(self.values[k % self.values.size])


def multisine(
    sample_time_s: float,
    period_s: float,
    band_hz: tuple[float, float],
    peak: float,
    seed: int = 0,
    amplitude_slope: float = 0.0,
) -> Multisine:
    """A random-phase multisine with every line of ``band_hz`` on the ``1/period_s`` grid, scaled to ``peak``."""
    n = round(period_s / sample_time_s)
    if n < 4:
        raise ValueError(f"period_s = {period_s} s is shorter than four samples of {sample_time_s} s")
    f_lo, f_hi = float(band_hz[0]), float(band_hz[1])
    nyquist = 0.5 / sample_time_s
    if not (0 < f_lo < f_hi <= nyquist):
        raise ValueError(f"band_hz must satisfy 0 < f_lo < f_hi <= {nyquist:g} Hz (Nyquist), got {band_hz}")
    if not (math.isfinite(peak) and peak > 0):
        raise ValueError(f"peak must be a positive number, got {peak!r}")
    df = 1.0 / (n * sample_time_s)
    lines = np.arange(max(1, math.ceil(f_lo / df - 1e-9)), math.floor(f_hi / df + 1e-9) + 1)
    lines = lines[lines < n / 2]
    if lines.size == 0:
        raise ValueError(f"no frequency line of the {df:g} Hz grid lies in {band_hz} Hz: lengthen the period")
    rng = np.random.default_rng(seed)
    spectrum = np.zeros(n // 2 + 1, dtype=complex)
    amp = (lines * df / f_lo) ** amplitude_slope
    spectrum[lines] = amp * np.exp(2j * np.pi * rng.random(lines.size))
    values = np.fft.irfft(spectrum, n)
    values *= peak / np.max(np.abs(values))
    return Multisine(values, float(sample_time_s), (f_lo, f_hi), lines * df)
