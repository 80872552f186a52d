"""The sampled-data loop: the rig between samples, the controller at each sample.

``simulate`` runs the compiled kernel (``flexlink.sim.batch.simulate_compiled``) when it
supports the arguments, and this module's pure-Python loop (``simulate_reference``)
otherwise or on request (``engine="reference"``); both give the same series to the
last bit. The reference is the readable definition that the kernel repeats.
"""

from __future__ import annotations

import importlib.util
import logging
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from flexlink.control.controller import Measurement, TwoStageController
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.model.sensors import TruthSensors
from flexlink.sim.propagators import row_sums
from flexlink.sim.result import RunRecord, SimulationResult
from flexlink.sim.stepper import STUCK, HybridStepper

SetPoints = float | Sequence[tuple[float, float]]
ENGINES = ("compiled", "reference")

_log = logging.getLogger("flexlink.sim")
_noticed: set[str] = set()


class SensorModel(Protocol):
    """Turns the rig's true outputs at a sample into what the controller reads."""

    def measure(
        self, k: int, theta_m: float, gamma_coup: float, theta_t: float, v_tip: float, aim_rad: float
    ) -> Measurement: ...


@dataclass(frozen=True)
class IdealSensors:
    """Exact readings; the vibrometer sees the tip within ``window_rad`` of its aim."""

    window_rad: float

    def measure(
        self, k: int, theta_m: float, gamma_coup: float, theta_t: float, v_tip: float, aim_rad: float
    ) -> Measurement:
        ok = abs(theta_t - aim_rad) <= self.window_rad
        return Measurement(theta_m, gamma_coup, v_tip if ok else 0.0, ok)


def normalise_setpoints(reference: SetPoints) -> list[tuple[float, float]]:
    """``0.5`` or ``[(t0, r0), (t1, r1), ...]`` -> sorted ``[(time_s, theta_t_rad)]``."""
    if isinstance(reference, int | float):
        pairs = [(0.0, float(reference))]
    else:
        try:
            pairs = [(float(t), float(r)) for t, r in reference]
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"reference must be an angle in rad or a list of (time_s, angle_rad) pairs, got {reference!r}"
            ) from exc
    if not pairs:
        raise ValueError("reference needs at least one (time_s, angle_rad) set-point")
    for t, r in pairs:
        if not (math.isfinite(t) and math.isfinite(r)) or t < 0:
            raise ValueError(f"set-point ({t}, {r}) must have a finite time >= 0 s and a finite angle in rad")
    return sorted(pairs)


@dataclass(frozen=True)
class RunSetup:
    """Checked arguments of one run, shared by ``simulate`` and the compiled kernel."""

    setpoints: list[tuple[float, float]]
    stepper: HybridStepper | None  # None only with build_stepper=False
    n_samples: int
    x: np.ndarray


def prepare_run(
    plant: FlexibleLinkPlant,
    controller: TwoStageController,
    reference: SetPoints,
    duration_s: float,
    x0: np.ndarray | None,
    stepper: HybridStepper | None,
    command_delay_samples: int,
    build_stepper: bool = True,
) -> RunSetup:
    """Check ``simulate``'s arguments; errors name the argument. ``build_stepper``: make one if none is given."""
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be a positive number of seconds, got {duration_s!r}")
    setpoints = normalise_setpoints(reference)
    ts = controller.sample_time_s
    if stepper is None:
        stepper = HybridStepper(plant, ts) if build_stepper else None
    elif stepper.sample_time_s != ts or stepper.plant is not plant:
        raise ValueError("stepper was built for another plant or sample time")
    x = np.zeros(plant.n_states) if x0 is None else np.array(x0, dtype=float)
    if x.shape != (plant.n_states,):
        raise ValueError(f"x0 must have {plant.n_states} entries, got {x.shape}")
    if int(command_delay_samples) != command_delay_samples or command_delay_samples < 0:
        raise ValueError(f"command_delay_samples must be an integer >= 0, got {command_delay_samples!r}")
    return RunSetup(setpoints, stepper, round(duration_s / ts) + 1, x)


def kernel_unsupported(controller: object, stepper: object, sensors: object) -> str | None:
    """Why the compiled kernel cannot run these arguments, or ``None`` if it can."""
    if sensors is not None and type(sensors) not in (IdealSensors, TruthSensors):
        return f"the sensor model {type(sensors).__name__} is not compiled (only IdealSensors and TruthSensors are)"
    if type(controller) is not TwoStageController:
        return f"the controller {type(controller).__name__} is not compiled (only TwoStageController is)"
    if stepper is not None and type(stepper) is not HybridStepper:
        return f"the stepper {type(stepper).__name__} is not compiled (only HybridStepper is)"
    if importlib.util.find_spec("numba") is None:
        return "numba is not installed"
    return None


