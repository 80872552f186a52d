"""Identification experiments on a rig (``flexlink experiment``), behind the ``Rig`` protocol.

``motor`` (eq. 21, eq. 24): brake off, PEA off, decoupling eq. (12) active and a
proportional position loop that keeps the link near its starting angle::

    V_m^c = K_p (theta_0 - theta_m) + u(t),      V_m = V_m^c + Gamma_coup / (n K_m)

with ``u`` a multisine (``signals.multisine``). ``V_m^c`` is the input of eq. (21);
the log keeps ``V_m`` and the decoupling gain ``1/(n K_m)`` in its metadata, so that
``flexlink identify`` recovers ``V_m^c`` exactly. The loop only keeps the link in its
workspace: identification uses ``V_m^c -> theta_m`` and ``theta_m -> Gamma_coup``,
which do not depend on ``K_p``.

``piezo`` (eq. 26): motor braked, a multisine on ``V_p``, ``v_tip`` from the vibrometer
aimed at the starting angle.

Both run through ``flexlink.runtime.loop.run_loop`` (real-time or virtual clock, the
Arrow run log of ``flexlink.runtime.log``) under ``guard.ExperimentGuard``. The
excitation fades in and out over ``fade_s`` so that the drives see no step.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass

from flexlink.control.supervisor import Stage
from flexlink.identify.guard import ExperimentGuard, GuardLimits
from flexlink.identify.signals import Multisine, multisine
from flexlink.runtime.adapters import CycleOutput
from flexlink.runtime.rig import Rig, RigSample

KINDS = ("motor", "piezo")


@dataclass(frozen=True)
class ExperimentSpec:
    """What an experiment applies; ``defaults(kind, ...)`` gives the documented safe defaults.

    ``amplitude_V``: peak of the multisine (on ``V_m^c`` or ``V_p``); ``band_hz``: its
    lines; ``period_s``: its period (frequency grid ``1/period_s``); ``kp_V_per_rad``:
    position loop gain (motor); ``decoupling_V_per_N_m``: ``1/(n K_m)`` of eq. (12);
    ``angle_range_rad``: allowed excursion from the starting angle; ``V_m_max``,
    ``V_p_max``: drive limits [V]; ``seed``: multisine phases.
    """

    kind: str
    duration_s: float
    amplitude_V: float
    band_hz: tuple[float, float]
    period_s: float = 20.0
    kp_V_per_rad: float = 2.0
    decoupling_V_per_N_m: float = 1.0 / 3.926
    angle_range_rad: float = 0.5
    V_m_max: float = 10.0
    V_p_max: float = 100.0
    fade_s: float = 0.5
    seed: int = 1

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"experiment kind must be one of {KINDS}, got {self.kind!r}")
        for name in ("duration_s", "amplitude_V", "period_s", "angle_range_rad", "V_m_max", "V_p_max"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"experiment {name} must be a positive number, got {value!r}")
        limit = self.V_m_max if self.kind == "motor" else self.V_p_max
        if self.amplitude_V > limit:
            raise ValueError(
                f"experiment amplitude {self.amplitude_V} V exceeds the {self.kind} drive limit {limit} V: "
                "lower --amplitude"
            )
        if self.duration_s < 2 * self.period_s:
            raise ValueError(
                f"experiment duration {self.duration_s} s must cover at least two multisine periods "
                f"({2 * self.period_s} s): raise --duration"
            )

    @classmethod
    def defaults(cls, kind: str, **overrides: object) -> ExperimentSpec:
        """Safe defaults (docs/identification.md): motor 1 V peak, piezo 10 V peak, 0.05-100 Hz, 60 s."""
        base: dict[str, object] = {
            "kind": kind,
            "duration_s": 60.0,
            "amplitude_V": 1.0 if kind == "motor" else 10.0,
            "band_hz": (0.05, 100.0),
        }
        base.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**base)  # type: ignore[arg-type]

    def metadata(self) -> dict[str, str]:
        """The spec as Arrow log metadata (``flexlink.experiment.*``)."""
        return {f"flexlink.experiment.{k}": repr(v) for k, v in asdict(self).items()}


class ExcitationController:
    """The ``CycleController`` of an experiment (module docstring)."""

    def __init__(self, spec: ExperimentSpec, sample_time_s: float) -> None:
        self.spec = spec
        self.sample_time_s = float(sample_time_s)
        self.signal: Multisine = multisine(sample_time_s, spec.period_s, spec.band_hz, spec.amplitude_V, spec.seed)
        self.guard = ExperimentGuard(
            GuardLimits(spec.V_m_max, spec.V_p_max, spec.angle_range_rad),
            check_vibrometer=spec.kind == "piezo",
            sample_time_s=sample_time_s,
        )
        self.last = CycleOutput(0.0, 0.0, True, int(Stage.IDLE), 0, 0)
        self.k = 0
        self.n_total = round(spec.duration_s / sample_time_s)

    def set_reference(self, theta_t_ref_rad: float) -> None:
        """Experiments hold their starting angle; the set-point only aims the vibrometer."""

    def advance_missed(self, n_samples: int) -> None:
        self.k += n_samples

    def trip(self) -> None:
        from flexlink.control.safety import FaultCode

        self.guard.latched = self.guard.latched or FaultCode.EXTERNAL

    @staticmethod
    def fault_name(fault: int) -> str:
        from flexlink.control.safety import FaultCode

        return FaultCode(fault).name.lower()

    def excitation(self, k: int) -> float:
        """``u`` at sample ``k``: the multisine with raised-cosine fade in and out."""
        ts = self.sample_time_s
        t, t_end = k * ts, self.n_total * ts
        fade = min(1.0, t / self.spec.fade_s, max(0.0, (t_end - t) / self.spec.fade_s))
        window = 0.5 - 0.5 * math.cos(math.pi * fade)
        return window * self.signal.at(k)

    def step(self, sample: RigSample, now_s: float, overrun: bool) -> CycleOutput:
        fault = self.guard.check(sample, now_s, overrun)
        u = self.excitation(self.k)
        self.k += 1
        spec = self.spec
        if self.guard.holding:
            return self.last
        if spec.kind == "motor":
            theta_0 = self.guard.theta_start if self.guard.theta_start is not None else sample.theta_m.value
            V_c = spec.kp_V_per_rad * (theta_0 - sample.theta_m.value) + u
            cmd = self.guard.limit(V_c + spec.decoupling_V_per_N_m * sample.gamma_coup.value, 0.0, False, Stage.STAGE1)
        else:
            cmd = self.guard.limit(0.0, u, True, Stage.STAGE2)
        reaction = 3 if self.guard.latched else 0
        self.last = CycleOutput(cmd.V_m, cmd.V_p, cmd.brake, int(cmd.stage), int(fault), reaction)
        return self.last


class DelayedRig:
    """A ``Rig`` whose commands take effect ``delay_samples`` samples late (a computation delay).

    The truth rig models the delay between reading the sensors and the command reaching
    the drives (``TruthRig.command_delay_samples``); an in-process ``SimRig`` has none,
    so this wrapper adds it for experiments that must see it.
    """

    def __init__(self, rig: Rig, delay_samples: int) -> None:
        self.rig = rig
        self.sample_time_s = rig.sample_time_s
        self.delay_samples = int(delay_samples)
        self._queue: deque[tuple[float, float, bool]] = deque([(0.0, 0.0, True)] * self.delay_samples)

    def start(self, now_s: float) -> float:
        return self.rig.start(now_s)

    def read(self, now_s: float) -> RigSample:
        return self.rig.read(now_s)

    def write(self, V_m: float, V_p: float, brake: bool) -> None:
        self._queue.append((V_m, V_p, brake))
        self.rig.write(*self._queue.popleft())

    def aim_vibrometer(self, theta_rad: float) -> None:
        self.rig.aim_vibrometer(theta_rad)

    def emergency_stop(self) -> None:
        self.rig.emergency_stop()

    def close(self) -> None:
        self.rig.close()

    def describe(self) -> str:
        return f"{self.rig.describe()}, command delay {self.delay_samples} sample(s)"


@dataclass(frozen=True)
class ExperimentOutcome:
    """What ``run_experiment`` reports besides the log."""

    fault: str
    rows: int
    vibrometer_lost_samples: int
    report: str


def run_experiment(rig: Rig, spec: ExperimentSpec, log_path: str, clock=None, aim_rad: float = 0.0):
    """Run ``spec`` on ``rig`` and write the Arrow run log to ``log_path``; returns an ``ExperimentOutcome``."""
    from flexlink.runtime.log import ExperimentLog
    from flexlink.runtime.loop import LOG_COLUMNS, run_loop

    ctrl = ExcitationController(spec, rig.sample_time_s)
    meta = {"flexlink.rig": rig.describe(), "flexlink.sample_time_s": repr(rig.sample_time_s)} | spec.metadata()
    log = ExperimentLog(log_path, LOG_COLUMNS, metadata=meta)
    try:
        report = run_loop(rig, ctrl, aim_rad, spec.duration_s, clock, "skip", log)
    finally:
        if not log.closed:
            log.close()
    return ExperimentOutcome(report.fault_name, log.rows_written, ctrl.guard.vibrometer_lost, report.format())
