"""Case expansion (flexlink.sweep.cases) and the plant / controller of a case (flexlink.sweep.evaluate)."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import control as ct
import numpy as np
import pytest
from scipy import stats
from scipy.optimize import brentq

from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.model.platform import paper_platform
from flexlink.sim.metrics import run_metrics
from flexlink.sim.simulator import simulate
from flexlink.sweep.cases import expand_cases
from flexlink.sweep.evaluate import (
    case_controller,
    case_plant,
    evaluate_chunk,
    evaluate_chunk_batch,
    evaluate_chunk_python,
)
from flexlink.sweep.spec import parse_spec

SPEC = """
[sweep]
seed = 11
[grid.plant]
coulomb_friction_N_m = [0.0, 0.01]
J0_kg_m2 = [0.1, 0.2, 0.3]
[random]
draws = 4
[random.plant]
payload_scale = { dist = "uniform", low = 0.5, high = 2.0 }
[random.controller]
kp = { dist = "normal", mean = 150.0, std = 10.0 }
"""


def test_expansion_is_deterministic_ordered_and_complete():
    spec = parse_spec(SPEC)
    a, b = expand_cases(spec), expand_cases(parse_spec(SPEC))
    assert a == b
    assert len(a) == spec.n_cases == 2 * 3 * 4
    assert [c.index for c in a] == list(range(24))
    assert sorted(c.case_id for c in a) == [c.case_id for c in a]
    assert len({c.case_id for c in a}) == 24
    # cartesian product, first list slowest, then the draws
    grid = list(itertools.product([0.0, 0.01], [0.1, 0.2, 0.3]))
    for c in a:
        assert c.grid_index == c.index // 4 and c.draw_index == c.index % 4
        assert (c.params["plant.coulomb_friction_N_m"], c.params["plant.J0_kg_m2"]) == grid[c.grid_index]
    # defaults are filled in; the decoupling (eq. 12) stays the nominal 1 / (n K_m) while J0 is swept
    assert a[5].params["controller.Kc"] == 0.84
    assert {c.params["controller.decoupling_V_per_N_m"] for c in a} == {1 / (39.26 * 0.1)}


def test_draws_are_per_case_streams_independent_of_other_parameters():
    spec = parse_spec(SPEC)
    cases = expand_cases(spec)
    kp = np.array([c.params["controller.kp"] for c in cases])
    assert len(set(kp)) == 24  # per-case draws: no repetition across grid points
    # removing one distribution leaves the other's draws unchanged
    fewer = parse_spec(SPEC.replace('kp = { dist = "normal", mean = 150.0, std = 10.0 }', ""))
    assert [c.params["plant.payload_scale"] for c in expand_cases(fewer)] == [
        c.params["plant.payload_scale"] for c in cases
    ]
    assert [
        c.params["controller.kp"] for c in expand_cases(parse_spec(SPEC.replace("seed = 11", "seed = 12")))
    ] != list(kp)
    # common draws: the same draws at every grid point
    common = expand_cases(parse_spec(SPEC.replace("draws = 4", "draws = 4\ncommon = true")))
    per_point = np.array([c.params["controller.kp"] for c in common]).reshape(6, 4)
    assert np.all(per_point == per_point[0]) and len(set(per_point[0])) == 4


def test_draws_follow_their_distributions():
    text = """
