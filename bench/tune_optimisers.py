"""Which optimiser ``flexlink tune`` should use: CMA-ES against scipy's differential evolution and random search.

    python bench/tune_optimisers.py [--budget CANDIDATES] [--seeds 1,2] [--json]

Every optimiser minimises the same score (``flexlink.tune.objective.scores``) over the
same unit cube (``flexlink.tune.space.TuneSpace``) on the same robust set, with the
same number of candidates, each generation one batch of compiled simulations. Printed:
the best score (tip settling time [s] as long as the robust set is within its ratio),
the nominal settling of the best candidate, and the wall time. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from tune import paper_tune_setup  # bench/tune.py (this script's folder is on sys.path)

from flexlink.tune.objective import braked_rigs, evaluate, scores
from flexlink.tune.optimize import DEFAULT_GENERATIONS, DEFAULT_POPSIZE, TuneSettings, start_values, tune
from flexlink.tune.space import TuneSpace

STEP_RAD = 0.5
DURATION_S = 10.0


class Objective:
    """Scores of candidate batches (unit-cube rows), counting candidates and keeping the best."""

    def __init__(self, space: TuneSpace, cases: list, rigs: list) -> None:
        self.space, self.cases, self.rigs = space, cases, rigs
        self.n_candidates = 0
        self.best = (np.inf, None)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        points = np.clip(np.atleast_2d(points), 0.0, 1.0)
        ev = evaluate([self.space.controller_at(u) for u in points], self.cases, STEP_RAD, DURATION_S, rigs=self.rigs)
        sc = scores(ev, DURATION_S)
        self.n_candidates += len(points)
        k = int(np.argmin(sc))
        if sc[k] < self.best[0]:
            self.best = (float(sc[k]), float(ev.settling_time_s[k, 0]))
        return sc


def run_cma(space, cases, budget: int, seed: int) -> dict:
    generations = max(1, budget // DEFAULT_POPSIZE)
    result = tune(space, cases, TuneSettings(generations=generations, popsize=DEFAULT_POPSIZE, seed=seed))
    return {
        "best_score_s": result.best_score,
        "nominal_settling_s": float(result.best_evaluation.settling_time_s[0, 0]),
        "candidates": generations * DEFAULT_POPSIZE,
    }


def run_differential_evolution(space, cases, rigs, budget: int, seed: int) -> dict:
    from scipy.optimize import differential_evolution

    objective = Objective(space, cases, rigs)
    n = len(space.dimensions)
    start = start_values(space, cases, rigs)
    x0 = np.array([d.unit(start[d.name]) for d in space.dimensions])
    differential_evolution(
        lambda x: objective(x.T),
        bounds=[(0.0, 1.0)] * n,
        popsize=1,  # n candidates per generation, close to CMA-ES's 16
        maxiter=max(1, budget // n - 1),
        x0=x0,
        seed=seed,
        polish=False,
        vectorized=True,
        updating="deferred",
        tol=0.0,
    )
    return {
        "best_score_s": objective.best[0],
        "nominal_settling_s": objective.best[1],
        "candidates": objective.n_candidates,
    }


def run_random(space, cases, rigs, budget: int, seed: int) -> dict:
    objective = Objective(space, cases, rigs)
    rng = np.random.default_rng(seed)
    n = len(space.dimensions)
    while objective.n_candidates < budget:
        objective(rng.random((min(64, budget - objective.n_candidates), n)))
    return {
        "best_score_s": objective.best[0],
        "nominal_settling_s": objective.best[1],
        "candidates": objective.n_candidates,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=DEFAULT_GENERATIONS * DEFAULT_POPSIZE, help="candidates each")
    ap.add_argument("--seeds", default="1", help="comma-separated seeds")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    space, cases = paper_tune_setup()
    rigs = braked_rigs(cases, space.reference.sample_time_s)
    Objective(space, cases[:1], rigs[:1])(space.reference_point())  # compile or load the kernel
    rows = []
    for seed in (int(s) for s in args.seeds.split(",")):
        for name, fn in (
            ("CMA-ES (cma)", lambda s=seed: run_cma(space, cases, args.budget, s)),
            (
                "differential evolution (scipy)",
                lambda s=seed: run_differential_evolution(space, cases, rigs, args.budget, s),
            ),
            ("random search", lambda s=seed: run_random(space, cases, rigs, args.budget, s)),
        ):
            t0 = time.perf_counter()
            out = fn()
            rows.append({"optimiser": name, "seed": seed, **out, "wall_s": time.perf_counter() - t0})
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"paper platform, {len(cases)} cases, about {args.budget} candidates each")
    print(
        f"{'optimiser':32s} {'seed':>4s} {'candidates':>10s} {'best score [s]':>15s} "
        f"{'nominal [s]':>12s} {'wall [s]':>9s}"
    )
    for r in rows:
        nominal = r["nominal_settling_s"]
        nominal_text = f"{nominal:12.3f}" if nominal is not None and np.isfinite(nominal) else f"{'-':>12s}"
        print(
            f"{r['optimiser']:32s} {r['seed']:4d} {r['candidates']:10d} {r['best_score_s']:15.3f} "
            f"{nominal_text} {r['wall_s']:9.1f}"
        )


if __name__ == "__main__":
    main()
