"""Latency of the pure-Python ``TwoStageController.step`` (``bench/run.py``)."""

from __future__ import annotations

import time

import numpy as np

from flexlink.control.controller import Measurement
from flexlink.control.paper import paper_controller
from flexlink.model.platform import paper_platform
from flexlink.sim.simulator import simulate


def bench_step() -> dict:
    """Replay the sensor readings of a 22 s, 4-move run into a fresh controller, timing each ``step``."""
    plant = paper_platform()
    schedule = [(0.0, 0.5), (5.5, 0.0), (11.0, -0.3), (16.5, 0.2)]
    duration_s = 22.0
    ref = simulate(plant, paper_controller(), schedule, duration_s)
    ts = ref.sample_time_s
    readings = [
        Measurement(
            float(ref.theta_m[k]),
            float(ref.gamma_coup[k]),
            float(ref.v_tip[k]) if ref.v_tip_valid[k] else 0.0,
            bool(ref.v_tip_valid[k]),
        )
        for k in range(ref.t.size)
    ]
    controller = paper_controller()
    step = controller.step
    ns = np.empty(ref.t.size, dtype=np.int64)
    stages = np.empty(ref.t.size, dtype=np.int8)
    clock = time.perf_counter_ns
    next_sp = 0
    for k, m in enumerate(readings):
        while next_sp < len(schedule) and schedule[next_sp][0] <= k * ts + 1e-12:
            controller.set_reference(schedule[next_sp][1])
            next_sp += 1
        t0 = clock()
        cmd = step(m)
        ns[k] = clock() - t0
        stages[k] = cmd.stage
    overhead = min(-clock() + clock() for _ in range(1000))  # back-to-back reads
    us = ns / 1e3
    by_stage = {}
    for name, code in (("STAGE1", 1), ("BRAKE", 2), ("STAGE2", 3), ("DONE", 4)):
        sel = us[stages == code]
        if sel.size:
            by_stage[name] = {
                "calls": int(sel.size),
                "median_us": float(np.median(sel)),
                "p99_us": float(np.percentile(sel, 99)),
            }
    active = us[(stages == 1) | (stages == 3)]
    return {
        "calls": int(us.size),
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
        "stage1_stage2_only": {
            "calls": int(active.size),
            "median_us": float(np.median(active)),
            "p99_us": float(np.percentile(active, 99)),
        },
        "by_stage": by_stage,
        "timer_overhead_ns": int(overhead),
        "replay_matches_reference_stages": bool(np.array_equal(stages, ref.stage)),
    }
