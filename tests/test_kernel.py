"""The compiled kernel (``simulate``'s default) against the pure-Python reference loop, scenario by scenario."""

from __future__ import annotations

import json
import math
import random
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm

from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller, paper_controller_parameters
from flexlink.control.parameters import SwitchingParameters
from flexlink.model.platform import paper_platform
from flexlink.model.truth import truth_rig
from flexlink.sim import flatten
from flexlink.sim import kernel as K
from flexlink.sim.batch import simulate_compiled
from flexlink.sim.simulator import IdealSensors, simulate, simulate_reference
from flexlink.sim.stepper import HybridStepper

FLOAT_SIGNALS = ("theta_m", "theta_t", "gamma_coup", "v_tip", "V_m", "V_p", "reference", "t")
DISCRETE_SIGNALS = ("v_tip_valid", "brake", "stage")


def _plant(coulomb=0.02, static=None, V_m_max=10.0, n_modes=4, hub_pea=0.0, strain_pea=0.0):
    plant = paper_platform(coulomb_friction_N_m=coulomb, V_m_max=V_m_max)
    if hub_pea or strain_pea:
        link = replace(plant.link, hub_pea_N_m_per_V=hub_pea, strain_pea_N_m_per_V=strain_pea)
        plant = replace(plant, link=link)
    if static is not None:
        plant = replace(plant, motor=replace(plant.motor, static_friction_N_m=static))
    if n_modes < plant.link.n_modes:
        link = plant.link
        fields = ("omega_rad_s", "zeta", "gamma", "coupling_N_m", "pea_gain_per_V", "phi_tip_m")
        plant = replace(plant, link=replace(link, **{f: getattr(link, f)[:n_modes] for f in fields}))
    return plant


def _controller(rule="guarded", stage2=True, V_p_max=100.0):
    params = paper_controller_parameters(switching=SwitchingParameters(rule=rule))
    return TwoStageController(replace(params, V_p_max=V_p_max), stage2_enabled=stage2)


# name: (plant, controller factory, reference, duration_s, extra simulate kwargs)
SCENARIOS = {
    "guarded_both_stages": (_plant(), _controller, 0.5, 6.0, {}),
    "paper_rule": (_plant(), lambda: _controller("paper"), 0.5, 4.0, {}),
    "frictionless": (_plant(coulomb=0.0), _controller, 0.5, 6.0, {}),
    "static_above_coulomb": (_plant(coulomb=0.02, static=0.06), _controller, 0.3, 6.0, {}),
    "setpoints_retarget_and_during_stage2": (
        _plant(),
        _controller,
        [(0.0, 0.5), (0.8, 0.45), (4.2, 0.2), (4.2, 0.25)],
        9.0,
        {},
    ),
    "pea_torque_on_hub_and_strain_gauge": (
        _plant(static=0.03, hub_pea=0.004, strain_pea=0.002),
        _controller,
        0.5,
        6.0,
        {},
    ),
    "stage2_disabled": (_plant(), lambda: _controller(stage2=False), 0.5, 5.0, {}),
    "saturation_V_m": (_plant(V_m_max=6.0), _controller, 6.0, 3.0, {}),
    "saturation_V_p": (_plant(), lambda: _controller(V_p_max=0.3), 0.5, 5.0, {}),
    "command_delay": (_plant(), _controller, 0.5, 6.0, {"command_delay_samples": 3}),
    "two_modes_late_setpoint": (_plant(n_modes=2), _controller, [(0.5, -0.4)], 6.0, {}),
    "physical_8_modes_friction_brake": (
        replace(
            truth_rig(n_modes=8).plant,
            motor=replace(truth_rig(n_modes=8).plant.motor, coulomb_friction_N_m=0.03, static_friction_N_m=0.05),
        ),
        _controller,
        [(0.0, 0.4), (5.0, -0.1)],
        9.0,
        {},
    ),
    "physical_12_modes": (truth_rig(n_modes=12).plant, lambda: _controller("paper"), 0.3, 4.0, {}),
    "initial_state_and_window": (
        _plant(),
        _controller,
        0.2,
        5.0,
        {"x0": np.array([0.05, 0.0, 0.001, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), "sensors": IdealSensors(0.02)},
    ),
}


def _max_diff(a, b):
    return float(np.max(np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))))


