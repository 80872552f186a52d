"""Designs for links other than the paper's: stiffer, heavier payload, six modes (beam physics)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_design_cases import LINKS, beam_link, link_report

from flexlink.analysis.loops import poles, stage1_closed_loop_plant, stage2_closed_loop, stage2_plant_rig
from flexlink.design.design import design_controller
from flexlink.design.spec import DesignError, DesignSpec


def test_the_links_differ_as_intended():
    base = beam_link()
    stiff, heavy, six = (LINKS[n]() for n in ("stiffer", "heavier_payload", "six_modes"))
    np.testing.assert_allclose(stiff.omega_rad_s, 2.0 * base.omega_rad_s, rtol=1e-9)  # EI x 4
    assert heavy.omega_rad_s[0] < 0.7 * base.omega_rad_s[0]  # payload lowers the first mode most
    assert six.n_modes == 6
    # eqs. (24), (26) of the paper-like beam have the paper's scale
    assert base.modes[0].coupling_gain == pytest.approx(5.0, rel=0.05)
    assert abs(base.modes[0].piezo_gain) == pytest.approx(0.015, rel=0.05)


@pytest.mark.parametrize("name", list(LINKS))
def test_designed_loops_are_stable_with_margins(name):
    rep = link_report(name)
    # continuous loops on the identified model and on the rig model (python-control, loops module)
    assert np.max(rep.stage1_poles.real) < 0 and np.max(rep.stage2_poles.real) < 0
    rig1 = poles(stage1_closed_loop_plant(rep.plant, rep.parameters))
    assert np.max(rig1[np.abs(rig1) > 1e-6].real) < 0
    rig2 = poles(stage2_closed_loop(stage2_plant_rig(rep.plant), rep.parameters.piezo))
    assert np.max(rig2.real) < 0
    for m in rep.margins:
        lo, hi = m.gain_range
        assert lo < 1.0 < hi, m.name
        assert m.phase_margin_deg > 0 and m.stability_margin > 0, m.name
    assert all(loop.stable for loop in rep.sampled)
    assert rep.outer.parameters.Kc > 0 and rep.outer.parameters.lam > 0


@pytest.mark.parametrize("name", list(LINKS))
def test_simulated_step_settles(name):
    rep = link_report(name)
    m = rep.switching.check_metrics
    assert math.isfinite(m.switch_time_s) and math.isfinite(m.settling_time_s)
    assert abs(m.final_error_rad) <= rep.parameters.switching.position_tol_rad
    assert m.residual_v_tip_m_s < rep.parameters.switching.done_v_tip_m_s
    # the switch is not premature: the motor is on target and the tip in the vibrometer window
    run = rep.switching.check_run
    k = round(m.switch_time_s / run.sample_time_s)
    assert abs(run.reference[k] - run.theta_m[k]) <= rep.parameters.switching.position_tol_rad
    assert np.all(run.v_tip_valid[k:])


@pytest.mark.parametrize("name", list(LINKS))
def test_stage2_damps_every_mode_more_than_stage1_alone(name):
    rep = link_report(name)
    for md in rep.mode_damping:
        assert md.stage2 > md.open_loop, md  # braked, stage 1 alone leaves the open-loop damping
        if md.mode > 1:
            assert md.stage2 > md.stage1, md  # during stage 1, modes 2..n stay lightly damped


def test_filter_signs_follow_the_physics():
    rep = link_report("six_modes")
    for (num, _), mode in zip(rep.parameters.piezo.filters[: rep.ident.n_modes], rep.ident.modes, strict=True):
        assert np.sign(num[0]) == np.sign(mode.piezo_gain)
    # this patch gives n = +, -, +, ...: the opposite of the paper's (-1)^i
    assert [np.sign(m.piezo_gain) for m in rep.ident.modes] == [(-1) ** i for i in range(6)]


def test_refusals_for_links_that_cannot_work():
    six = LINKS["six_modes"]()
    # mode 6's band (upper -3 dB edge 1.354 x 379 = 513 rad/s) must lie below 0.9 pi / Ts
    with pytest.raises(DesignError, match=r"mode 6 \(w = 379 rad/s\) is outside the filters' reach at Ts = 0.006 s"):
        design_controller(six, spec=DesignSpec(sample_time_s=6e-3, servo_fast_pole_rad_s=100.0), with_switching=False)
    with pytest.raises(DesignError, match="sample time too long"):
        design_controller(
            beam_link(), spec=DesignSpec(sample_time_s=5e-3, servo_fast_pole_rad_s=679.0), with_switching=False
        )
