"""``identify`` end to end on constructed logs (python-control simulations of eqs. 21, 24, 26)."""

import control as ct
import numpy as np
import pytest

from flexlink.identify import identify_details
from flexlink.identify.logs import ExperimentData
from flexlink.identify.signals import multisine

TS = 1e-3
GAIN, POLE = 30.0, 3.0
MODES = [(9.0, 0.004, 4.0, -0.02), (55.0, 0.002, 3.0, 0.08)]  # w, zeta, k, n


def _logs(period_s: float = 8.0, periods: int = 2):
    n = round(period_s * periods / TS)
    t = np.arange(n) * TS
    rng = np.random.default_rng(11)
    u = np.tile(multisine(TS, period_s, (0.1, 20.0), 1.0, seed=5).values, periods)
    motor = ct.tf([GAIN], [1.0, POLE, 0.0])
    coupling = sum((ct.tf([k, 0.0, 0.0], [1.0, 2 * z * w, w * w]) for w, z, k, _ in MODES), ct.tf([0.0], [1.0]))
    piezo = sum((ct.tf([nn, 0.0], [1.0, 2 * z * w, w * w]) for w, z, _, nn in MODES), ct.tf([0.0], [1.0]))
    theta = ct.forced_response(ct.c2d(ct.ss(motor), TS, "zoh"), T=t, U=u).outputs
    gamma_clean = ct.forced_response(ct.c2d(ct.ss(ct.minreal(coupling * motor, verbose=False)), TS, "zoh"), T=t, U=u)
    gamma = gamma_clean.outputs + 1e-4 * rng.standard_normal(n)
    vp = 10.0 * u
    v = ct.forced_response(ct.c2d(ct.ss(piezo), TS, "zoh"), T=t, U=vp).outputs + 1e-5 * rng.standard_normal(n)
    zeros, ones = np.zeros(n), np.ones(n)
    m = ExperimentData("motor.csv", t, u, zeros, zeros, theta, gamma, zeros, ones.astype(bool), band_hz=(0.1, 20.0))
    p = ExperimentData("piezo.csv", t, zeros, vp, ones, zeros, zeros, v, ones.astype(bool), band_hz=(0.1, 20.0))
    return m, p


def test_identify_recovers_constructed_eqs_21_24_26():
    m, p = _logs()
    est, details = identify_details(m, p)
    assert est.n_modes == 2
    assert abs(est.motor_gain / GAIN - 1) < 0.01 and abs(est.motor_pole / POLE - 1) < 0.01
    assert details.piezo_delay_samples == 0 and est.uncertainty.delay_samples == 0
    for mode, (w, z, k, n) in zip(est.modes, MODES):
        assert abs(mode.omega_rad_s / w - 1) < 1e-3
        assert abs(mode.damping_ratio / z - 1) < 0.1
        assert abs(mode.coupling_gain / k - 1) < 0.02
        assert abs(mode.piezo_gain / n - 1) < 0.02
    assert all(v > 90.0 for v in est.uncertainty.fit_percent.values())


def test_asking_for_more_modes_than_the_band_holds_is_refused():
    m, p = _logs(period_s=4.0)
    with pytest.raises(ValueError, match="only 2 mode"):
        identify_details(m, p, n_modes=3)
