"""The fault matrix: every injected fault started in every stage, on the simulated plant.

A ``SimLoop`` is the paper platform (``HybridStepper``, exact ZOH with stick-slip)
behind a ``SafetySupervisor``, with a ``FaultInjector`` between them on both streams.
For each stage a nominal 0.5 rad move is run once and its state is kept
``PRE_ROLL`` samples before the fault's onset; each scenario restarts from there (the
injector sees the pre-roll, so delays and stuck values have a past) and runs
``horizon`` samples past the onset (``AFTER_FAULT`` samples past a latched fault).

``SCENARIOS`` holds what is documented for each fault: the fault codes that must be
raised when it starts in each stage (``()``: the fault is tolerated, nothing beyond
``TOLERATE`` may happen). The reaction to each code is ``POLICY``. ``tests/test_fault_matrix.py``
checks every run against these definitions and ``docs/faults.md`` shows the tables
made by ``policy_table`` and ``matrix_table`` (``docs/gen_faults.py`` rewrites them).

The matrix runs with ``brake_s = 0.02`` (a brake's engagement time) so that the brake
is a stage of its own; the default 1 ms brake lasts a single sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from flexlink.control.controller import Command, TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.control.parameters import ControllerParameters
from flexlink.control.safety import (
    CONDITIONS,
    POLICY,
    POLICY_STAGES,
    FaultCode,
    Reaction,
    RigReading,
    SafetyConfig,
    SafetyLimits,
    SafetyOutput,
    SafetySupervisor,
)
from flexlink.control.supervisor import Stage
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.model.platform import paper_platform
from flexlink.runtime import faults as fl
from flexlink.sim.stepper import STUCK, HybridStepper

MOVE_RAD = 0.5
PRE_ROLL = 20
DEFAULT_HORIZON = 200
AFTER_FAULT = 20
"""Samples run once a FAULT is latched (nothing but a reset edge can change it)."""


class SampleRecord(NamedTuple):
    now_s: float
    reading: RigReading
    """What the safety supervisor read (after the sensor faults)."""
    output: SafetyOutput
    applied: Command
    """What reached the plant (after the actuator faults)."""


class SimLoop:
    """Plant, fault injector and safety supervisor advanced one sample at a time."""

    def __init__(
        self,
        plant: FlexibleLinkPlant,
        params: ControllerParameters,
        config: SafetyConfig | None = None,
        stepper: HybridStepper | None = None,
    ) -> None:
        self.plant = plant
        self.sample_time_s = params.sample_time_s
        self.stepper = stepper if stepper is not None else HybridStepper(plant, self.sample_time_s)
        self.safety = SafetySupervisor(TwoStageController(params), config)
        self.injector = fl.FaultInjector()
        self._c_out, self._d_out = plant.output_matrices()
        self.x = np.zeros(plant.n_states)
        self.regime = STUCK
        self.k = 0
        self.V_p_applied = 0.0
        self.aim_rad = 0.0

    def set_reference(self, theta_t_ref_rad: float) -> None:
        self.aim_rad = theta_t_ref_rad
        self.safety.set_reference(theta_t_ref_rad)

    def step(self) -> SampleRecord:
        now_s = self.k * self.sample_time_s
        theta_m, gamma_coup, theta_t, v_tip = self._c_out @ self.x + self._d_out[:, 1] * self.V_p_applied
        valid = bool(abs(theta_t - self.aim_rad) <= self.plant.vibrometer_window_rad)
        r = RigReading.at(now_s, float(theta_m), float(gamma_coup), float(v_tip) if valid else 0.0, valid)
        r = self.injector.reading(self.k, r)
        out = self.safety.step(r, now_s)
        applied = self.injector.command(self.k, out.command)
        self.x, self.regime = self.stepper.advance(self.x, self.regime, applied.V_m, applied.V_p, applied.brake)
        self.V_p_applied = min(max(applied.V_p, -self.plant.V_p_max), self.plant.V_p_max)
        self.k += 1
        return SampleRecord(now_s, r, out, applied)

    def snapshot(self) -> tuple:
        return (self.x.copy(), self.regime, self.k, self.V_p_applied, self.aim_rad, self.safety.snapshot())

    def restore(self, snap: tuple) -> None:
        x, self.regime, self.k, self.V_p_applied, self.aim_rad, safety = snap
        self.x = x.copy()
        self.safety.restore(safety)


FaultFactory = Callable[[int, float], list[fl.Fault]]


@dataclass(frozen=True)
class Scenario:
    """One injected fault and the codes documented for it per stage of onset."""

    name: str
    make: FaultFactory
    """(onset sample, sample time) -> the faults to inject."""
    expect: dict[Stage, tuple[FaultCode, ...]] = field(default_factory=dict)
    late_stage1: bool = False
    """Start it late in stage 1 (the vibrometer sees the tip), not 20 ms into the move."""
    stage1_horizon: int = DEFAULT_HORIZON
    """Samples run past an onset in stage 1 (slow drifts need longer); other stages run ``DEFAULT_HORIZON``."""

    def expected(self, stage: Stage) -> tuple[FaultCode, ...]:
        return self.expect.get(stage, ())


def _all(*codes: FaultCode) -> dict[Stage, tuple[FaultCode, ...]]:
    return {stage: codes for stage in POLICY_STAGES}


def _only(stage: Stage, *codes: FaultCode) -> dict[Stage, tuple[FaultCode, ...]]:
    return {stage: codes}


_S = FaultCode
_STALE = {"theta_m": _S.THETA_M_STALE, "gamma_coup": _S.GAMMA_COUP_STALE, "v_tip": _S.V_TIP_STALE}
_INVALID = {"theta_m": _S.THETA_M_INVALID, "gamma_coup": _S.GAMMA_COUP_INVALID, "v_tip": _S.V_TIP_INVALID}
_NOISE = {"theta_m": 1e-4, "gamma_coup": 0.01, "v_tip": 0.01}
_OFFSET = {"theta_m": 0.05, "gamma_coup": 0.2, "v_tip": 0.01}
_DRIFT = {"theta_m": 1.0, "gamma_coup": 1.0, "v_tip": 0.05}


def _sensor_scenarios(s: str) -> list[Scenario]:
    late = s == "v_tip"
    slow = DEFAULT_HORIZON if late else 2500
    stuck = {"theta_m": _only(Stage.STAGE1, _S.MOTOR_STALL), "gamma_coup": _only(Stage.STAGE1, _S.OUT_OF_ENVELOPE)}
    moving = {stage: (_S.OUT_OF_ENVELOPE,) for stage in POLICY_STAGES if stage != Stage.IDLE}
    drifting = {"theta_m": moving, "gamma_coup": _only(Stage.STAGE1, _S.OUT_OF_ENVELOPE)}
    offset = {"gamma_coup": _only(Stage.STAGE1, _S.OUT_OF_ENVELOPE)}
    return [
        Scenario(f"{s} off", lambda k, ts: [fl.Off(sensor=s, start=k)], _all(_STALE[s]), late),
        Scenario(f"{s} stuck", lambda k, ts: [fl.Stuck(sensor=s, start=k)], stuck.get(s, {}), late, slow),
        Scenario(f"{s} NaN", lambda k, ts: [fl.NotANumber(sensor=s, start=k)], _all(_INVALID[s]), late),
        Scenario(f"{s} garbage", lambda k, ts: [fl.Garbage(sensor=s, start=k, seed=1)], _all(_INVALID[s]), late),
        Scenario(
            f"{s} noise burst",
            lambda k, ts: [fl.NoiseBurst(sensor=s, start=k, stop=k + 50, sigma=_NOISE[s], seed=2)],
            {},
            late,
        ),
        Scenario(f"{s} delayed 2", lambda k, ts: [fl.Delayed(sensor=s, start=k, delay=2)], {}, late),
        Scenario(f"{s} delayed 10", lambda k, ts: [fl.Delayed(sensor=s, start=k, delay=10)], _all(_STALE[s]), late),
        Scenario(
            f"{s} intermittent",
            lambda k, ts: [fl.Intermittent(sensor=s, start=k, probability=0.6, seed=3)],
            _all(_STALE[s]),
            late,
        ),
        Scenario(
            f"{s} offset",
            lambda k, ts: [fl.Offset(sensor=s, start=k, offset=_OFFSET[s])],
            offset.get(s, {}),
            late,
            slow,
        ),
        Scenario(
            f"{s} drift",
            lambda k, ts: [fl.Drift(sensor=s, start=k, rate_per_s=_DRIFT[s], sample_time_s=ts)],
            drifting.get(s, {}),
            late,
            slow,
        ),
    ]


_RIG_SENSOR_SCENARIOS: list[Scenario] = [
    Scenario("theta_m glitch 0.05 rad", lambda k, ts: [fl.Spike(sensor="theta_m", start=k, size=0.05)]),
    Scenario(
        "gamma_coup saturated at 0.05 N m", lambda k, ts: [fl.Saturated(sensor="gamma_coup", start=k, limit=0.05)]
    ),
    Scenario(
        "gamma_coup spikes 20 N m",
        lambda k, ts: [fl.Spike(sensor="gamma_coup", start=k, size=20.0, every=25)],
        _all(_S.GAMMA_COUP_INVALID),
    ),
    Scenario(
        "gamma_coup cable break",
        lambda k, ts: [fl.CableBreak(sensor="gamma_coup", start=k, rail=12.0)],
        _all(_S.GAMMA_COUP_INVALID),
    ),
]

SCENARIOS: list[Scenario] = [
    *_sensor_scenarios("theta_m"),
    *_sensor_scenarios("gamma_coup"),
    *_sensor_scenarios("v_tip"),
    *_RIG_SENSOR_SCENARIOS,
    Scenario("V_m saturated at 0.3 V", lambda k, ts: [fl.ActuatorSaturation(channel="V_m", start=k, limit=0.3)]),
    Scenario(
        "V_m stuck",
        lambda k, ts: [fl.ActuatorStuck(channel="V_m", start=k)],
        _only(Stage.STAGE1, _S.OUT_OF_ENVELOPE),
        stage1_horizon=500,
    ),
    Scenario("V_p saturated at 0.05 V", lambda k, ts: [fl.ActuatorSaturation(channel="V_p", start=k, limit=0.05)]),
    Scenario("V_p stuck", lambda k, ts: [fl.ActuatorStuck(channel="V_p", start=k)]),
    Scenario("brake stuck released", lambda k, ts: [fl.ActuatorStuck(channel="brake", start=k, value=False)]),
    Scenario(
        "brake stuck engaged",
        lambda k, ts: [fl.ActuatorStuck(channel="brake", start=k, value=True)],
        _only(Stage.STAGE1, _S.MOTOR_STALL),
    ),
    Scenario("e-stop pressed", lambda k, ts: [fl.EStop(start=k, stop=k + 20)], _all(_S.ESTOP)),
    Scenario("packet loss, 3 samples", lambda k, ts: [fl.PacketLoss(start=k, stop=k + 3)], _all(_S.PACKET_LOST)),
    Scenario("packet loss, sustained", lambda k, ts: [fl.PacketLoss(start=k)], _all(_S.PACKET_LOST, _S.PACKETS_LOST)),
    Scenario("one overrun", lambda k, ts: [fl.Overrun(start=k, stop=k + 1)], _all(_S.OVERRUN)),
    Scenario("overrun every sample", lambda k, ts: [fl.Overrun(start=k)], _all(_S.OVERRUN, _S.OVERRUNS)),
]


def matrix_controller_parameters() -> ControllerParameters:
    params = paper_controller_parameters()
    return replace(params, switching=replace(params.switching, brake_s=0.02))


@lru_cache(maxsize=1)
def _rig() -> tuple[FlexibleLinkPlant, ControllerParameters, HybridStepper]:
    plant, params = paper_platform(), matrix_controller_parameters()
    return plant, params, HybridStepper(plant, params.sample_time_s)


def new_loop() -> SimLoop:
    """A ``SimLoop`` of the matrix: paper platform, paper controller with a 20 ms brake, at rest."""
    plant, params, stepper = _rig()
    return SimLoop(plant, params, stepper=stepper)


@lru_cache(maxsize=1)
def _shared_loop() -> SimLoop:
    return new_loop()


@dataclass(frozen=True)
class StageStarts:
    """Snapshots ``PRE_ROLL`` samples before each stage's onset, and the onsets."""

    snapshots: dict[tuple[Stage, bool], tuple]
    onsets: dict[tuple[Stage, bool], int]


