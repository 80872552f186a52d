"""Compiled runs: one (``simulate_compiled``) or many at once (``simulate_batch``).

Both run the numba kernel (``flexlink.sim.kernel``), which repeats the loop of
``flexlink.sim.simulator.simulate_reference`` with ideal sensors or the truth rig's
(``flexlink.model.sensors.TruthSensors``). ``simulate_compiled``
(what ``flexlink.simulate`` runs by default) uses the same cached ``HybridStepper``
propagators as the reference and returns the same ``SimulationResult`` to the last
bit; ``simulate_batch`` computes each plant's propagators in the kernel and returns the
``run_metrics`` figures of every case as arrays (and, on request, the time series),
spreading chunks of cases over threads (the kernel releases the GIL) or forked worker
processes. numba's ``prange`` was measured too and was no faster, and it adds a compile
and threading-layer constraints, so it is not offered (docs/performance.md).
"""

from __future__ import annotations

import math
import multiprocessing
import numbers
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from dataclasses import dataclass, replace

import numpy as np

from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import ControllerParameters
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.model.sensors import TruthSensors
from flexlink.sim import flatten, jit_cache
from flexlink.sim import kernel as K
from flexlink.sim.metrics import RESIDUAL_WINDOW_S, SETTLING_TOL_RAD, RunMetrics
from flexlink.sim.result import SimulationResult
from flexlink.sim.simulator import IdealSensors, SensorModel, SetPoints, normalise_setpoints, prepare_run
from flexlink.sim.stepper import HybridStepper

BACKENDS = ("threads", "processes")
METRIC_NAMES = tuple(RunMetrics.__dataclass_fields__)
BATCH_LEVELS = HybridStepper.__dataclass_fields__["levels"].default
"""Dyadic levels of the event search in batches (``HybridStepper``'s default)."""

_FORK_BATCH: tuple | None = None  # the batch that forked workers read (copy-on-write)
_FORK_LOCK = threading.Lock()  # one process-pool batch at a time sets _FORK_BATCH


def _check_run(duration_s: float, command_delay_samples: int) -> None:
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be a positive number of seconds, got {duration_s!r}")
    if int(command_delay_samples) != command_delay_samples or command_delay_samples < 0:
        raise ValueError(f"command_delay_samples must be an integer >= 0, got {command_delay_samples!r}")


def _result(series_f: np.ndarray, series_i: np.ndarray, n_samples: int, ts: float) -> SimulationResult:
    return SimulationResult(
        t=np.arange(n_samples) * ts,
        theta_m=series_f[K.R_THETA_M, :n_samples],
        theta_t=series_f[K.R_THETA_T, :n_samples],
        gamma_coup=series_f[K.R_GAMMA, :n_samples],
        v_tip=series_f[K.R_V_TIP, :n_samples],
        v_tip_valid=series_i[K.R_VALID, :n_samples].view(np.bool_),
        V_m=series_f[K.R_V_M, :n_samples],
        V_p=series_f[K.R_V_P, :n_samples],
        brake=series_i[K.R_BRAKE, :n_samples].view(np.bool_),
        stage=series_i[K.R_STAGE, :n_samples],
        reference=series_f[K.R_REF, :n_samples],
        sample_time_s=ts,
    )


@dataclass(frozen=True)
class CompiledCase:
    """One run packed for ``kernel.run_case``; ``run`` updates ``x`` and ``state`` in place."""

    plant: tuple[np.ndarray, ...]
    ctrl: tuple[np.ndarray, ...]
    state: tuple[np.ndarray, ...]
    schedule: tuple[np.ndarray, np.ndarray]
    sensor: tuple[np.ndarray, np.ndarray]
    x: np.ndarray
    n_samples: int
    delay: int
    sample_time_s: float

    def copy(self) -> CompiledCase:
        """The same case with fresh copies of the arrays that a run changes."""
        return replace(self, state=tuple(a.copy() for a in self.state), x=self.x.copy())

    def run(self, exact: bool = True, record: bool = True) -> tuple[np.ndarray, SimulationResult | None]:
        """``(metrics, result)``: ``metrics[kernel.M_*]`` as ``run_metrics`` defines them.

        ``exact`` is accepted for compatibility: every run now reproduces the reference exactly.
        """
        n = self.n_samples if record else 1
        series_f = np.empty((K.R_FLOAT_SIZE, n))
        series_i = np.empty((K.R_INT_SIZE, n), dtype=np.int8)
        metrics = np.zeros(K.M_SIZE)
        metric_q = flatten.metric_settings(0.0, SETTLING_TOL_RAD, RESIDUAL_WINDOW_S)
        out = (series_f, series_i, metrics)
        args = (
            self.plant,
            self.ctrl,
            self.state,
            self.schedule,
            self.sensor,
            self.x,
            self.n_samples,
            self.delay,
            metric_q,
        )
        jit_cache.before_kernel("run_case")
        K.run_case(*args, bool(record), out, K.work_buffers(self.x.shape[0], self.delay))
        return metrics, _result(series_f, series_i, self.n_samples, self.sample_time_s) if record else None


