"""Discrete band-pass filters keep their designed centre, bandwidth and peak gain (scipy measurements)."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy import signal

from flexlink.control.bandpass import EDGE_LIMIT, bandpass_section, check_reach, discrete_band
from flexlink.control.blocks import SecondOrderSection

TS = 1e-3


def eq19(w: float, sign: float = 1.0) -> tuple[list[float], list[float]]:
    """The filter of eqs. (18)-(19): ``B = w / sqrt(2)``, constant term ``w^2 - B^2/4``."""
    b = w / math.sqrt(2.0)
    return [math.copysign(b, sign), 0.0], [1.0, b, w * w - b * b / 4.0]


def measured(b, a, ts: float = TS) -> tuple[float, float, float]:
    """Peak frequency, -3 dB bandwidth [rad/s] and peak gain from a dense ``freqz`` grid."""
    w = np.linspace(1.0, math.pi / ts * (1 - 1e-9), 400_001)
    _, h = signal.freqz(b, a, worN=w * ts)
    mag = np.abs(h)
    k = int(np.argmax(mag))
    band = w[mag >= mag[k] / math.sqrt(2.0)]
    return float(w[k]), float(band[-1] - band[0]), float(mag[k])


@pytest.mark.parametrize("method", ["tustin", "zoh", "matched"])
@pytest.mark.parametrize("w_ts", [0.1, 0.71, 1.1, 1.5])
def test_centre_bandwidth_and_peak_gain_within_1_percent(method, w_ts):
    num, den = eq19(w_ts / TS, -1.0)
    sec = bandpass_section(num, den, TS, method)
    centre, width, peak = measured(sec.num, sec.den)
    assert centre == pytest.approx(math.sqrt(den[2]), rel=1e-2)
    assert width == pytest.approx(den[1], rel=1e-2)
    assert peak == pytest.approx(abs(num[0]) / den[1], rel=1e-2)
    # the sign (phase at the peak) is kept
    _, h = signal.freqz(sec.num, sec.den, worN=[math.sqrt(den[2]) * TS])
    assert np.sign(h[0].real) == -1.0


def test_plain_discretisations_miss_the_band_at_w_ts_0_71():
    """Why the correction exists: uncorrected Tustin puts the centre > 3 % low and the band > 10 % narrow."""
    num, den = eq19(710.0)
    bz, az = signal.bilinear(num, den, fs=1 / TS)
    centre, width, _ = measured(bz, az)
    assert centre < 0.97 * math.sqrt(den[2]) and width < 0.9 * den[1]
    zoh = ct.c2d(ct.tf(num, den), TS, "zoh")
    _, width_zoh, _ = measured(zoh.num[0][0], zoh.den[0][0])
    assert abs(width_zoh / den[1] - 1) > 0.02


def test_tustin_is_the_direct_digital_resonator_of_scipy():
    for w in (50.0, 700.0, 1800.0):
        num, den = eq19(w)
        sec = bandpass_section(num, den, TS, "tustin")
        w0, bw = math.sqrt(den[2]), den[1]
        b, a = signal.iirpeak(w0 * TS / math.pi, w0 / bw, fs=2.0)
        np.testing.assert_allclose(sec.den, a, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(sec.num, b * num[0] / bw, rtol=1e-12, atol=1e-14)


def test_closed_form_band_measurement_matches_a_dense_grid():
    rng = np.random.default_rng(3)
    for _ in range(10):
        w = rng.uniform(20, 1500)
        sec = SecondOrderSection.from_continuous(*eq19(w), TS, "zoh")
        band = discrete_band(sec, TS)
        centre, width, peak = measured(sec.num, sec.den)
        assert band.centre_rad_s == pytest.approx(centre, abs=0.02)
        assert band.bandwidth_rad_s == pytest.approx(width, abs=0.05)
        assert band.peak_gain == pytest.approx(peak, rel=1e-6)


def test_reach_limit_names_the_method_and_the_limit():
    w_edge = (1 / math.sqrt(8) + 1.0) * 2000.0  # upper -3 dB edge of eq19(2000)
    check_reach(*eq19(2000.0), TS, "tustin")
    assert w_edge < EDGE_LIMIT["tustin"] * math.pi / TS
    with pytest.raises(ValueError, match=r"with method zoh: .* below 0.7 x Nyquist = 2199 rad/s"):
        bandpass_section(*eq19(2000.0), TS, "zoh")
    with pytest.raises(ValueError, match=r"with method tustin: .* 0.9 x Nyquist"):
        bandpass_section(*eq19(2200.0), TS, "tustin")