@lru_cache(maxsize=1)
def stage_starts() -> StageStarts:
    loop = new_loop()
    loop.set_reference(MOVE_RAD)
    stages = []
    while not stages or stages[-1] != Stage.DONE or len(stages) - stages.index(Stage.DONE) < 100:
        stages.append(loop.step().output.command.stage)
        if len(stages) > 20000:
            raise RuntimeError("the nominal move did not reach DONE in 20 s")
    st = np.array(stages)
    switch = int(np.flatnonzero(st == Stage.BRAKE)[0])
    onsets = {
        (Stage.STAGE1, False): 20,
        (Stage.STAGE1, True): switch - 100,
        (Stage.BRAKE, False): switch + 1,
        (Stage.STAGE2, False): int(np.flatnonzero(st == Stage.STAGE2)[0]) + 50,
        (Stage.DONE, False): int(np.flatnonzero(st == Stage.DONE)[0]) + 50,
    }
    snapshots = {}
    loop = new_loop()
    loop.set_reference(MOVE_RAD)
    for key, onset in sorted(onsets.items(), key=lambda item: item[1]):
        while loop.k < onset - PRE_ROLL:
            loop.step()
        snapshots[key] = loop.snapshot()
    idle = new_loop()
    for _ in range(10):
        idle.step()
    snapshots[(Stage.IDLE, False)] = idle.snapshot()
    onsets[(Stage.IDLE, False)] = 10 + PRE_ROLL
    return StageStarts(snapshots, onsets)


