"""`flexlink design` and `flexlink simulate` command functions (files in, files out)."""

from __future__ import annotations

import argparse
import csv
import json

import numpy as np
import pytest
from test_design_cases import beam_link

from flexlink.config.controller_file import load_controller_parameters
from flexlink.config.model_file import ModelExtras, load_model, plant_from_model, resolve_model, save_model
from flexlink.control.controller import TwoStageController
from flexlink.design.commands import (
    add_design_arguments,
    add_simulate_arguments,
    run_design,
    run_simulate,
)
from flexlink.design.spec import DesignError, DesignSpec
from flexlink.sim.simulator import simulate


def design_args(*argv):
    p = argparse.ArgumentParser()
    add_design_arguments(p)
    return p.parse_args(list(argv))


def simulate_args(*argv):
    p = argparse.ArgumentParser()
    add_simulate_arguments(p)
    return p.parse_args(list(argv))


def read_csv(path):
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    """`flexlink design` of a two-mode model file, figures included."""
    root = tmp_path_factory.mktemp("cli")
    model = root / "two_modes.toml"
    save_model(model, beam_link(n_modes=2), ModelExtras(name="two_modes", design=DesignSpec(servo_settling_time_s=0.6)))
    out = root / "design"
    assert run_design(design_args("--model", str(model), "--out", str(out))) == 0
    return root, model, out


def test_design_writes_controller_json_report_and_figures(designed):
    _, _, out = designed
    data = json.loads((out / "design.json").read_text())
    assert data["model"] == "two_modes"
    assert data["servo_design"]["settling_time_s"] == pytest.approx(0.6)
    assert len(data["piezo"]["filters"]) == 2 + data["spillover"]["shaping_filters"]
    assert load_controller_parameters(out / "controller.toml").piezo.kp == data["piezo"]["kp"]
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == sorted(
        [
            "margins.png",
            "outer_criterion.png",
            "pole_maps.png",
            "spillover_root_locus.png",
            "stage1_root_locus.png",
            "stage2_kp.png",
            "stage2_root_locus.png",
            "step_response.png",
        ]
    )
    assert all((out / p).stat().st_size > 10_000 for p in pngs)
    md = (out / "design.md").read_text()
    assert all(f"]({p})" in md for p in pngs)


def test_design_then_simulate_equals_designing_in_memory(designed):
    root, model, out = designed
    common = ("--model", str(model), "--setpoints", "0:0.5,3:0.2", "--duration", "4")
    args_a = simulate_args(*common, "--controller", str(out / "controller.toml"), "--out", str(root / "a"))
    assert run_simulate(args_a) == 0
    assert (root / "a" / "simulation.png").stat().st_size > 10_000
    names, values = read_csv(root / "a" / "timeseries.csv")
    # the same run from the API, with the loaded controller
    ident, extras = load_model(model)
    params = load_controller_parameters(out / "controller.toml")
    ref = simulate(plant_from_model(ident, extras), TwoStageController(params), [(0.0, 0.5), (3.0, 0.2)], 4.0)
    ref = ref.as_columns()
    assert names == list(ref)
    for i, name in enumerate(names):
        np.testing.assert_array_equal(values[:, i], ref[name])
    metrics = json.loads((root / "a" / "metrics.json").read_text())
    assert metrics["switch_time_s"] == pytest.approx(ref["t_s"][np.argmax(ref["stage"] == 2)])
    # designing in memory (no --controller) gives the very same time series
    run_simulate(simulate_args(*common, "--no-figures", "--out", str(root / "b")))
    assert (root / "a" / "timeseries.csv").read_text() == (root / "b" / "timeseries.csv").read_text()


def test_user_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[motor]\ngain = 1.0\n")
    with pytest.raises(ValueError, match=r"bad.toml: \[motor\] .pole: missing"):
        run_design(design_args("--model", str(bad), "--out", str(tmp_path)))
    with pytest.raises(DesignError, match="sample time too long"):
        run_design(design_args("--model", "paper", "--out", str(tmp_path), "--sample-time", "0.002"))
    with pytest.raises(ValueError, match="--outer-kc .* and outer_lambda"):
        run_design(design_args("--model", "paper", "--out", str(tmp_path), "--outer-kc", "0.84"))


def test_command_line_speed_option_replaces_the_files():
    from flexlink.design.commands import _spec_from_args

    _, extras = resolve_model("paper")
    spec = _spec_from_args(extras, design_args("--model", "paper", "--initial-voltage", "2.0"))
    assert spec.servo_dominant_pole_rad_s is None and spec.initial_voltage_V == 2.0
    assert spec.servo_fast_pole_rad_s == extras.design.servo_fast_pole_rad_s
