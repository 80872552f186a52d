"""Plausibility checks of a model file: numbers that parse but are probably wrong.

Each check returns a one-line warning naming the file, the table and what to look at:

* the eq. (24) and eq. (26) denominators of one mode disagree in frequency by more than
  ``FREQUENCY_MISMATCH`` (the paper's rig: < 0.4 %); a ratio near 2 pi says one of
  them is in Hz, a ratio near its own frequency says one lists ``w`` instead of ``w^2``;
* the frequency ratio of modes 2 and 1 is below ``MIN_MODE_RATIO``: a link clamped
  at the hub has ``w_2 / w_1 >= 6.27`` (Euler-Bernoulli beam, any tip mass), and
  writing ``w`` instead of ``w^2`` takes the square root of that ratio;
* the first mode lies below ``MIN_MODE_OVER_SERVO`` times the servo's dominant pole
  ``b`` (docs/design.md): the motor would move faster than the outer loop can damp it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from flexlink.config.model_file import ModelExtras
    from flexlink.model.identified import IdentifiedLink

FREQUENCY_MISMATCH = 0.03
MIN_MODE_RATIO = 2.6
MIN_MODE_OVER_SERVO = 0.5


def _servo_dominant_pole(ident: IdentifiedLink, extras: ModelExtras) -> float:
    from flexlink.design.servo import (
        DEFAULT_VOLTAGE_FRACTION,
        dominant_pole_for_settling,
        dominant_pole_for_voltage,
    )

    spec = extras.design
    if spec.servo_dominant_pole_rad_s is not None:
        return spec.servo_dominant_pole_rad_s
    if spec.servo_settling_time_s is not None:
        return dominant_pole_for_settling(spec.servo_settling_time_s)
    volts = spec.initial_voltage_V or DEFAULT_VOLTAGE_FRACTION * extras.limits.V_m_max
    return dominant_pole_for_voltage(ident.motor_gain, spec.step_rad, volts)


def model_warnings(label: str, ident: IdentifiedLink, extras: ModelExtras) -> list[str]:
    """Warnings (module docstring) for the model ``ident`` read from file ``label``."""
    out = []
    for i, m in enumerate(ident.modes):
        w_c, w_p = math.sqrt(m.coupling_den[2]), math.sqrt(m.piezo_den[2])
        ratio = max(w_c, w_p) / min(w_c, w_p)
        if ratio - 1 <= FREQUENCY_MISMATCH:
            continue
        hint = "check that both are in rad/s and that the last coefficient is w^2"
        if abs(ratio / (2 * math.pi) - 1) < 0.05 or abs(ratio / (2 * math.pi) ** 2 - 1) < 0.05:
            hint = "the ratio is about 2 pi: one of them looks like Hz, the model needs rad/s"
        elif abs(ratio / math.sqrt(max(w_c, w_p)) - 1) < 0.2:
            hint = "one of them looks like w instead of w^2 in its last coefficient"
        out.append(
            f"{label}: [[mode]] {i + 1}: coupling_den gives w = {w_c:.4g} rad/s but piezo_den {w_p:.4g} rad/s "
            f"({100 * (ratio - 1):.0f} % apart; the two identifications of one mode agree within a few %): {hint}"
        )
    w = ident.omega_rad_s
    if w.size >= 2 and w[1] / w[0] < MIN_MODE_RATIO:
        out.append(
            f"{label}: [[mode]] 2 is only {w[1] / w[0]:.3g} times the frequency of mode 1 (a link clamped at the hub "
            f"has at least 6.27): check that the dens' last coefficients are w^2 in (rad/s)^2, not w or Hz"
        )
    b = _servo_dominant_pole(ident, extras)
    if w[0] < MIN_MODE_OVER_SERVO * b:
        out.append(
            f"{label}: [[mode]] 1 (w = {w[0]:.4g} rad/s) is below half the servo's dominant pole b = {b:.4g} rad/s: "
            "check its units (rad/s, not Hz), or slow the servo ([design] servo_dominant_pole_rad_s)"
        )
    return out
