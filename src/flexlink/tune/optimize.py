"""CMA-ES over the scheme's free parameters (``flexlink.tune.space``), scored on the robust set.

The search starts at the reference controller (the paper's configuration on the paper's
platform, else the controller ``flexlink design`` makes), with ``K_p`` lowered until the
stage-2 loop passes the spillover check on every plant of the set (``start_values``),
with step ``sigma0`` in the unit cube, population ``popsize``, for ``generations`` generations; each generation is one
batch of ``popsize x len(cases)`` compiled simulations (``flexlink.tune.objective``).
``cma`` draws from numpy's global generator, seeded from ``seed``: with the same
arguments the search visits the same candidates and returns the same controller
(the batch results do not depend on the number of worker threads).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from flexlink.control.parameters import ControllerParameters
from flexlink.tune.objective import Evaluation, braked_rigs, evaluate, scores
from flexlink.tune.space import TuneSpace
from flexlink.tune.variants import RobustCase

DEFAULT_POPSIZE = 16
DEFAULT_GENERATIONS = 120
DEFAULT_SIGMA0 = 0.2
DEFAULT_DURATION_S = 10.0


@dataclass(frozen=True)
class TuneSettings:
    """Search budget and the move it is scored on."""

    step_rad: float = 0.5
    duration_s: float = DEFAULT_DURATION_S
    popsize: int = DEFAULT_POPSIZE
    generations: int = DEFAULT_GENERATIONS
    sigma0: float = DEFAULT_SIGMA0
    seed: int = 1
    n_workers: int = 2

    def __post_init__(self) -> None:
        if not (self.step_rad != 0 and abs(self.step_rad) < 10):
            raise ValueError(f"step_rad must be a non-zero move in rad, got {self.step_rad!r}")
        if not (self.duration_s > 0):
            raise ValueError(f"duration_s must be positive, got {self.duration_s!r}")
        for name in ("popsize", "generations", "n_workers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if self.popsize < 2:
            raise ValueError(f"popsize must be >= 2 for CMA-ES, got {self.popsize}")
        if not (0 < self.sigma0 <= 1):
            raise ValueError(f"sigma0 must lie in (0, 1] (the search space is the unit cube), got {self.sigma0!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")


@dataclass(frozen=True)
class TuneResult:
    """The best candidate, the reference's evaluation and the search history."""

    best_values: dict[str, float]
    best_parameters: ControllerParameters
    best_score: float
    best_evaluation: Evaluation
    reference_score: float
    reference_evaluation: Evaluation
    history: list[float]
    """Best score after each generation."""
    generation_scores: list[list[float]]
    """Every candidate's score, generation by generation (the search's trace)."""
    n_simulations: int
    settings: TuneSettings
    case_names: tuple[str, ...]


KP_BACKOFF = 0.8


def start_values(space: TuneSpace, cases: Sequence[RobustCase], rigs: Sequence) -> dict[str, float]:
    """The reference's values with ``K_p`` lowered by ``KP_BACKOFF`` steps until stage 2 decays on every case."""
    from flexlink.control.stages import Stage2
    from flexlink.tune.spillover import radius_limit, stage2_spectral_radius

    values = space.reference_values()
    ref = space.reference
    limit = radius_limit(ref.sample_time_s)
    kp_low = space.dimensions[space.names.index("kp")].low
    while values["kp"] > kp_low:
        p = space.parameters(values)
        stage2 = Stage2.from_continuous(p.piezo, p.sample_time_s, p.method)
        worst = max(
            stage2_spectral_radius(r, stage2, c.command_delay_samples) for r, c in zip(rigs, cases, strict=True)
        )
        if worst <= limit:
            break
        values["kp"] = max(kp_low, values["kp"] * KP_BACKOFF)
    return values


Progress = Callable[[int, float], object]
"""``progress(generation_done, best_score_so_far)``."""


def tune(
    space: TuneSpace,
    cases: Sequence[RobustCase],
    settings: TuneSettings | None = None,
    progress: Progress | None = None,
) -> TuneResult:
    """Minimise ``objective.scores`` over ``space`` (module docstring)."""
    import cma

    s = settings or TuneSettings()
    cases = list(cases)
    rigs = braked_rigs(cases, space.reference.sample_time_s)
    ref_eval = evaluate([space.reference], cases, s.step_rad, s.duration_s, s.n_workers, rigs=rigs)
    ref_score = float(scores(ref_eval, s.duration_s)[0])
    start = start_values(space, cases, rigs)
    x0 = np.array([d.unit(start[d.name]) for d in space.dimensions])
    start_eval = evaluate([space.parameters(start)], cases, s.step_rad, s.duration_s, s.n_workers, rigs=rigs)
    start_score = float(scores(start_eval, s.duration_s)[0])
    opts = {
        "bounds": [0.0, 1.0],
        "popsize": s.popsize,
        "seed": s.seed + 1,  # cma treats 0 as "seed from the clock"
        "verbose": -9,
        "maxiter": s.generations,
        "tolfun": 0.0,
        "tolflatfitness": s.generations + 1,
        "tolstagnation": s.generations + 1,
    }
    es = cma.CMAEvolutionStrategy(x0.tolist(), s.sigma0, opts)
    best_u, best_score = x0, min(ref_score, start_score)
    if ref_score < start_score:
        best_u = space.reference_point()
    history: list[float] = []
    trace: list[list[float]] = []
    n_sims = ref_eval.n_simulations + start_eval.n_simulations
    for gen in range(s.generations):
        pop = es.ask()
        ev = evaluate([space.controller_at(u) for u in pop], cases, s.step_rad, s.duration_s, s.n_workers, rigs=rigs)
        n_sims += ev.n_simulations
        sc = scores(ev, s.duration_s)
        es.tell(pop, sc.tolist())
        trace.append(sc.tolist())
        k = int(np.argmin(sc))
        if sc[k] < best_score:
            best_u, best_score = np.asarray(pop[k], dtype=float), float(sc[k])
        history.append(best_score)
        if progress is not None:
            progress(gen + 1, best_score)
    best_values = space.values(best_u)
    best_params = space.parameters(best_values)
    best_eval = evaluate([best_params], cases, s.step_rad, s.duration_s, s.n_workers, rigs=rigs)
    n_sims += best_eval.n_simulations
    return TuneResult(
        best_values=best_values,
        best_parameters=best_params,
        best_score=float(scores(best_eval, s.duration_s)[0]),
        best_evaluation=best_eval,
        reference_score=ref_score,
        reference_evaluation=ref_eval,
        history=history,
        generation_scores=trace,
        n_simulations=n_sims,
        settings=s,
        case_names=tuple(c.name for c in cases),
    )


__all__ = ["TuneResult", "TuneSettings", "tune"]
