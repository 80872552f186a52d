"""flexlink performance benchmarks: ``python bench/run.py [--json] [--no-cold]``.

One run measures, on this machine, next to a plain C loop of the same discrete system
compiled with ``cc -O2`` in the same run (ratios are what compares across runs):

1. one 10 s paper maneuver (0.5 rad step): ``flexlink.simulate`` end to end on fresh
   ``paper_platform()`` / ``paper_controller()`` objects (built before the clock
   starts), the same with the set-up cache cleared before every call (a plant never
   seen), the kernel call alone, and the pure-Python reference (``engine="reference"``);
2. the same loop with python-control's ``input_output_response`` as a user would write
   it, over a shorter horizon and scaled to 10 s;
3. 10,000 payload and friction variants on 2 workers, per backend, next to the kernel
   alone per case and the C limit (C time x cases / workers);
4. cost against the number of modes (4, 8, 12, 30) and the maneuver's duration;
5. cold start: the first ``simulate`` (API and CLI), ``simulate_batch`` and ``sweep``
   in new processes with an empty numba cache, then again with the cache they left;
6. median and p99 latency of the pure-Python ``TwoStageController.step``;
7. peak memory of a child process running the 10,000-case batch without series.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from baselines import DURATION_S, METRICS, STEP_RAD, bench_c, bench_python_control
from batch_bench import bench_batch, bench_memory, memory_child
from cold_start import bench_cold_start
from scaling import bench_durations, bench_modes
from step_latency import bench_step

import flexlink
from flexlink.control.paper import paper_controller
from flexlink.model.platform import paper_platform
from flexlink.sim import flatten
from flexlink.sim.batch import compile_case, simulate_batch
from flexlink.sim.metrics import run_metrics


def _stats(times: list[tuple[float, float]]) -> dict[str, float]:
    """Median and min of ``(wall, cpu)`` pairs [s]."""
    wall, cpu = [t[0] for t in times], [t[1] for t in times]
    return {
        "median_s": statistics.median(wall),
        "min_s": min(wall),
        "cpu_median_s": statistics.median(cpu),
        "cpu_min_s": min(cpu),
        "repeats": len(times),
    }


def _clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _since(start: tuple[float, float]) -> tuple[float, float]:
    wall, cpu = _clock()
    return wall - start[0], cpu - start[1]


def bench_single(repeats: int) -> dict:
    """The 10 s paper maneuver: kernel alone, ``flexlink.simulate`` (warm and cold set-up), reference."""
    plant, controller = paper_platform(), paper_controller()
    case = compile_case(plant, controller, STEP_RAD, DURATION_S)
    case.copy().run(record=False)  # warm-up (loads the cached machine code)
    times = []
    for _ in range(repeats):
        run = case.copy()
        t0 = _clock()
        run.run(record=False)
        times.append(_since(t0))
    out: dict = {"kernel_alone": _stats(times)}
    out["kernel_metrics"] = dict(zip(METRICS, map(float, case.copy().run(record=False)[0]), strict=True))
    fresh = [(paper_platform(), paper_controller()) for _ in range(repeats)]  # new objects, equal parameters
    for name, clear in (("simulate_end_to_end", False), ("simulate_end_to_end_new_plant", True)):
        times = []
        for p, c in fresh:
            c.reset()
            if clear:
                flatten.clear_setup_cache()
            t0 = _clock()
            result = flexlink.simulate(p, c, STEP_RAD, DURATION_S)
            times.append(_since(t0))
        out[name] = _stats(times)
    t0 = _clock()
    reference = flexlink.simulate(plant, paper_controller(), STEP_RAD, DURATION_S, engine="reference")
    out["reference_simulate_s"] = _since(t0)[1]
    out["default_equals_reference_bit_for_bit"] = all(
        np.array_equal(getattr(result, s), getattr(reference, s)) for s in ("theta_t", "V_m", "V_p", "stage")
    )
    out["reference_metrics"] = run_metrics(reference).as_dict()
    return out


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


def ratios_and_targets(report: dict, n_cases: int) -> None:
    s, c_s = report["single"], report["c_loop"].get("cpu_median_s", float("nan"))
    kernel_s = s["kernel_alone"]["cpu_median_s"]
    e2e_s = s["simulate_end_to_end"]["cpu_median_s"]
    batch = report["batch"]
    default_backend = simulate_batch.__kwdefaults__["backend"]
    batch_s = batch.get(default_backend, {}).get("wall_s", float("nan")) * 10_000 / n_cases
    batch_cpu_s = batch.get(default_backend, {}).get("cpu_s", float("nan")) * 10_000 / n_cases
    c_limit_s = c_s * 10_000 / batch["n_workers"]
    report["ratios"] = {
        "simulate_over_c": e2e_s / c_s,
        "simulate_new_plant_over_c": s["simulate_end_to_end_new_plant"]["cpu_median_s"] / c_s,
        "kernel_over_c": kernel_s / c_s,
        "reference_over_c": s["reference_simulate_s"] / c_s,
        "python_control_over_c": report["python_control"]["scaled_to_10s_s"] / c_s,
        "batch_10000_over_c_limit": batch_s / c_limit_s,
        "batch_10000_cpu_over_c_cpu": batch_cpu_s / (c_s * 10_000),
        "batch_cpu_per_case_over_kernel_alone": batch.get(default_backend, {}).get(
            "cpu_per_case_over_kernel_alone", float("nan")
        ),
    }
    report["batch"]["c_limit_10000_s"] = c_limit_s
    targets = {
        "simulate_end_to_end_within_2x_c": e2e_s <= 2 * c_s,
        f"batch_10000_within_6s_on_2_cores_{default_backend}": batch_s <= 6.0,
        "batch_10000_cpu_within_12s": batch_cpu_s <= 12.0,
        "batch_memory_under_300MB": report["memory"]["maxrss_MB"] < 300.0,
        "step_median_under_10us": report["step"]["median_us"] < 10.0,
    }
    modes = {row["n_modes"]: row for row in report["modes"]["rows"]}
    if 12 in modes:
        targets["12_modes_within_3x_4_modes"] = modes[12]["simulate_over_4_modes"] <= 3.0
    cold = report.get("cold_start")
    if cold:
        targets["first_cli_simulate_under_20s_cold"] = cold["cli_simulate_cold"]["wall_s"] < 20.0
        targets["later_first_simulate_call_under_1s"] = cold["api_simulate_warm"]["first_simulate_s"] < 1.0
        targets["first_cli_simulate_under_20s_cold_cpu"] = cold["cli_simulate_cold"]["cpu_s"] < 20.0
        targets["later_first_simulate_call_under_1s_cpu"] = cold["api_simulate_warm"]["first_simulate_cpu_s"] < 1.0
    report["targets"] = targets


def text_report(report: dict) -> str:
    """The figures of ``report`` as lines, ratios to the C loop next to the times."""
    s, r, m, c = report["single"], report["ratios"], report["machine"], report["c_loop"]
    ms = 1e3
    lines = [
        f"machine: {m['cpu']}, {m['cores']} cores, load average {m['load_average_at_start']} -> "
        f"{m['load_average_at_end']}",
        "CPU time per call (median; wall in the JSON), ratios to the C loop of this run:",
        f"10 s maneuver, plain C (cc -O2):              {c['cpu_median_s'] * ms:8.3f} ms = 1",
        f"10 s maneuver, flexlink.simulate end to end:  {s['simulate_end_to_end']['cpu_median_s'] * ms:8.3f} ms"
        f" = {r['simulate_over_c']:.2f} x C",
        f"  the same, set-up cache cleared each call:   "
        f"{s['simulate_end_to_end_new_plant']['cpu_median_s'] * ms:8.3f} ms"
        f" = {r['simulate_new_plant_over_c']:.2f} x C",
        f"  kernel call alone:                          {s['kernel_alone']['cpu_median_s'] * ms:8.3f} ms"
        f" = {r['kernel_over_c']:.2f} x C",
        f"  engine='reference' (pure Python):           {s['reference_simulate_s'] * ms:8.1f} ms"
        f" = {r['reference_over_c']:.0f} x C (bit-identical: {s['default_equals_reference_bit_for_bit']})",
        f"  python-control loop (scaled to 10 s):       {report['python_control']['scaled_to_10s_s']:8.2f} s"
        f"  = {r['python_control_over_c']:.0f} x C",
    ]
    b = report["batch"]
    c_limit = b["c_limit_10000_s"] * b["n_cases"] / 10_000
    lines.append(
        f"{b['n_cases']} variants, {b['n_workers']} workers: C limit {c_limit:.2f} s,"
        f" kernel alone {b['kernel_alone_per_case_s'] * ms:.3f} ms/case, packing {b['pack_s']:.3f} s"
    )
    for name in b["backends"]:
        x = b[name]
        lines.append(
            f"  {name:9s}: {x['wall_s']:6.2f} s wall ({x['wall_s'] / c_limit:.2f}"
            f" x C limit), {x['cpu_s']:6.2f} s CPU = {x['cpu_per_case_over_kernel_alone']:.2f} x kernel alone per case"
        )
    lines.append(f"  batch CPU / C CPU for the same number of cases: {r['batch_10000_cpu_over_c_cpu']:.2f}")
    lines.append(f"  peak RSS of the batch process: {report['memory']['maxrss_MB']:.0f} MB")
    lines.append("modes (10 s, stage 2 off): n, states, simulate ms, x 4 modes, (n/n4)^2, kernel/C, ns/sample")
    for row in report["modes"]["rows"]:
        cells = (
            f"{row['n_modes']:3d}",
            f"{row['n_states']:3d}",
            f"{row['simulate_s'] * ms:8.3f}",
            f"{row['simulate_over_4_modes']:6.2f}",
            f"{row['state_dim_squared_over_4_modes']:6.2f}",
            f"{row['kernel_over_c']:6.2f}",
            f"{row['kernel_ns_per_sample']:7.0f}",
        )
        lines.append("  " + " ".join(cells))
    lines.append("duration: s, simulate ms, x 10 s, kernel us per simulated s")
    for row in report["durations"]["rows"]:
        lines.append(
            f"  {row['duration_s']:5.1f} {row['simulate_s'] * ms:8.3f} {row['simulate_over_10s']:6.2f}"
            f" {row['kernel_us_per_simulated_s']:8.1f}"
        )
    for name, entry in report.get("cold_start", {}).items():
        extra = "".join(f", {k} {v:.2f} s" for k, v in entry.items() if k.endswith("_s") and k != "wall_s")
        lines.append(f"cold start {name}: {entry['wall_s']:.2f} s process{extra}; notice: {entry['compile_notice']}")
    st = report["step"]
    lines.append(f"controller step: median {st['median_us']:.2f} us, p99 {st['p99_us']:.2f} us")
    lines += [f"  target {name}: {'met' if ok else 'MISSED'}" for name, ok in report["targets"].items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument("--cases", type=int, default=10_000, help="batch size (default 10000)")
    parser.add_argument("--workers", type=int, default=2, help="batch workers (default 2)")
    parser.add_argument("--repeats", type=int, default=30, help="repeats of single maneuvers (default 30)")
    parser.add_argument("--pc-horizon", type=float, default=1.0, help="python-control horizon [s] (default 1)")
    parser.add_argument("--backends", default="threads,processes", help="batch backends to time")
    parser.add_argument("--no-cold", action="store_true", help="skip the cold-start processes")
    parser.add_argument("--cold-robustness", action="store_true", help="also time `flexlink robustness --quick`")
    parser.add_argument("--memory-child", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.memory_child:
        print(json.dumps(memory_child(args.memory_child, args.workers)))
        return 0

    report: dict = {"machine": machine()}
    report["single"] = bench_single(args.repeats)
    report["c_loop"] = bench_c(max(args.repeats, 100))
    report["python_control"] = bench_python_control(args.pc_horizon)
    report["batch"] = bench_batch(args.cases, args.workers, args.backends.split(","))
    report["memory"] = bench_memory(args.cases, args.workers)
    report["modes"] = bench_modes(max(5, args.repeats // 3))
    report["durations"] = bench_durations(max(5, args.repeats // 3))
    if not args.no_cold:
        report["cold_start"] = bench_cold_start(args.cold_robustness)
    report["step"] = bench_step()
    report["machine"]["load_average_at_end"] = list(os.getloadavg())
    k_metrics = report["single"]["kernel_metrics"]
    report["c_loop"]["max_abs_metric_diff_vs_kernel"] = max(
        abs(report["c_loop"][k] - k_metrics[k]) for k in METRICS if k in report["c_loop"] and np.isfinite(k_metrics[k])
    )
    ratios_and_targets(report, args.cases)
    print(json.dumps(report, indent=2) if args.json else text_report(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
