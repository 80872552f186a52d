"""The minimum-jerk reference profile: its polynomial, the loop it drives, and the compiled kernel's copy."""

from dataclasses import replace

import control as ct
import numpy as np
import pytest
from test_simulate import continuous_stage1

from flexlink import TwoStageController, paper_controller_parameters, paper_platform, simulate
from flexlink.config.controller_file import load_controller_parameters, save_controller_parameters
from flexlink.control.controller import Measurement
from flexlink.control.parameters import ReferenceProfile
from flexlink.control.reference import min_jerk_fraction, profiled_reference

MOVE_S = 0.4175


def quintic_through_rest_to_rest() -> np.ndarray:
    """Coefficients c0..c5 of the quintic with p(0)=0, p(1)=1 and zero speed and acceleration at both ends."""
    rows = [
        [1, 0, 0, 0, 0, 0],
        [1, 1, 1, 1, 1, 1],
        [0, 1, 0, 0, 0, 0],
        [0, 1, 2, 3, 4, 5],
        [0, 0, 2, 0, 0, 0],
        [0, 0, 2, 6, 12, 20],
    ]
    return np.linalg.solve(np.array(rows, dtype=float), np.array([0, 1, 0, 0, 0, 0], dtype=float))


def test_fraction_is_the_rest_to_rest_quintic():
    coeffs = quintic_through_rest_to_rest()
    n = 417.5
    for k in range(0, 420):
        tau = min(k / n, 1.0)
        expected = np.polynomial.polynomial.polyval(tau, coeffs)
        assert min_jerk_fraction(k, n) == pytest.approx(expected, abs=1e-14)
    assert min_jerk_fraction(10**9, n) == 1.0
    # n = 0 is a step: the target at once, exactly
    assert profiled_reference(0.1, 0.7, 0, 0.0) == 0.7
    assert profiled_reference(0.1, 0.7, 418, n) == 0.7


def test_controller_follows_the_profile_and_restarts_it_on_a_retarget():
    params = replace(paper_controller_parameters(), reference=ReferenceProfile(MOVE_S))
    ctrl = TwoStageController(params)
    coeffs = quintic_through_rest_to_rest()
    ctrl.set_reference(0.5)
    seen = []
    for _ in range(200):
        seen.append(ctrl.profiled_reference_rad)
        ctrl.step(Measurement(theta_m=0.0, gamma_coup=0.0))
    tau = np.arange(200) * 1e-3 / MOVE_S
    np.testing.assert_allclose(seen, 0.5 * np.polynomial.polynomial.polyval(tau, coeffs), atol=1e-14)
    here = ctrl.profiled_reference_rad
    ctrl.set_reference(0.3)  # retarget mid-move: a new profile from where the reference is
    assert ctrl.profiled_reference_rad == here
    ctrl.set_reference(0.3)  # the same set-point again changes nothing
    assert ctrl.profiled_reference_rad == here and ctrl.state.profile_samples == 0


def test_profiled_loop_follows_the_continuous_prediction():
    """Stage 1 (no switch, no friction) driven by the profile, against python-control driven by the quintic."""
    plant = paper_platform(coulomb_friction_N_m=0.0)
    params = paper_controller_parameters(plant.motor)
    params = replace(
        params,
        switching=replace(params.switching, rule="paper", mu=1e-12),
        reference=ReferenceProfile(MOVE_S),
    )
    res = simulate(plant, TwoStageController(params), 0.5, 3.0)
    tau = np.minimum(res.t / MOVE_S, 1.0)
    r = 0.5 * np.polynomial.polynomial.polyval(tau, quintic_through_rest_to_rest())
    theta_c = ct.forced_response(continuous_stage1(plant, params), res.t, r).outputs[0]
    assert np.max(np.abs(res.theta_m - theta_c)) < 0.01 * 0.5
    # the voltage rises smoothly from zero instead of the step's kick at the first sample
    assert abs(res.V_m[0]) < 1e-9
    step = simulate(plant, TwoStageController(replace(params, reference=ReferenceProfile())), 0.5, 3.0)
    assert abs(step.V_m[0]) > 0.1


def test_compiled_kernel_runs_the_profile_bit_for_bit():
    plant = paper_platform()
    params = replace(paper_controller_parameters(plant.motor), reference=ReferenceProfile(MOVE_S))
    sp = [(0.0, 0.5), (0.2, 0.3), (6.0, -0.2), (6.05, 0.1)]
    a = simulate(plant, TwoStageController(params), sp, 12.0)
    b = simulate(plant, TwoStageController(params), sp, 12.0, engine="reference")
    for name in ("theta_m", "theta_t", "V_m", "V_p", "stage"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.switch_times_s.size >= 2


def test_controller_file_keeps_the_profile(tmp_path):
    params = replace(paper_controller_parameters(), reference=ReferenceProfile(MOVE_S))
    path = tmp_path / "controller.toml"
    save_controller_parameters(params, path)
    assert load_controller_parameters(path) == params
    text = path.read_text().replace(f"move_time_s = {MOVE_S!r}", "move_time_s = -1.0")
    path.write_text(text)
    with pytest.raises(ValueError, match=r"reference.*move_time_s.*>= 0"):
        load_controller_parameters(path)
    # files without a [reference] table load as a step
    text = "\n".join(line for line in text.splitlines() if "move_time_s" not in line and line != "[reference]")
    path.write_text(text)
    assert load_controller_parameters(path).reference == ReferenceProfile()