@pytest.fixture(scope="module")
def runs():
    """Each scenario through the reference, ``simulate``'s default and ``simulate_compiled(exact=False)``."""
    out = {}
    for name, (plant, make, reference, duration_s, kwargs) in SCENARIOS.items():
        ref_ctrl, default_ctrl, fast_ctrl = make(), make(), make()
        ref = simulate(plant, ref_ctrl, reference, duration_s, engine="reference", **kwargs)
        default = simulate(plant, default_ctrl, reference, duration_s, **kwargs)
        stepper = HybridStepper(plant, 1e-3)
        fast = simulate_compiled(plant, fast_ctrl, reference, duration_s, stepper=stepper, exact=False, **kwargs)
        out[name] = (ref, default, fast, ref_ctrl, default_ctrl, fast_ctrl)
    return out


@pytest.mark.parametrize("name", SCENARIOS)
def test_default_simulate_is_bit_identical_to_the_reference(runs, name):
    ref, default, fast, ref_ctrl, default_ctrl, fast_ctrl = runs[name]
    for run in (default, fast):
        for signal in FLOAT_SIGNALS + DISCRETE_SIGNALS:
            a, b = getattr(ref, signal), getattr(run, signal)
            assert a.dtype == b.dtype, signal
            np.testing.assert_array_equal(a, b, err_msg=signal, strict=True)  # every bit, not a tolerance
    assert default_ctrl.state == ref_ctrl.state  # the controller is left where the reference leaves it
    assert fast_ctrl.state == ref_ctrl.state


def test_the_default_engine_is_the_kernel(monkeypatch):
    from flexlink.sim import batch

    calls = []
    real = batch.simulate_compiled
    monkeypatch.setattr(batch, "simulate_compiled", lambda *a, **k: calls.append(a) or real(*a, **k))
    plant = _plant()
    simulate(plant, paper_controller(), 0.5, 0.2)
    assert len(calls) == 1
    simulate(plant, paper_controller(), 0.5, 0.2, engine="reference")
    assert len(calls) == 1
    with pytest.raises(ValueError, match="engine"):
        simulate(plant, paper_controller(), 0.5, 0.2, engine="fast")


def test_unsupported_arguments_fall_back_with_one_notice(caplog):
    from flexlink.sim import simulator

    class ScaledSensors:
        """Reads theta_m 1 % high: not something the kernel compiles."""

        def measure(self, k, theta_m, gamma_coup, theta_t, v_tip, aim_rad):
            from flexlink.control.controller import Measurement

            return Measurement(1.01 * theta_m, gamma_coup, 0.0, False)

    simulator._noticed.clear()
    plant = _plant()
    with caplog.at_level("WARNING", logger="flexlink.sim"):
        a = simulate(plant, paper_controller(), 0.5, 0.3, sensors=ScaledSensors())
        b = simulate(plant, paper_controller(), 0.5, 0.3, sensors=ScaledSensors())
    notices = [r for r in caplog.records if r.name == "flexlink.sim"]
    assert len(notices) == 1 and "ScaledSensors" in notices[0].getMessage()
    assert "\n" not in notices[0].getMessage() and "reference" in notices[0].getMessage()
    ref = simulate_reference(plant, paper_controller(), 0.5, 0.3, sensors=ScaledSensors())
    np.testing.assert_array_equal(a.V_m, ref.V_m)
    np.testing.assert_array_equal(b.V_m, ref.V_m)
    # the sensors matter: the 1 % bias changes the commands the ideal run gives
    assert np.max(np.abs(a.V_m - simulate(plant, paper_controller(), 0.5, 0.3).V_m)) > 1e-3


def test_scenarios_cover_what_they_claim(runs):
    """Guard against scenarios that silently stop exercising their feature."""
    stages = {name: set(np.unique(r[0].stage).tolist()) for name, r in runs.items()}
    assert {1, 2, 3, 4} <= stages["guarded_both_stages"]
    assert 3 not in stages["stage2_disabled"] and 4 in stages["stage2_disabled"]
    ref = runs["setpoints_retarget_and_during_stage2"][0]
    assert ref.stage[round(4.2 / 1e-3) - 1] == 3 and ref.stage[round(4.2 / 1e-3)] == 1  # new move from stage 2
    assert np.max(np.abs(runs["saturation_V_m"][0].V_m)) == 10.0  # controller limit; the rig clips at 6 V
    assert np.max(np.abs(runs["saturation_V_p"][0].V_p)) == 0.3
    early = runs["paper_rule"][0].switch_time_s
    assert early < runs["guarded_both_stages"][0].switch_time_s  # eq. (20) alone fires early (docs/paper-notes.md)
    pea = runs["pea_torque_on_hub_and_strain_gauge"][0]
    assert np.max(np.abs(pea.V_p)) > 0.1  # stage 2 drives the PEA while the hub term is active
    static = runs["static_above_coulomb"][0]
    assert np.sum((np.diff(static.theta_m) == 0.0) & (static.stage[1:] == 1)) > 100  # sticks while driven


