"""Fault injection: composable wrappers on the ``RigReading`` and ``Command`` streams.

Each fault is active on the samples ``start <= k < stop`` (``stop=None``: for ever) and
is called on every sample, active or not, so that faults with memory (``Off``,
``Stuck``, ``Delayed``) know the stream before their onset. Random faults draw from
their own ``numpy`` generator seeded by ``seed``: a run is reproducible.

Sensor faults (``sensor`` is ``"theta_m"``, ``"gamma_coup"`` or ``"v_tip"``):

- ``Off``: the sensor stops delivering; value, timestamp and flag stay those of its
  last delivery (the reading grows stale).
- ``Stuck``: fresh timestamps, but the value is frozen at the last one before onset.
- ``NotANumber``: the value is NaN, the sensor still claims it valid.
- ``Garbage``: corrupted frames: NaN, +/-inf or absurd magnitudes (1e3 to 1e300).
- ``NoiseBurst``: white Gaussian noise of ``sigma`` added.
- ``Delayed``: value, timestamp and flag of ``delay`` samples ago.
- ``Intermittent``: each sample is dropped (as ``Off``) with ``probability``.
- ``Offset``, ``Drift``: ``offset`` added, or ``rate_per_s * (k - start) * sample_time_s``.
- ``Spike``: ``size`` added on one sample (or every ``every``-th): a glitch.
- ``Saturated``: the value clipped at +/- ``limit``; ``CableBreak``: the value at ``rail``.

Link faults: ``EStop``, ``PacketLoss`` (no new packet: every sensor frozen, flag
``packet_lost``), ``Overrun`` (flag every ``every``-th sample), ``ResetButton``.

Actuator faults on the command stream (``channel`` ``"V_m"``, ``"V_p"`` or ``"brake"``):
``ActuatorSaturation`` (clipped to +/-``limit``), ``ActuatorStuck`` (held at ``value``,
or at the command of the sample before onset).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from flexlink.control.controller import Command
from flexlink.control.safety import RigReading

SENSORS = ("theta_m", "gamma_coup", "v_tip")
CHANNELS = ("V_m", "V_p", "brake")
_FIELDS = {s: (s, f"{s}_t_s", f"{s}_valid") for s in SENSORS}

Triple = tuple[float, float, bool]


@dataclass(kw_only=True)
class Fault:
    """Base: a fault active on ``start <= k < stop``; identity on both streams."""

    start: int = 0
    stop: int | None = None

    def __post_init__(self) -> None:
        if int(self.start) != self.start or self.start < 0:
            raise ValueError(f"fault start must be a sample index >= 0, got {self.start!r}")
        if self.stop is not None and (int(self.stop) != self.stop or self.stop <= self.start):
            raise ValueError(f"fault stop must be a sample index > start ({self.start}), got {self.stop!r}")

    def active(self, k: int) -> bool:
        return self.start <= k and (self.stop is None or k < self.stop)

    def reading(self, k: int, r: RigReading) -> RigReading:
        return r

    def command(self, k: int, c: Command) -> Command:
        return c


@dataclass(kw_only=True)
class SensorFault(Fault):
    """A fault on one sensor's (value, timestamp, flag); subclasses define ``corrupt``."""

    sensor: str = "theta_m"
    _delivered: Triple | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.sensor not in SENSORS:
            raise ValueError(f"sensor must be one of {SENSORS}, got {self.sensor!r}")

    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        raise NotImplementedError

    def observe(self, k: int, true: Triple) -> None:
        """Called on every sample with the uncorrupted triple (for faults with memory)."""

    def reading(self, k: int, r: RigReading) -> RigReading:
        names = _FIELDS[self.sensor]
        true = (getattr(r, names[0]), getattr(r, names[1]), getattr(r, names[2]))
        self.observe(k, true)
        last = self._delivered if self._delivered is not None else true
        out = self.corrupt(k, true, last) if self.active(k) else true
        self._delivered = out
        if out is true:
            return r
        return r._replace(**dict(zip(names, out, strict=True)))


@dataclass(kw_only=True)
class Off(SensorFault):
    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        return last


@dataclass(kw_only=True)
class Stuck(SensorFault):
    _value: float | None = field(default=None, init=False, repr=False)

    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        if self._value is None:
            self._value = last[0]
        return (self._value, true[1], true[2])


@dataclass(kw_only=True)
class NotANumber(SensorFault):
    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        return (math.nan, true[1], True)


@dataclass(kw_only=True)
class Garbage(SensorFault):
    seed: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        self._rng = np.random.default_rng(self.seed)

    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        kind = self._rng.integers(4)
        if kind == 0:
            value = math.nan
        elif kind == 1:
            value = math.inf if self._rng.random() < 0.5 else -math.inf
        else:
            value = float(np.sign(self._rng.random() - 0.5) * 10.0 ** self._rng.uniform(3.0, 300.0))
        return (value, true[1], True)


