"""The rig interface: what a real-time loop needs from hardware, simulated or real.

Per sample the loop calls ``read`` (sensors with timestamps and validity), then
``write`` (motor voltage, brake, PEA voltage). ``emergency_stop`` brings the rig to its
safe state (motor off, brake on, PEA off) and latches it for the rest of the session.
All times are in the loop's clock (``time.monotonic`` seconds for a real-time run, the
virtual clock for an as-fast-as-possible run).

Implementations: ``flexlink.runtime.sim_rig.SimRig`` (the simulated plant in-process)
and ``flexlink.runtime.udp_rig.UdpRig`` (the packet protocol of ``packets.py``, served
by ``flexlink emulate`` or by a real rig's front end).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True, slots=True)
class SensorReading:
    """One sensor value as the rig delivered it."""

    value: float
    time_s: float
    """When the value was sampled, in the loop's clock [s]."""
    valid: bool
    """The rig vouches for the value (for the vibrometer: the tip is in its window)."""


@dataclass(frozen=True, slots=True)
class RigSample:
    """What ``Rig.read`` returns: the newest sample the rig has delivered."""

    seq: int
    """The rig's sample number (increases by one per rig sample)."""
    theta_m: SensorReading
    """Motor angle, encoder [rad]."""
    gamma_coup: SensorReading
    """Coupling torque, strain gauge [N m]."""
    v_tip: SensorReading
    """Tip speed, laser vibrometer [m/s]."""
    fresh: bool
    """A new rig sample arrived since the previous ``read`` (else the old one is repeated)."""
    lost: int
    """Rig samples that were skipped or lost since the previous ``read``."""
    estop: bool = False
    """E-stop latched at the rig."""
    drive_tripped: bool = False
    """The drive's own watchdog has braked (commands stopped for longer than its timeout)."""


class Rig(Protocol):
    """A rig the real-time loop can drive (see the module docstring)."""

    sample_time_s: float

    def start(self, now_s: float) -> float:
        """Connect and get ready; return the time of the loop's first deadline (> ``now_s``)."""
        ...

    def read(self, now_s: float) -> RigSample:
        """The newest sensor sample at ``now_s``."""
        ...

    def write(self, V_m: float, V_p: float, brake: bool) -> None:
        """Command motor voltage [V], PEA voltage [V] and the brake until the next write."""
        ...

    def aim_vibrometer(self, theta_rad: float) -> None:
        """Point the vibrometer at the tip angle ``theta_rad`` (its validity window is centred there)."""
        ...

    def emergency_stop(self) -> None:
        """Safe state now (motor off, brake on, PEA off), latched for the rest of the session."""
        ...

    def close(self) -> None:
        """End the session; the rig brakes."""
        ...

    def describe(self) -> str:
        """One line naming the rig, for logs and reports."""
        ...
