"""Outer loop C(s) (eq. 17): the stage-1 realisation, the first-mode criterion and its optimum."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from test_design_cases import paper_report

from flexlink.analysis.loops import hidden_origin_mode_removed, poles, stage1_closed_loop_identified
from flexlink.control.paper import PAPER_OUTER, PAPER_SERVO
from flexlink.control.parameters import OuterLoopParameters
from flexlink.design.outer import FIRST, Stage1Poles, design_outer, stage1_matrix
from flexlink.design.spec import DesignError
from flexlink.model.identified import paper_identified_link


def same_set(a, b, rtol):
    cost = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    r, c = linear_sum_assignment(cost)
    assert r.size == len(a) == len(b)
    assert np.all(cost[r, c] <= rtol * np.maximum(np.abs(np.asarray(b)[c]), 1.0))


@pytest.mark.parametrize(("kc", "lam"), [(0.84, 4.76), (0.18, 3.65), (3.0, 0.5)])
def test_minimal_realisation_matches_the_loops_module(kc, lam):
    ident = paper_identified_link()
    mine = np.linalg.eigvals(stage1_matrix(ident, PAPER_SERVO, kc, lam))
    ref = hidden_origin_mode_removed(
        poles(stage1_closed_loop_identified(ident, PAPER_SERVO, OuterLoopParameters(kc, lam)))
    )
    assert mine.size == 2 * ident.n_modes + 4
    same_set(mine, ref, 1e-8)


def test_first_mode_poles_of_the_paper_design():
    """docs/paper-notes.md: slowest poles about -2.97 +/- 0.39j and -4.88 +/- 17.6j, both from the motor/mode-1 pair."""
    tracker = Stage1Poles(paper_identified_link(), PAPER_SERVO)
    p = tracker(PAPER_OUTER.Kc, PAPER_OUTER.lam)
    first = p[tracker.labels == FIRST]
    same_set(first, [-2.97 + 0.39j, -2.97 - 0.39j, -4.88 + 17.6j, -4.88 - 17.6j], 0.01)
    assert tracker.criterion(PAPER_OUTER.Kc, PAPER_OUTER.lam) == pytest.approx(2.97, rel=0.01)
    # the other poles stay with the modes 2-4 and the servo's fast pair
    others = p[tracker.labels != FIRST]
    assert np.all(np.abs(others) > 40.0)


def test_optimum_beats_the_paper_and_is_a_local_maximum():
    rep = paper_report()
    od = rep.outer
    assert od.criterion_per_s > od.paper_criterion_per_s
    tracker = Stage1Poles(rep.ident, rep.parameters.servo)
    kc, lam = od.parameters.Kc, od.parameters.lam
    assert tracker.criterion(kc, lam) == pytest.approx(od.criterion_per_s, rel=1e-9)
    # a local maximum among the pairs the move constraint (tip overshoot, peak V_m) admits
    move = rep.move[1]
    assert move.admissible(kc, lam)
    for dk, dl in ((1.03, 1), (1 / 1.03, 1), (1, 1.03), (1, 1 / 1.03), (1.03, 1.03), (1 / 1.03, 1 / 1.03)):
        better = tracker.criterion(kc * dk, lam * dl) > od.criterion_per_s * (1 + 1e-3)
        assert not better or not move.admissible(kc * dk, lam * dl)
    # every stage-1 pole is stable and the criterion is the slowest first-mode decay
    assert np.max(rep.stage1_poles.real) < 0
    assert od.criterion_per_s == pytest.approx(np.min(-rep.first_mode_poles.real))


def test_passivity_and_stability_refusals():
    ident = paper_identified_link()
    with pytest.raises(DesignError, match="passivity condition violated"):
        design_outer(ident, PAPER_SERVO, fixed=(-0.84, 4.76))
    with pytest.raises(DesignError, match="passivity condition violated"):
        design_outer(ident, PAPER_SERVO, fixed=(0.84, 0.0))
    # a huge integral gain destabilises stage 1 (the criterion map's unstable corner)
    with pytest.raises(DesignError, match="stage-1 loop is unstable"):
        design_outer(ident, PAPER_SERVO, fixed=(10.0, 500.0))