def compile_case(
    plant: FlexibleLinkPlant,
    controller: TwoStageController,
    reference: SetPoints,
    duration_s: float,
    x0: np.ndarray | None = None,
    stepper: HybridStepper | None = None,
    sensors: SensorModel | None = None,
    command_delay_samples: int = 0,
) -> CompiledCase:
    """Check and pack the arguments of ``simulate`` (same checks, same messages).

    The plant's part (propagators included) comes from ``flatten.kernel_plant``'s cache:
    the same propagators ``HybridStepper`` uses, so the run is the reference's to the bit.
    """
    run = prepare_run(plant, controller, reference, duration_s, x0, stepper, command_delay_samples, False)
    if sensors is not None and type(sensors) not in (IdealSensors, TruthSensors):
        raise ValueError(
            "sensors: the compiled kernel supports None, IdealSensors and TruthSensors, "
            f"got {type(sensors).__name__}; use flexlink.simulate(..., engine='reference') for other sensor models"
        )
    if stepper is not None and type(stepper) is not HybridStepper:
        raise ValueError(f"stepper: the compiled kernel supports HybridStepper only, got {type(stepper).__name__}")
    levels = BATCH_LEVELS if stepper is None else stepper.levels
    window = sensors.window_rad if type(sensors) is IdealSensors else None
    fc = flatten.flat_controller(controller)
    return CompiledCase(
        plant=flatten.kernel_plant(plant, controller.sample_time_s, levels, window),
        ctrl=(fc.sos, fc.ctrl_f, fc.ctrl_i),
        state=(fc.sos_state, fc.window, fc.state_f, fc.state_i),
        schedule=flatten.setpoint_arrays(run.setpoints),
        sensor=flatten.flat_sensors(sensors.params if type(sensors) is TruthSensors else None, run.n_samples),
        x=np.ascontiguousarray(run.x),
        n_samples=run.n_samples,
        delay=int(command_delay_samples),
        sample_time_s=controller.sample_time_s,
    )


def simulate_compiled(
    plant: FlexibleLinkPlant,
    controller: TwoStageController,
    reference: SetPoints,
    duration_s: float,
    x0: np.ndarray | None = None,
    stepper: HybridStepper | None = None,
    sensors: SensorModel | None = None,
    command_delay_samples: int = 0,
    *,
    exact: bool = True,
) -> SimulationResult:
    """``simulate`` run by the compiled kernel: same arguments, same result, same final controller state.

    Ideal sensors (``None`` or ``IdealSensors``) and ``TruthSensors`` are compiled; other sensor models
    raise ``ValueError`` (``flexlink.simulate`` falls back to the reference for them).
    The series are those of ``simulate(..., engine="reference")`` to the last bit (both
    sum every product in the same order); ``exact`` is accepted for compatibility and
    changes nothing.
    """
    case = compile_case(plant, controller, reference, duration_s, x0, stepper, sensors, command_delay_samples)
    _, result = case.run(exact=exact, record=True)
    controller.state = flatten.unpack_state(*case.state)
    return result


