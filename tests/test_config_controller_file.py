"""controller.toml: bit-exact round trip, the reference discrete sections, clear errors."""

from __future__ import annotations

import tomllib
from dataclasses import replace

import numpy as np
import pytest
from test_design_cases import paper_report

from flexlink.config.controller_file import (
    controller_text,
    discrete_blocks,
    load_controller_parameters,
    save_controller_parameters,
)
from flexlink.control.blocks import SecondOrderSection
from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.control.parameters import PiezoParameters, ServoParameters, SwitchingParameters
from flexlink.model.platform import paper_platform
from flexlink.sim.simulator import simulate


def awkward_parameters():
    """Coefficients whose decimal forms are long, to catch any rounding on the way."""
    p = paper_controller_parameters()
    return replace(
        p,
        servo=ServoParameters(a2=2.06 + 1e-15, a1=1.0 / 3.0, a0=950000.0 / 7.0, g=1371.8, b1=12218.0, b0=2.0**-30),
        piezo=PiezoParameters(filters=((((0.1 + 0.2), 0.0), (1.0, 4.659, 37.99)),), kp=153.0 + 2.0**-40),
        switching=SwitchingParameters(N=17, mu=0.011, rule="paper", hold_s=0.0),
        sample_time_s=1e-3 / 3.0,
        method="zoh",
    )


@pytest.mark.parametrize("make", [paper_controller_parameters, awkward_parameters, lambda: paper_report().parameters])
def test_round_trip_is_bit_exact(tmp_path, make):
    params = make()
    path = tmp_path / "controller.toml"
    save_controller_parameters(params, path)
    back = load_controller_parameters(path)
    assert back == params
    assert controller_text(back) == path.read_text()


def test_discrete_sections_are_the_blocks_the_controller_runs(tmp_path):
    params = paper_report().parameters
    path = tmp_path / "controller.toml"
    save_controller_parameters(params, path)
    data = tomllib.loads(path.read_text())
    ctrl = TwoStageController(params)
    for name, block in (("outer", ctrl.stage1.outer), ("c1", ctrl.stage1.c1), ("c2", ctrl.stage1.c2)):
        assert SecondOrderSection(**data["discrete"][name]) == block
    assert tuple(SecondOrderSection(**f) for f in data["discrete"]["filter"]) == ctrl.stage2.filters
    # and they are the Tustin map of C1: s = (2/T)(z - 1)/(z + 1), multiplied through by (z + 1)^2
    s = params.servo
    k = 2.0 / params.sample_time_s
    zm, zp = np.array([1.0, -1.0]), np.array([1.0, 1.0])
    num = s.a2 * k * k * np.polymul(zm, zm) + s.a1 * k * np.polymul(zm, zp) + s.a0 * np.polymul(zp, zp)
    den = k * k * np.polymul(zm, zm) + s.g * k * np.polymul(zm, zp)
    c1 = discrete_blocks(params)["c1"]
    np.testing.assert_allclose(c1.num, num / den[0], rtol=1e-9)
    np.testing.assert_allclose(c1.den, den / den[0], rtol=1e-9, atol=1e-12)


def test_loaded_controller_simulates_identically(tmp_path):
    params = paper_report().parameters
    path = tmp_path / "controller.toml"
    save_controller_parameters(params, path)
    plant = paper_platform()
    a = simulate(plant, TwoStageController(params), [(0.0, 0.5)], 2.5)
    b = simulate(plant, TwoStageController(load_controller_parameters(path)), [(0.0, 0.5)], 2.5)
    for name, col in a.as_columns().items():
        np.testing.assert_array_equal(col, b.as_columns()[name])


def edited(tmp_path, old, new):
    text = controller_text(paper_controller_parameters())
    assert old in text
    path = tmp_path / "controller.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("a2 = 2.06\n", "", "controller.toml: [servo] .a2: missing"),
        (
            "Kc = 0.84",
            "Kc = -0.84",
            "controller.toml: [outer]: invalid outer loop: outer.Kc must be a positive finite number",
        ),
        ("version = 1", "version = 2", "controller.toml: version: this flexlink reads version 1, got 2"),
        ("kp = 153.0", "kp = 153.0\ngain = 1.0", "controller.toml: [piezo] .gain: unknown key"),
        ('method = "tustin"', 'method = "euler"', "controller.toml: file: invalid controller: controller.method"),
        ("N = 10", "N = 10.5", "controller.toml: [switching] .N: expected an integer"),
        ("den = [1.0, 4.659, 37.99]", "den = [1.0, 4.659]", "[[piezo.filter]] 1 .den: expected 3 numbers"),
        ("[discrete.c1]\nb0 = 2.19", "[discrete.c1]\nb0 = 3.19", "controller.toml: [discrete.c1] .b0: 3.19"),
    ],
)
def test_malformed_files_name_file_key_and_problem(tmp_path, old, new, message):
    with pytest.raises(ValueError) as info:
        load_controller_parameters(edited(tmp_path, old, new))
    assert message in str(info.value)


def test_discrete_section_is_optional(tmp_path):
    text = controller_text(paper_controller_parameters())
    path = tmp_path / "controller.toml"
    path.write_text(text[: text.index("# For reference")])
    assert load_controller_parameters(path) == paper_controller_parameters()
