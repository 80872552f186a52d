"""Numbers the docs quote are the code's constants (one source; a change to either fails here)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from flexlink.config.model_file import RigData
from flexlink.control.paper import paper_controller_parameters
from flexlink.design.switching import POSITION_TOL_FRACTION
from flexlink.sim.metrics import SETTLING_TOL_RAD
from flexlink.sweep.parameters import PARAMETERS

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _sweep_rows() -> dict[str, str]:
    rows = {}
    for line in (DOCS / "sweeps.md").read_text().splitlines():
        m = re.match(r"\| `([A-Za-z_.0-9]+)` \| (\w+) \| ([^|]+) \|", line)
        if m:
            rows[m.group(1)] = m.group(3).strip()
    return rows


def test_sweep_table_defaults_are_the_parameters_defaults():
    rows = _sweep_rows()
    checked = 0
    for name, text in rows.items():
        if name not in PARAMETERS or PARAMETERS[name].default is None:
            continue
        try:
            value = float(text)
        except ValueError:
            continue
        assert value == pytest.approx(float(PARAMETERS[name].default)), name
        checked += 1
    assert checked >= 8  # the table really was read


def test_sweep_switching_defaults_are_the_paper_controllers():
    switching = paper_controller_parameters().switching
    rows = _sweep_rows()
    for field in ("N", "mu", "position_tol_rad", "hold_s", "done_v_tip_m_s", "stage2_timeout_s"):
        text = rows[f"controller.switching.{field}"]
        m = re.fullmatch(r"controller's \(paper: ([0-9.e-]+)\)", text)
        assert m, text
        assert float(m.group(1)) == pytest.approx(getattr(switching, field)), field
        assert PARAMETERS[f"controller.switching.{field}"].default == getattr(switching, field)


def test_design_doc_position_tolerance():
    text = (DOCS / "design.md").read_text()
    pattern = (
        r"`position_tol_rad = ([0-9.]+) x vibrometer_window_rad` \(([0-9.]+) mrad with the default "
        r"([0-9.]+) rad\s+window; the paper's controller, not designed here, keeps ([0-9.]+) mrad\)"
    )
    m = re.search(pattern, text)
    assert m
    fraction, mrad, window, paper_mrad = (float(g) for g in m.groups())
    assert fraction == POSITION_TOL_FRACTION and window == RigData().vibrometer_window_rad
    assert mrad * 1e-3 == pytest.approx(POSITION_TOL_FRACTION * RigData().vibrometer_window_rad)
    assert mrad * 1e-3 == pytest.approx(SETTLING_TOL_RAD)  # "It equals the toolkit's settling tolerance"
    assert paper_mrad * 1e-3 == pytest.approx(paper_controller_parameters().switching.position_tol_rad)


def test_settling_definition_quoted_in_the_docs():
    """The settling definition a user reads (README, studio docs) is the code's: X mrad and Y m/s."""
    from flexlink.analysis.moves import TIP_REST_M_S
    from flexlink.sim.settling import TIP_SPEED_TOL_M_S, TIP_TOL_RAD

    pattern = r"theta_t\*?\|? <= ([0-9.]+) mrad`? and `?\|v_tip\| <= ([0-9.e-]+) m/s"
    texts = [(DOCS.parent / "README.md").read_text(), (DOCS / "studio.md").read_text()]
    quoted = [q for text in texts for q in re.findall(pattern, text)]
    assert len(quoted) >= 2, "the settling definition is quoted in the README and docs/studio.md"
    for mrad, speed in quoted:
        assert float(mrad) * 1e-3 == pytest.approx(TIP_TOL_RAD) == pytest.approx(SETTLING_TOL_RAD)
        assert float(speed) == pytest.approx(TIP_SPEED_TOL_M_S) == pytest.approx(TIP_REST_M_S)