@dataclass(frozen=True)
class BatchResult:
    """``run_metrics`` of every case as arrays (``nan`` where an event did not happen)."""

    switch_time_s: np.ndarray
    settling_time_s: np.ndarray
    residual_v_tip_m_s: np.ndarray
    final_error_rad: np.ndarray
    peak_V_m: np.ndarray
    peak_V_p: np.ndarray
    series: list[SimulationResult] | None = None
    """One ``SimulationResult`` per case with ``return_series=True`` (views of shared arrays)."""

    @property
    def n_cases(self) -> int:
        return int(self.switch_time_s.shape[0])

    def metrics(self, case: int) -> RunMetrics:
        return RunMetrics(**{name: float(getattr(self, name)[case]) for name in METRIC_NAMES})

    def as_columns(self) -> dict[str, np.ndarray]:
        """One column per metric (units in the names), for pandas or Parquet."""
        return {name: getattr(self, name) for name in METRIC_NAMES}


def _broadcast(name: str, items: list, n_cases: int) -> list:
    if len(items) == 1:
        return items * n_cases
    if len(items) != n_cases:
        raise ValueError(f"{name} must hold one entry or one per case ({n_cases}), got {len(items)}")
    return items


def _is_schedule(reference: object) -> bool:
    """A number or a sequence of (time_s, angle_rad) pairs (one case's set-points)."""
    if isinstance(reference, numbers.Real):
        return True
    try:
        return all(len(p) == 2 and all(isinstance(v, numbers.Real) for v in p) for p in reference)
    except TypeError:
        return False


def _as_list(value: object, kind: type | tuple[type, ...]) -> list:
    if isinstance(value, kind):
        return [value]
    return list(value)


def _distinct(items: list) -> tuple[list, np.ndarray]:
    """Distinct objects (by identity) and each item's index among them."""
    first: dict[int, int] = {}
    distinct = []
    idx = np.empty(len(items), dtype=np.int64)
    for i, item in enumerate(items):
        key = id(item)
        if key not in first:
            first[key] = len(distinct)
            distinct.append(item)
        idx[i] = first[key]
    return distinct, idx


def flatten_batch(
    plants: FlexibleLinkPlant | Sequence[FlexibleLinkPlant],
    controllers: TwoStageController | ControllerParameters | Sequence[TwoStageController | ControllerParameters],
    references: SetPoints | Sequence[SetPoints],
    duration_s: float,
    command_delay_samples: int | Sequence[int] = 0,
    sensors: SensorModel | Sequence[SensorModel | None] | None = None,
) -> flatten.FlatBatch:
    """Validate and broadcast the cases of ``simulate_batch`` into a ``FlatBatch``."""
    plant_list = _as_list(plants, FlexibleLinkPlant)
    ctrl_list = _as_list(controllers, TwoStageController | ControllerParameters)
    ref_list = [references] if _is_schedule(references) else list(references)
    ref_list = [float(r) if isinstance(r, numbers.Real) else r for r in ref_list]
    delay_list = (
        [command_delay_samples] if isinstance(command_delay_samples, numbers.Integral) else list(command_delay_samples)
    )
    sensor_list = [sensors] if sensors is None or not isinstance(sensors, Sequence) else list(sensors)
    n_cases = max(len(plant_list), len(ctrl_list), len(ref_list), len(delay_list), len(sensor_list))
    if n_cases == 0 or not (plant_list and ctrl_list and ref_list and delay_list):
        raise ValueError("simulate_batch needs at least one plant, controller, reference and delay")
    for d in delay_list:
        _check_run(duration_s, d)
    for i, p in enumerate(plant_list):
        if not isinstance(p, FlexibleLinkPlant):
            raise ValueError(f"plants[{i}] must be a FlexibleLinkPlant, got {type(p).__name__}")
    ctrls = []
    for i, c in enumerate(ctrl_list):
        if isinstance(c, ControllerParameters):
            c = TwoStageController(c)
        if not isinstance(c, TwoStageController):
            raise ValueError(f"controllers[{i}] must be a TwoStageController or ControllerParameters")
        ctrls.append(c)
    plant_list = _broadcast("plants", plant_list, n_cases)
    ctrls = _broadcast("controllers", ctrls, n_cases)
    ref_list = _broadcast("references", ref_list, n_cases)
    delays = np.array(_broadcast("command_delay_samples", delay_list, n_cases), dtype=np.int64)
    sensor_list = _broadcast("sensors", sensor_list, n_cases)
    for i, (sensor, plant) in enumerate(zip(sensor_list, plant_list, strict=True)):
        ideal_here = type(sensor) is IdealSensors and sensor.window_rad == plant.vibrometer_window_rad
        if not (sensor is None or ideal_here or type(sensor) is TruthSensors):
            raise ValueError(
                f"sensors[{i}]: a batch runs None (ideal sensors with the plant's field of view) or "
                f"TruthSensors, got {type(sensor).__name__}; use flexlink.simulate for other sensor models"
            )
    # one row per distinct sensor model: TruthSensors by their parameters, ideal sensors (None) share one
    sensor_keys = [sensor.params if type(sensor) is TruthSensors else None for sensor in sensor_list]
    distinct_keys = list(dict.fromkeys(sensor_keys))
    sensor_idx = np.array([distinct_keys.index(key) for key in sensor_keys], dtype=np.int64)

    plant_objs, plant_idx = _distinct(plant_list)
    ctrl_objs, ctrl_idx = _distinct(ctrls)
    ref_objs, ref_idx = _distinct(ref_list)
    flat_ctrls = [flatten.flat_controller(c) for c in ctrl_objs]
    flat_refs = []
    for i, r in enumerate(ref_objs):
        try:
            flat_refs.append(flatten.setpoint_arrays(normalise_setpoints(r)))
        except ValueError as exc:
            raise ValueError(f"references[{i}]: {exc}") from exc
    samples_per_ctrl = np.array([round(duration_s / c.sample_time_s) + 1 for c in ctrl_objs], dtype=np.int64)
    n_noise = int(samples_per_ctrl.max())
    flat_sensors = [flatten.flat_sensors(key, n_noise) for key in distinct_keys]
    return flatten.flat_batch(
        plant_objs,
        flat_ctrls,
        flat_refs,
        flat_sensors,
        plant_idx,
        ctrl_idx,
        ref_idx,
        sensor_idx,
        delays,
        samples_per_ctrl[ctrl_idx],
    )


