"""The outer-loop optimum keeps the tip overshoot and peak motor voltage of the paper's pair (python-control step)."""

from __future__ import annotations

import dataclasses

import control as ct
import numpy as np
from test_design_cases import paper_report

from flexlink.analysis.loops import stage1_closed_loop_plant
from flexlink.control.parameters import OuterLoopParameters
from flexlink.design.design import design_controller
from flexlink.design.report import report_dict


def move(rep, kc: float, lam: float) -> tuple[float, float]:
    """Tip overshoot [rad] and peak |V_m| [V] of the linear step move, by ``control.step_response``."""
    params = dataclasses.replace(rep.parameters, outer=OuterLoopParameters(Kc=kc, lam=lam))
    sys = stage1_closed_loop_plant(rep.plant, params)
    step = rep.spec.step_rad
    t = np.linspace(0.0, 60.0 / rep.servo.dominant_pole_rad_s, 3000)
    y = ct.step_response(sys, t).outputs
    theta_t, v_m = step * np.squeeze(y[2]), step * np.squeeze(y[4])
    return float(np.max(theta_t) - step), float(np.max(np.abs(v_m)))


def test_optimised_outer_loop_overshoots_no_more_than_the_papers_pair():
    rep = paper_report()
    data = report_dict(rep)
    od = data["outer_design"]
    kc, lam = data["outer"]["Kc"], data["outer"]["lambda"]
    over, peak = move(rep, kc, lam)
    over_paper, peak_paper = move(rep, 0.84, 4.76)
    step = rep.spec.step_rad
    assert over <= 1.02 * (over_paper + 1e-3 * step)  # the constraint samples the move at 3.3 ms
    assert peak <= 1.01 * peak_paper
    np.testing.assert_allclose(od["move_constraint"]["tip_overshoot_rad"], over, atol=2e-5)
    # the criterion is still at least as good as the paper's
    assert od["criterion_per_s"] >= od["paper"]["criterion_per_s"]


def test_without_the_constraint_the_optimum_overshoots():
    rep = paper_report()
    spec = dataclasses.replace(rep.spec, outer_constraint="off", spillover="off")
    free = design_controller(rep.ident, rep.plant, spec, with_switching=False)
    over, _ = move(rep, free.outer.parameters.Kc, free.outer.parameters.lam)
    assert over > 0.05  # about 0.1 rad on the paper's link
    assert free.outer.criterion_per_s >= paper_report().outer.criterion_per_s
