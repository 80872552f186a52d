"""``flexlink tune`` on the paper's platform with its default budget: time, simulations, and their cost.

    python bench/tune.py [--seed N] [--generations G] [--popsize P] [--json]

Prints the wall and CPU time of the search (the target: under 2 minutes on 2 cores),
the number of simulations, and, measured in the same run, what one simulation of the
robust set costs in the search against one ``flexlink.simulate`` of the same case on
the pure-Python reference path (``engine="reference"``), with the noisy truth rig both
compiled and on the reference path. Numbers are printed, never asserted.
"""

from __future__ import annotations

import argparse
import json
import time

from flexlink.config.model_file import motor_from_model, resolve_model
from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.sim.simulator import simulate
from flexlink.tune.optimize import DEFAULT_GENERATIONS, DEFAULT_POPSIZE, TuneSettings, tune
from flexlink.tune.space import TuneSpace
from flexlink.tune.variants import robust_set


def _timed(fn):
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def paper_tune_setup() -> tuple[TuneSpace, list]:
    """The search space around the paper's configuration and the default robust set, on the paper's platform."""
    ident, extras = resolve_model("paper")
    reference = paper_controller_parameters(motor_from_model(ident, extras))
    return TuneSpace(reference, ident.motor_gain, ident.motor_pole), robust_set(ident, extras)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--generations", type=int, default=DEFAULT_GENERATIONS)
    ap.add_argument("--popsize", type=int, default=DEFAULT_POPSIZE)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    space, cases = paper_tune_setup()
    settings = TuneSettings(generations=args.generations, popsize=args.popsize, seed=args.seed)
    tune(space, cases[:1], TuneSettings(generations=1, popsize=2, duration_s=0.5))  # compile or load the kernel
    result, wall, cpu = _timed(lambda: tune(space, cases, settings))

    truth = next(c for c in cases if c.truth)

    def one(case, engine):
        return simulate(
            case.plant,
            TwoStageController(result.best_parameters),
            settings.step_rad,
            settings.duration_s,
            sensors=case.sensors,
            command_delay_samples=case.command_delay_samples,
            engine=engine,
        )

    one(truth, "compiled")  # the single-run kernel, compiled or loaded
    _, ref_wall, _ = _timed(lambda: one(cases[0], "reference"))
    _, truth_ref_wall, _ = _timed(lambda: one(truth, "reference"))
    _, truth_kernel_wall, _ = _timed(lambda: one(truth, "compiled"))
    per_sim = wall / result.n_simulations
    figures = {
        "simulations": result.n_simulations,
        "cases": len(cases),
        "wall_s": wall,
        "cpu_s": cpu,
        "under_2_minutes": wall < 120.0,
        "per_simulation_ms": 1e3 * per_sim,
        "reference_simulate_nominal_ms": 1e3 * ref_wall,
        "reference_over_search_per_simulation": ref_wall / per_sim,
        "truth_rig_with_sensors_reference_ms": 1e3 * truth_ref_wall,
        "truth_rig_with_sensors_compiled_ms": 1e3 * truth_kernel_wall,
        "truth_reference_over_compiled": truth_ref_wall / truth_kernel_wall,
        "nominal_settling_s": float(result.best_evaluation.settling_time_s[0, 0]),
        "reference_settling_s": float(result.reference_evaluation.settling_time_s[0, 0]),
    }
    if args.json:
        print(json.dumps(figures, indent=2))
        return
    print(f"flexlink tune, paper platform, {args.generations} x {args.popsize}, seed {args.seed}, {len(cases)} cases")
    print(f"  {result.n_simulations} simulations: {wall:.1f} s wall, {cpu:.1f} s CPU (target: under 120 s wall)")
    print(
        f"  per simulation in the search: {1e3 * per_sim:.2f} ms wall; one reference-path simulate of the "
        f"nominal case: {1e3 * ref_wall:.0f} ms ({ref_wall / per_sim:.0f}x)"
    )
    print(
        f"  truth rig with its sensors, one 10 s run: reference {1e3 * truth_ref_wall:.0f} ms, compiled "
        f"{1e3 * truth_kernel_wall:.1f} ms ({truth_ref_wall / truth_kernel_wall:.0f}x)"
    )
    print(
        f"  nominal tip settling {figures['nominal_settling_s']:.3f} s (paper's configuration "
        f"{figures['reference_settling_s']:.3f} s)"
    )


if __name__ == "__main__":
    main()
