"""The ``[safety]`` table: every limit and window of the safety layer, from a TOML file.

It lives in ``controller.toml`` (next to the controller it protects) or in a file of
its own given with ``--safety FILE`` (either a bare table or one under ``[safety]``)::

    [safety]
    theta_m_max_age_s = 0.0055      # SafetyConfig fields (docs/faults.md), any subset
    max_lost = 10
    hold_timeout_s = 0.05           # the rig's drive: hold of the last command, then brake
    session_timeout_s = 1.0         # the rig: no packet from the session owner -> session over
    telemetry_decimation = 10       # rig-side loop: one telemetry packet every n samples
    theta_m_rate_max_rad_s = 20.0   # encoder plausibility: speed and acceleration limits
    theta_m_accel_max_rad_s2 = 5e3

Missing keys take the defaults of ``SafetyConfig`` and ``SafetySettings``; unknown keys
and non-finite or non-positive values are refused with the file and key named.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path

from flexlink.config.toml_io import TableReader, read_toml
from flexlink.control.safety import SafetyConfig

_CONFIG_KEYS = tuple(f.name for f in fields(SafetyConfig))
_INTEGER_KEYS = ("max_lost", "max_overruns", "telemetry_decimation")


@dataclass(frozen=True)
class SafetySettings:
    """The safety supervisor's ``SafetyConfig`` plus the rig's and the link's own limits."""

    config: SafetyConfig = field(default_factory=SafetyConfig)
    hold_timeout_s: float = 0.05
    session_timeout_s: float = 1.0
    telemetry_decimation: int = 10
    theta_m_rate_max_rad_s: float = 20.0
    theta_m_accel_max_rad_s2: float = 5.0e3

    def __post_init__(self) -> None:
        for name in ("hold_timeout_s", "session_timeout_s", "theta_m_rate_max_rad_s", "theta_m_accel_max_rad_s2"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"safety.{name} must be a positive number, got {value!r}")
        if not (isinstance(self.telemetry_decimation, int) and 1 <= self.telemetry_decimation <= 1000):
            raise ValueError(
                f"safety.telemetry_decimation must be a whole number 1..1000, got {self.telemetry_decimation!r}"
            )


_OWN_KEYS = tuple(f.name for f in fields(SafetySettings) if f.name != "config")


def safety_from_table(reader: TableReader) -> SafetySettings:
    """``SafetySettings`` from a ``[safety]`` table; errors name the file and the key."""
    reader.check_keys(_CONFIG_KEYS + _OWN_KEYS)
    values: dict[str, dict[str, float | int]] = {"config": {}, "own": {}}
    for key in reader.table:
        if key in _INTEGER_KEYS:
            value = reader.integer(key)
            if value < 0:
                raise reader.error(key, f"expected a whole number >= 0, got {value}")
        else:
            value = reader.number(key)
        values["config" if key in _CONFIG_KEYS else "own"][key] = value
    try:
        return SafetySettings(SafetyConfig(**values["config"]), **values["own"])
    except ValueError as exc:
        raise reader.error("", str(exc)) from None


def load_safety_settings(path: str | Path) -> SafetySettings:
    """The ``[safety]`` table of ``path`` (a controller file or a safety file); defaults without one."""
    _, root = read_toml(path)
    if root.has("safety"):
        return safety_from_table(root.sub_table("safety"))
    if root.has("format"):  # a controller file without a [safety] table
        return SafetySettings()
    return safety_from_table(root)
