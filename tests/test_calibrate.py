"""Tests of the calibration of physical parameters to identified transfer functions (eqs. 24, 26)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_physical import fe_cantilever

from flexlink.analysis import loops
from flexlink.control.paper import paper_controller_parameters
from flexlink.model.calibrate import calibrate, compare_closed_loop_poles, paper_physical_parameters, save_calibration
from flexlink.model.identified import IdentifiedLink, IdentifiedMode, paper_identified_link
from flexlink.model.physical import physical_platform
from flexlink.model.physical_file import load_physical_parameters
from flexlink.model.platform import paper_platform


def test_paper_frequencies_within_one_percent():
    ident = paper_identified_link()
    plant = physical_platform(calibrate(ident).physics_only)
    w24 = np.sqrt([m.coupling_den[2] for m in ident.modes])
    w26 = np.sqrt([m.piezo_den[2] for m in ident.modes])
    assert np.max(np.abs(plant.link.omega_rad_s / w24 - 1)) < 0.01
    assert np.max(np.abs(plant.link.omega_rad_s / w26 - 1)) < 0.01


def test_corrected_platform_reproduces_identified_residues():
    ident = paper_identified_link()
    link = physical_platform(calibrate(ident).params).link
    np.testing.assert_allclose(-link.coupling_N_m * link.gamma, [m.coupling_gain for m in ident.modes], rtol=1e-10)
    np.testing.assert_allclose(link.phi_tip_m * link.pea_gain_per_V, [m.piezo_gain for m in ident.modes], rtol=1e-10)
    np.testing.assert_allclose(link.zeta, [m.damping_ratio for m in ident.modes], rtol=1e-12)


def _nearest_residuals(ref: np.ndarray, cand: np.ndarray) -> np.ndarray:
    ref, cand = loops.upper_half(ref), loops.upper_half(cand)
    assert ref.size == cand.size
    return np.array([np.min(np.abs(cand - p)) / abs(p) for p in ref])


def _poles(plant, params):
    s1 = loops.hidden_origin_mode_removed(loops.poles(loops.stage1_closed_loop_plant(plant, params)))
    s2 = loops.poles(loops.stage2_closed_loop(loops.stage2_plant_rig(plant), params.piezo))
    return s1, s2


def test_calibrated_platform_reproduces_paper_closed_loop_poles():
    ref = paper_platform()
    params = paper_controller_parameters(ref.motor)
    result = calibrate(paper_identified_link())
    r1, r2 = _poles(ref, params)
    c1, c2 = _poles(physical_platform(result.params), params)
    assert np.max(_nearest_residuals(r1, c1)) < 0.05
    assert np.max(_nearest_residuals(r2, c2)) < 0.05
    cmp = compare_closed_loop_poles(ref, physical_platform(result.params), params)
    np.testing.assert_allclose(np.sort(cmp.stage1_residual), np.sort(_nearest_residuals(r1, c1)), rtol=1e-9)
    # beam physics alone misses k_1 (5 identified vs about 3.5): the slow stage-1 poles move > 5 %
    p1, _ = _poles(physical_platform(result.physics_only), params)
    assert np.max(_nearest_residuals(r1, p1)) > 0.05


def test_k1_needs_the_largest_correction():
    result = calibrate(paper_identified_link())
    k_theory_per_EI_L = 3.93  # docs/paper-notes.md: w_1^2 gamma_1^2 L / EI at mu ~ 0.02
    EI_per_L = result.params.EI_N_m2 / result.params.length_m
    assert result.coupling_correction[0] == pytest.approx(5.0 / (k_theory_per_EI_L * EI_per_L), rel=2e-3)
    assert result.coupling_correction[0] > 1.3 and np.all(result.coupling_correction[1:] < 1.0)


def _synthetic_identified(rho, EI, L, m, x2, kp, zeta=0.003) -> IdentifiedLink:
    """Eqs. (24) and (26) of a link computed by finite elements (independent of flexlink.model.beam)."""
    w, gamma, tip, b = fe_cantilever(rho, EI, L, m, x2, kp, n_el=60)
    modes = []
    for i in range(4):
        den = (1.0, 2 * zeta * w[i], w[i] ** 2)
        modes.append(IdentifiedMode(w[i] ** 2 * gamma[i] ** 2, den, tip[i] * b[i], den))
    return IdentifiedLink(motor_gain=20.0, motor_pole=3.0, modes=tuple(modes))


def test_recovers_a_known_link():
    rho, EI, L, m, x2, kp = 0.3, 1.5, 0.8, 0.06, 0.08, -0.005
    result = calibrate(_synthetic_identified(rho, EI, L, m, x2, kp), length_m=L, J0_kg_m2=0.2)
    p = result.params
    assert p.EI_N_m2 == pytest.approx(EI, rel=1e-3)
    assert p.rho_kg_per_m == pytest.approx(rho, rel=1e-3)
    assert p.tip_mass_kg == pytest.approx(m, rel=2e-3)
    assert p.pea_x2_m == pytest.approx(x2, rel=2e-3)
    assert p.pea_moment_N_m_per_V == pytest.approx(kp, rel=2e-3)
    np.testing.assert_allclose(result.coupling_correction, 1.0, atol=2e-3)
    np.testing.assert_allclose(result.pea_correction, 1.0, atol=3e-3)
    assert p.nKm_N_m_per_V == pytest.approx(4.0) and p.nu_N_m_s_per_rad == pytest.approx(0.6)


def test_parameter_file_round_trip(tmp_path):
    result = calibrate(paper_identified_link())
    path = tmp_path / "link.toml"
    save_calibration(result, path, "the paper platform")
    text = path.read_text()
    assert "[calibration]" in text and "coupling_residual_beam_only" in text
    assert load_physical_parameters(path) == result.params
    assert paper_physical_parameters() == result.params


def test_bad_input():
    one = paper_identified_link()
    single = IdentifiedLink(one.motor_gain, one.motor_pole, one.modes[:1])
    with pytest.raises(ValueError, match="at least two"):
        calibrate(single)
    with pytest.raises(ValueError, match="length_m"):
        calibrate(one, length_m=-1.0)
    with pytest.raises(ValueError, match="pea_x1_m"):
        calibrate(one, pea_x1_m=2.0)


def test_calibrated_motor_keeps_the_identified_motor_with_the_residual_inertia():
    from flexlink.model.physical import physical_modes

    ident = paper_identified_link()
    params = calibrate(ident).params
    residual = physical_modes(params).residual_inertia_kg_m2
    # the identified eq. (21) motor (J0 = 0.1 kg m^2) carries the 4-mode model's residual inertia
    assert 0.0 < residual < 1e-3 and math.isclose(params.J0_kg_m2 + residual, 0.1, rel_tol=1e-12)
    motor = physical_platform(params).motor
    assert math.isclose(motor.drive_gain_rad_s2_per_V, ident.motor_gain, rel_tol=1e-12)
    assert math.isclose(motor.viscous_per_s, ident.motor_pole, rel_tol=1e-12)
    # with ten modes the hub gets the beam's total inertia: J0 + J_r(10) + sum gamma^2 = J0 + I_beam
    ten = physical_platform(params.replace(n_modes=10))
    i_beam = params.rho_kg_per_m * params.length_m**3 / 3 + params.tip_mass_kg * params.length_m**2
    assert math.isclose(ten.motor.J0_kg_m2 + float(np.sum(ten.link.gamma**2)), params.J0_kg_m2 + i_beam, rel_tol=1e-10)


def test_save_calibration_writes_the_users_rig_data(tmp_path):
    from flexlink.config.model_file import load_model
    from flexlink.model.calibrate import calibrate_model

    src = tmp_path / "my_link.toml"
    paper = (Path(__file__).resolve().parents[1] / "src/flexlink/data/paper.toml").read_text()
    src.write_text(
        paper.partition("[limits]")[0]
        + "\n[limits]\nV_m_max = 12.5\nV_p_max = 80.0\n"
        + "[physical]\nJ0_kg_m2 = 0.05\ncoulomb_friction_N_m = 0.03\nstatic_friction_N_m = 0.045\n"
        + "length_m = 0.7\nvibrometer_window_rad = 0.02\n"
    )
    ident, extras = load_model(src)
    out = tmp_path / "calibrated.toml"
    save_calibration(calibrate_model(ident, extras), out)
    back = load_physical_parameters(out)
    assert (back.V_m_max, back.V_p_max) == (12.5, 80.0)
    assert (back.coulomb_friction_N_m, back.static_friction_N_m) == (0.03, 0.045)
    assert (back.length_m, back.vibrometer_window_rad) == (0.7, 0.02)
    # the file's J0 is the identified model's: hub plus the residual inertia of the modes left out
    assert math.isclose(physical_platform(back).motor.J0_kg_m2, 0.05, rel_tol=1e-12)
