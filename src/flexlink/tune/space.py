"""The free parameters of the two-stage scheme that ``flexlink tune`` searches, and their ranges.

A candidate is a point of the unit cube; each coordinate maps log-uniformly onto one
parameter's range (``N`` is rounded to an integer):

==========================  ===========================================================
``servo_dominant_pole_rad_s``  ``b`` of the servo's ``(s + a)^2 (s + b)^2`` (eq. 15)
``servo_fast_pole_rad_s``      ``a`` (kept ``>= 2 b``)
``servo_a2_share``             share of ``a2`` kept in ``C1`` (the rest moves to ``b1`` in ``C2``)
``servo_a1_share``             share of ``a1`` kept in ``C1`` (the rest moves to ``b0``)
``outer_Kc``, ``outer_lambda`` the outer loop ``C(s) = Kc (s + lambda) / s`` (eq. 17)
``kp``                         stage-2 gain ``K_p`` (eq. 27)
``filter_bandwidth_scale``     every band-pass width ``B_i`` times this factor (eq. 19)
``switch_mu_V``                eq. (20)'s threshold ``mu``
``switch_N``                   eq. (20)'s window ``N`` [samples]
``switch_position_tol_rad``    the guard's motor position tolerance
``switch_hold_s``              how long the guard's condition must hold
``reference_move_time_s``      duration of the minimum-jerk reference move
                               (``flexlink.control.reference``)
``filter_gain_i``              relative gain of band-pass ``F_i`` (one per filter; 1 = eq. 27)
==========================  ===========================================================

The reference profile is the search's strongest lever: a set-point step asks the motor
for a voltage kick that excites the link's higher modes, which only the PEA can damp,
after the switch; a smooth move excites them far less. Its range starts at
``REFERENCE_MOVE_MIN_S`` (a log-uniform range cannot hold 0), so a reference controller
with a step starts the search with that shortest move.

The two shares are the servo's second degree of freedom: ``D(s)`` (eq. 15's closed-loop
poles) depends on ``a2 + b1`` and ``a1 + b0`` only, so moving part of ``a2``, ``a1`` from
``C1`` to ``C2`` keeps the poles and removes the voltage kick a set-point step gives
(``V = a2 step`` at the first sample): the reference reaches the motor through a smoother
numerator, which excites the link's higher modes less (a prefilter inside eq. 15).

Sample time, discretisation, decoupling gain and voltage limits stay those of the
reference controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from flexlink.control.parameters import (
    ControllerParameters,
    OuterLoopParameters,
    PiezoParameters,
    ReferenceProfile,
    ServoParameters,
)
from flexlink.design.servo import MIN_POLE_RATIO, fit_servo_poles, servo_from_poles


@dataclass(frozen=True)
class Dimension:
    """One searched parameter: name and log-uniform range ``[low, high]``."""

    name: str
    low: float
    high: float
    integer: bool = False

    def value(self, u: float) -> float:
        u = min(max(float(u), 0.0), 1.0)
        v = math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        return float(round(v)) if self.integer else v

    def unit(self, value: float) -> float:
        v = min(max(float(value), self.low), self.high)
        return (math.log(v) - math.log(self.low)) / (math.log(self.high) - math.log(self.low))


REFERENCE_MOVE_MIN_S = 0.02
DIMENSIONS: tuple[Dimension, ...] = (
    Dimension("servo_dominant_pole_rad_s", 3.0, 40.0),
    Dimension("servo_fast_pole_rad_s", 100.0, 950.0),
    Dimension("servo_a2_share", 0.01, 1.0),
    Dimension("servo_a1_share", 0.01, 1.0),
    Dimension("outer_Kc", 0.05, 10.0),
    Dimension("outer_lambda", 0.2, 50.0),
    Dimension("kp", 5.0, 3000.0),
    Dimension("filter_bandwidth_scale", 0.25, 2.0),
    Dimension("switch_mu_V", 1e-3, 3.0),
    Dimension("switch_N", 1.0, 60.0, integer=True),
    Dimension("switch_position_tol_rad", 5e-5, 8e-3),
    Dimension("switch_hold_s", 1e-3, 0.3),
    Dimension("reference_move_time_s", REFERENCE_MOVE_MIN_S, 3.0),
)
NAMES = tuple(d.name for d in DIMENSIONS)
FILTER_GAIN_RANGE = (0.1, 10.0)


def scale_bandwidths(piezo: PiezoParameters, factor: float, gains: tuple[float, ...] = ()) -> PiezoParameters:
    """Every band-pass ``sigma B s / (s^2 + B s + w^2 - B^2/4)`` with ``B -> factor B``, same centre ``w``.

    ``gains`` (one per filter, default 1) multiply each filter's numerator.
    """
    filters = []
    for i, (num, den) in enumerate(piezo.filters):
        bw = den[1] / den[0]
        w2 = den[2] / den[0] + bw * bw / 4.0
        nb = factor * bw
        sign = math.copysign(1.0, num[0]) if num[0] != 0 else 1.0
        g = gains[i] if gains else 1.0
        filters.append(((g * sign * nb, 0.0), (1.0, nb, w2 - nb * nb / 4.0)))
    return replace(piezo, filters=tuple(filters))


def shift_servo(servo: ServoParameters, values: dict[str, float]) -> ServoParameters:
    """Keep ``servo_a2_share`` of ``a2`` and ``servo_a1_share`` of ``a1`` in ``C1``; the rest goes to ``C2``."""
    f2, f1 = values.get("servo_a2_share", 1.0), values.get("servo_a1_share", 1.0)
    return replace(
        servo,
        a2=f2 * servo.a2,
        b1=servo.b1 + (1.0 - f2) * servo.a2,
        a1=f1 * servo.a1,
        b0=servo.b0 + (1.0 - f1) * servo.a1,
    )


@dataclass(frozen=True)
class TuneSpace:
    """Maps unit-cube points to controllers around a reference controller on a motor ``K / (s (s + p))``."""

    reference: ControllerParameters
    motor_gain: float
    motor_pole: float

    @property
    def n_filters(self) -> int:
        return len(self.reference.piezo.filters)

    @property
    def dimensions(self) -> tuple[Dimension, ...]:
        gains = tuple(Dimension(f"filter_gain_{i + 1}", *FILTER_GAIN_RANGE) for i in range(self.n_filters))
        return DIMENSIONS + gains

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.dimensions)

    def values(self, u: np.ndarray) -> dict[str, float]:
        """Parameter values of the unit-cube point ``u``."""
        return {d.name: d.value(x) for d, x in zip(self.dimensions, np.asarray(u, dtype=float), strict=True)}

    def reference_values(self) -> dict[str, float]:
        """The reference controller expressed in this space's parameters (clipped to the ranges)."""
        ref = self.reference
        a, b, _ = fit_servo_poles(ref.servo, self.motor_gain, self.motor_pole)
        sw = ref.switching
        return {
            "servo_dominant_pole_rad_s": b,
            "servo_fast_pole_rad_s": a,
            "servo_a2_share": 1.0,
            "servo_a1_share": 1.0,
            "outer_Kc": ref.outer.Kc,
            "outer_lambda": ref.outer.lam,
            "kp": ref.piezo.kp,
            "filter_bandwidth_scale": 1.0,
            "switch_mu_V": sw.mu,
            "switch_N": float(sw.N),
            "switch_position_tol_rad": sw.position_tol_rad,
            "switch_hold_s": sw.hold_s,
            "reference_move_time_s": ref.reference.move_time_s,
        } | {f"filter_gain_{i + 1}": 1.0 for i in range(self.n_filters)}

    def reference_point(self) -> np.ndarray:
        vals = self.reference_values()
        return np.array([d.unit(vals[d.name]) for d in self.dimensions])

    def parameters(self, values: dict[str, float]) -> ControllerParameters:
        """The controller of a set of parameter values."""
        ref = self.reference
        b = values["servo_dominant_pole_rad_s"]
        a = max(values["servo_fast_pole_rad_s"], MIN_POLE_RATIO * b)
        servo = shift_servo(servo_from_poles(self.motor_gain, self.motor_pole, a, b), values)
        gains = tuple(values[f"filter_gain_{i + 1}"] for i in range(self.n_filters))
        piezo = replace(scale_bandwidths(ref.piezo, values["filter_bandwidth_scale"], gains), kp=values["kp"])
        switching = replace(
            ref.switching,
            rule="guarded",
            mu=values["switch_mu_V"],
            N=int(values["switch_N"]),
            position_tol_rad=values["switch_position_tol_rad"],
            hold_s=values["switch_hold_s"],
        )
        return replace(
            ref,
            servo=servo,
            outer=OuterLoopParameters(Kc=values["outer_Kc"], lam=values["outer_lambda"]),
            piezo=piezo,
            switching=switching,
            reference=ReferenceProfile(values["reference_move_time_s"]),
        )

    def controller_at(self, u: np.ndarray) -> ControllerParameters:
        return self.parameters(self.values(u))


__all__ = ["DIMENSIONS", "NAMES", "Dimension", "TuneSpace", "scale_bandwidths", "shift_servo"]
