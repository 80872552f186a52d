"""How the kernel's cost grows with the number of modes and the maneuver's duration (``bench/run.py``).

Modes: the Euler-Bernoulli truth rig's plant (``truth_rig(n_modes=N).plant``, calibrated
to the paper's platform) with 4, 8, 12 and 30 modes, the paper's controller with stage 2
off (at K_p = 153 stage 2 destabilises beam mode 5 when more than 4 modes are modelled,
docs/design.md; the per-sample work is the same, and the run stays finite), a 0.5 rad
move over 10 s. Each is timed through ``flexlink.simulate`` (end to end, after a
warm-up) and as the kernel call alone, next to the plain C loop of the same case
compiled now (CPU time of the process, median). Duration: the paper maneuver over 2.5-40 s.
"""

from __future__ import annotations

import statistics
import time

from baselines import STEP_RAD, bench_c

import flexlink
from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller, paper_controller_parameters
from flexlink.model.platform import paper_platform
from flexlink.model.truth import truth_rig
from flexlink.sim.batch import compile_case

MODES = (4, 8, 12, 30)
DURATIONS_S = (2.5, 5.0, 10.0, 20.0, 40.0)


def _median_kernel_s(plant, make_controller, duration_s: float, repeats: int) -> tuple[float, float]:
    """(kernel alone, ``flexlink.simulate`` end to end) median CPU seconds of this process."""
    case = compile_case(plant, make_controller(), STEP_RAD, duration_s)
    case.copy().run(record=False)
    kernel = []
    for _ in range(repeats):
        run = case.copy()
        t0 = time.process_time()
        run.run(record=False)
        kernel.append(time.process_time() - t0)
    e2e = []
    for _ in range(repeats):
        ctrl = make_controller()
        t0 = time.process_time()
        flexlink.simulate(plant, ctrl, STEP_RAD, duration_s)
        e2e.append(time.process_time() - t0)
    return statistics.median(kernel), statistics.median(e2e)


def bench_modes(repeats: int) -> dict:
    params = paper_controller_parameters()

    def make():
        return TwoStageController(params, stage2_enabled=False)

    rows = []
    for n_modes in MODES:
        plant = truth_rig(n_modes=n_modes).plant
        kernel_s, e2e_s = _median_kernel_s(plant, make, 10.0, repeats)
        c = bench_c(max(repeats, 30), plant, make(), 10.0)
        rows.append(
            {
                "n_modes": n_modes,
                "n_states": plant.n_states,
                "kernel_s": kernel_s,
                "simulate_s": e2e_s,
                "c_loop_s": c.get("cpu_median_s", float("nan")),
                "kernel_ns_per_sample": kernel_s / 10_001 * 1e9,
            }
        )
    base = rows[0]
    for row in rows:
        row["kernel_over_c"] = row["kernel_s"] / row["c_loop_s"]
        row["simulate_over_4_modes"] = row["simulate_s"] / base["simulate_s"]
        row["kernel_over_4_modes"] = row["kernel_s"] / base["kernel_s"]
        row["state_dim_squared_over_4_modes"] = (row["n_states"] / base["n_states"]) ** 2
    return {"controller": "paper, stage 2 off", "plant": "truth_rig(n_modes=N).plant", "rows": rows}


def bench_durations(repeats: int) -> dict:
    plant = paper_platform()
    rows = []
    for duration_s in DURATIONS_S:
        kernel_s, e2e_s = _median_kernel_s(plant, paper_controller, duration_s, repeats)
        rows.append({"duration_s": duration_s, "kernel_s": kernel_s, "simulate_s": e2e_s})
    ref = next(r for r in rows if r["duration_s"] == 10.0)
    for row in rows:
        row["kernel_us_per_simulated_s"] = row["kernel_s"] / row["duration_s"] * 1e6
        row["simulate_over_10s"] = row["simulate_s"] / ref["simulate_s"]
    return {"rows": rows}
