"""Discrete blocks against scipy and python-control on random inputs."""

import control as ct
import numpy as np
import pytest
from scipy import signal

from flexlink.control.blocks import ZERO_STATE, SecondOrderSection
from flexlink.control.paper import PAPER_OUTER, PAPER_PIEZO, PAPER_SERVO

BLOCKS = [PAPER_SERVO.c1(), PAPER_SERVO.c2(), PAPER_OUTER.tf(), *[(list(n), list(d)) for n, d in PAPER_PIEZO.filters]]


def run_block(block: SecondOrderSection, u: np.ndarray) -> np.ndarray:
    state, out = ZERO_STATE, []
    for value in u:
        y, state = block.step(state, float(value))
        out.append(y)
    return np.array(out)


@pytest.mark.parametrize("num,den", BLOCKS)
@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_block_matches_scipy_lfilter_and_c2d(num, den, method):
    dt = 1e-3
    block = SecondOrderSection.from_continuous(num, den, dt, method)
    # coefficients equal python-control's own discretisation
    ref = ct.c2d(ct.tf(num, den), dt, "tustin" if method == "tustin" else "zoh")
    bz = np.trim_zeros(np.asarray(ref.num[0][0], float), "f")
    az = np.asarray(ref.den[0][0], float)
    bz = np.concatenate([np.zeros(az.size - bz.size), bz]) / az[0]
    az = az / az[0]
    np.testing.assert_allclose(block.num[: az.size], bz, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(block.den[: az.size], az, rtol=1e-10, atol=1e-12)
    # time response equals scipy's direct-form filter on random input
    u = np.random.default_rng(1).normal(size=500)
    expected = signal.lfilter(bz, az, u)
    np.testing.assert_allclose(run_block(block, u), expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))


def test_random_second_order_blocks_match_lfilter():
    rng = np.random.default_rng(7)
    for _ in range(20):
        wn, z = rng.uniform(1, 300), rng.uniform(0.05, 1.5)
        num = rng.normal(size=3)
        den = [1.0, 2 * z * wn, wn**2]
        block = SecondOrderSection.from_continuous(num, den, 1e-3)
        bz, az = signal.bilinear(num, den, fs=1e3)
        u = rng.normal(size=300)
        np.testing.assert_allclose(run_block(block, u), signal.lfilter(bz, az, u), rtol=1e-8, atol=1e-8)


def test_tustin_keeps_integrator_at_z_equal_one():
    block = SecondOrderSection.from_continuous(*PAPER_OUTER.tf(), 1e-3)
    assert block.den[1] == pytest.approx(-1.0, abs=1e-15)
    # a constant input ramps: C(s) = Kc (1 + lambda/s) integrates
    y = run_block(block, np.ones(1001))
    assert y[-1] == pytest.approx(0.84 + 0.84 * 4.76 * 1.0, rel=1e-3)


def test_bad_blocks_are_refused():
    with pytest.raises(ValueError, match="order <= 2"):
        SecondOrderSection.from_continuous([1.0], [1.0, 2.0, 3.0, 4.0], 1e-3)
    with pytest.raises(ValueError, match="method"):
        SecondOrderSection.from_continuous([1.0], [1.0, 2.0], 1e-3, "euler")
    with pytest.raises(ValueError, match="sample_time_s"):
        SecondOrderSection.from_continuous([1.0], [1.0, 2.0], 0.0)
    with pytest.raises(ValueError, match="b1"):
        SecondOrderSection(1.0, float("nan"), 0.0, 0.0, 0.0)