@dataclass(kw_only=True)
class NoiseBurst(SensorFault):
    sigma: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        self._rng = np.random.default_rng(self.seed)

    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        return (true[0] + self.sigma * float(self._rng.standard_normal()), true[1], true[2])


@dataclass(kw_only=True)
class Delayed(SensorFault):
    delay: int = 1

    def __post_init__(self) -> None:
        super().__post_init__()
        if int(self.delay) != self.delay or self.delay < 1:
            raise ValueError(f"delay must be a whole number of samples >= 1, got {self.delay!r}")
        self._history: deque[Triple] = deque(maxlen=self.delay + 1)

    def observe(self, k: int, true: Triple) -> None:
        self._history.append(true)

    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        return self._history[0]


@dataclass(kw_only=True)
class Intermittent(SensorFault):
    probability: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0.0 <= self.probability <= 1.0:
            raise ValueError(f"probability must be within [0, 1], got {self.probability!r}")
        self._rng = np.random.default_rng(self.seed)

    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        return last if self._rng.random() < self.probability else true


@dataclass(kw_only=True)
class Offset(SensorFault):
    offset: float = 0.0

    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        return (true[0] + self.offset, true[1], true[2])


@dataclass(kw_only=True)
class Drift(SensorFault):
    rate_per_s: float = 0.0
    sample_time_s: float = 1e-3

    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        return (true[0] + self.rate_per_s * (k - self.start) * self.sample_time_s, true[1], true[2])


@dataclass(kw_only=True)
class Spike(SensorFault):
    """A single-sample glitch (or one every ``every`` samples): ``size`` added, flagged valid."""

    size: float = 0.0
    every: int = 0

    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        hit = k == self.start if self.every <= 0 else (k - self.start) % self.every == 0
        return (true[0] + self.size, true[1], true[2]) if hit else true


@dataclass(kw_only=True)
class Saturated(SensorFault):
    """The sensor's amplifier clips at +/- ``limit`` (the reading still flagged valid)."""

    limit: float = 0.0

    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        return (min(max(true[0], -self.limit), self.limit), true[1], true[2])


@dataclass(kw_only=True)
class CableBreak(SensorFault):
    """An open bridge or cable: the reading sits at the amplifier's rail ``rail``, flagged valid."""

    rail: float = 0.0

    def corrupt(self, k: int, true: Triple, last: Triple) -> Triple:
        return (self.rail, true[1], true[2])


@dataclass(kw_only=True)
class EStop(Fault):
    def reading(self, k: int, r: RigReading) -> RigReading:
        return r._replace(estop=True) if self.active(k) else r


@dataclass(kw_only=True)
class ResetButton(Fault):
    def reading(self, k: int, r: RigReading) -> RigReading:
        return r._replace(reset=True) if self.active(k) else r


@dataclass(kw_only=True)
class Overrun(Fault):
    every: int = 1

    def reading(self, k: int, r: RigReading) -> RigReading:
        return r._replace(overrun=True) if self.active(k) and (k - self.start) % self.every == 0 else r


@dataclass(kw_only=True)
class PacketLoss(Fault):
    """No packet arrives: the loop sees the last delivered reading again, flagged ``packet_lost``."""

    _delivered: RigReading | None = field(default=None, init=False, repr=False)

    def reading(self, k: int, r: RigReading) -> RigReading:
        if self.active(k) and self._delivered is not None:
            return self._delivered._replace(packet_lost=True, estop=r.estop, overrun=r.overrun, reset=r.reset)
        self._delivered = r
        return r


@dataclass(kw_only=True)
class ActuatorFault(Fault):
    channel: str = "V_m"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.channel not in CHANNELS:
            raise ValueError(f"channel must be one of {CHANNELS}, got {self.channel!r}")


@dataclass(kw_only=True)
class ActuatorSaturation(ActuatorFault):
    limit: float = 0.0

    def command(self, k: int, c: Command) -> Command:
        if not self.active(k) or self.channel == "brake":
            return c
        value = getattr(c, self.channel)
        return c._replace(**{self.channel: min(max(value, -self.limit), self.limit)})


@dataclass(kw_only=True)
class ActuatorStuck(ActuatorFault):
    value: float | bool | None = None
    _previous: Command | None = field(default=None, init=False, repr=False)

    def command(self, k: int, c: Command) -> Command:
        if not self.active(k):
            self._previous = c
            return c
        if self.value is None:
            self.value = getattr(self._previous if self._previous is not None else c, self.channel)
        return c._replace(**{self.channel: self.value})


class FaultInjector:
    """Applies ``faults`` in order to each reading and each command."""

    def __init__(self, faults: Sequence[Fault] = ()) -> None:
        self.faults = list(faults)

    def reading(self, k: int, r: RigReading) -> RigReading:
        for f in self.faults:
            r = f.reading(k, r)
        return r

    def command(self, k: int, c: Command) -> Command:
        for f in self.faults:
            c = f.command(k, c)
        return c
