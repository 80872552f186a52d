"""Spillover-robust stage 2 on the beam truth rig calibrated to the paper (6, 8 and 12 modes).

The checks use the truth rig's own linear loops (python-control, ``analysis.loops``) and
an independent root-locus continuation written here; the beam frequencies come from
the frequency equation solved with scipy.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy.optimize import brentq, linear_sum_assignment
from test_design_cases import paper_report

from flexlink.analysis import loops
from flexlink.analysis.robustness import linear_case
from flexlink.control.paper import paper_controller_parameters
from flexlink.design.piezo import filter_bank
from flexlink.design.spillover import extrapolated_plant
from flexlink.model.identified import paper_identified_link
from flexlink.model.truth import TruthRig, truth_rig


def mode_damping_by_continuation(g: ct.StateSpace, piezo, kp: float, omegas: np.ndarray) -> np.ndarray:
    """Damping of each plant mode's pole pair at ``kp``, followed from ``kp = 0`` in small gain steps."""
    p = loops.poles(loops.stage2_closed_loop(g, piezo, 1e-9))
    plant_p = np.linalg.eigvals(np.asarray(g.A))
    owner = -np.ones(p.size, dtype=int)
    for i, w in enumerate(omegas):
        for target in plant_p[np.argsort(np.abs(np.abs(plant_p) - w))[:2]]:
            free = np.where(owner < 0)[0]
            owner[free[np.argmin(np.abs(p[free] - target))]] = i
    for k in np.geomspace(1e-4, 1.0, 150) * kp:
        new = loops.poles(loops.stage2_closed_loop(g, piezo, k))
        rows, cols = linear_sum_assignment(np.abs(p[:, None] - new[None, :]))
        order = np.empty_like(cols)
        order[rows] = cols
        p = new[order]
    return np.array([np.min(-p[owner == i].real / np.abs(p[owner == i])) for i in range(omegas.size)])


@pytest.mark.parametrize("n_modes", [6, 8, 12])
def test_robust_design_keeps_both_stages_stable_on_the_truth_rig(n_modes):
    params = paper_report().parameters
    rig = truth_rig(TruthRig(n_modes=n_modes))
    case = linear_case(rig.plant, params, rig.command_delay_samples)
    assert case["stage1_stable"] and case["stage2_stable"] and case["stage2_sampled_stable"]
    g = loops.stage2_plant_rig(rig.plant)
    damping = mode_damping_by_continuation(g, params.piezo, params.piezo.kp, rig.plant.link.omega_rad_s[:4])
    assert np.min(damping) >= 0.06


def test_paper_kp_153_is_unstable_there_and_reported_so():
    rig = truth_rig(TruthRig(n_modes=6))
    case = linear_case(rig.plant, paper_controller_parameters(), rig.command_delay_samples)
    assert not case["stage2_stable"]
    spill = paper_report().spillover
    assert not spill.paper_check.stable and spill.check.stable
    # the continuous stable range of the paper's bank on 12 modes: 0 to about 18.6 (python-control bisection)
    g = loops.stage2_plant_rig(truth_rig(TruthRig(n_modes=12)).plant)
    stable = [
        np.max(loops.poles(loops.stage2_closed_loop(g, paper_controller_parameters().piezo, k)).real) < 0
        for k in (18.0, 19.5)
    ]
    assert stable == [True, False]
    assert spill.paper_check.continuous_stable_kp_range[1] == pytest.approx(18.6, rel=0.01)


def test_extrapolated_frequencies_follow_the_beam_frequency_equation():
    ident = paper_identified_link()
    ext = extrapolated_plant(ident)
    assert ext.omega_rad_s.size >= 12 and ext.omega_rad_s[-1] >= 3 * ident.omega_rad_s[-1]
    mu = ext.tip_mass_ratio

    def eq(b: float) -> float:
        return 1 + math.cos(b) * math.cosh(b) + mu * b * (math.cos(b) * math.sinh(b) - math.sin(b) * math.cosh(b))

    roots, grid = [], np.linspace(0.5, 45.0, 20000)
    vals = [eq(b) / math.cosh(b) for b in grid]
    for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:], strict=True):
        if fa * fb < 0:
            roots.append(brentq(eq, a, b))
    beta = np.array(roots[: ext.omega_rad_s.size])
    np.testing.assert_allclose(ext.omega_rad_s / ext.omega_rad_s[0], (beta / beta[0]) ** 2, rtol=1e-6)
    # damping assumption: the last identified ratio held, or the one asked for
    np.testing.assert_allclose(ext.zeta[4:], ident.modes[-1].damping_ratio)
    np.testing.assert_allclose(extrapolated_plant(ident, damping=0.01).zeta[4:], 0.01)


def test_design_without_shaping_would_be_unstable_at_the_chosen_gain():
    spill = paper_report().spillover
    assert not spill.unshaped_check.stable
    assert spill.check.unmodelled_min_damping >= spill.check.required_damping
    g = loops.stage2_plant_rig(truth_rig(TruthRig(n_modes=12)).plant)
    kp = paper_report().parameters.piezo.kp
    bank = filter_bank(paper_identified_link(), 1e-3)
    assert np.max(loops.poles(loops.stage2_closed_loop(g, bank, kp)).real) > 0


def test_every_design_is_verified_on_twelve_modes_and_the_verdict_matches_python_control():
    rep = paper_report()
    v = rep.verification
    assert v is not None and v.n_modes >= 12 and v.stable
    ext = extrapolated_plant(paper_identified_link())
    g = loops.stage2_plant_rig(ext.plant)
    # independent: eigenvalues of python-control's feedback of the extended plant and the continuous bank
    closed = ct.feedback(g, ct.ss(loops.filter_bank(rep.parameters.piezo)), sign=-1)
    assert np.max(np.linalg.eigvals(np.asarray(closed.A)).real) < 0
    s1 = loops.poles(loops.stage1_closed_loop_plant(ext.plant, rep.parameters))
    assert np.max(s1[np.abs(s1) > 1e-7].real) < 0
    # the stage-2 damping it reports for mode 5 is that of the continuation
    damping = mode_damping_by_continuation(g, rep.parameters.piezo, rep.parameters.piezo.kp, ext.omega_rad_s[:6])
    np.testing.assert_allclose(v.stage2[:6], damping, rtol=0.05)


def test_sampled_loop_response_in_margins_figure_matches_python_control():
    from flexlink.design.figures_loops import _sampled_stage2, _unwrapped_deg

    rep = paper_report()
    p = rep.parameters
    w = np.array([5.0, 50.0, 300.0])
    got = _sampled_stage2(rep, w)
    # independent: python-control's discrete frequency response of the same series connection
    ts = p.sample_time_s
    plant = ct.c2d(rep.ident.piezo_ss(), ts, "zoh")
    from flexlink.control.stages import Stage2

    bank = None
    for f in Stage2.from_continuous(p.piezo, ts, p.method).filters:
        block = ct.ss(f.as_tf(ts))
        bank = block if bank is None else ct.parallel(bank, block)
    ref = ct.frequency_response(ct.series(plant, p.piezo.kp * bank), w)
    np.testing.assert_allclose(got, np.asarray(ref.complex).ravel(), rtol=1e-6)
    # unwrapping: no jump larger than 180 deg between neighbouring samples
    dense = _sampled_stage2(rep, np.geomspace(1.0, 3000.0, 4000))
    assert np.max(np.abs(np.diff(_unwrapped_deg(dense)))) < 180.0
