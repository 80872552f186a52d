"""The ``--setpoints`` text every command reads: one strict parser.

Accepted forms (angles of the tip, ``theta_t*``, in rad; times in s)::

    0.5                 a single move at t = 0
    -0.3                negative angles are fine
    0:0.5,8:0.2         time:angle pairs, times strictly increasing

Refused: duplicate or decreasing times, negative times, non-finite numbers, and angles
outside the model's set-point range (``[limits] theta_max_rad`` of the model file,
``DEFAULT_THETA_MAX_RAD`` when the file does not set it). Every message names the
option, what is wrong and what to write instead.

``argparse`` reads a value that starts with ``-`` (``--setpoints -1:0.5``) as an option;
``join_option_values`` rewrites such pairs as ``--setpoints=-1:0.5`` before parsing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

SETPOINT_OPTIONS = ("--setpoints",)
DEFAULT_THETA_MAX_RAD = math.pi
_EXAMPLE = "e.g. 0.5, or 0:0.5,8:0.2 (time_s:angle_rad pairs)"


def _number(text: str, option: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{option}: {what} {text.strip()!r} is not a number; write {_EXAMPLE}") from None
    if not math.isfinite(value):
        raise ValueError(f"{option}: {what} {text.strip()!r} must be finite; write {_EXAMPLE}")
    return value


def parse_setpoints(
    text: str,
    theta_max_rad: float = DEFAULT_THETA_MAX_RAD,
    range_source: str = "the default set-point range",
    option: str = "--setpoints",
) -> list[tuple[float, float]]:
    """``text`` (module docstring) -> ``[(time_s, angle_rad), ...]``, sorted, checked.

    ``theta_max_rad``: largest ``|angle|`` accepted; ``range_source`` says where that
    range comes from (it is quoted in the message).
    """
    text = text.strip()
    if not text:
        raise ValueError(f"{option}: empty; write {_EXAMPLE}")
    pairs: list[tuple[float, float]] = []
    if ":" not in text and "," not in text:
        pairs.append((0.0, _number(text, option, "angle")))
    else:
        for item in text.split(","):
            parts = item.split(":")
            if len(parts) != 2:
                raise ValueError(f"{option}: {item.strip()!r} is not a time_s:angle_rad pair; write {_EXAMPLE}")
            t = _number(parts[0], option, "time")
            pairs.append((t, _number(parts[1], option, "angle")))
    for k, (t, _) in enumerate(pairs):
        if t < 0:
            raise ValueError(f"{option}: time {t:g} s is negative; set-point times start at 0 s")
        if k and t <= pairs[k - 1][0]:
            problem = "appears twice" if t == pairs[k - 1][0] else f"comes after {pairs[k - 1][0]:g} s"
            raise ValueError(
                f"{option}: time {t:g} s {problem}; list the set-points once each, in increasing time order"
            )
    for t, angle in pairs:
        if abs(angle) > theta_max_rad:
            raise ValueError(
                f"{option}: angle {angle:g} rad (at {t:g} s) is outside +/-{theta_max_rad:g} rad, {range_source}; "
                "choose a smaller angle or raise theta_max_rad in the model file's [limits] table"
            )
    return pairs


def join_option_values(argv: Sequence[str], options: Sequence[str] = SETPOINT_OPTIONS) -> list[str]:
    """``["--setpoints", "-1:0.5"]`` -> ``["--setpoints=-1:0.5"]`` (values that look like options)."""
    out: list[str] = []
    words = list(argv)
    k = 0
    while k < len(words):
        word = words[k]
        if word in options and k + 1 < len(words) and words[k + 1].startswith("-") and _looks_numeric(words[k + 1]):
            out.append(f"{word}={words[k + 1]}")
            k += 2
            continue
        out.append(word)
        k += 1
    return out


def _looks_numeric(word: str) -> bool:
    """``-1:0.5``, ``-0.3``, ``-.5`` (not ``--out`` or ``-h``)."""
    rest = word[1:]
    return bool(rest) and (rest[0].isdigit() or (rest[0] == "." and rest[1:2].isdigit()))


def move_windows(setpoints: Sequence[tuple[float, float]], duration_s: float) -> list[tuple[float, float, float]]:
    """``(start_s, stop_s, angle_rad)`` of every move; a move lasts until the next set-point."""
    starts = [t for t, _ in setpoints]
    stops = [*starts[1:], duration_s]
    return [(t0, t1, r) for (t0, r), t1 in zip(setpoints, stops, strict=True)]
