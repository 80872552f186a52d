"""Tests of the robustness study on a tiny grid (flexlink.analysis.robustness and its command)."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import control as ct
import numpy as np
import pytest

from flexlink.analysis import loops, robustness
from flexlink.analysis.robustness import RobustnessGrid, run_study
from flexlink.analysis.robustness_commands import add_arguments, run
from flexlink.analysis.robustness_report import markdown_report, poles_figure, settling_figure, verdicts
from flexlink.analysis.simultaneous import simultaneous_closed_loop
from flexlink.control.paper import paper_controller_parameters
from flexlink.model.calibrate import paper_physical_parameters
from flexlink.model.physical import physical_platform
from flexlink.model.truth import TruthRig

MU0 = 0.0197548  # nominal payload ratio of the calibrated paper link (eq. 24 ratios)
TINY = RobustnessGrid((MU0, 1.0), (4, 5), duration_s=5.0)
REQUIRED = (
    "tip_mass_ratio",
    "n_modes",
    "stage1_stable",
    "stage2_stable",
    "stage1_min_damping",
    "stage2_min_damping",
    "switch_time_s",
    "settling_time_s",
    "residual_v_tip_m_s",
    "peak_V_m",
    "peak_V_p",
)


@pytest.fixture(scope="module")
def study():
    calls = []
    s = run_study(TINY, workers=2, progress=lambda done, total: calls.append((done, total)))
    assert calls[-1] == (5, 5) and len(calls) == 5
    return s


def independent_stage2(mu: float, n: int) -> np.ndarray:
    """Braked PEA -> tip-speed loop from the modal data alone (eq. 26 form), V_p = -kp sum F_i v_tip."""
    link = physical_platform(paper_physical_parameters().with_tip_mass_ratio(mu).replace(n_modes=n)).link
    w, z, res = link.omega_rad_s, link.zeta, link.phi_tip_m * link.pea_gain_per_V
    a = np.zeros((2 * n, 2 * n))
    for i in range(n):
        a[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[0, 1], [-(w[i] ** 2), -2 * z[i] * w[i]]]
    b = np.tile([0.0, 1.0], n)[:, None]
    c = np.zeros((1, 2 * n))
    c[0, 1::2] = res
    plant = ct.ss(a, b, c, 0)
    piezo = paper_controller_parameters().piezo
    filt = sum((ct.tf(list(num), list(den)) for num, den in piezo.filters), ct.tf(0, 1))
    return np.linalg.eigvals(ct.feedback(plant, ct.ss(piezo.kp * filt)).A)


def test_cases_have_the_required_fields(study):
    assert [(c["tip_mass_ratio"], c["n_modes"]) for c in study.cases] == TINY.cases
    for c in study.cases:
        assert set(REQUIRED) <= set(c)
    text = json.dumps(study.as_dict())
    assert "NaN" not in text


def test_stage2_verdicts_match_an_independent_loop(study):
    for c in study.cases:
        p = independent_stage2(c["tip_mass_ratio"], c["n_modes"])
        assert c["stage2_stable"] == bool(np.max(p.real) < 0)
        osc = p[np.abs(p.imag) > 1e-6]
        assert c["stage2_min_damping"] == pytest.approx(np.min(-osc.real / np.abs(osc)), abs=1e-6)
    # the 5th beam mode is what the filters of eq. (27) destabilise at the nominal payload
    five = study.case(MU0, 5)
    assert not five["stage2_stable"] and 300 < five["stage2_worst_pole_rad_s"] < 450
    # the sampled 1 ms loop with the truth rig's 1-sample delay agrees at the nominal payload
    assert not five["stage2_sampled_stable"] and study.case(MU0, 4)["stage2_sampled_stable"]


def test_stage1_is_stable_for_every_case(study):
    # passivity: k_i > 0 for every payload, independently checked by the eigenvalues of the loop
    for c in study.cases:
        plant = physical_platform(
            paper_physical_parameters().with_tip_mass_ratio(c["tip_mass_ratio"]).replace(n_modes=c["n_modes"])
        )
        p = np.linalg.eigvals(loops.stage1_closed_loop_plant(plant, paper_controller_parameters()).A)
        assert c["stage1_stable"] == bool(np.max(p[np.abs(p) > 1e-7].real) < 0)


def test_simultaneous_loop_without_pea_gain_is_stage1_plus_filters():
    params = paper_controller_parameters()
    plant = physical_platform(paper_physical_parameters())
    zero = replace(params, piezo=replace(params.piezo, kp=0.0))
    both = np.sort_complex(loops.hidden_origin_mode_removed(loops.poles(simultaneous_closed_loop(plant, zero))))
    s1 = loops.hidden_origin_mode_removed(loops.poles(loops.stage1_closed_loop_plant(plant, params)))
    filt = np.concatenate([np.roots(den) for _, den in params.piezo.filters])
    ref = np.sort_complex(np.concatenate((s1, filt)))
    np.testing.assert_allclose(both, ref, rtol=1e-6, atol=1e-6)


def test_report_and_figures(study):
    rows = verdicts(study)
    claims = [r[0] for r in rows]
    assert any("Stage 1" in c for c in claims) and any("spillover" in c for c in claims)
    assert any("at once" in c for c in claims)
    md = markdown_report(study, 1.0)
    assert "| claim | verdict | evidence |" in md
    case_rows = [line for line in md.splitlines() if line.startswith(("| 0.01975 |", "| 1 |"))]
    assert len(case_rows) == len(study.cases)
    for fig in (poles_figure(study), settling_figure(study)):
        assert len(fig.axes) >= 4


def test_command_writes_outputs(tmp_path, monkeypatch):
    monkeypatch.setattr(
        robustness,
        "quick_grid",
        lambda physical=None, controller=None: RobustnessGrid(
            (MU0,), (4,), duration_s=4.0, truth=TruthRig(physical=physical), controller=controller
        ),
    )
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["--out", str(tmp_path / "out"), "--quick", "--workers", "1", "--no-progress"])
    assert run(args) == 0
    data = json.loads((tmp_path / "out" / "robustness.json").read_text())
    assert set(REQUIRED) <= set(data["cases"][0])
    assert data["controller"] == "paper" and data["controller_kp"] == 153.0
    # side by side: the paper's K_p = 153 loses stage 2 from 6 modes on; the robust design keeps it
    rows = {(r["controller"], r["n_modes"]): r for r in data["side_by_side"]}
    g6 = loops.stage2_plant_rig(physical_platform(paper_physical_parameters().replace(n_modes=6)))
    paper_cl = ct.feedback(g6, ct.ss(loops.filter_bank(paper_controller_parameters().piezo)), sign=-1)
    assert np.max(np.linalg.eigvals(np.asarray(paper_cl.A)).real) > 0
    assert not rows[("paper (eqs. 22-27)", 6)]["stage2_stable"]
    for n in (6, 8, 12):
        r = rows[("flexlink robust design", n)]
        assert r["stage1_stable"] and r["stage2_stable"] and r["stage2_sampled_stable"]
        assert r["stage2_identified_min_damping"] >= 0.06
    assert "side by side" in (tmp_path / "out" / "robustness.md").read_text()
    for name in ("robustness.md", "robustness_poles.png", "robustness_settling.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    with pytest.raises(ValueError, match="workers"):
        run(parser.parse_args(["--out", str(tmp_path / "x"), "--workers", "0"]))


def test_bad_grid():
    with pytest.raises(ValueError, match="tip_mass_ratios"):
        RobustnessGrid((-1.0,), (4,))
    with pytest.raises(ValueError, match="n_modes"):
        RobustnessGrid((0.0,), (0,))
    with pytest.raises(ValueError, match="workers"):
        run_study(TINY, workers=0)