[sweep]
seed = 5
[random]
draws = 400
[random.plant]
payload_scale = { dist = "uniform", low = 0.5, high = 2.0 }
J0_kg_m2 = { dist = "lognormal", median = 0.1, sigma = 0.2 }
coulomb_friction_N_m = { dist = "loguniform", low = 0.001, high = 0.1 }
[random.controller.switching]
N = { dist = "integers", low = 5, high = 7 }
rule = { dist = "choice", values = ["paper", "guarded"] }
"""
    cases = expand_cases(parse_spec(text))
    col = {k: np.array([c.params[k] for c in cases]) for k in cases[0].params}
    assert stats.kstest(col["plant.payload_scale"], stats.uniform(0.5, 1.5).cdf).pvalue > 1e-3
    assert stats.kstest(np.log(col["plant.J0_kg_m2"]), stats.norm(math.log(0.1), 0.2).cdf).pvalue > 1e-3
    assert stats.kstest(np.log10(col["plant.coulomb_friction_N_m"]), stats.uniform(-3, 2).cdf).pvalue > 1e-3
    assert set(col["controller.switching.N"].tolist()) == {5, 6, 7}
    assert all(isinstance(c.params["controller.switching.N"], int) for c in cases)
    assert set(col["controller.switching.rule"].tolist()) == {"paper", "guarded"}


def test_default_case_is_the_paper_platform_and_controller():
    """The sweep's builders, at default values, give the core API's paper rig: same metrics."""
    text = "[plant]\ncoulomb_friction_N_m = 0.01\n[controller]\nkp = 100.0\n[scenario]\nduration_s = 2.0\n"
    case = expand_cases(parse_spec(text))[0]
    (row,) = evaluate_chunk_python([case])
    plant = paper_platform(coulomb_friction_N_m=0.01)
    params = paper_controller_parameters(plant.motor)
    controller = TwoStageController(replace(params, piezo=replace(params.piezo, kp=100.0)))
    expected = run_metrics(simulate(plant, controller, 0.5, 2.0)).as_dict()
    np.testing.assert_equal(row, {"case_index": 0, **expected, "error": None})  # nan == nan here


def beam_roots(mu: float, n: int) -> np.ndarray:
    """Roots of 1 + cos b cosh b + mu b (cos b sinh b - sin b cosh b) = 0 (docs/paper-notes.md), divided by cosh b."""

    def f(b: float) -> float:
        return 1 / math.cosh(b) + math.cos(b) + mu * b * (math.cos(b) * math.tanh(b) - math.sin(b))

    grid = np.linspace(0.1, 3.2 * n, 4000)
    vals = [f(b) for b in grid]
    roots = [brentq(f, grid[k], grid[k + 1]) for k in range(len(grid) - 1) if vals[k] * vals[k + 1] < 0]
    return np.array(roots[:n])


@pytest.mark.parametrize("scale", [0.0, 0.5, 3.0])
def test_payload_scale_follows_beam_theory(scale):
    nominal = paper_platform()
    link0, mu0 = nominal.link, nominal.notes["tip_mass_ratio"]
    case = expand_cases(parse_spec(f"[plant]\npayload_scale = {scale}\n"))[0]
    link = case_plant(case.params, case.base).link
    # frequencies move like (beta_i L)^2 of the clamped beam with the new tip mass
    ratio = (beam_roots(mu0 * scale, 4) / beam_roots(mu0, 4)) ** 2
    np.testing.assert_allclose(link.omega_rad_s / link0.omega_rad_s, ratio, rtol=1e-8)
    # the inertia the link shows the hub, sum gamma_i^2 = rho L^3 (1/3 + mu) (4 modes carry all but 0.1 %)
    np.testing.assert_allclose(
        np.sum(link.gamma**2) / np.sum(link0.gamma**2), (1 / 3 + mu0 * scale) / (1 / 3 + mu0), rtol=2e-3
    )
    np.testing.assert_array_equal(link.zeta, link0.zeta)


def test_frequency_and_damping_scales_move_the_braked_poles():
    """Poles of the braked rig (python-control) sit at the scaled w_i, zeta_i; hub inertia unchanged."""
    text = "[plant]\nfrequency_scale = 1.1\nfrequency_scale_3 = 0.9\ndamping_scale = 2.0\ndamping_scale_2 = 0.5\n"
    case = expand_cases(parse_spec(text))[0]
    plant = case_plant(case.params, case.base)
    link0 = paper_platform().link
    w_expected = link0.omega_rad_s * np.array([1.1, 1.1, 0.99, 1.1])
    z_expected = link0.zeta * np.array([2.0, 1.0, 2.0, 2.0])
    poles = ct.poles(plant.linear_ss(locked=True))
    poles = poles[poles.imag > 0]
    poles = poles[np.argsort(np.abs(poles))]
    np.testing.assert_allclose(np.abs(poles), np.sort(w_expected), rtol=1e-9)
    order = np.argsort(w_expected)
    np.testing.assert_allclose(-poles.real / np.abs(poles), z_expected[order], rtol=1e-7)
    # link inertia seen by the hub at low frequency: sum k_i / w_i^2 with k_i = -c_i gamma_i
    lnk = plant.link
    np.testing.assert_allclose(
        np.sum(-lnk.coupling_N_m * lnk.gamma / lnk.omega_rad_s**2),
        np.sum(-link0.coupling_N_m * link0.gamma / link0.omega_rad_s**2),
        rtol=1e-12,
    )


def test_decoupling_stays_nominal_unless_swept():
    case = expand_cases(parse_spec("[grid.plant]\nJ0_kg_m2 = [0.2]\n"))[0]
    plant = case_plant(case.params, case.base)
    assert plant.motor.J0_kg_m2 == 0.2
    assert case_controller(case.params, case.base).params.decoupling_V_per_N_m == pytest.approx(1 / (39.26 * 0.1))
    text = "[plant]\nJ0_kg_m2 = 0.2\n[controller]\ndecoupling_V_per_N_m = 0.127\n"
    matched = expand_cases(parse_spec(text))[0]
    assert case_controller(matched.params, matched.base).params.decoupling_V_per_N_m == 0.127


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[plant]\nJ0_kg_m2 = -0.1\n", "J0_kg_m2 must be a positive"),
        ("[plant]\npayload_scale = -1.0\n", "plant.payload_scale must be"),
        ("[plant]\nfrequency_scale_2 = 0.0\n", "plant.frequency_scale_2 must be positive"),
        ("[plant]\ndamping_scale = -1.0\n", "plant.damping_scale_1 must be >= 0"),
        ("[controller]\nKc = -1.0\n", "outer.Kc must be a positive finite number"),
        ("[controller.switching]\nmu = 0.0\n", "switching.mu must be a positive finite number"),
    ],
)
def test_bad_values_fail_their_case_with_the_field_named(text, message):
    (row,) = evaluate_chunk(expand_cases(parse_spec(text + "[scenario]\nduration_s = 0.01\n")))
    assert row["error"].startswith("ValueError: ") and message in row["error"]
    assert all(math.isnan(row[k]) for k in row if k not in ("case_index", "error"))


# both switching rules (eq. 20 alone switches early), stick-slip, two set-points, failing cases
BATCH_SPEC = """
[scenario]
reference_rad = [[0.0, 0.3], [0.5, 0.35]]
duration_s = 4.0
sample_time_s = 1e-3
[grid.plant]
coulomb_friction_N_m = [0.0, 0.05]
J0_kg_m2 = [0.1, -0.1]
[grid.controller.switching]
rule = ["paper", "guarded"]
"""


def test_compiled_batch_gives_the_rows_of_the_reference_simulator():
    """evaluate_chunk (compiled kernel) vs simulate + run_metrics, case by case, and chunking independence."""
    cases = expand_cases(parse_spec(BATCH_SPEC))
    batch = evaluate_chunk_batch(cases)
    python = evaluate_chunk_python(cases)
    np.testing.assert_equal(evaluate_chunk(cases), batch)  # the sweep runs the compiled kernel
    assert [r["error"] for r in batch] == [r["error"] for r in python]
    assert sum(r["error"] is None for r in batch) == 4
    assert any(not math.isnan(r["switch_time_s"]) for r in python)  # both stages are exercised
    assert any(not math.isnan(r["settling_time_s"]) for r in python)
    for b, p in zip(batch, python):
        assert b["case_index"] == p["case_index"]
        # sample-time events agree exactly; continuous figures to rounding of the kernel's sums
        np.testing.assert_array_equal(
            [b["switch_time_s"], b["settling_time_s"]], [p["switch_time_s"], p["settling_time_s"]]
        )
        for name in ("residual_v_tip_m_s", "final_error_rad", "peak_V_m", "peak_V_p"):
            np.testing.assert_allclose(b[name], p[name], rtol=0, atol=1e-9, err_msg=name)
    # a case's row does not depend on the chunk it runs in
    alone = [row for case in cases for row in evaluate_chunk_batch([case])]
    np.testing.assert_equal(alone, batch)
