"""The 2DOF servo of eq. (15) by pole placement: the design law behind eqs. (22)-(23).

Plant (eq. 21, decoupled motor): ``theta_m = K / (s (s + p)) V_c``. Control (Fig. 3):
``V_c = C1 (theta_m* - theta_m) - C2 theta_m`` with ``C1 = (a2 s^2 + a1 s + a0)/(s (s + g))``,
``C2 = (b1 s + b0)/(s + g)``. Writing ``C2 = s (b1 s + b0) / (s (s + g))``::

    theta_m / theta_m* = K N1(s) / D(s),
    D(s) = s^2 (s + p)(s + g) + K (a2 s^2 + a1 s + a0) + K s (b1 s + b0)
         = s^4 + (p + g) s^3 + (p g + K a2 + K b1) s^2 + K (a1 + b0) s + K a0.

Asking ``D = (s + a)^2 (s + b)^2`` (double fast pole ``a``, double dominant pole ``b``)
and ``N1 = a2 (s + a)^2`` (C1's zeros cancel the fast pair) gives, coefficient by
coefficient::

    a1 = 2 a a2,  a0 = a^2 a2                       (N1 = a2 (s + a)^2)
    s^0:  K a0 = a^2 b^2           ->  a2 = b^2 / K
    s^3:  p + g = 2 (a + b)        ->  g  = 2 a + 2 b - p
    s^2:  p g + K (a2 + b1) = a^2 + 4 a b + b^2  ->  b1 = (a^2 + 4 a b - p g) / K
    s^1:  K (a1 + b0) = 2 a b (a + b)            ->  b0 = 2 a^2 b / K

so ``theta_m / theta_m* = b^2 / (s + b)^2`` (critically damped, unity DC gain) and
the first sample of a ``step`` move asks ``V_c = a2 * step`` (C2 sees ``theta_m = 0``);
that is the largest servo voltage of the move (``b^2/K ((s + p)/(s + b)^2)`` decays
from it). The 2 % settling time of ``b^2/(s+b)^2`` is ``SETTLING_BT / b``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, least_squares

from flexlink.control.parameters import ServoParameters
from flexlink.design.spec import DesignError

FAST_POLE_TIMES_TS = 0.68
"""Default ``a * Ts``: the fast pole as fast as the sampling allows (docs/design.md)."""
MAX_FAST_POLE_TIMES_TS = 1.0
"""Refusal bound on ``a * Ts``: beyond it the sampled loop's fast poles lose damping (< 0.7)."""
MIN_POLE_RATIO = 2.0
"""``a >= MIN_POLE_RATIO * b``: the cancelled pair must be faster than the dominant pair."""
DEFAULT_VOLTAGE_FRACTION = 0.1
"""Default servo kick ``a2 * step_rad`` as a fraction of ``V_m_max`` (the paper's design: 1.03 V of 10 V)."""
SETTLING_BT: float = brentq(lambda x: (1.0 + x) * math.exp(-x) - 0.02, 1.0, 20.0)
"""``b * t_s`` for the 2 % settling time of ``b^2/(s+b)^2`` (about 5.834)."""


@dataclass(frozen=True)
class ServoDesign:
    """Servo poles, coefficients and where ``b`` came from."""

    fast_pole_rad_s: float
    dominant_pole_rad_s: float
    parameters: ServoParameters
    b_from: str
    initial_voltage_per_rad: float

    @property
    def settling_time_s(self) -> float:
        return SETTLING_BT / self.dominant_pole_rad_s


def servo_from_poles(motor_gain: float, motor_pole: float, a: float, b: float) -> ServoParameters:
    """Eq. (15) coefficients placing ``(s + a)^2 (s + b)^2`` (module docstring)."""
    K, p = float(motor_gain), float(motor_pole)
    a2 = b * b / K
    g = 2.0 * a + 2.0 * b - p
    return ServoParameters(
        a2=a2,
        a1=2.0 * a * a2,
        a0=a * a * a2,
        g=g,
        b1=(a * a + 4.0 * a * b - p * g) / K,
        b0=2.0 * a * a * b / K,
    )


def servo_characteristic(servo: ServoParameters, motor_gain: float, motor_pole: float) -> np.ndarray:
    """Coefficients of ``D(s)`` (descending powers) for any eq. (15) servo."""
    K, p = motor_gain, motor_pole
    return np.array(
        [1.0, p + servo.g, p * servo.g + K * (servo.a2 + servo.b1), K * (servo.a1 + servo.b0), K * servo.a0]
    )