def test_continuing_from_the_controller_state():
    plant = _plant()
    stepper = HybridStepper(plant, 1e-3)
    ref_ctrl, ker_ctrl = paper_controller(), paper_controller()
    simulate_reference(plant, ref_ctrl, 0.5, 3.0, stepper=stepper)
    simulate_compiled(plant, ker_ctrl, 0.5, 3.0, stepper=stepper)
    assert ker_ctrl.state == ref_ctrl.state
    ref = simulate_reference(plant, ref_ctrl, 0.5, 3.0, stepper=stepper)  # the rig restarts at rest, not the controller
    ker = simulate_compiled(plant, ker_ctrl, 0.5, 3.0, stepper=stepper)
    np.testing.assert_array_equal(ref.V_m, ker.V_m)
    np.testing.assert_array_equal(ref.stage, ker.stage)


def test_bad_input_is_rejected_like_simulate():
    plant, ctrl = _plant(), paper_controller()

    class NoisySensors:
        def measure(self, *args):
            raise AssertionError

    with pytest.raises(ValueError, match="supports None, IdealSensors and TruthSensors, got NoisySensors"):
        simulate_compiled(plant, ctrl, 0.5, 1.0, sensors=NoisySensors())
    with pytest.raises(ValueError, match="duration_s"):
        simulate_compiled(plant, ctrl, 0.5, -1.0)
    with pytest.raises(ValueError, match="command_delay_samples"):
        simulate_compiled(plant, ctrl, 0.5, 1.0, command_delay_samples=1.5)
    with pytest.raises(ValueError, match="x0"):
        simulate_compiled(plant, ctrl, 0.5, 1.0, x0=np.zeros(3))


@pytest.mark.parametrize("locked", [False, True])
@pytest.mark.parametrize("n_modes", [4, 1])
def test_kernel_propagators_match_scipy_expm(locked, n_modes):
    plant = _plant(n_modes=n_modes)
    a, b = plant.matrices(locked)
    levels, dt = 20, 1e-3
    phis_t = np.empty((levels + 1, a.shape[0], a.shape[0]))
    gams = np.empty((levels + 1, a.shape[0], b.shape[1]))
    K.dyadic_propagators(a, b, dt, phis_t, gams)
    phis = phis_t.transpose(0, 2, 1)
    n, m = b.shape
    for k in (0, 1, 5, 12, levels):
        aug = np.zeros((n + m, n + m))
        aug[:n, :n], aug[:n, n:] = a, b
        e = expm(aug * (dt / 2**k))
        np.testing.assert_allclose(phis[k], e[:n, :n], rtol=0, atol=1e-13 * np.abs(e[:n, :n]).max())
        np.testing.assert_allclose(gams[k], e[:n, n:], rtol=0, atol=1e-13 * np.abs(e[:n, n:]).max())


def test_window_sum_is_pythons_sum():
    rng = random.Random(5)
    for _ in range(200):
        n = rng.randint(1, 12)
        values = [abs(rng.gauss(0, 1)) * 10 ** rng.randint(-8, 2) for _ in range(n)]
        head = rng.randrange(n)
        ring = np.empty(n)
        for i, v in enumerate(values):
            ring[(head + i) % n] = v
        assert K.window_sum(ring, head, n, n, flatten.COMPENSATED_SUM) == sum(values)


def test_kernel_functions_release_the_gil():
    for fn in (K.run_case, K.run_cases, K.controller_step, K.advance):
        assert fn.targetoptions["nogil"] is True


CACHE_PROBE = """
import json, time
t0 = time.perf_counter()
from flexlink.control.paper import paper_controller
from flexlink.model.platform import paper_platform
from flexlink.sim import kernel as K
from flexlink.sim.batch import simulate_compiled
simulate_compiled(paper_platform(), paper_controller(), 0.5, 0.05)
stats = K.run_case.stats
print(json.dumps({"hits": sum(stats.cache_hits.values()), "misses": sum(stats.cache_misses.values()),
                  "cache_path": stats.cache_path, "seconds": time.perf_counter() - t0}))
"""


def test_jit_cache_is_reused_by_a_second_process():
    def probe():
        out = subprocess.run([sys.executable, "-c", CACHE_PROBE], check=True, capture_output=True, text=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    first = probe()
    from pathlib import Path

    index_files = list(Path(first["cache_path"]).glob("kernel.run_case-*.nbi"))
    assert index_files, f"no numba index file for run_case in {first['cache_path']}"
    second = probe()
    assert second["hits"] >= 1 and second["misses"] == 0
    print(f"first process {first['seconds']:.2f} s, second {second['seconds']:.2f} s (compile cached)")
    assert math.isfinite(second["seconds"])
