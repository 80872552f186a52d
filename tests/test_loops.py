"""Closed-loop poles of both stages against independent python-control computations."""

import control as ct
import numpy as np
import pytest

from flexlink import paper_identified_link
from flexlink.analysis import loops
from flexlink.analysis.reproduce import reproduce_paper
from flexlink.control.paper import PAPER_OUTER, PAPER_PIEZO, PAPER_SERVO


def modal_sum_ss(terms) -> ct.StateSpace:
    """Parallel connection of SISO transfer functions, each converted on its own."""
    total = None
    for num, den in terms:
        part = ct.ss(ct.tf(num, den))
        total = part if total is None else ct.parallel(total, part)
    return total


def match_within(reported: np.ndarray, expected: np.ndarray, rel: float) -> None:
    """Every reported pole has an expected pole within ``rel`` of its magnitude, and vice versa."""
    for a, b in ((reported, expected), (expected, reported)):
        for z in a:
            d = np.min(np.abs(b - z))
            assert d <= rel * abs(z), f"pole {z} has no partner within {100 * rel} % (nearest {d})"


@pytest.fixture(scope="module")
def paper():
    return reproduce_paper(n_locus=20)


def test_stage1_poles_match_an_independent_state_space_loop(paper):
    ident = paper_identified_link()
    # theta_m = G V_c, Gamma = H theta_m, theta_m* = r - C Gamma, V_c = C1 (theta_m* - theta_m) - C2 theta_m
    g = ct.ss(ident.motor_tf())
    h = modal_sum_ss([([m.coupling_gain, 0, 0], list(m.coupling_den)) for m in ident.modes])
    c1, c2, c = (ct.ss(ct.tf(*f)) for f in (PAPER_SERVO.c1(), PAPER_SERVO.c2(), PAPER_OUTER.tf()))
    # one state vector [g, c1, c2, h, c]; every signal as a row over it (reference zero)
    blocks = [g, c1, c2, h, c]
    off = np.cumsum([0, *[b.nstates for b in blocks]])
    A = np.zeros((off[-1], off[-1]))

    def rows(i):
        out = np.zeros((1, off[-1]))
        out[:, off[i] : off[i + 1]] = blocks[i].C
        return out

    theta = rows(0)  # the motor is strictly proper
    gamma = rows(3) + float(h.D[0, 0]) * theta
    corr = rows(4) + float(c.D[0, 0]) * gamma
    e = -corr - theta
    vc = rows(1) + float(c1.D[0, 0]) * e - (rows(2) + float(c2.D[0, 0]) * theta)
    for i, (b, u) in enumerate(zip(blocks, [vc, e, theta, theta, gamma])):
        A[off[i] : off[i + 1], off[i] : off[i + 1]] = b.A
        A[off[i] : off[i + 1]] += b.B @ u
    expected = np.linalg.eigvals(A)
    # structural cancellations of this realisation: the servo's shared pole -g appears
    # twice (C1 and C2 realised apart), and C's integrator meets the s^2 of eq. (24)
    expected = expected[np.abs(expected) > 1e-6]
    expected = np.delete(expected, np.argmin(np.abs(expected + PAPER_SERVO.g)))
    reported = paper.stage1_poles
    assert reported.size == expected.size
    match_within(reported, expected, 0.005)
    assert np.max(reported.real) < 0
    # docs/paper-notes.md: slowest poles about -2.97 +/- 0.39j and -4.88 +/- 17.6j
    slow = loops.upper_half(reported)[:2]
    assert slow[0] == pytest.approx(-2.97 + 0.39j, abs=0.02)
    assert slow[1] == pytest.approx(-4.88 + 17.6j, abs=0.05)


def test_servo_poles_are_the_design_law(paper):
    # docs/paper-notes.md: -679.08 +/- 8.01j and -8.94 +/- 0.99j; compare with the polynomial of eq. (15) directly
    s = PAPER_SERVO
    K, p = 39.26, 4.24
    char = np.polyadd(
        np.polymul([1, s.g, 0], [1, p, 0]), K * np.polyadd([s.a2, s.a1, s.a0], np.polymul([s.b1, s.b0], [1, 0]))
    )
    expected = np.roots(char)
    match_within(paper.servo_poles, expected, 1e-6)


def test_stage2_poles_match_an_independent_feedback(paper):
    ident = paper_identified_link()
    plant = modal_sum_ss([([m.piezo_gain, 0], list(m.piezo_den)) for m in ident.modes])
    bank = modal_sum_ss([(list(num), list(den)) for num, den in PAPER_PIEZO.filters])
    closed = ct.feedback(plant, 153.0 * bank, sign=-1)
    expected = np.linalg.eigvals(closed.A)
    match_within(paper.stage2_closed_loop_poles, expected, 0.005)
    z = -expected.real / np.abs(expected)
    assert paper.min_damping_closed == pytest.approx(z.min(), rel=1e-6)
    assert paper.min_damping_closed > 10 * paper.min_damping_open
    # K_p = 153 is inside the stable range, whose upper end is near 322 (docs/paper-notes.md)
    lo, hi = paper.stable_kp_range
    assert lo <= 0.0 < 153.0 < hi
    assert hi == pytest.approx(322, rel=0.01)
    unstable = ct.feedback(plant, 1.01 * hi * bank, sign=-1)
    assert np.max(np.linalg.eigvals(unstable.A).real) > 0


def test_eq27_from_eqs_26_18_19(paper):
    """Eq. (27) reproduced from the corrected eq. (18), eq. (19) and the eq. (26) frequencies."""
    assert paper.filters_max_rel_error < 1e-3
    for (num, den), m in zip(paper.filters_computed.filters, paper_identified_link().modes, strict=True):
        w2 = m.piezo_den[2]
        B = np.sqrt(w2) / np.sqrt(2)
        assert den[1] == pytest.approx(B, rel=1e-12)
        assert den[2] == pytest.approx(w2 - B**2 / 4, rel=1e-12)
        assert abs(num[0]) == pytest.approx(B, rel=1e-12)
