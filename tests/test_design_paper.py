"""`flexlink design --model paper`: the issue's acceptance numbers, checked independently."""

from __future__ import annotations

import dataclasses
import json
import math

import control as ct
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from test_design_cases import paper_report

from flexlink.config.model_file import plant_from_model, resolve_model
from flexlink.control.paper import PAPER_PIEZO
from flexlink.design.design import design_controller
from flexlink.design.report import report_dict

EQ_22_23 = {"a2": 2.06, "a1": 2801.7, "a0": 950000.0, "g": 1371.8, "b1": 12218.0, "b0": 210000.0}


@pytest.fixture(scope="module")
def data():
    d = report_dict(paper_report())
    json.dumps(d, allow_nan=False)  # design.json is strict JSON
    return d


def full_set(pairs):
    """[[re, im >= 0], ...] (one of each conjugate pair) back to every pole."""
    return np.array([z for re, im in pairs for z in ((complex(re, im), complex(re, -im)) if im > 0 else (re,))])


def assert_same_poles(pairs, reference, rtol):
    mine = full_set(pairs)
    ref = np.asarray(reference, complex)
    assert mine.size == ref.size
    cost = np.abs(mine[:, None] - ref[None, :])
    r, c = linear_sum_assignment(cost)
    rel = cost[r, c] / np.abs(ref[c])
    assert np.max(rel) < rtol, (mine[r], ref[c])


def python_control_stage1(servo, outer, ident):
    """Fig. 3 with exact decoupling, from transfer functions (eqs. 15, 17, 21, 24)."""
    motor = ct.ss(ct.tf([ident.motor_gain], [1.0, ident.motor_pole, 0.0]), inputs="V_c", outputs="theta_m")
    terms = [ct.ss(ct.tf([m.coupling_gain, 0.0, 0.0], list(m.coupling_den))) for m in ident.modes]
    link = terms[0]
    for t in terms[1:]:
        link = ct.parallel(link, t)
    link = ct.ss(link, inputs="theta_m", outputs="gamma")
    c = ct.ss(ct.tf([outer["Kc"], outer["Kc"] * outer["lambda"]], [1.0, 0.0]), inputs="gamma", outputs="corr")
    c1 = ct.ss(ct.tf([servo["a2"], servo["a1"], servo["a0"]], [1.0, servo["g"], 0.0]), inputs="e", outputs="u1")
    c2 = ct.ss(ct.tf([servo["b1"], servo["b0"]], [1.0, servo["g"]]), inputs="theta_m", outputs="u2")
    err = ct.summing_junction(["r", "-corr", "-theta_m"], "e")
    vc = ct.summing_junction(["u1", "-u2"], "V_c")
    cl = ct.interconnect([motor, link, c, c1, c2, err, vc], inputs="r", outputs="theta_m")
    p = np.linalg.eigvals(cl.A)
    # Not loop poles: the integration constant of C (origin, docs/paper-notes.md), and the second copy
    # of -g that separate realisations of C1 and C2 carry (they share the pole s = -g).
    p = p[np.abs(p) > 1e-6]
    return np.delete(p, np.argmin(np.abs(p + servo["g"])))


def python_control_stage2(piezo, ident):
    plant = None
    for m in ident.modes:
        t = ct.ss(ct.tf([m.piezo_gain, 0.0], list(m.piezo_den)))
        plant = t if plant is None else ct.parallel(plant, t)
    bank = None
    for f in piezo["filters"]:
        t = ct.ss(ct.tf(f["num"], f["den"]))
        bank = t if bank is None else ct.parallel(bank, t)
    return np.linalg.eigvals(ct.feedback(plant, piezo["kp"] * bank, sign=-1).A)


def test_design_json_has_the_issue_keys(data):
    assert set(data["servo"]) == set(EQ_22_23)
    assert set(data["outer"]) == {"Kc", "lambda"}
    assert {"filters", "kp", "stable_kp_range"} <= set(data["piezo"])
    assert all(set(f) == {"num", "den"} for f in data["piezo"]["filters"])
    for key in ("stage1_closed_loop_poles", "stage2_closed_loop_poles"):
        assert all(len(z) == 2 and z[1] >= 0 for z in data[key])


def test_servo_reproduces_eqs_22_23_within_2_percent(data):
    for key, printed in EQ_22_23.items():
        assert abs(data["servo"][key] / printed - 1.0) < 0.02, key


