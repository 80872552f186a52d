"""Per-plant set-up: dyadic propagators against scipy, ordered sums, the set-up cache, the compile notice."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm

from flexlink.control.paper import paper_controller
from flexlink.model.platform import paper_platform
from flexlink.sim import flatten, jit_cache, propagators
from flexlink.sim.simulator import simulate, simulate_reference
from flexlink.sim.stepper import HybridStepper

TS = 1e-3


@pytest.mark.parametrize("locked", [False, True])
def test_dyadic_propagators_match_scipy_expm_at_every_level(locked):
    plant = paper_platform()
    a, b = plant.matrices(locked)
    levels = 20
    phis, gams = propagators.dyadic_propagators(a, b, TS, levels)
    n, m = b.shape
    for k in range(levels + 1):
        aug = np.zeros((n + m, n + m))
        aug[:n, :n], aug[:n, n:] = a, b
        e = expm(aug * (TS / 2**k))
        np.testing.assert_allclose(phis[k], e[:n, :n], rtol=0, atol=1e-13 * np.abs(e[:n, :n]).max())
        # Gamma_k shrinks like 2^-k: compare relative to its own size
        np.testing.assert_allclose(gams[k], e[:n, n:], rtol=0, atol=1e-12 * np.abs(e[:n, n:]).max())


def test_dyadic_propagators_of_a_stiff_plant_need_extra_halvings():
    """|A| Ts >> 1 (a 30-mode beam): the series starts below the finest level and still matches expm."""
    rng = np.random.default_rng(3)
    a = np.diag(-rng.uniform(1e3, 5e5, size=6)) + rng.normal(scale=10.0, size=(6, 6))
    b = rng.normal(size=(6, 3))
    phis, gams = propagators.dyadic_propagators(a, b, 1e-2, 4)
    aug = np.zeros((9, 9))
    aug[:6, :6], aug[:6, 6:] = a, b
    for k in range(5):
        e = expm(aug * (1e-2 / 2**k))
        np.testing.assert_allclose(phis[k], e[:6, :6], rtol=0, atol=1e-12)
        np.testing.assert_allclose(gams[k], e[:6, 6:], rtol=0, atol=1e-12 * np.abs(e[:6, 6:]).max())


def test_row_sums_add_each_row_left_to_right():
    rng = np.random.default_rng(0)
    for n in (1, 3, 10, 26):
        m = rng.normal(size=(5, n)) * 10.0 ** rng.integers(-8, 8, size=(5, n))
        v = rng.normal(size=n) * 10.0 ** rng.integers(-8, 8, size=n)
        expected = []
        for row in m:
            acc = float(row[0]) * float(v[0])
            for j in range(1, n):
                acc += float(row[j]) * float(v[j])
            expected.append(acc)
        assert row_list(propagators.row_sums(m, v)) == expected


def row_list(a):
    return [float(x) for x in a]


def test_the_same_plant_built_again_hits_the_cache():
    flatten.clear_setup_cache()
    ts = paper_controller().sample_time_s
    first = flatten.kernel_plant(paper_platform(), ts, 20, None)
    again = flatten.kernel_plant(paper_platform(), ts, 20, None)  # a new object with equal parameters
    assert all(x is y for x, y in zip(first, again, strict=True))
    assert (
        HybridStepper(paper_platform(), ts).propagators[0][0] is HybridStepper(paper_platform(), ts).propagators[0][0]
    )


@pytest.mark.parametrize(
    "change",
    [
        lambda p: replace(p, link=replace(p.link, omega_rad_s=p.link.omega_rad_s * (1 + 1e-12))),
        lambda p: replace(p, motor=replace(p.motor, coulomb_friction_N_m=0.021)),
        lambda p: replace(p, motor=replace(p.motor, V_m_max=0.8)),
        lambda p: replace(p, link=replace(p.link, phi_tip_m=p.link.phi_tip_m * 1.01)),
        lambda p: replace(p, vibrometer_window_rad=0.02),
    ],
    ids=["frequency", "friction", "drive_limit", "tip_output", "window"],
)
def test_a_changed_parameter_never_hits_the_cache(change):
    """Each change must give the run of a cold cache for the changed plant, not the cached one."""
    signals = ("theta_t", "V_m", "stage", "v_tip_valid")
    base = paper_platform()
    changed = change(base)
    base_run = simulate(base, paper_controller(), 0.5, 3.0)  # the base plant is cached now
    warm = simulate(changed, paper_controller(), 0.5, 3.0)
    flatten.clear_setup_cache()
    cold = simulate_reference(changed, paper_controller(), 0.5, 3.0)
    for signal in signals:
        np.testing.assert_array_equal(getattr(warm, signal), getattr(cold, signal), err_msg=signal)
    # the change matters, so the check above could catch a stale entry
    assert any(not np.array_equal(getattr(warm, s), getattr(base_run, s)) for s in signals)


def test_a_different_sample_time_is_a_different_entry():
    plant = paper_platform()
    a = flatten.kernel_plant(plant, 1e-3, 20, None)[0]
    b = flatten.kernel_plant(plant, 2e-3, 20, None)[0]
    expected = expm(plant.matrices(False)[0] * 2e-3)
    np.testing.assert_allclose(b[0, 0].T, expected, rtol=0, atol=1e-13)
    assert not np.allclose(a[0, 0], b[0, 0])


def test_the_cache_is_bounded():
    flatten.clear_setup_cache()
    base = paper_platform()
    for i in range(propagators.CACHE_SIZE + 5):
        plant = replace(base, link=replace(base.link, omega_rad_s=base.link.omega_rad_s * (1 + i * 1e-6)))
        HybridStepper(plant, TS)
    assert len(propagators._CACHE) == propagators.CACHE_SIZE


PROBE = """
import json
from flexlink.sim import jit_cache
print(json.dumps({"cached": jit_cache.is_cached("run_case"), "batch": jit_cache.is_cached("run_cases")}))
"""


def test_a_cold_numba_cache_is_detected(tmp_path):
    """An empty NUMBA_CACHE_DIR has no machine code: the notice would be given (nothing is compiled here)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", PROBE], check=True, capture_output=True, text=True, env=env)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"cached": False, "batch": False}