@dataclass(frozen=True)
class ScenarioRun:
    scenario: Scenario
    stage: Stage
    onset: int
    """Index of the onset sample in ``records``."""
    records: list[SampleRecord]
    limits: SafetyLimits


def run_scenario(scenario: Scenario, stage: Stage) -> ScenarioRun:
    """``scenario`` started in ``stage``; the records start ``PRE_ROLL`` samples before the onset."""
    starts = stage_starts()
    key = (stage, scenario.late_stage1 and stage == Stage.STAGE1)
    loop = _shared_loop()  # every mutable part is restored or replaced below
    loop.restore(starts.snapshots[key])
    onset = starts.onsets[key]
    loop.injector = fl.FaultInjector(scenario.make(onset, loop.sample_time_s))
    horizon = scenario.stage1_horizon if stage == Stage.STAGE1 else DEFAULT_HORIZON
    records, latched = [], 0
    while len(records) < PRE_ROLL + horizon and latched < AFTER_FAULT:
        records.append(loop.step())
        latched = latched + 1 if loop.safety.latched else 0
    return ScenarioRun(scenario, stage, PRE_ROLL, records, loop.safety.limits)


def run_matrix() -> list[ScenarioRun]:
    return [run_scenario(sc, stage) for sc in SCENARIOS for stage in POLICY_STAGES]


