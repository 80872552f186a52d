"""Identification numerics against independent computations (scipy, python-control, constructed signals)."""

import control as ct
import numpy as np
import pytest
from scipy.signal import cont2discrete, dlsim, lfilter

from flexlink.identify import discrete
from flexlink.identify.frf import empirical_frf, find_modes
from flexlink.identify.modal_fit import fit_modes
from flexlink.identify.motor_fit import fit_motor
from flexlink.identify.signals import multisine
from flexlink.identify.uncertainty import sandwich_covariance, textbook_covariance

TS = 1e-3


@pytest.mark.parametrize(("w", "z"), [(6.6, 0.0057), (228.5, 0.0018), (900.0, 0.4)])
def test_mode_filters_match_cont2discrete(w, z):
    u = np.cumsum(np.random.default_rng(1).standard_normal(3000))
    for fast, num, hold in (
        (discrete.coupling_term(w, z, TS, u), [1.0, 0.0, 0.0], "foh"),
        (discrete.piezo_term(w, z, TS, u), [1.0, 0.0], "zoh"),
    ):
        b, a, _ = cont2discrete((num, [1.0, 2 * z * w, w * w]), TS, method=hold)
        ref = lfilter(np.squeeze(b), a, u)
        assert np.max(np.abs(fast - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_motor_increment_is_the_difference_of_the_zoh_response():
    t = np.arange(4000) * TS
    u = np.sin(3.0 * t) + 0.3 * np.sign(np.sin(0.7 * t))
    theta = ct.forced_response(ct.c2d(ct.tf([1.0], [1.0, 4.24, 0.0]), TS, "zoh"), T=t, U=u).outputs
    assert np.allclose(np.cumsum(discrete.motor_increment(4.24, TS, u)), theta, atol=1e-10)


def test_multisine_has_power_only_on_its_band_lines():
    sig = multisine(TS, 2.0, (1.0, 20.0), 3.0, seed=4)
    spectrum = np.abs(np.fft.rfft(sig.values))
    f = np.fft.rfftfreq(sig.values.size, TS)
    inside = (f >= 1.0) & (f <= 20.0)
    assert np.isclose(np.max(np.abs(sig.values)), 3.0)
    assert np.max(spectrum[~inside]) < 1e-9 * np.max(spectrum)
    assert np.all(spectrum[inside] > 0.5 * np.max(spectrum))
    assert np.isclose(sig.at(5), sig.at(5 + sig.values.size))


def test_sandwich_equals_textbook_for_white_residuals_and_tracks_coloured_ones():
    rng = np.random.default_rng(0)
    n = 20000
    X = np.column_stack([np.sin(np.arange(n) * 0.01), rng.standard_normal(n)])
    ratio = np.sqrt(np.diag(sandwich_covariance(X, rng.standard_normal(n))))
    ratio /= np.sqrt(np.diag(textbook_covariance(X, rng.standard_normal(n))))
    assert np.allclose(ratio, 1.0, atol=0.1)
    ests = []
    for _ in range(100):  # slowly coloured noise: the textbook std is too small for the slow regressor
        y = X @ [2.0, 3.0] + lfilter([1.0], [1.0, -0.95], rng.standard_normal(n))
        b, *_ = np.linalg.lstsq(X, y, rcond=None)
        ests.append(b[0])
    r = y - X @ b
    mc = np.std(ests)
    assert 0.6 * mc < np.sqrt(sandwich_covariance(X, r)[0, 0]) < 1.6 * mc
    assert np.sqrt(textbook_covariance(X, r)[0, 0]) < 0.5 * mc


def _modal_system(omegas, zetas, gains):
    return sum((ct.tf([g, 0.0], [1.0, 2 * z * w, w * w]) for w, z, g in zip(omegas, zetas, gains)), ct.tf([0.0], [1.0]))


def test_modal_fit_recovers_a_constructed_two_mode_response_with_its_uncertainty():
    omegas, zetas, gains = [12.0, 75.0], [0.004, 0.002], [-0.05, 0.2]
    sig = multisine(TS, 5.0, (0.2, 40.0), 5.0, seed=2)
    u = np.tile(sig.values, 6)
    sysd = ct.c2d(ct.ss(_modal_system(omegas, zetas, gains)), TS, "zoh")
    clean = np.squeeze(dlsim((sysd.A, sysd.B, sysd.C, sysd.D, TS), u)[1])
    rng = np.random.default_rng(7)
    y = clean + 1e-3 * rng.standard_normal(u.size)
    frf = empirical_frf(u, y, TS, 5.0, (0.2, 40.0))
    w0 = find_modes(frf)
    assert w0.size == 2 and np.allclose(w0, omegas, rtol=0.03)
    fit = fit_modes(lambda w, z: discrete.piezo_term(w, z, TS, u), y, w0, frf.resolution_rad_s)
    assert np.allclose(fit.omega_rad_s, omegas, rtol=1e-4)
    assert np.allclose(fit.zeta, zetas, rtol=0.05)
    assert np.allclose(fit.gain, gains, rtol=0.01)
    # errors within 4 reported standard deviations
    values = np.concatenate((fit.omega_rad_s, fit.zeta, fit.gain))
    assert np.all(np.abs(values - np.concatenate((omegas, zetas, gains))) <= 4 * fit.std())


def test_motor_fit_recovers_gain_pole_and_delay_of_a_constructed_closed_loop():
    gain, pole, delay = 39.26, 4.24, 1
    phi_b, phi_a, _ = cont2discrete(([gain], [1.0, pole, 0.0]), TS, method="zoh")
    b, a = np.squeeze(phi_b), phi_a
    exc = np.tile(multisine(TS, 4.0, (0.25, 50.0), 1.0, seed=3).values, 5)
    rng = np.random.default_rng(5)
    theta = np.zeros(exc.size)
    v = np.zeros(exc.size)
    applied = np.zeros(exc.size + delay)
    # direct-form simulation of the plant under a proportional loop, quantised encoder
    for k in range(exc.size):
        y_k = 0.0
        if k >= 1:
            y_k += b[1] * applied[k - 1] - a[1] * theta[k - 1]
        if k >= 2:
            y_k += b[2] * applied[k - 2] - a[2] * theta[k - 2]
        theta[k] = y_k
        measured = np.round(theta[k] / 1.5e-6) * 1.5e-6
        v[k] = 2.0 * (0.0 - measured) + exc[k]
        applied[k + delay] = v[k]
    theta_meas = np.round(theta / 1.5e-6) * 1.5e-6 + 0.0 * rng.standard_normal(exc.size)
    fit = fit_motor(v, theta_meas, np.zeros(exc.size), TS)
    assert fit.delay_samples == delay
    assert abs(fit.gain / gain - 1) < 2e-3
    assert abs(fit.pole / pole - 1) < 5e-3


def test_interpolation_compensation_makes_the_first_order_hold_match_the_smooth_input():
    w, wn, z = 378.0, 380.0, 0.02  # near resonance, where a mode's gain is decided
    t = np.arange(6000) * TS
    x = np.sin(w * t)
    g = complex(ct.tf([1.0, 0.0, 0.0], [1.0, 2 * z * wn, wn * wn])(1j * w))
    exact = np.abs(g) * np.sin(w * t + np.angle(g))  # steady state of the continuous system
    tail = slice(3000, -2)
    raw = discrete.coupling_term(wn, z, TS, x)
    comp = discrete.coupling_term(wn, z, TS, x, discrete.interpolation_compensated(x))
    raw_err = np.max(np.abs(raw - exact)[tail]) / np.abs(g)
    comp_err = np.max(np.abs(comp - exact)[tail]) / np.abs(g)
    assert raw_err > 5e-3  # linear interpolation: (w Ts)^2 / 12 = 1.2 %
    assert comp_err < 0.1 * raw_err


def test_the_estimate_is_an_identified_link_and_flexlink_identify_is_callable():
    import flexlink
    from flexlink.identify import api
    from flexlink.identify.result import IdentifiedLinkEstimate, Uncertainty
    from flexlink.model.identified import paper_identified_link
    from flexlink.model.platform import plant_from_identified

    paper = paper_identified_link()
    unc = Uncertainty(0.1, 0.01, (), 1, 0.02, 0.0)
    est = IdentifiedLinkEstimate(paper.motor_gain, paper.motor_pole, paper.modes, uncertainty=unc)
    assert est.plain() == paper and est.uncertainty is unc
    a = plant_from_identified(est).linear_ss()
    b = plant_from_identified(paper).linear_ss()
    assert np.allclose(a.A, b.A) and np.allclose(a.C, b.C)
    assert callable(flexlink.identify) and flexlink.identify.identify is api.identify
