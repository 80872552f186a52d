"""Robustness of the paper's fixed controllers to payload and unmodelled modes (the study's core).

The controllers of eqs. (22)-(27) (``paper_controller_parameters()``), designed on the
4-mode identified model, are held fixed. The truth rig (``flexlink.model.truth``) is
swept over the tip payload ``mu = m / (rho L)`` (0 to 2, the nominal is 0.0198, so up
to about 100 times the nominal payload) and the number of modes (4 to 12). Per case:

* linear loops (``flexlink.analysis.loops``, continuous time, no friction): stage-1
  (Fig. 3) and stage-2 (Fig. 4, motor braked) stability, largest real part and minimum
  modal damping, the poles;
* one simulated move of ``reference_rad`` on the truth rig (``flexlink.sim.simulator``):
  switch time, tip settling time (``run_metrics``, 1 mrad, and a 5 mrad variant),
  residual vibration, final error, peak voltages.

Plus the simultaneous-operation check (``flexlink.analysis.simultaneous``) at the
nominal payload and at the heaviest one. Cases run on ``workers`` processes; the core
reports progress through a callback ``progress(done, total)`` and does no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field

import control as ct
import numpy as np

from flexlink.analysis import loops
from flexlink.analysis.simultaneous import simultaneous_case
from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.control.parameters import ControllerParameters
from flexlink.control.stages import Stage2
from flexlink.model.calibrate import paper_physical_parameters
from flexlink.model.physical import physical_platform
from flexlink.model.truth import TruthRig, truth_rig
from flexlink.sim.metrics import run_metrics

Progress = Callable[[int, int], None]
LOOSE_SETTLING_TOL_RAD = 5e-3


def nominal_tip_mass_ratio() -> float:
    """The paper link's payload ratio implied by eq. (24) (about 0.0198)."""
    return paper_physical_parameters().tip_mass_ratio


@dataclass(frozen=True)
class RobustnessGrid:
    """The sweep: payload ratios x truth-rig mode counts, one move each."""

    tip_mass_ratios: tuple[float, ...]
    n_modes: tuple[int, ...]
    reference_rad: float = 0.5
    duration_s: float = 25.0
    truth: TruthRig = field(default_factory=TruthRig)
    controller: ControllerParameters | None = None
    """The controller studied (None: the paper's, eqs. 22-27)."""

    @property
    def studied_controller(self) -> ControllerParameters:
        return self.controller or paper_controller_parameters()

    def __post_init__(self) -> None:
        mus = tuple(float(m) for m in self.tip_mass_ratios)
        if not mus or any(not math.isfinite(m) or m < 0 for m in mus):
            raise ValueError(f"tip_mass_ratios must be non-negative numbers, got {self.tip_mass_ratios!r}")
        modes = tuple(self.n_modes)
        if not modes or any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in modes):
            raise ValueError(f"n_modes must be integers >= 1, got {self.n_modes!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration_s must be a positive number of seconds, got {self.duration_s!r}")
        object.__setattr__(self, "tip_mass_ratios", mus)
        object.__setattr__(self, "n_modes", modes)

    @property
    def cases(self) -> list[tuple[float, int]]:
        return [(mu, n) for mu in self.tip_mass_ratios for n in self.n_modes]


def default_grid(physical=None, controller: ControllerParameters | None = None) -> RobustnessGrid:
    """8 payloads x 5 mode counts (40 moves of 25 s); ``physical``: the link (default the paper's)."""
    mu0 = nominal_tip_mass_ratio() if physical is None else physical.tip_mass_ratio
    mus = tuple(sorted({0.0, mu0, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0}))
    return RobustnessGrid(mus, (4, 6, 8, 10, 12), truth=TruthRig(physical=physical), controller=controller)


def quick_grid(physical=None, controller: ControllerParameters | None = None) -> RobustnessGrid:
    """4 payloads x 2 mode counts, 15 s moves (a smoke run)."""
    mu0 = nominal_tip_mass_ratio() if physical is None else physical.tip_mass_ratio
    mus = tuple(sorted({0.0, mu0, 0.5, 1.0}))
    return RobustnessGrid(mus, (4, 10), duration_s=15.0, truth=TruthRig(physical=physical), controller=controller)


