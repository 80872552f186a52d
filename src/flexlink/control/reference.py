"""The tip set-point as stage 1 sees it: a step, or a minimum-jerk move of a set duration.

The paper feeds the new set-point ``theta_t*`` to stage 1 as a step (eq. 25). A step
asks the motor for a voltage kick whose broadband content excites every mode of the
link, the higher ones included, which only the PEA damps, after the switch. With
``move_time_s = T > 0`` the reference instead travels from where it was to the new
set-point along the minimum-jerk profile

    r(k) = r0 + (theta_t* - r0) (10 tau^3 - 15 tau^4 + 6 tau^5),   tau = min(k Ts / T, 1)

whose position, speed and acceleration are continuous, so the motor is asked for a
smooth acceleration. ``T = 0`` is the paper's step. The switch still waits for the
motor at the final set-point (eq. 20 and the guard): the profile only shapes how the
move gets there.
"""

from __future__ import annotations


def min_jerk_fraction(k: float, n: float) -> float:
    """Share of the move done after ``k`` of ``n`` samples (1 once ``k >= n``)."""
    if k >= n:
        return 1.0
    tau = k / n
    return tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))


def profiled_reference(start_rad: float, target_rad: float, k: float, n: float) -> float:
    """``r(k)`` of the module docstring; exactly ``target_rad`` once ``k >= n`` (``n = 0``: a step)."""
    if k >= n:
        return target_rad
    return start_rad + (target_rad - start_rad) * min_jerk_fraction(k, n)


__all__ = ["min_jerk_fraction", "profiled_reference"]
