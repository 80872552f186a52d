"""Round trip on the truth rig: experiment -> identify -> design -> run, against the true model's design.

Shortened for CI (16 s experiments instead of the default 60 s); the truth rig runs
in-process with every sensor effect and its one-sample command delay.
"""

import numpy as np

from flexlink.cli import main
from flexlink.config.controller_file import load_controller_parameters
from flexlink.config.model_file import load_model, resolve_model
from flexlink.control.controller import TwoStageController
from flexlink.control.supervisor import Stage
from flexlink.design.commands import design_from_model
from flexlink.identify.rigs import truth_sim_rig
from flexlink.model.truth import truth_rig
from flexlink.runtime.adapters import SafetyController
from flexlink.runtime.loop import run_loop
from flexlink.runtime.timing import VirtualClock
from flexlink.sim.metrics import run_metrics


def test_experiment_identify_design_run_on_the_truth_rig(tmp_path, capsys):
    m, p, model = tmp_path / "motor.arrow", tmp_path / "piezo.arrow", tmp_path / "model.toml"
    for kind, log in (("motor", m), ("piezo", p)):
        argv = ["experiment", "--rig", "truth", "--kind", kind, "--duration", "16", "--period", "8", "--out", str(log)]
        assert main(argv) == 0
    assert main(["identify", "--motor", str(m), "--piezo", str(p), "--modes", "4", "--out", str(model)]) == 0
    assert main(["design", "--model", str(model), "--out", str(tmp_path / "design"), "--no-figures"]) == 0
    capsys.readouterr()

    ident, _ = load_model(model)
    paper, paper_extras = resolve_model("paper")  # the truth rig is calibrated to this model
    assert abs(ident.motor_gain / paper.motor_gain - 1) < 0.02
    assert np.allclose(ident.omega_rad_s, paper.omega_rad_s, rtol=0.01)

    designed = load_controller_parameters(tmp_path / "design" / "controller.toml")
    report = run_loop(truth_sim_rig(), SafetyController(TwoStageController(designed)), 0.5, 8.0, VirtualClock())
    assert report.fault == 0
    assert Stage.STAGE2 in report.stages
    assert abs(report.final_theta_m_rad - 0.5) < 2e-3

    reference = design_from_model(paper, paper_extras).parameters
    rig = truth_rig()
    ours = run_metrics(rig.simulate(TwoStageController(designed), 0.5, 8.0))
    true = run_metrics(rig.simulate(TwoStageController(reference), 0.5, 8.0))
    assert abs(ours.switch_time_s / true.switch_time_s - 1) < 0.10
    assert abs(ours.residual_v_tip_m_s / true.residual_v_tip_m_s - 1) < 0.10
