"""Every baseline on the same plants, limits and moves: the numbers behind ``flexlink compare``.

Per controller (``flexlink.control.baselines``) and run (a move from rest on one plant):

* tip settling time (``flexlink.sim.settling``: 1 mrad and 3e-4 m/s from then on), and
  the angle-only settling time (1 mrad, ``flexlink.sim.metrics.settling_time_s``);
* overshoot: how far the tip passes the set-point, in the direction of the move [rad];
* residual tip speed: RMS of ``v_tip`` after settling (over the last second if it never settles) [m/s];
* peak ``|V_m|``, ``|V_p|`` [V]; saturation time: samples at a drive limit [s];
* effort ``int V_m^2 dt`` and ``int V_p^2 dt`` [V^2 s] (the electrical energy is this
  over the winding or PEA impedance, which the models do not carry).

The runs are: every move (several amplitudes, both directions) on the nominal model;
the design move on the link with the payload scaled (``payload_factors``); with
``truth``, the design move on the truth rig (12 modes, its sensor noise, quantisation and
one sample of delay) at the nominal payload and at the extreme payloads. All runs use
``flexlink.simulate`` (the baselines other than the two-stage scheme have no compiled
form) on ``workers`` processes; progress is reported through a callback, no I/O here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass

import numpy as np

from flexlink.control.baselines import baseline_factories
from flexlink.control.parameters import ControllerParameters
from flexlink.model.identified import IdentifiedLink
from flexlink.model.physical import physical_platform
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.sim.metrics import settling_time_s as angle_settling_time_s
from flexlink.sim.result import SimulationResult
from flexlink.sim.settling import TIP_TOL_RAD, tip_settling_time_s
from flexlink.sim.simulator import simulate
from flexlink.tune.variants import RobustCase, physical_of_model, robust_set

DEFAULT_MOVES_RAD = (0.5, -0.5, 0.2, -0.2)
DEFAULT_PAYLOADS = (0.5, 0.75, 1.0, 1.5, 2.0)
DEFAULT_DURATION_S = 10.0
SATURATION_FRACTION = 0.999


@dataclass(frozen=True)
class RunFigures:
    """Figures of merit of one run (module docstring); ``nan`` where not defined."""

    controller: str
    case: str
    move_rad: float
    payload_factor: float
    truth: bool
    settling_time_s: float
    angle_settling_time_s: float
    overshoot_rad: float
    residual_v_tip_rms_m_s: float
    final_error_rad: float
    peak_V_m: float
    peak_V_p: float
    saturation_time_s: float
    effort_V_m_V2_s: float
    effort_V_p_V2_s: float

    def as_dict(self) -> dict[str, object]:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


def run_figures(
    result: SimulationResult, controller: str, case: RobustCase, move_rad: float, V_m_max: float, V_p_max: float
) -> RunFigures:
    """The figures of one move from rest to ``move_rad``."""
    t, ts = result.t, result.sample_time_s
    target = float(result.reference[-1])
    settle = tip_settling_time_s(t, result.theta_t, result.v_tip, target)
    after = t >= (settle if math.isfinite(settle) else t[-1] - 1.0)
    sign = 1.0 if move_rad >= 0 else -1.0
    sat = (np.abs(result.V_m) >= SATURATION_FRACTION * V_m_max) | (np.abs(result.V_p) >= SATURATION_FRACTION * V_p_max)
    return RunFigures(
        controller=controller,
        case=case.name,
        move_rad=float(move_rad),
        payload_factor=case.payload_factor,
        truth=case.truth,
        settling_time_s=settle,
        angle_settling_time_s=angle_settling_time_s(t, result.theta_t, target, 0.0, TIP_TOL_RAD),
        overshoot_rad=float(max(0.0, np.max(sign * (result.theta_t - target)))),
        residual_v_tip_rms_m_s=float(np.sqrt(np.mean(result.v_tip[after] ** 2))),
        final_error_rad=float(result.theta_t[-1] - target),
        peak_V_m=float(np.max(np.abs(result.V_m))),
        peak_V_p=float(np.max(np.abs(result.V_p))),
        saturation_time_s=float(np.count_nonzero(sat) * ts),
        effort_V_m_V2_s=float(np.sum(result.V_m**2) * ts),
        effort_V_p_V2_s=float(np.sum(result.V_p**2) * ts),
    )


@dataclass(frozen=True)
class CompareSetup:
    """Everything a worker needs to rebuild the controllers and plants (picklable)."""

    ident: IdentifiedLink
    plant: FlexibleLinkPlant
    paper: ControllerParameters
    tuned: ControllerParameters | None
    cases: tuple[RobustCase, ...]
    duration_s: float


@dataclass(frozen=True)
class Task:
    controller: str
    case_index: int
    move_rad: float
    keep_series: bool


def compare_cases(
    ident: IdentifiedLink,
    extras,
    payload_factors: Sequence[float] = DEFAULT_PAYLOADS,
    truth: bool = True,
) -> list[RobustCase]:
    """Nominal model, the payload sweep on the calibrated link, and (``truth``) the truth rig at 1x and the extremes."""
    for f in payload_factors:
        if not (f > 0):
            raise ValueError(f"--payloads: factors must be positive multiples of the nominal payload, got {f!r}")
    nominal = robust_set(ident, extras, (), None, ())[0]
    phys = physical_of_model(ident, extras)
    mu0 = phys.tip_mass_ratio
    cases = [nominal]
    for f in payload_factors:
        plant = physical_platform(phys.with_tip_mass_ratio(f * mu0), name=f"payload x{f:g}")
        cases.append(RobustCase(f"payload x{f:g}", plant, payload_factor=f))
    if truth:
        extremes = tuple(sorted({min(payload_factors), max(payload_factors)} - {1.0})) if payload_factors else ()
        cases += robust_set(ident, extras, extremes, 12, ())[1 + len(extremes) :]
    return cases


_WORKER: dict[str, object] = {}


def _init_worker(setup: CompareSetup) -> None:
    _WORKER["setup"] = setup
    _WORKER["factories"] = baseline_factories(setup.ident, setup.plant, setup.paper, setup.tuned)


def _run(task: Task) -> tuple[RunFigures, SimulationResult | None]:
    setup: CompareSetup = _WORKER["setup"]  # type: ignore[assignment]
    factories = _WORKER["factories"]
    case = setup.cases[task.case_index]
    controller = factories[task.controller]()  # type: ignore[index]
    result = simulate(
        case.plant,
        controller,
        task.move_rad,
        setup.duration_s,
        sensors=case.sensors,
        command_delay_samples=case.command_delay_samples,
    )
    figs = run_figures(result, task.controller, case, task.move_rad, setup.paper.V_m_max, setup.paper.V_p_max)
    return figs, (result if task.keep_series else None)


@dataclass(frozen=True)
class Comparison:
    """Every run's figures and the series of the design move on the nominal model."""

    runs: list[RunFigures]
    series: dict[str, SimulationResult]
    controllers: tuple[str, ...]
    case_names: tuple[str, ...]
    moves_rad: tuple[float, ...]
    design_move_rad: float


