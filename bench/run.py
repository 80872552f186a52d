"""flexlink performance benchmarks: ``python bench/run.py [--json]``.

One run measures, on this machine:

1. one 10 s paper maneuver (0.5 rad step) with the compiled kernel (after warm-up,
   median of repeats): the kernel call alone and ``simulate_compiled`` end to end;
2. the same loop with python-control's ``input_output_response`` as a user would write
   it (continuous nonlinear plant per sample, the Python controller between samples),
   over a shorter horizon and scaled to 10 s;
3. a plain C version of the same discrete loop, generated from the plant/controller
   numbers, compiled with ``cc -O2`` and timed in C with ``clock_gettime``;
4. 10,000 batch variants (payload and friction) on 2 workers, per backend;
5. median and p99 latency of the pure-Python ``TwoStageController.step``;
6. peak memory of a child process running the 10,000-case batch without series.

Ratios are printed next to the times, and each performance target is checked.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from flexlink.control.controller import Measurement
from flexlink.control.paper import paper_controller
from flexlink.model.platform import paper_platform
from flexlink.sim.batch import compile_case, simulate_batch, simulate_compiled
from flexlink.sim.metrics import run_metrics
from flexlink.sim.simulator import simulate
from flexlink.sim.stepper import HybridStepper

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baselines import DURATION_S, METRICS, STEP_RAD, bench_c, bench_python_control

HERE = Path(__file__).resolve().parent


def _stats(seconds: list[float]) -> dict[str, float]:
    return {"median_s": statistics.median(seconds), "min_s": min(seconds), "repeats": len(seconds)}


# ----------------------------------------------------------------------------- 1. kernel


def bench_kernel(repeats: int) -> dict:
    plant = paper_platform()
    controller = paper_controller()
    stepper = HybridStepper(plant, controller.sample_time_s)
    case = compile_case(plant, controller, STEP_RAD, DURATION_S, stepper=stepper)
    out: dict = {}
    for name, exact in (("kernel_plain_loops", False), ("kernel_exact_blas", True)):
        case.copy().run(exact=exact, record=False)  # warm-up (loads the cached machine code)
        times = []
        for _ in range(repeats):
            run = case.copy()
            t0 = time.perf_counter()
            run.run(exact=exact, record=False)
            times.append(time.perf_counter() - t0)
        out[name] = _stats(times)
    out["kernel_metrics"] = dict(zip(METRICS, map(float, case.copy().run(exact=False, record=False)[0]), strict=True))
    times = []
    for _ in range(repeats):
        controller.reset()
        t0 = time.perf_counter()
        simulate_compiled(plant, controller, STEP_RAD, DURATION_S, stepper=stepper, exact=False)
        times.append(time.perf_counter() - t0)
    out["simulate_compiled_end_to_end"] = _stats(times)
    controller.reset()
    t0 = time.perf_counter()
    reference = simulate(plant, controller, STEP_RAD, DURATION_S, stepper=stepper)
    out["reference_python_simulate_s"] = time.perf_counter() - t0
    out["reference_metrics"] = run_metrics(reference).as_dict()
    return out


# ----------------------------------------------------------------------------- 2. python-control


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


def bench_batch(n_cases: int, n_workers: int, backends: list[str]) -> dict:
    t0 = time.perf_counter()
    plants = variant_plants(n_cases)
    build_s = time.perf_counter() - t0
    controller = paper_controller()
    simulate_batch(plants[:8], controller, STEP_RAD, DURATION_S, n_workers=n_workers)  # warm-up
    out: dict = {"n_cases": n_cases, "n_workers": n_workers, "build_plants_s": build_s}
    result = None
    out["backends"] = backends
    for backend in backends:
        gc.collect()
        cpu0 = _cpu_seconds()
        t0 = time.perf_counter()
        result = simulate_batch(plants, controller, STEP_RAD, DURATION_S, n_workers=n_workers, backend=backend)
        wall = time.perf_counter() - t0
        cpu = _cpu_seconds() - cpu0
        out[backend] = {"wall_s": wall, "cpu_s": cpu, "cases_per_s": n_cases / wall}
    # spot check against the pure-Python reference
    worst = 0.0
    for i in range(3):
        ref = run_metrics(simulate(plants[i], paper_controller(), STEP_RAD, DURATION_S)).as_dict()
        for name in METRICS:
            a, b = ref[name], float(getattr(result, name)[i])
            if not (np.isnan(a) and np.isnan(b)):
                worst = max(worst, abs(a - b))
    out["max_abs_metric_diff_vs_reference_3_cases"] = worst
    out["switched_fraction"] = float(np.mean(np.isfinite(result.switch_time_s)))
    return out


# ----------------------------------------------------------------------------- 5. step latency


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


# ----------------------------------------------------------------------------- 6. memory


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
    cmd = [sys.executable, str(Path(__file__).resolve()), "--memory-child", str(n_cases), "--workers", str(n_workers)]
    proc = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------------- report


def machine() -> dict:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba

    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "load_average_at_start": list(os.getloadavg()),
    }


def text_report(report: dict) -> str:
    """The figures of ``report`` as lines, ratios next to the times."""
    k, r, m = report["kernel"], report["ratios"], report["machine"]
    pc = report["python_control"]
    lines = [
        f"machine: {m['cpu']}, {m['cores']} cores, load average {m['load_average_at_start']}",
        f"one 10 s maneuver, kernel (plain loops): {k['kernel_plain_loops']['median_s'] * 1e3:9.3f} ms"
        f" = {r['kernel_over_c']:.2f} x C",
        f"one 10 s maneuver, kernel (exact BLAS):  {k['kernel_exact_blas']['median_s'] * 1e3:9.3f} ms"
        f" = {r['kernel_exact_over_c']:.2f} x C",
        f"one 10 s maneuver, simulate_compiled:    {k['simulate_compiled_end_to_end']['median_s'] * 1e3:9.3f} ms"
        f" = {r['simulate_compiled_over_c']:.2f} x C",
        f"one 10 s maneuver, plain C (cc -O2):     {report['c_loop']['median_s'] * 1e3:9.3f} ms",
        f"one 10 s maneuver, python-control:       {pc['scaled_to_10s_s']:9.3f} s "
        f" = {r['python_control_over_kernel']:.0f} x kernel (measured over {pc['horizon_s']} s, scaled)",
        f"one 10 s maneuver, pure-Python simulate: {k['reference_python_simulate_s']:9.3f} s "
        f" = {r['python_simulate_over_kernel']:.0f} x kernel",
    ]
    batch = report["batch"]
    for name in batch["backends"]:
        b = batch[name]
        lines.append(
            f"{batch['n_cases']} variants, {batch['n_workers']} workers, {name:9s}: {b['wall_s']:7.2f} s wall, "
            f"{b['cpu_s']:7.2f} s CPU"
        )
    s = report["step"]
    lines.append(f"controller step: median {s['median_us']:.2f} us, p99 {s['p99_us']:.2f} us over {s['calls']} calls")
    lines.append(f"batch peak memory (child maxrss): {report['memory']['maxrss_MB']:.0f} MB")
    lines += [f"  target {name}: {'met' if ok else 'MISSED'}" for name, ok in report["targets"].items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument("--cases", type=int, default=10_000, help="batch size (default 10000)")
    parser.add_argument("--workers", type=int, default=2, help="batch workers (default 2)")
    parser.add_argument("--repeats", type=int, default=30, help="repeats of the single maneuver (default 30)")
    parser.add_argument("--pc-horizon", type=float, default=1.0, help="python-control horizon [s] (default 1)")
    parser.add_argument("--backends", default="threads,processes", help="batch backends to time")
    parser.add_argument("--memory-child", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.memory_child:
        print(json.dumps(memory_child(args.memory_child, args.workers)))
        return 0

    report: dict = {"machine": machine()}
    report["kernel"] = bench_kernel(args.repeats)
    report["c_loop"] = bench_c(max(args.repeats, 100))
    report["python_control"] = bench_python_control(args.pc_horizon)
    report["batch"] = bench_batch(args.cases, args.workers, args.backends.split(","))
    report["step"] = bench_step()
    report["memory"] = bench_memory(args.cases, args.workers)
    report["machine"]["load_average_at_end"] = list(os.getloadavg())

    kernel_s = report["kernel"]["kernel_plain_loops"]["median_s"]
    e2e_s = report["kernel"]["simulate_compiled_end_to_end"]["median_s"]
    exact_s = report["kernel"]["kernel_exact_blas"]["median_s"]
    c_s = report["c_loop"].get("median_s", float("nan"))
    pc_s = report["python_control"]["scaled_to_10s_s"]
    default_backend = simulate_batch.__kwdefaults__["backend"]
    batch_s = report["batch"].get(default_backend, {}).get("wall_s", float("nan"))
    c_metrics = {k: report["c_loop"].get(k) for k in METRICS}
    k_metrics = report["kernel"]["kernel_metrics"]
    report["c_loop"]["max_abs_metric_diff_vs_kernel"] = max(
        abs(c_metrics[k] - k_metrics[k]) for k in METRICS if np.isfinite(k_metrics[k])
    )
    report["ratios"] = {
        "kernel_over_c": kernel_s / c_s,
        "simulate_compiled_over_c": e2e_s / c_s,
        "kernel_exact_over_c": exact_s / c_s,
        "python_control_over_kernel": pc_s / kernel_s,
        "python_control_over_simulate_compiled": pc_s / e2e_s,
        "python_simulate_over_kernel": report["kernel"]["reference_python_simulate_s"] / kernel_s,
    }
    scale = 10_000 / args.cases
    report["targets"] = {
        "maneuver_within_5x_c": kernel_s <= 5 * c_s,
        "maneuver_1000x_faster_than_python_control": pc_s >= 1000 * kernel_s,
        f"batch_10000_under_20s_on_2_cores_{default_backend}": batch_s * scale < 20.0,
        "step_median_under_10us": report["step"]["median_us"] < 10.0,
        "step_p99_under_50us": report["step"]["p99_us"] < 50.0,
        "batch_memory_under_500MB": report["memory"]["maxrss_MB"] < 500.0,
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(text_report(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
