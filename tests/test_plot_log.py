"""`flexlink plot LOG [--against-simulation]` on a log of a short SimRig run."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from flexlink.cli import main
from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.model.platform import paper_platform
from flexlink.plot.commands import add_arguments, read_log_columns, setpoints_from_reference, simulate_log
from flexlink.runtime.adapters import SafetyController
from flexlink.runtime.log import ExperimentLog
from flexlink.runtime.loop import LOG_COLUMNS, run_loop
from flexlink.runtime.sim_rig import SimRig
from flexlink.runtime.timing import VirtualClock

SETPOINTS = [(0.0, 0.3), (1.2, 0.1)]


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("plot") / "run.arrow"
    rig = SimRig(paper_platform(), 1e-3)
    controller = SafetyController(TwoStageController(paper_controller_parameters()))
    meta = {"flexlink.rig": "sim (test)", "flexlink.sample_time_s": "0.001"}
    run_loop(rig, controller, SETPOINTS, 2.0, VirtualClock(), log=ExperimentLog(path, LOG_COLUMNS, metadata=meta))
    return path


def test_setpoints_are_read_back_from_the_reference():
    t = np.arange(10) * 0.5 + 3.0
    ref = np.array([0.2] * 4 + [-0.1] * 3 + [0.4] * 3)
    assert setpoints_from_reference(t, ref) == [(0.0, 0.2), (2.0, -0.1), (3.5, 0.4)]


def test_simulation_of_the_log_reproduces_the_sim_rig_run(log_path):
    cols, meta = read_log_columns(log_path)
    got = np.array(setpoints_from_reference(cols["t_s"], cols["reference_rad"]))
    np.testing.assert_allclose(got, np.array(SETPOINTS), atol=1e-9)
    result, _ = simulate_log(cols, meta, None, "paper")
    # SimRig runs the same plant model: the simulated response is the logged one, sample by sample
    assert result.t.size == cols["t_s"].size
    np.testing.assert_allclose(result.t, cols["t_s"], atol=1e-9)
    np.testing.assert_allclose(result.theta_m, cols["theta_m_rad"], atol=1e-9)
    np.testing.assert_allclose(result.V_p, cols["V_p"], atol=1e-9)
    np.testing.assert_array_equal(result.stage, cols["stage"])


def test_plot_command_writes_the_figure(log_path, tmp_path, capsys):
    out = tmp_path / "figs" / "run.png"
    assert main(["plot", str(log_path), "--against-simulation", "--out", str(out)]) == 0
    assert out.stat().st_size > 20_000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = capsys.readouterr().out
    assert "the paper's controller" in text and "2000 samples" in text


def _run(argv):
    p = argparse.ArgumentParser()
    add_arguments(p)
    from flexlink.plot.commands import run

    return run(p.parse_args(argv))


def test_plot_errors_are_one_line(log_path, tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        _run([str(tmp_path / "missing.arrow")])
    junk = tmp_path / "junk.arrow"
    junk.write_bytes(b"this is not arrow")
    with pytest.raises(ValueError, match="not an experiment log"):
        _run([str(junk)])
    with pytest.raises(ValueError, match="is a directory"):
        _run([str(log_path), "--out", str(tmp_path)])
    with pytest.raises(ValueError, match="ending in .png"):
        _run([str(log_path), "--out", str(tmp_path / "x.pdf")])