def fit_servo_poles(servo: ServoParameters, motor_gain: float, motor_pole: float) -> tuple[float, float, float]:
    """``(a, b, worst relative coefficient error)`` of the design law closest to ``servo``.

    Least squares on the relative errors of the six coefficients, started from the
    roots of ``D(s)``: this is how ``a ~ 678`` and ``b ~ 9.0`` are recovered from
    eqs. (22)-(23).
    """
    target = np.array([servo.a2, servo.a1, servo.a0, servo.g, servo.b1, servo.b0])
    roots = np.sort(np.abs(np.roots(servo_characteristic(servo, motor_gain, motor_pole))))
    x0 = np.array([math.sqrt(roots[2] * roots[3]), math.sqrt(roots[0] * roots[1])])

    def residual(x: np.ndarray) -> np.ndarray:
        s = servo_from_poles(motor_gain, motor_pole, x[0], x[1])
        return np.array([s.a2, s.a1, s.a0, s.g, s.b1, s.b0]) / target - 1.0

    fit = least_squares(residual, x0, x_scale=x0)
    return float(fit.x[0]), float(fit.x[1]), float(np.max(np.abs(fit.fun)))


def dominant_pole_for_settling(settling_time_s: float) -> float:
    """``b`` whose critically damped response settles to 2 % in ``settling_time_s``."""
    return SETTLING_BT / settling_time_s


def dominant_pole_for_voltage(motor_gain: float, step_rad: float, initial_voltage_V: float) -> float:
    """``b`` such that a ``step_rad`` move starts with ``a2 * step = initial_voltage_V``."""
    return math.sqrt(motor_gain * initial_voltage_V / step_rad)


def design_servo(
    motor_gain: float,
    motor_pole: float,
    sample_time_s: float,
    V_m_max: float,
    step_rad: float = 0.5,
    fast_pole_rad_s: float | None = None,
    dominant_pole_rad_s: float | None = None,
    settling_time_s: float | None = None,
    initial_voltage_V: float | None = None,
) -> ServoDesign:
    """The servo of eq. (15) for a motor ``K/(s (s+p))``, or ``DesignError`` with the reason.

    ``a`` defaults to ``FAST_POLE_TIMES_TS / sample_time_s``; ``b`` is given, or set by
    the settling time, or by the initial voltage of a ``step_rad`` move (default
    ``DEFAULT_VOLTAGE_FRACTION * V_m_max``).
    """
    a = FAST_POLE_TIMES_TS / sample_time_s if fast_pole_rad_s is None else float(fast_pole_rad_s)
    if dominant_pole_rad_s is not None:
        b, b_from = float(dominant_pole_rad_s), "given"
    elif settling_time_s is not None:
        b, b_from = dominant_pole_for_settling(settling_time_s), f"2 % settling time {settling_time_s:g} s"
    else:
        volts = DEFAULT_VOLTAGE_FRACTION * V_m_max if initial_voltage_V is None else float(initial_voltage_V)
        b = dominant_pole_for_voltage(motor_gain, step_rad, volts)
        b_from = f"initial voltage {volts:g} V for a {step_rad:g} rad step"
    if a * sample_time_s > MAX_FAST_POLE_TIMES_TS:
        raise DesignError(
            f"sample time too long for the servo's fast poles: a * Ts = {a:g} rad/s * {sample_time_s:g} s = "
            f"{a * sample_time_s:.3g} > {MAX_FAST_POLE_TIMES_TS:g} (the sampled loop's fast poles lose their "
            f"damping); sample faster or lower servo_fast_pole_rad_s to <= {MAX_FAST_POLE_TIMES_TS / sample_time_s:g}"
        )
    if a < MIN_POLE_RATIO * b:
        raise DesignError(
            f"servo fast pole a = {a:g} rad/s is not well above the dominant pole b = {b:g} rad/s "
            f"(need a >= {MIN_POLE_RATIO:g} b): sample faster (a defaults to {FAST_POLE_TIMES_TS:g}/Ts) "
            "or ask for a slower servo"
        )
    servo = servo_from_poles(motor_gain, motor_pole, a, b)
    kick = servo.a2 * step_rad
    if kick > V_m_max:
        raise DesignError(
            f"servo too fast for the drive: a {step_rad:g} rad step starts at a2 * step = {kick:.3g} V "
            f"> V_m_max = {V_m_max:g} V; lower b to <= {dominant_pole_for_voltage(motor_gain, step_rad, V_m_max):.4g}"
        )
    return ServoDesign(a, b, servo, b_from, servo.a2)
