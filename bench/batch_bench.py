"""10,000 payload and friction variants through ``simulate_batch``, and the batch's peak memory (``bench/run.py``)."""

from __future__ import annotations

import gc
import json
import resource
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from baselines import DURATION_S, METRICS, STEP_RAD

from flexlink.control.paper import paper_controller
from flexlink.model.platform import paper_platform
from flexlink.sim.batch import compile_case, flatten_batch, simulate_batch
from flexlink.sim.metrics import run_metrics
from flexlink.sim.simulator import simulate


def variant_plants(n_cases: int, seed: int = 0) -> list:
    """Payload and friction variants of the paper's rig.

    Payload: modal frequencies scaled by ``1/sqrt(1 + dm)``, ``dm ~ U(-0.2, 0.5)``;
    Coulomb friction ``~ U(0, 0.04) N m``, static friction ``Coulomb * U(1, 1.5)``.
    """
    rng = np.random.default_rng(seed)
    base = paper_platform()
    plants = []
    for i in range(n_cases):
        dm = rng.uniform(-0.2, 0.5)
        fc = rng.uniform(0.0, 0.04)
        fs = fc * rng.uniform(1.0, 1.5)
        link = replace(base.link, omega_rad_s=base.link.omega_rad_s / np.sqrt(1.0 + dm))
        motor = replace(base.motor, coulomb_friction_N_m=fc, static_friction_N_m=fs)
        plants.append(replace(base, link=link, motor=motor, name=f"variant-{i}"))
    return plants


def _cpu_seconds() -> float:
    """CPU time of this process and its finished children (user + system) [s]."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def kernel_per_case_s(plants: list, n: int) -> float:
    """Mean CPU time of the kernel alone (set-up excluded) on the first ``n`` variants, run one after the other."""
    cases = [compile_case(plant, paper_controller(), STEP_RAD, DURATION_S) for plant in plants[:n]]
    t0 = time.process_time()
    for case in cases:
        case.run(record=False)
    return (time.process_time() - t0) / len(cases)


def bench_batch(n_cases: int, n_workers: int, backends: list[str]) -> dict:
    t0 = time.perf_counter()
    plants = variant_plants(n_cases)
    build_s = time.perf_counter() - t0
    controller = paper_controller()
    simulate_batch(plants[:8], controller, STEP_RAD, DURATION_S, n_workers=n_workers)  # warm-up
    out: dict = {"n_cases": n_cases, "n_workers": n_workers, "build_plants_s": build_s}
    t0 = time.perf_counter()
    flatten_batch(plants, controller, STEP_RAD, DURATION_S)
    out["pack_s"] = time.perf_counter() - t0
    out["kernel_alone_per_case_s"] = kernel_per_case_s(plants, 300)
    result = None
    out["backends"] = backends
    for backend in backends:
        gc.collect()
        cpu0 = _cpu_seconds()
        t0 = time.perf_counter()
        result = simulate_batch(plants, controller, STEP_RAD, DURATION_S, n_workers=n_workers, backend=backend)
        wall = time.perf_counter() - t0
        cpu = _cpu_seconds() - cpu0
        out[backend] = {
            "wall_s": wall,
            "cpu_s": cpu,
            "cases_per_s": n_cases / wall,
            "cpu_per_case_over_kernel_alone": cpu / n_cases / out["kernel_alone_per_case_s"],
        }
    # spot check against the pure-Python reference
    worst = 0.0
    for i in range(3):
        ref = run_metrics(simulate(plants[i], paper_controller(), STEP_RAD, DURATION_S, engine="reference")).as_dict()
        for name in METRICS:
            a, b = ref[name], float(getattr(result, name)[i])
            if not (np.isnan(a) and np.isnan(b)):
                worst = max(worst, abs(a - b))
    out["max_abs_metric_diff_vs_reference_3_cases"] = worst
    out["switched_fraction"] = float(np.mean(np.isfinite(result.switch_time_s)))
    return out


def memory_child(n_cases: int, n_workers: int) -> dict:
    """Run in a child process: peak RSS of the 10,000-case batch without series."""
    import tracemalloc

    plants = variant_plants(n_cases)
    controller = paper_controller()
    simulate_batch(plants[:2], controller, STEP_RAD, DURATION_S, n_workers=1)  # load the cached kernel
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    tracemalloc.start()
    simulate_batch(plants, controller, STEP_RAD, DURATION_S, n_workers=n_workers)
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {
        "n_cases": n_cases,
        "maxrss_MB": peak,
        "maxrss_before_batch_MB": before,
        "tracemalloc_peak_during_batch_MB": traced_peak / 2**20,
    }


def bench_memory(n_cases: int, n_workers: int) -> dict:
    cmd = [
        sys.executable,
        str(Path(__file__).resolve().parent / "run.py"),
        "--memory-child",
        str(n_cases),
        "--workers",
        str(n_workers),
    ]
    proc = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])