def test_filters_reproduce_eq_27_within_0_1_percent(data):
    # the identified modes' filters come first; the spillover shaping filters follow
    n_shaping = data["spillover"]["shaping_filters"]
    assert len(data["piezo"]["filters"]) == 4 + n_shaping
    for f, (pnum, pden) in zip(data["piezo"]["filters"][:4], PAPER_PIEZO.filters, strict=True):
        np.testing.assert_allclose([f["num"][0], *f["den"][1:]], [pnum[0], *pden[1:]], rtol=1e-3)


def test_kp_damps_at_least_as_well_as_153_without_the_spillover_constraint():
    ident, extras = resolve_model("paper")
    spec = dataclasses.replace(extras.design, spillover="off")
    rep = design_controller(ident, plant_from_model(ident, extras), spec, with_switching=False)
    pz = rep.piezo
    assert len(rep.parameters.piezo.filters) == 4
    assert pz.min_damping >= pz.paper_min_damping
    lo, hi = pz.stable_kp_range
    assert lo <= rep.parameters.piezo.kp <= hi and lo <= 153.0 <= hi


def test_robust_design_keeps_most_of_the_damping(data):
    assert data["spillover"]["status"] == "robust"
    assert data["piezo_design"]["min_damping"] >= 0.06
    lo, hi = data["piezo"]["stable_kp_range"]
    assert lo <= data["piezo"]["kp"] <= hi


def test_closed_loop_poles_agree_with_python_control(data):
    ident = paper_report().ident
    assert_same_poles(
        data["stage1_closed_loop_poles"], python_control_stage1(data["servo"], data["outer"], ident), 5e-3
    )
    assert_same_poles(data["stage2_closed_loop_poles"], python_control_stage2(data["piezo"], ident), 5e-3)


def test_outer_optimum_reported_next_to_the_paper(data):
    od = data["outer_design"]
    assert od["paper"] == {"Kc": 0.84, "lambda": 4.76, "criterion_per_s": pytest.approx(2.97, rel=0.01)}
    assert od["criterion_per_s"] > od["paper"]["criterion_per_s"]
    assert min(-re for re, _ in od["first_mode_poles"]) == pytest.approx(od["criterion_per_s"])


def test_stage2_damps_every_mode_more_than_stage1_alone(data):
    for m in data["mode_damping"]:
        assert m["stage2"] > m["open_loop"]  # after the switch stage 1 leaves the braked link ringing
        if m["mode"] > 1:
            assert m["stage2"] > m["stage1"]  # stage 1 does not damp modes 2..n (docs/paper-notes.md)


def test_margins_and_sampled_loops(data):
    for name, m in data["margins"].items():
        lo, hi = m["gain_range"]
        assert lo < 1.0 and (hi is None or hi > 1.0), name
        assert m["phase_margin_deg"] > 0 and m["stability_margin"] > 0, name
    # stage 2: the gain margin is the stable range over K_p
    hi = data["margins"]["stage 2 (at V_p)"]["gain_range"][1]
    assert hi * data["piezo"]["kp"] == pytest.approx(data["piezo"]["stable_kp_range_continuous"][1], rel=1e-4)
    # the sampled loop (what runs, where K_p is chosen) tolerates a little less gain
    assert 0.9 * hi * data["piezo"]["kp"] < data["piezo"]["stable_kp_range"][1] < hi * data["piezo"]["kp"]
    for loop in data["sampled_loops"].values():
        assert loop["spectral_radius"] < 1.0
    assert data["sampled_loops"]["stage 1"]["fast_pole_damping"] > 0.5


def test_switching_choice_and_check_run(data):
    sw = data["switching"]
    rep = paper_report()
    assert sw["predicted_switch_s"] == pytest.approx(sw["check_run"]["switch_time_s"])
    assert sw["predicted_switch_s"] >= sw["ready_time_s"]
    run = rep.switching.check_run
    k = round(sw["predicted_switch_s"] / run.sample_time_s)
    assert abs(run.reference[k] - run.theta_m[k]) <= sw["position_tol_rad"]
    assert math.isfinite(sw["check_run"]["settling_time_s"])
    assert abs(sw["check_run"]["final_error_rad"]) <= sw["position_tol_rad"]
    # the paper's eq. (20) alone fires during the transient (docs/paper-notes.md switching hazard)
    assert sw["paper_eq20_fires_s"] < sw["ready_time_s"]