def first_detection(run: ScenarioRun, code: FaultCode) -> int | None:
    """Samples from onset to the first sample whose ``active`` holds ``code``."""
    for i, rec in enumerate(run.records[run.onset :]):
        if rec.output.active >> code & 1:
            return i
    return None


def first_reaction(run: ScenarioRun, reaction: Reaction) -> int | None:
    for i, rec in enumerate(run.records[run.onset :]):
        if rec.output.reaction >= reaction:
            return i
    return None


def reaction_timeline(run: ScenarioRun) -> list[tuple[Reaction, int]]:
    """Each new worst reaction from the onset on, with its sample offset."""
    timeline: list[tuple[Reaction, int]] = []
    for i, rec in enumerate(run.records[run.onset :]):
        if rec.output.reaction > (timeline[-1][0] if timeline else Reaction.NONE):
            timeline.append((Reaction(rec.output.reaction), i))
    return timeline


def cell(run: ScenarioRun) -> str:
    """``CODE@n`` per expected code, then the reactions reached (n: samples after onset)."""
    codes = []
    for code in run.scenario.expected(run.stage):
        n = first_detection(run, code)
        codes.append(f"{code.name}@{'missed' if n is None else n}")
    steps = " -> ".join(f"{r.name.lower()}@{n}" for r, n in reaction_timeline(run))
    if not codes and not steps:
        return "not detected"
    return ": ".join(part for part in (" ".join(codes), steps) if part)


_STAGE_NAMES = {Stage.IDLE: "idle", Stage.STAGE1: "stage 1", Stage.BRAKE: "brake", Stage.STAGE2: "stage 2"}


def _stage_name(stage: Stage) -> str:
    return _STAGE_NAMES.get(stage, "done")


def policy_table() -> str:
    """Markdown: fault code x stage -> reaction, with the detecting condition."""
    head = "| code | condition | " + " | ".join(_stage_name(s) for s in POLICY_STAGES) + " |"
    rows = [head, "|" + " --- |" * (2 + len(POLICY_STAGES))]
    for code, reactions in POLICY.items():
        cells = " | ".join(r.name.lower() for r in reactions)
        rows.append(f"| `{code.name}` ({int(code)}) | {CONDITIONS[code]} | {cells} |")
    return "\n".join(rows)


def matrix_table(runs: list[ScenarioRun]) -> str:
    """Markdown: injected fault x stage of onset -> codes, reactions and samples from onset."""
    by_key = {(run.scenario.name, run.stage): run for run in runs}
    head = "| injected fault | " + " | ".join(_stage_name(s) for s in POLICY_STAGES) + " |"
    rows = [head, "|" + " --- |" * (1 + len(POLICY_STAGES))]
    for sc in SCENARIOS:
        name = sc.name + (" (late stage 1)" if sc.late_stage1 else "")
        rows.append(f"| {name} | " + " | ".join(cell(by_key[(sc.name, s)]) for s in POLICY_STAGES) + " |")
    return "\n".join(rows)
