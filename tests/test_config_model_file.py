"""Model files (TOML): the shipped paper platform, exact round trips, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from flexlink.config.model_file import (
    Limits,
    ModelExtras,
    RigData,
    builtin_model_path,
    load_model,
    model_text,
    plant_from_model,
    resolve_model,
    save_model,
)
from flexlink.design.spec import DesignSpec
from flexlink.model.identified import IdentifiedLink, IdentifiedMode, paper_identified_link
from flexlink.model.platform import paper_platform

GOOD = """
[motor]
gain = 39.26
pole = 4.24

[[mode]]
coupling_gain = 5.0
coupling_den = [1.0, 0.075, 43.42]
piezo_gain = -0.01475
piezo_den = [1.0, 0.07512, 43.42]

[[mode]]
coupling_gain = 3.5
coupling_den = [1.0, 0.131, 1720.2]
piezo_gain = 0.07578
piezo_den = [1.0, 0.1309, 1725.0]
"""


def write(tmp_path, text, name="paper.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_shipped_paper_model_is_eqs_21_24_26():
    ident, extras = resolve_model("paper")
    assert ident == paper_identified_link()
    assert extras.name == "paper"
    assert extras.limits == Limits(V_m_max=10.0, V_p_max=100.0)
    assert extras.design.sample_time_s == 1e-3


def test_paper_plant_from_model_equals_paper_platform():
    ident, extras = load_model(builtin_model_path("paper"))
    mine, ref = plant_from_model(ident, extras), paper_platform()
    for locked in (False, True):
        for a, b in zip(mine.matrices(locked), ref.matrices(locked), strict=True):
            np.testing.assert_array_equal(a, b)
    assert mine.motor == ref.motor
    assert mine.V_p_max == ref.V_p_max and mine.vibrometer_window_rad == ref.vibrometer_window_rad


def test_minimal_file_and_defaults(tmp_path):
    ident, extras = load_model(write(tmp_path, GOOD, "two.toml"))
    assert ident.n_modes == 2 and ident.modes[1].piezo_gain == 0.07578
    assert extras == ModelExtras(name="two")


def test_round_trip_is_bit_exact(tmp_path):
    awkward = [0.1 + 0.2, 1.0 / 3.0, 2.0**-40, 1e22 / 7.0]
    modes = (
        IdentifiedMode(awkward[0], (1.0, awkward[2], 43.0 + awkward[1]), -awkward[3] * 1e-23, (1.0, 0.07, 43.1)),
        IdentifiedMode(5.5, (1.0, 0.13, 1720.2), 0.07578, (1.0, 0.1309, 1725.0)),
    )
    ident = IdentifiedLink(39.26 + 1e-13, 4.24, modes)
    extras = ModelExtras(
        name='odd "name"',
        limits=Limits(V_m_max=12.5, V_p_max=150.0),
        physical=RigData(
            J0_kg_m2=0.05, coulomb_friction_N_m=0.0, static_friction_N_m=0.01, tip_participation=(1.1, -0.1)
        ),
        design=DesignSpec(sample_time_s=5e-4, servo_settling_time_s=0.7, kp_objective="decay"),
    )
    path = tmp_path / "m.toml"
    save_model(path, ident, extras)
    back_ident, back_extras = load_model(path)
    assert back_ident == ident
    assert back_extras == extras
    assert model_text(back_ident, back_extras) == path.read_text()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            ("piezo_den = [1.0, 0.1309, 1725.0]", "piezo_den = [1.0, 0.1309]"),
            "paper.toml: [[mode]] 2 .piezo_den: expected 3 numbers [1, 2 z w, w^2], got 2",
        ),
        (("gain = 39.26\n", ""), "paper.toml: [motor] .gain: missing"),
        (("pole = 4.24", "pole = -4.24"), "paper.toml: [motor] .pole: expected a positive number, got -4.24"),
        (("coupling_gain = 3.5", "coupling_gian = 3.5"), "paper.toml: [[mode]] 2 .coupling_gian: unknown key"),
        (("coupling_gain = 3.5", 'coupling_gain = "3.5"'), "paper.toml: [[mode]] 2 .coupling_gain: expected a number"),
        (("coupling_gain = 3.5", "coupling_gain = -3.5"), "paper.toml: [[mode]] 2 .coupling_gain: must be positive"),
        (("piezo_gain = 0.07578", "piezo_gain = 0.0"), "paper.toml: [[mode]] 2 .piezo_gain: must be non-zero"),
        (("[1.0, 0.1309, 1725.0]", "[1.0, 0.1309, 40.0]"), "paper.toml: [[mode]] tables must be ordered"),
        (("[1.0, 0.131, 1720.2]", "[1.0, true, 1720.2]"), ".coupling_den: expected 3 numbers [1, 2 z w, w^2], entry 1"),
        (("[motor]", "[motor\n"), "paper.toml: not valid TOML"),
        (("[motor]", "[limits]\nV_m_max = 0.0\n[motor]"), "paper.toml: [limits] .V_m_max: expected a positive number"),
        (("[motor]", "[design]\nkp_objective = 'fast'\n[motor]"), "paper.toml: [design] .kp_objective: must be one of"),
        (("[motor]", "[physical]\ntip_participation = [1.0]\n[motor]"), "[physical] .tip_participation: expected 2"),
        (("[motor]", "colour = 'red'\n[motor]"), "paper.toml: colour: unknown key"),
    ],
)
def test_malformed_files_name_file_key_and_problem(tmp_path, edit, message):
    old, new = edit
    assert old in GOOD or old == "[motor]"
    with pytest.raises(ValueError) as info:
        load_model(write(tmp_path, GOOD.replace(old, new, 1)))
    assert message in str(info.value)


def test_empty_mode_table_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match=r"empty.toml: \[\[mode\]\] 1 .coupling_gain: missing"):
        load_model(write(tmp_path, "[motor]\ngain = 1.0\npole = 2.0\n[[mode]]\n", "empty.toml"))
    with pytest.raises(ValueError, match="missing.toml: no such file"):
        load_model(tmp_path / "missing.toml")


def test_no_modes(tmp_path):
    with pytest.raises(ValueError, match=r"none.toml: mode: missing"):
        load_model(write(tmp_path, "[motor]\ngain = 1.0\npole = 2.0\n", "none.toml"))


def test_physical_parameter_files_are_models_too(tmp_path):
    """A physical-parameter file (flexlink.model.physical_file) gives the TFs of its rig model."""
    from flexlink.design.design import design_controller
    from flexlink.model.physical import PhysicalParameters, physical_modes
    from flexlink.model.physical_file import save_physical_parameters

    params = PhysicalParameters(
        rho_kg_per_m=0.216,
        EI_N_m2=1.876,
        length_m=1.2,
        tip_mass_kg=0.04,
        J0_kg_m2=0.05,
        nu_N_m_s_per_rad=0.21,
        nKm_N_m_per_V=2.0,
        coulomb_friction_N_m=0.02,
        pea_x2_m=0.07,
        pea_moment_N_m_per_V=0.004,
        n_modes=3,
        zeta=(0.006, 0.002),
    )
    path = tmp_path / "strip.toml"
    save_physical_parameters(params, path)
    ident, extras = resolve_model(path)
    pm = physical_modes(params)
    np.testing.assert_allclose([m.coupling_gain for m in ident.modes], pm.coupling_residue, rtol=1e-12)
    np.testing.assert_allclose([m.piezo_gain for m in ident.modes], pm.piezo_residue, rtol=1e-12)
    np.testing.assert_allclose(ident.omega_rad_s, pm.modes.omega_rad_s, rtol=1e-12)
    # the motor accelerates the hub plus the residual inertia of the modes left out: with the three modes'
    # sum gamma_i^2 the hub carries J0 + I_beam in total, I_beam = rho L^3 / 3 + m L^2
    J = 0.05 + params.rho_kg_per_m * 1.2**3 / 3 + 0.04 * 1.2**2 - float(np.sum(pm.modes.gamma**2))
    assert ident.motor_gain == pytest.approx(2.0 / J) and ident.motor_pole == pytest.approx(0.21 / J)
    plant = plant_from_model(ident, extras)
    assert plant is extras.rig and plant.motor.static_friction_N_m is None
    rep = design_controller(ident, plant, name=extras.name, with_switching=False)
    assert np.max(rep.stage1_poles.real) < 0 and np.max(rep.stage2_poles.real) < 0