def test_the_compile_notice_is_silent_when_the_kernel_is_there():
    simulate(paper_platform(), paper_controller(), 0.5, 0.1)  # compiled or loaded in this process
    seen: list[str] = []
    jit_cache.set_compile_notice(seen.append)
    try:
        jit_cache._checked.clear()
        jit_cache.before_kernel("run_case")
    finally:
        jit_cache.set_compile_notice(None)
    assert seen == []
    assert jit_cache.is_cached("run_case")
    message = jit_cache.compile_message("run_case")
    assert message.startswith("compiling the simulation kernel, once per install, about ") and "\n" not in message


def _plants_for_matrices():
    from flexlink.model.truth import truth_rig

    base = paper_platform()
    pea = replace(base, link=replace(base.link, hub_pea_N_m_per_V=0.004, strain_pea_N_m_per_V=0.002))
    return [base, pea, truth_rig(n_modes=8).plant, truth_rig(n_modes=2).plant]


def test_batch_kernel_builds_the_plant_matrices_of_the_model():
    """What a batch packs per plant is numbers; the kernel's matrices equal FlexibleLinkPlant's bit for bit."""
    from flexlink.sim import kernel as K

    plants = _plants_for_matrices()
    n_modes, model, modal, plant_f = flatten.plant_parameters(plants)
    for i, plant in enumerate(plants):
        m = int(n_modes[i])
        n = 2 + 2 * m
        for locked in (False, True):
            a, b = np.zeros((n, n)), np.zeros((n, 3))
            K.plant_matrices(model[i], np.ascontiguousarray(modal[i, :, :m]), plant_f[i], m, locked, a, b)
            a_ref, b_ref = plant.matrices(locked)
            np.testing.assert_array_equal(a, a_ref, strict=True)
            np.testing.assert_array_equal(b, b_ref, strict=True)
        c, d = np.zeros((4, n)), np.zeros(4)
        K.output_matrices(model[i], np.ascontiguousarray(modal[i, :, :m]), plant_f[i], m, c, d)
        c_ref, d_ref = plant.output_matrices()
        np.testing.assert_array_equal(c, c_ref, strict=True)
        np.testing.assert_array_equal(d, d_ref[:, 1], strict=True)
