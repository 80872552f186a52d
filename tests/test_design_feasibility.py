"""Inputs that cannot work are refused before the outer-loop search, and every search has a bounded cost.

No timing: each case either proves the search was never entered (the search is
replaced by a function that fails the test) or counts the work done.
"""

from __future__ import annotations

import numpy as np
import pytest

import flexlink.design.design as design_module
from flexlink.config.model_file import identified_from_plant, plant_from_model, resolve_model
from flexlink.design.design import design_controller
from flexlink.design.spec import DesignError, DesignSpec
from flexlink.design.tracking import follow
from flexlink.model.physical import physical_platform
from flexlink.model.physical_file import load_physical_parameters

EXAMPLE = "examples/my_link.toml"


@pytest.fixture
def no_search(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("the outer-loop search ran before the feasibility checks refused the design")

    monkeypatch.setattr(design_module, "design_outer", forbidden)


def example():
    ident, extras = resolve_model(EXAMPLE)
    return ident, plant_from_model(ident, extras), extras.design


def test_filter_reach_refused_before_the_search(no_search):
    ident, plant, spec = example()
    # mode 6 at 567.7 rad/s: band edge 1.354 w = 768 rad/s > 0.9 pi / 0.005 = 565 rad/s
    with pytest.raises(DesignError, match=r"mode 6 .* outside the filters' reach at Ts = 0.005 s with method tustin"):
        design_controller(ident, plant, DesignSpec(sample_time_s=0.005), with_switching=False)


def test_ten_millisecond_sample_time_refused_before_the_search(no_search):
    ident, plant, _ = example()
    with pytest.raises(DesignError, match=r"sample time too long|outside the filters' reach"):
        design_controller(ident, plant, DesignSpec(sample_time_s=0.01), with_switching=False)
    # with a servo slow enough for 10 ms, the filters' reach is what refuses
    with pytest.raises(DesignError, match=r"mode 4 .* Ts = 0.01 s"):
        design_controller(
            ident, plant, DesignSpec(sample_time_s=0.01, servo_fast_pole_rad_s=60.0), with_switching=False
        )


def test_a_700_m_link_is_refused_before_the_search(no_search):
    params = load_physical_parameters(EXAMPLE).replace(length_m=700.0)
    plant = physical_platform(params)
    long_ident = identified_from_plant(plant)
    assert np.min(long_ident.omega_rad_s) < 1e-4  # the physics: w ~ 1 / L^2
    with pytest.raises(DesignError, match=r"first mode .* 1000 times slower than the servo's dominant pole"):
        design_controller(long_ident, plant, DesignSpec(), with_switching=False)


def test_follow_has_a_bounded_cost_when_poles_of_two_groups_coincide():
    """Two independent subsystems with the same poles (labelled apart) once stalled the path at 1e-7 steps."""
    a0 = np.diag([-1.0, -1.0, -5.0])
    calls = []

    def path(t: float) -> np.ndarray:
        calls.append(t)
        return a0 + t * np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -3.0]])

    labels = np.array([0, 1, 2])
    out = follow(path, labels, np.linalg.eigvals(a0), max_evals=50)
    assert len(calls) <= 50
    np.testing.assert_allclose(np.sort(out.real), [-8.0, -1.0, -1.0], atol=1e-9)
