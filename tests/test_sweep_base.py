"""A sweep over a user's model file and controller file (flexlink.sweep.base)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from flexlink.config.controller_file import save_controller_parameters
from flexlink.config.model_file import ModelExtras, RigData, save_model
from flexlink.control.paper import paper_controller_parameters
from flexlink.model.identified import IdentifiedLink, paper_identified_link
from flexlink.model.plant import MotorParameters
from flexlink.model.platform import plant_from_identified
from flexlink.sweep.cases import expand_cases
from flexlink.sweep.evaluate import case_controller, case_plant, evaluate_chunk
from flexlink.sweep.spec import SpecError, load_spec


def two_mode_model(tmp_path, J0=0.15, friction=0.01):
    paper = paper_identified_link()
    ident = IdentifiedLink(paper.motor_gain, paper.motor_pole, paper.modes[:2])
    extras = ModelExtras(name="rig", physical=RigData(J0_kg_m2=J0, coulomb_friction_N_m=friction, length_m=0.8))
    save_model(tmp_path / "models" / "rig.toml", ident, extras)
    return ident


@pytest.fixture
def files(tmp_path):
    (tmp_path / "models").mkdir()
    ident = two_mode_model(tmp_path)
    params = paper_controller_parameters(MotorParameters(J0_kg_m2=0.15))
    params = replace(params, piezo=replace(params.piezo, kp=120.0))
    save_controller_parameters(params, tmp_path / "ctrl.toml")
    spec = tmp_path / "spec.toml"
    spec.write_text(
        '[sweep]\nmodel = "models/rig.toml"\ncontroller = "ctrl.toml"\n'
        "[scenario]\nduration_s = 1.0\n[grid.plant]\nfrequency_scale_2 = [1.0, 1.1]\n"
    )
    return spec, ident, params


def test_defaults_come_from_the_model_and_controller_files(files):
    spec_path, ident, params = files
    spec = load_spec(spec_path)
    cases = expand_cases(spec)
    p = cases[0].params
    assert (p["plant.J0_kg_m2"], p["plant.coulomb_friction_N_m"], p["plant.length_m"]) == (0.15, 0.01, 0.8)
    assert p["controller.kp"] == 120.0
    assert p["controller.decoupling_V_per_N_m"] == params.decoupling_V_per_N_m
    # the nominal case is the model's rig and the file's controller, exactly
    plant = case_plant(p, cases[0].base)
    motor = MotorParameters(39.26, 4.24, J0_kg_m2=0.15, coulomb_friction_N_m=0.01)
    expected = plant_from_identified(ident, motor, length_m=0.8)
    for name in ("omega_rad_s", "zeta", "gamma", "coupling_N_m", "pea_gain_per_V", "phi_tip_m"):
        np.testing.assert_array_equal(getattr(plant.link, name), getattr(expected.link, name))
    assert case_controller(p, cases[0].base).params == params
    # the stiffer mode 2 of the second case
    stiff = case_plant(cases[1].params, cases[1].base)
    np.testing.assert_allclose(stiff.link.omega_rad_s / expected.link.omega_rad_s, [1.0, 1.1], rtol=1e-15)
    rows = evaluate_chunk(cases)
    assert all(r["error"] is None for r in rows)


def test_file_contents_enter_the_spec_hash(files, tmp_path):
    spec_path, _, _ = files
    before = load_spec(spec_path).spec_hash
    assert load_spec(spec_path).spec_hash == before
    two_mode_model(tmp_path, J0=0.2)
    assert load_spec(spec_path).spec_hash != before


def test_model_errors_name_the_spec_key_and_the_file(files, tmp_path):
    spec_path, _, _ = files
    text = spec_path.read_text()
    spec_path.write_text(text + "[plant]\ndamping_scale_3 = 2.0\n")
    with pytest.raises(SpecError, match="plant.damping_scale_3: the model has 2 modes"):
        load_spec(spec_path)
    spec_path.write_text(text.replace("models/rig.toml", "models/none.toml"))
    with pytest.raises(SpecError, match=r"spec.toml: sweep.model: 'models/none.toml': .*none.toml"):
        load_spec(spec_path)
    (tmp_path / "ctrl.toml").write_text("format = 'flexlink-controller'\n")
    spec_path.write_text(text)
    with pytest.raises(SpecError, match=r"sweep.controller: 'ctrl.toml': .*ctrl.toml"):
        load_spec(spec_path)
