"""The rig's drive logic: arming, latched faults, the held command and its watchdog.

Pure logic on the rig's clock (no sockets), used by the emulator and meant as the
specification of a real rig's front end:

- The drive starts **disarmed** (motor off, brake on, PEA off). Only ``arm`` by the
  owner of a live session makes it apply commands.
- **Latched faults** (``RigFault``): ``ESTOP`` (e-stop command or the rig's button),
  ``OVERCURRENT``, ``PEA_FAULT``, ``BRAKE_FAULT`` disarm at once and stay latched
  until an action at the rig (``reset_at_rig``: the emulator's SIGUSR2, a button on a
  real rig) *and then* an explicit ``arm``; neither a new session nor an ``arm``
  alone clears them. ``WATCHDOG`` and ``LOOP_FAULT`` disarm too, and are cleared by
  the owner's next ``arm``.
- **Bounds**: a command is refused (``check`` returns the reason) unless
  ``|V_m| <= V_m_max``, ``|V_p| <= V_p_max`` and all values are finite; the rig
  never clips a command into something the host did not send.
- **Freshness**: each command carries the rig sample it was computed from
  (``sensor_ack``); its age is the rig's clock minus the send time of that sample. A
  command older than ``hold_timeout_s`` is refused; a held command is applied only
  while its age stays within ``hold_timeout_s``, then the watchdog trips. So a stalled
  host's queued commands are never applied, however many arrive at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flexlink.runtime.packets import RigFault

SAFE = (0.0, 0.0, True)
RIG_ACTION_FAULTS = RigFault.ESTOP | RigFault.OVERCURRENT | RigFault.PEA_FAULT | RigFault.BRAKE_FAULT
SEND_RING = 1 << 12
"""Send times of the last 4096 rig samples are kept (4 s at 1 kHz) to age acknowledged commands."""


@dataclass
class HeldCommand:
    V_m: float
    V_p: float
    brake: bool
    data_time_s: float
    """Rig-clock send time of the sample the command was computed from."""


class Drive:
    """The drive's arming, latches, bounds and watchdog (see the module docstring)."""

    def __init__(self, V_m_max: float, V_p_max: float, hold_timeout_s: float) -> None:
        if not (math.isfinite(hold_timeout_s) and hold_timeout_s > 0):
            raise ValueError(f"hold_timeout_s must be a positive number of seconds, got {hold_timeout_s!r}")
        self.V_m_max = float(V_m_max)
        self.V_p_max = float(V_p_max)
        self.hold_timeout_s = float(hold_timeout_s)
        self.armed = False
        self.faults = RigFault(0)
        self.reset_done = False
        """An action at the rig cleared the rig-action faults since they latched (``arm`` may follow)."""
        self.held: HeldCommand | None = None
        self.trips = 0
        self._sent_seq = [-1] * SEND_RING
        self._sent_time = [0.0] * SEND_RING

    # -- what the rig sent -----------------------------------------------------------
    def sent(self, seq: int, time_s: float) -> None:
        """The rig sent the sensors of sample ``seq`` at ``time_s`` (its clock)."""
        i = seq % SEND_RING
        self._sent_seq[i] = seq
        self._sent_time[i] = time_s

    def sent_time(self, seq: int) -> float | None:
        i = seq % SEND_RING
        return self._sent_time[i] if self._sent_seq[i] == seq else None

    # -- faults and arming -------------------------------------------------------------
    def latch(self, fault: RigFault) -> None:
        if self.armed:
            self.trips += 1
        self.armed = False
        self.held = None
        if fault & RIG_ACTION_FAULTS:
            self.reset_done = False
        self.faults |= fault

    def reset_at_rig(self) -> None:
        """The action at the rig (button, signal): clears the rig-action latches; ``arm`` must follow."""
        self.faults &= ~RIG_ACTION_FAULTS
        self.reset_done = True

    def arm(self, now_s: float) -> bool:
        """The session owner's ARM: arms unless a rig-action fault is still latched.

        The drive then holds the safe command as if sent at ``now_s``: the watchdog
        trips if no fresh command follows within ``hold_timeout_s``.
        """
        if self.faults & RIG_ACTION_FAULTS:
            return False
        self.faults = RigFault(0)
        self.armed = True
        self.held = HeldCommand(*SAFE, now_s)
        return True

    def disarm(self) -> None:
        self.armed = False
        self.held = None

    # -- commands ----------------------------------------------------------------------
    def check(self, V_m: float, V_p: float, sensor_ack: int, now_s: float) -> tuple[str, float]:
        """``("", data_time)`` for a command the drive may hold, else ``(reason, nan)``."""
        if not (math.isfinite(V_m) and math.isfinite(V_p)):
            return "non_finite", math.nan
        if abs(V_m) > self.V_m_max or abs(V_p) > self.V_p_max:
            return "limits", math.nan
        sent = self.sent_time(sensor_ack)
        if sent is None:
            return "ack", math.nan
        if now_s - sent > self.hold_timeout_s:
            return "old", math.nan
        return "", sent

    def hold(self, V_m: float, V_p: float, brake: bool, data_time_s: float) -> None:
        """Hold a checked command (ignored while disarmed)."""
        if self.armed:
            self.held = HeldCommand(V_m, V_p, bool(brake), data_time_s)

    def applied(self, t_s: float) -> tuple[float, float, bool]:
        """What the actuators get at rig time ``t_s``; trips the watchdog on a command too old."""
        if not self.armed:
            return SAFE
        h = self.held
        if h is None:  # armed without a watchdog time: cannot happen through arm()
            return SAFE
        if t_s - h.data_time_s > self.hold_timeout_s:
            self.latch(RigFault.WATCHDOG)
            return SAFE
        return (h.V_m, h.V_p, h.brake)
