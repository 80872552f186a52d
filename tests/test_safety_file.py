"""The [safety] table (controller file or --safety FILE) and the truth rig of a user's model file."""

import pytest

from flexlink.config.controller_file import load_controller_parameters, save_controller_parameters
from flexlink.config.safety_file import SafetySettings, load_safety_settings
from flexlink.control.paper import paper_controller_parameters
from flexlink.control.safety import SafetyConfig
from flexlink.model.calibrate import paper_physical_parameters
from flexlink.model.physical_file import save_physical_parameters
from flexlink.runtime.commands import load_plant


def test_safety_table_in_a_controller_file_sets_limits_and_keeps_the_rest_default(tmp_path):
    path = tmp_path / "controller.toml"
    save_controller_parameters(paper_controller_parameters(), path)
    with path.open("a") as f:
        f.write("\n[safety]\nmax_lost = 40\nlost_window_s = 0.5\nhold_timeout_s = 0.1\ntelemetry_decimation = 5\n")
    assert load_controller_parameters(path) == paper_controller_parameters()  # the controller is unchanged
    s = load_safety_settings(path)
    assert s.config == SafetyConfig(max_lost=40, lost_window_s=0.5)
    assert (s.hold_timeout_s, s.telemetry_decimation, s.session_timeout_s) == (
        0.1,
        5,
        SafetySettings().session_timeout_s,
    )


def test_a_bare_safety_file_and_a_controller_file_without_one(tmp_path):
    bare = tmp_path / "safety.toml"
    bare.write_text("theta_m_max_age_s = 0.01\nsession_timeout_s = 2.0\n")
    s = load_safety_settings(bare)
    assert s.config.theta_m_max_age_s == 0.01 and s.session_timeout_s == 2.0
    ctrl = tmp_path / "controller.toml"
    save_controller_parameters(paper_controller_parameters(), ctrl)
    assert load_safety_settings(ctrl) == SafetySettings()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[safety]\nmax_lots = 3\n", "max_lots: unknown key"),
        ("[safety]\nmax_lost = 2.5\n", "max_lost: expected an integer"),
        ("[safety]\nhold_timeout_s = -1.0\n", "hold_timeout_s must be a positive number"),
        ("[safety]\nhold_max_s = nan\n", "hold_max_s: expected a finite number"),
        ("[safety]\ntelemetry_decimation = 0\n", "telemetry_decimation must be a whole number 1..1000"),
    ],
)
def test_bad_safety_tables_name_the_file_and_the_key(tmp_path, text, message):
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as info:
        load_safety_settings(path)
    assert "s.toml" in str(info.value)


def test_truth_rig_of_a_users_physical_model_file(tmp_path):
    params = paper_physical_parameters().replace(tip_mass_kg=2 * paper_physical_parameters().tip_mass_kg)
    path = tmp_path / "my_link.toml"
    save_physical_parameters(params, path)
    plant, sensors = load_plant(str(path), truth=True)
    paper_truth, _ = load_plant("paper", truth=True)
    assert plant.link.n_modes == paper_truth.link.n_modes == 10  # beam modes beyond the identified ones
    # a heavier payload lowers the first clamped-mass mode (beam theory: omega_1 falls with the tip mass)
    assert plant.link.omega_rad_s[0] < paper_truth.link.omega_rad_s[0]
    assert sensors is not None