def compare(
    setup: CompareSetup,
    moves_rad: Sequence[float] = DEFAULT_MOVES_RAD,
    workers: int = 2,
    progress: Callable[[int, int], object] | None = None,
) -> Comparison:
    """Run every task (module docstring) and collect the figures."""
    if not moves_rad:
        raise ValueError("compare needs at least one move")
    names = tuple(baseline_factories(setup.ident, setup.plant, setup.paper, setup.tuned))
    design = float(moves_rad[0])
    tasks = [Task(n, 0, float(m), float(m) == design) for n in names for m in moves_rad]
    tasks += [Task(n, i, design, False) for n in names for i in range(1, len(setup.cases))]
    out: list[tuple[RunFigures, SimulationResult | None]] = []
    if workers > 1:
        import multiprocessing

        ctx = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(setup,)) as pool:
            for k, item in enumerate(pool.map(_run, tasks)):
                out.append(item)
                if progress is not None:
                    progress(k + 1, len(tasks))
    else:
        _init_worker(setup)
        for k, task in enumerate(tasks):
            out.append(_run(task))
            if progress is not None:
                progress(k + 1, len(tasks))
    runs = [f for f, _ in out]
    series = {f.controller: s for f, s in out if s is not None}
    return Comparison(runs, series, names, tuple(c.name for c in setup.cases), tuple(moves_rad), design)


def worst(values: Sequence[float]) -> float:
    """Largest value, ``nan`` (not settled) counting as the worst."""
    vals = list(values)
    if not vals or any(not math.isfinite(v) for v in vals):
        return math.nan
    return max(vals)


def summary(c: Comparison) -> dict[str, dict[str, object]]:
    """Per controller: the design move on the nominal model, worst over moves, payloads and the truth rig."""
    out: dict[str, dict[str, object]] = {}
    for name in c.controllers:
        mine = [r for r in c.runs if r.controller == name]
        nominal = [r for r in mine if r.case == c.case_names[0]]
        design = next(r for r in nominal if r.move_rad == c.design_move_rad)
        payload = [r for r in mine if r.case.startswith("payload")]
        truth = [r for r in mine if r.truth]
        out[name] = {
            "design_move": design.as_dict(),
            "worst_settling_over_moves_s": worst([r.settling_time_s for r in nominal]),
            "worst_overshoot_over_moves_rad": max(r.overshoot_rad for r in nominal),
            "worst_settling_over_payloads_s": worst([r.settling_time_s for r in payload]) if payload else None,
            "worst_settling_on_truth_s": worst([r.settling_time_s for r in truth]) if truth else None,
            "peak_V_m_over_all": max(r.peak_V_m for r in mine),
            "peak_V_p_over_all": max(r.peak_V_p for r in mine),
        }
    return out


__all__ = [
    "DEFAULT_MOVES_RAD",
    "DEFAULT_PAYLOADS",
    "CompareSetup",
    "Comparison",
    "RunFigures",
    "compare",
    "compare_cases",
    "run_figures",
    "summary",
    "worst",
]
