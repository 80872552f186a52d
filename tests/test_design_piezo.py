"""Stage 2: the band-pass bank reproduces eq. (27); K_p from the root locus."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flexlink.analysis.loops import poles, stage2_closed_loop
from flexlink.control.paper import PAPER_PIEZO
from flexlink.design.piezo import PAPER_KP, Stage2Poles, design_kp, filter_bank, objective, stage2_matrix
from flexlink.design.spec import DesignError
from flexlink.model.identified import IdentifiedLink, paper_identified_link


def test_filters_reproduce_eq_27_within_0_1_percent():
    bank = filter_bank(paper_identified_link(), 1e-3)
    for (num, den), (pnum, pden) in zip(bank.filters, PAPER_PIEZO.filters, strict=True):
        assert num[1] == 0.0 and den[0] == 1.0
        np.testing.assert_allclose(num[0], pnum[0], rtol=1e-3)
        np.testing.assert_allclose(den[1:], pden[1:], rtol=1e-3)


def test_signs_follow_the_piezo_gains():
    ident = paper_identified_link()
    signs = [np.sign(num[0]) for num, _ in filter_bank(ident, 1e-3).filters]
    assert signs == [(-1) ** i for i in range(1, 5)]  # eq. (18) on the paper's data
    flipped = dataclasses.replace(ident.modes[1], piezo_gain=-ident.modes[1].piezo_gain)
    other = IdentifiedLink(ident.motor_gain, ident.motor_pole, (ident.modes[0], flipped, *ident.modes[2:]))
    assert np.sign(filter_bank(other, 1e-3).filters[1][0][0]) == 1.0 * np.sign(flipped.piezo_gain)
    # the rule is what makes each loop negative feedback: the opposite sign lowers the damping
    bank = filter_bank(ident, 1e-3)
    (num, den) = bank.filters[1]
    wrong = dataclasses.replace(bank, filters=(bank.filters[0], ((-num[0], 0.0), den), *bank.filters[2:]))
    zeta_open = ident.modes[1].damping_ratio
    assert Stage2Poles(ident, bank).mode_damping(20.0)[1] > zeta_open
    assert Stage2Poles(ident, wrong).mode_damping(20.0)[1] < zeta_open


def test_state_space_loop_matches_the_loops_module():
    ident = paper_identified_link()
    for kp in (0.0, 153.0, 300.0):
        mine = np.sort_complex(np.linalg.eigvals(stage2_matrix(ident, PAPER_PIEZO, kp)))
        ref = np.sort_complex(poles(stage2_closed_loop(ident.piezo_ss(), PAPER_PIEZO, kp)))
        np.testing.assert_allclose(mine, ref, atol=1e-9 * np.max(np.abs(ref)))


def test_kp_beats_153_inside_the_stable_range():
    ident = paper_identified_link()
    d = design_kp(ident, filter_bank(ident, 1e-3), "damping")
    lo, hi = d.stable_kp_range
    assert lo == 0.0 and hi == pytest.approx(322, rel=0.01)  # docs/paper-notes.md: stable up to ~322
    assert 160 < d.parameters.kp < 185  # docs/paper-notes.md: peak near ~170
    assert d.min_damping >= d.paper_min_damping >= 0.08
    # stable just inside, unstable just outside the reported range
    assert objective(np.linalg.eigvals(stage2_matrix(ident, d.parameters, 0.999 * hi)), "damping") > 0
    assert objective(np.linalg.eigvals(stage2_matrix(ident, d.parameters, 1.001 * hi)), "damping") == -np.inf
    # a local maximum of the objective
    for k in (0.97, 1.03):
        p = np.linalg.eigvals(stage2_matrix(ident, d.parameters, k * d.parameters.kp))
        assert objective(p, "damping") <= d.min_damping + 1e-9
    assert d.paper_kp == PAPER_KP


def test_decay_objective_and_every_mode_damped():
    ident = paper_identified_link()
    bank = filter_bank(ident, 1e-3)
    d = design_kp(ident, bank, "decay")
    p = np.linalg.eigvals(stage2_matrix(ident, d.parameters, d.parameters.kp))
    assert d.objective_value == pytest.approx(np.min(-p.real))
    assert d.objective_value >= d.paper_objective_value
    damp = Stage2Poles(ident, d.parameters).mode_damping(d.parameters.kp)
    assert np.all(damp > np.array([m.damping_ratio for m in ident.modes]))


def test_refusals():
    ident = paper_identified_link()
    # mode 4's band (upper -3 dB edge 1.354 w4 = 310 rad/s) no longer fits below 0.9 x Nyquist at 10 ms
    edge = 228.9 * (1 / 8**0.5 + (1 / 8 + 7 / 8) ** 0.5)
    assert 0.9 * np.pi / 1e-2 < edge < 0.9 * np.pi / 9e-3
    filter_bank(ident, 9e-3, "matched")
    with pytest.raises(DesignError, match=r"0.7 x Nyquist"):  # ZOH reaches less far
        filter_bank(ident, 9e-3, "zoh")
    with pytest.raises(DesignError, match=r"mode 4 .* outside the filters' reach at Ts = 0.01 s with method matched"):
        filter_bank(ident, 1e-2, "matched")
    with pytest.raises(DesignError, match="unstable at kp"):
        design_kp(ident, filter_bank(ident, 1e-3), fixed_kp=400.0)
    with pytest.raises(DesignError, match="inactive"):
        design_kp(ident, filter_bank(ident, 1e-3), fixed_kp=0.0)
