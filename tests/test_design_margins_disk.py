"""Sensitivity peaks and disk margins of the design's loops against python-control."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

import flexlink as fl
from flexlink.control.paper import paper_controller_parameters
from flexlink.design import margins as mg


def _loops():
    ident = fl.paper_identified_link()
    p = paper_controller_parameters()
    return {
        "servo": mg.servo_loop(p.servo, ident.motor_gain, ident.motor_pole),
        "outer": mg.outer_loop(ident, p.servo, p.outer),
        "stage 2": mg.stage2_loop(ident, p.piezo),
    }


@pytest.mark.parametrize("name", ["servo", "outer", "stage 2"])
def test_disk_margin_and_sensitivity_peaks_match_python_control(name: str) -> None:
    loop = _loops()[name]
    m = mg.margins(name, loop)
    w = mg.frequency_grid(loop)
    sys = ct.ss(*loop)
    dm, dgm, dpm = ct.disk_margins(sys, w, skew=0.0)
    assert m.disk_margin == pytest.approx(float(dm), rel=1e-9)
    assert m.disk_phase_margin_deg == pytest.approx(float(dpm), rel=1e-9)
    if np.isfinite(dgm):
        assert m.disk_gain_margin_db == pytest.approx(float(dgm), rel=1e-9)
    resp = ct.frequency_response(sys, w).complex.ravel()
    s = 1.0 / (1.0 + resp)
    assert m.sensitivity_peak == pytest.approx(float(np.max(np.abs(s))), rel=1e-9)
    assert m.complementary_sensitivity_peak == pytest.approx(float(np.max(np.abs(resp * s))), rel=1e-9)
    # a disk margin guarantees a phase variation: the classical phase margin at the crossover is at least that
    assert abs(m.phase_margin_deg) >= m.disk_phase_margin_deg - 1e-6


def test_disk_variations_closed_form() -> None:
    gm, pm = mg.disk_variations(0.5)
    assert gm == pytest.approx(20 * np.log10(1.25 / 0.75))
    assert pm == pytest.approx(np.degrees(2 * np.arctan(0.25)))
    assert mg.disk_variations(2.5)[0] == np.inf