def _nan_to_none(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _pairs(p: np.ndarray) -> list[list[float]]:
    return [[float(z.real), float(z.imag)] for z in loops.upper_half(p)]


def stage2_discrete_filters(params: ControllerParameters) -> ct.StateSpace:
    """``kp sum F_i(z)`` exactly as the controller runs it (its second-order sections), ``v_tip -> u``."""
    stage2 = Stage2.from_continuous(params.piezo, params.sample_time_s, params.method)
    total = None
    for f in stage2.filters:
        block = ct.ss(f.as_tf(params.sample_time_s))
        total = block if total is None else ct.parallel(total, block)
    return stage2.kp * total


def stage2_sampled_spectral_radius(plant, params: ControllerParameters, delay_samples: int = 0) -> float:
    """Largest ``|z|`` of the sampled stage-2 loop: ZOH rig, filters discretised as the controller, delay ``z^-d``."""
    ts = params.sample_time_s
    rig = ct.c2d(loops.stage2_plant_rig(plant), ts, "zoh")
    filters = stage2_discrete_filters(params)
    if delay_samples:
        filters = ct.series(filters, ct.ss(ct.tf([1.0], [1.0] + [0.0] * delay_samples, ts)))
    return float(np.max(np.abs(np.linalg.eigvals(ct.feedback(rig, filters, sign=-1).A))))


def linear_case(plant, params: ControllerParameters, delay_samples: int = 0) -> dict[str, object]:
    """Stage-1 and stage-2 stability, damping and poles of ``plant`` under ``params``.

    The continuous loops have no sampling and no delay; ``stage2_sampled_*`` is the
    stage-2 loop as the 1 ms controller runs it, with ``delay_samples`` of computation delay.
    """
    z2 = stage2_sampled_spectral_radius(plant, params, delay_samples)
    s1 = loops.hidden_origin_mode_removed(loops.poles(loops.stage1_closed_loop_plant(plant, params)))
    s2 = loops.poles(loops.stage2_closed_loop(loops.stage2_plant_rig(plant), params.piezo))
    worst2 = s2[np.argmax(s2.real)]
    return {
        "stage1_stable": bool(np.max(s1.real) < 0),
        "stage2_stable": bool(np.max(s2.real) < 0),
        "stage1_min_damping": loops.min_modal_damping(s1),
        "stage2_min_damping": loops.min_modal_damping(s2),
        "stage1_max_real_per_s": float(np.max(s1.real)),
        "stage2_max_real_per_s": float(np.max(s2.real)),
        "stage2_worst_pole_rad_s": float(abs(worst2.imag)),
        "stage2_sampled_stable": bool(z2 < 1.0),
        "stage2_sampled_max_abs_z": z2,
        "stage1_poles": _pairs(s1),
        "stage2_poles": _pairs(s2),
        "omega_rad_s": [float(w) for w in plant.link.omega_rad_s],
    }


def run_case(tip_mass_ratio: float, n_modes: int, grid: RobustnessGrid) -> dict[str, object]:
    """One case of the study (picklable entry point of the worker processes)."""
    params = grid.studied_controller
    rig = truth_rig(grid.truth, n_modes=n_modes, tip_mass_ratio=tip_mass_ratio)
    out: dict[str, object] = {"tip_mass_ratio": float(tip_mass_ratio), "n_modes": int(n_modes)}
    out |= linear_case(rig.plant, params, rig.command_delay_samples)
    result = rig.simulate(TwoStageController(params), grid.reference_rad, grid.duration_s)
    m = run_metrics(result)
    loose = run_metrics(result, tol_rad=LOOSE_SETTLING_TOL_RAD)
    out |= {
        "switch_time_s": _nan_to_none(m.switch_time_s),
        "settling_time_s": _nan_to_none(m.settling_time_s),
        "settling_time_5mrad_s": _nan_to_none(loose.settling_time_s),
        "residual_v_tip_m_s": float(m.residual_v_tip_m_s),
        "final_error_rad": float(m.final_error_rad),
        "peak_V_m": float(m.peak_V_m),
        "peak_V_p": float(m.peak_V_p),
    }
    return out


def simultaneous_checks(grid: RobustnessGrid) -> list[dict[str, object]]:
    """Both stages at once vs sequential: nominal payload (4 modes and most modes) and the heaviest payload."""
    params = grid.studied_controller
    mu0 = nominal_tip_mass_ratio()
    base = grid.truth.physical or paper_physical_parameters()
    cases = [(mu0, 4), (mu0, max(grid.n_modes)), (max(grid.tip_mass_ratios), 4)]
    out = []
    for mu, n in dict.fromkeys(cases):
        phys = base.with_tip_mass_ratio(mu).replace(n_modes=n, strain_pea_N_m_per_V=None)
        out.append(simultaneous_case(physical_platform(phys), params))
    return out


def stage2_gain_ranges(grid: RobustnessGrid) -> list[dict[str, float]]:
    """Stable ``K_p`` interval of stage 2 at the nominal payload for each mode count (``[0, 0]``: none)."""
    params = grid.studied_controller
    base = grid.truth.physical or paper_physical_parameters()
    mu0 = nominal_tip_mass_ratio()
    out = []
    for n in grid.n_modes:
        plant = physical_platform(base.with_tip_mass_ratio(mu0).replace(n_modes=n))
        g = loops.stage2_plant_rig(plant)
        kps = np.geomspace(0.5, 500.0, 60)
        stable = [bool(np.max(loops.poles(loops.stage2_closed_loop(g, params.piezo, k)).real) < 0) for k in kps]
        if any(stable):
            probe = float(kps[int(np.argmax(stable))])
            lo, hi = loops.stable_gain_range(lambda k, g=g: loops.stage2_closed_loop(g, params.piezo, k), probe, 1e4)
        else:
            lo = hi = 0.0
        out.append({"n_modes": n, "kp_min": lo, "kp_max": hi})
    return out


@dataclass(frozen=True)
class RobustnessStudy:
    """Everything the study computed (plain numbers, JSON-ready through ``as_dict``)."""

    grid: RobustnessGrid
    cases: list[dict[str, object]]
    simultaneous: list[dict[str, object]]
    stage2_kp_ranges: list[dict[str, float]]
    nominal_tip_mass_ratio: float
    controller_kp: float
    V_p_max: float

    def as_dict(self) -> dict[str, object]:
        g = asdict(self.grid)
        g["truth"] = {k: v for k, v in g["truth"].items() if k != "physical"}
        g.pop("controller", None)
        return {
            "grid": g,
            "nominal_tip_mass_ratio": self.nominal_tip_mass_ratio,
            "controller_kp": self.controller_kp,
            "V_p_max": self.V_p_max,
            "cases": self.cases,
            "simultaneous": self.simultaneous,
            "stage2_kp_ranges": self.stage2_kp_ranges,
        }

    def case(self, tip_mass_ratio: float, n_modes: int) -> dict[str, object]:
        for c in self.cases:
            if c["n_modes"] == n_modes and math.isclose(c["tip_mass_ratio"], tip_mass_ratio, abs_tol=1e-12):
                return c
        raise KeyError((tip_mass_ratio, n_modes))


def run_study(
    grid: RobustnessGrid | None = None, workers: int = 2, progress: Progress | None = None
) -> RobustnessStudy:
    """Run every case of ``grid`` (default ``default_grid()``) on ``workers`` processes (1: in this process)."""
    grid = grid or default_grid()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    todo = grid.cases
    results: dict[tuple[float, int], dict[str, object]] = {}
    total = len(todo) + 1
    if workers == 1:
        for k, (mu, n) in enumerate(todo):
            results[(mu, n)] = run_case(mu, n, grid)
            if progress:
                progress(k + 1, total)
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(run_case, mu, n, grid): (mu, n) for mu, n in todo}
            for k, fut in enumerate(as_completed(futures)):
                results[futures[fut]] = fut.result()
                if progress:
                    progress(k + 1, total)
    simultaneous = simultaneous_checks(grid)
    kp_ranges = stage2_gain_ranges(grid)
    if progress:
        progress(total, total)
    return RobustnessStudy(
        grid=grid,
        cases=[results[c] for c in todo],
        simultaneous=simultaneous,
        stage2_kp_ranges=kp_ranges,
        nominal_tip_mass_ratio=nominal_tip_mass_ratio(),
        controller_kp=grid.studied_controller.piezo.kp,
        V_p_max=(grid.truth.physical or paper_physical_parameters()).V_p_max,
    )


def cases_by_modes(study: RobustnessStudy, key: str) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """``{n_modes: (tip_mass_ratios, values of key)}`` with ``None`` as ``nan`` (for figures and tables)."""
    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for n in study.grid.n_modes:
        rows: Sequence[dict[str, object]] = sorted(
            (c for c in study.cases if c["n_modes"] == n), key=lambda c: c["tip_mass_ratio"]
        )
        mu = np.array([c["tip_mass_ratio"] for c in rows], dtype=float)
        val = np.array([np.nan if c[key] is None else c[key] for c in rows], dtype=float)
        out[n] = (mu, val)
    return out