def _run_range(batch: flatten.FlatBatch, lo: int, hi: int, offset: int, settings: tuple) -> None:
    """Cases ``lo..hi-1`` into rows ``case - offset`` of the output arrays in ``settings`` (releases the GIL)."""
    metric_q, _exact, record, series_f, series_i, metrics = settings
    data = (batch.plants, batch.controllers, batch.references, batch.sensors, batch.cases)
    K.run_cases(lo, hi, offset, data, BATCH_LEVELS, metric_q, record, (series_f, series_i, metrics))


def _fork_worker(lo: int, hi: int) -> tuple[int, int, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Process-pool worker: cases ``lo..hi-1`` of the batch inherited at fork."""
    batch, metric_q, exact, record, n_max = _FORK_BATCH
    series_f, series_i = _series_arrays(hi - lo, n_max, record)
    metrics = np.zeros((hi - lo, K.M_SIZE))
    _run_range(batch, lo, hi, lo, (metric_q, exact, record, series_f, series_i, metrics))
    return lo, hi, metrics, series_f if record else None, series_i if record else None


def _series_arrays(n_cases: int, n_samples: int, record: bool) -> tuple[np.ndarray, np.ndarray]:
    """Series buffers, or 1-sample placeholders when nothing is recorded."""
    shape = (n_cases, n_samples) if record else (1, 1)
    return (
        np.zeros((shape[0], K.R_FLOAT_SIZE, shape[1])),
        np.zeros((shape[0], K.R_INT_SIZE, shape[1]), dtype=np.int8),
    )


def simulate_batch(
    plants: FlexibleLinkPlant | Sequence[FlexibleLinkPlant],
    controllers: TwoStageController | ControllerParameters | Sequence[TwoStageController | ControllerParameters],
    references: SetPoints | Sequence[SetPoints],
    duration_s: float,
    *,
    n_workers: int = 2,
    return_series: bool = False,
    progress: Callable[[int], object] | None = None,
    command_delay_samples: int | Sequence[int] = 0,
    backend: str = "threads",
    chunk_size: int | None = None,
    move_start_s: float = 0.0,
    tol_rad: float = SETTLING_TOL_RAD,
    residual_window_s: float = RESIDUAL_WINDOW_S,
    exact: bool = False,
    sensors: SensorModel | Sequence[SensorModel | None] | None = None,
) -> BatchResult:
    """Run every case (plant, controller, reference) for ``duration_s`` and return its ``run_metrics``.

    ``plants``, ``controllers`` and ``references`` are one item (used by every case)
    or one per case. A reference is an angle [rad] or a list of ``(time_s, angle_rad)``
    pairs, so ``references=[0.5, 0.3]`` is two cases and ``[(0, 0.5), (2, 0)]`` is one
    schedule for all cases (write ``[[(0, 0.5)], [(0, 0.3)]]`` for one schedule each).
    Every case starts with the plant at rest and the controller in its current state
    (controllers are not modified). Plants may have different numbers of modes.
    ``sensors`` (one or one per case): ``None`` for ideal readings, or a ``TruthSensors``
    (quantisation, noise, offset and the vibrometer's range, as ``simulate`` with it).

    ``progress(n)`` is called with the number of cases finished since the last call
    (``tqdm(...).update`` fits). ``backend``: ``"threads"`` (default: ``n_workers``
    threads run chunks of ``chunk_size`` cases; the kernel releases the GIL) or
    ``"processes"`` (``n_workers`` forked processes; not for programs whose other threads
    hold locks). Memory without series is a few hundred bytes per case; with
    ``return_series`` it is ``88 * n_samples`` bytes per case, and each distinct
    ``TruthSensors`` (by its parameters, the seed included) adds ``16 * n_samples`` bytes of noise.

    Propagators are computed in the kernel (``kernel.dyadic_propagators``, within about
    1e-14 of ``HybridStepper``'s), so results match ``simulate`` + ``run_metrics`` to
    rounding (``exact`` is accepted for compatibility and changes nothing).
    ``move_start_s``, ``tol_rad`` and ``residual_window_s`` are those of ``run_metrics``.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if int(n_workers) != n_workers or n_workers < 1:
        raise ValueError(f"n_workers must be a positive integer, got {n_workers!r}")
    batch = flatten_batch(plants, controllers, references, duration_s, command_delay_samples, sensors)
    jit_cache.before_kernel("run_cases")
    n_cases = batch.n_cases
    n_max = batch.max_samples
    if chunk_size is None:
        chunk_size = max(1, min(256, math.ceil(n_cases / (4 * n_workers))))
    record = bool(return_series)
    series_f, series_i = _series_arrays(n_cases, n_max, record)
    metrics = np.zeros((n_cases, K.M_SIZE))
    metric_q = flatten.metric_settings(move_start_s, tol_rad, residual_window_s)
    out = (metric_q, exact, record, series_f, series_i, metrics)
    chunks = [(lo, min(lo + chunk_size, n_cases)) for lo in range(0, n_cases, chunk_size)]

    def report(n: int) -> None:
        if progress is not None:
            progress(n)

    if backend == "threads" and n_workers > 1 and len(chunks) > 1:
        with ThreadPoolExecutor(max_workers=n_workers) as pool:
            futures = {pool.submit(_run_range, batch, lo, hi, 0, out): hi - lo for lo, hi in chunks}
            for fut in as_completed(futures):
                fut.result()
                report(futures[fut])
    elif backend == "processes" and n_workers > 1 and len(chunks) > 1:
        global _FORK_BATCH
        _run_range(batch, 0, 0, 0, out)  # compile or load the kernel once, before forking
        _FORK_LOCK.acquire()
        _FORK_BATCH = (batch, metric_q, exact, record, n_max)
        try:
            ctx = multiprocessing.get_context("fork")
            with ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx) as pool:
                futures = [pool.submit(_fork_worker, lo, hi) for lo, hi in chunks]
                for fut in as_completed(futures):
                    lo, hi, m, sf, si = fut.result()
                    metrics[lo:hi] = m
                    if record:
                        series_f[lo:hi], series_i[lo:hi] = sf, si
                    report(hi - lo)
        finally:
            _FORK_BATCH = None
            _FORK_LOCK.release()
    else:
        for lo, hi in chunks:
            _run_range(batch, lo, hi, 0, out)
            report(hi - lo)

    series = None
    if record:
        ts_case = batch.controllers[1][batch.cases[1], K.C_TS]
        series = [_result(series_f[i], series_i[i], int(batch.cases[5][i]), float(ts_case[i])) for i in range(n_cases)]
    return BatchResult(*(metrics[:, i].copy() for i in range(K.M_SIZE)), series=series)
