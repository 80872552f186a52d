"""flexlink compare and flexlink tune from the command line (tiny budgets)."""

import json

from flexlink.cli import main
from flexlink.config.controller_file import load_controller_parameters


def test_compare_writes_table_and_json(tmp_path, capsys):
    out = tmp_path / "cmp"
    args = ["compare", "--moves", "0.2", "--payloads", "1", "--duration", "2", "--workers", "1"]
    assert main([*args, "--no-figures", "--no-progress", "--out", str(out)]) == 0
    data = json.loads((out / "compare.json").read_text())
    assert "paper two-stage" in data["controllers"] and "rigid PD" in data["controllers"]
    assert len(data["runs"]) == len(data["controllers"]) * 2  # the move on the nominal model and payload x1
    md = (out / "compare.md").read_text()
    assert "| rigid PD |" in md and "## Findings" in md
    assert "compare:" in capsys.readouterr().out


def test_compare_bad_payloads_is_one_line_naming_the_option(tmp_path, capsys):
    assert main(["compare", "--payloads", "heavy", "--out", str(tmp_path)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--payloads" in err[0]


def test_tune_writes_a_controller_that_simulate_loads(tmp_path, capsys):
    out = tmp_path / "tune"
    args = ["tune", "--robust", "none", "--generations", "1", "--popsize", "2", "--seed", "3"]
    assert main([*args, "--no-figures", "--no-progress", "--out", str(out)]) == 0
    params = load_controller_parameters(out / "controller.toml")
    assert params.switching.rule == "guarded"
    data = json.loads((out / "tune.json").read_text())
    assert data["n_simulations"] == 1 + 1 + 2 + 1
    sim_out = tmp_path / "sim"
    sim = ["simulate", "--model", "paper", "--controller", str(out / "controller.toml"), "--duration", "2"]
    assert main([*sim, "--no-figures", "--out", str(sim_out)]) == 0
    assert (sim_out / "timeseries.csv").exists()


def test_tune_bad_budget_is_one_line_naming_the_option(tmp_path, capsys):
    assert main(["tune", "--popsize", "1", "--out", str(tmp_path)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--popsize" in err[0]