def _notice_fallback(reason: str) -> None:
    """One line per reason and process (logging's last-resort handler prints it to stderr)."""
    if reason in _noticed:
        return
    _noticed.add(reason)
    _log.warning("flexlink.simulate: %s; running the pure-Python reference path", reason)


def simulate(
    plant: FlexibleLinkPlant,
    controller: TwoStageController,
    reference: SetPoints,
    duration_s: float,
    x0: np.ndarray | None = None,
    stepper: HybridStepper | None = None,
    sensors: SensorModel | None = None,
    command_delay_samples: int = 0,
    *,
    engine: str = "compiled",
) -> SimulationResult:
    """Run ``controller`` against ``plant`` for ``duration_s``; the controller keeps its final state.

    ``engine="compiled"`` (default) runs the numba kernel, ``"reference"`` the
    pure-Python loop; the series are identical. Arguments the kernel does not support
    (a sensor model other than ``IdealSensors`` or ``TruthSensors``, a controller other than
    ``TwoStageController``, no numba) run the reference, with a one-line notice (a
    ``logging`` warning of ``flexlink.sim``, once per reason and process).
    See ``simulate_reference`` for what is simulated.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "compiled":
        reason = kernel_unsupported(controller, stepper, sensors)
        if reason is None:
            from flexlink.sim.batch import simulate_compiled

            return simulate_compiled(
                plant, controller, reference, duration_s, x0, stepper, sensors, command_delay_samples
            )
        _notice_fallback(reason)
    return simulate_reference(plant, controller, reference, duration_s, x0, stepper, sensors, command_delay_samples)


def simulate_reference(
    plant: FlexibleLinkPlant,
    controller: TwoStageController,
    reference: SetPoints,
    duration_s: float,
    x0: np.ndarray | None = None,
    stepper: HybridStepper | None = None,
    sensors: SensorModel | None = None,
    command_delay_samples: int = 0,
) -> SimulationResult:
    """Run ``controller`` against ``plant`` for ``duration_s`` in pure Python (the definition).

    Sensors are sampled at ``t_k = k Ts``; the command computed from them is held over
    ``[t_k, t_k+1)`` (zero-order hold, no computation delay). The strain reading sees
    the PEA voltage in force when it is sampled (the previous command). The vibrometer
    is aimed at the current set-point: its reading is valid while the tip angle is
    within ``plant.vibrometer_window_rad`` of it (``sensors`` replaces these ideal
    readings, e.g. with the truth rig's noise and quantisation).
    ``command_delay_samples`` delays every command by that many samples (computation
    delay of a real target); the rig sees zero voltages and the brake until then.
    """
    run = prepare_run(plant, controller, reference, duration_s, x0, stepper, command_delay_samples)
    setpoints, stepper, n_samples, x = run.setpoints, run.stepper, run.n_samples, run.x
    ts = controller.sample_time_s
    c_out, d_out = plant.output_matrices()
    if sensors is None:
        sensors = IdealSensors(plant.vibrometer_window_rad)
    pending: deque[tuple[float, float, bool]] = deque([(0.0, 0.0, True)] * int(command_delay_samples))

    rec = RunRecord(n_samples)
    regime = STUCK
    next_sp = 0
    aim = setpoints[0][1]
    V_p_applied = 0.0
    for k in range(n_samples):
        t = k * ts
        while next_sp < len(setpoints) and setpoints[next_sp][0] <= t + 1e-12:
            aim = setpoints[next_sp][1]
            controller.set_reference(aim)
            next_sp += 1
        theta_m, gamma_coup, theta_t, v_tip = row_sums(c_out, x) + d_out[:, 1] * V_p_applied
        meas = sensors.measure(k, theta_m, gamma_coup, theta_t, v_tip, aim)
        cmd = controller.step(meas)
        rec.store(k, theta_m, theta_t, gamma_coup, v_tip, meas.v_tip_valid, cmd.V_m, cmd.V_p, cmd.brake, cmd.stage, aim)
        pending.append((cmd.V_m, cmd.V_p, cmd.brake))
        V_m_applied, V_p_applied, brake_applied = pending.popleft()
        x, regime = stepper.advance(x, regime, V_m_applied, V_p_applied, brake_applied)
        V_p_applied = min(max(V_p_applied, -plant.V_p_max), plant.V_p_max)  # what the amplifier delivers
    return rec.result(ts)
