"""Continuous-time closed loops of both stages, as python-control systems.

Stage 1 (Fig. 3) is assembled from the decoupled motor (eq. 21), the coupling model
(eq. 24, or the rig model) and the controllers ``C``, ``C1``, ``C2``; stage 2 (Fig. 4)
from the braked PEA-to-tip-speed model (eq. 26, or the rig model) and ``-kp sum F_i``.
State-space objects throughout: the 16th-order polynomial of the stage-2 loop has
badly conditioned roots.
"""

from __future__ import annotations

from collections.abc import Sequence

import control as ct
import numpy as np

from flexlink.control.parameters import ControllerParameters, OuterLoopParameters, PiezoParameters, ServoParameters
from flexlink.model.identified import IdentifiedLink
from flexlink.model.plant import FlexibleLinkPlant


def servo_ss(servo: ServoParameters) -> ct.StateSpace:
    """The 2DOF servo of eq. (15) as one minimal system ``[e, theta_m] -> V_c``.

    ``V_c = C1 e - C2 theta_m = (N1(s) e - s N2(s) theta_m) / (s^2 + g s)``: ``C1`` and
    ``C2`` share the pole ``-g``, so two states suffice (observable canonical form).
    """
    a2, a1, a0, g, b1, b0 = servo.a2, servo.a1, servo.a0, servo.g, servo.b1, servo.b0
    d1, d0 = g, 0.0
    nums = [(a2, a1, a0), (-b1, -b0, 0.0)]
    a = np.array([[-d1, 1.0], [-d0, 0.0]])
    b = np.array([[n1 - d1 * n2, n0 - d0 * n2] for n2, n1, n0 in nums]).T
    d = np.array([[n2 for n2, _, _ in nums]])
    return ct.ss(a, b, [[1.0, 0.0]], d, inputs=["e", "theta_m"], outputs="V_c", name="servo")


def stage1_controller_blocks(servo: ServoParameters, outer: OuterLoopParameters) -> list[ct.InputOutputSystem]:
    c = ct.ss(ct.tf(*outer.tf()), inputs="gamma_coup", outputs="corr", name="C")
    err = ct.summing_junction(inputs=["theta_t_ref", "-corr", "-theta_m"], output="e", name="err")
    return [servo_ss(servo), c, err]


def hidden_origin_mode_removed(p: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    """Stage-1 poles without the mode at the origin.

    The integrator of ``C(s)`` acts on ``Gamma_coup``, whose model has ``s^2`` zeros
    (eq. 24): the constant of that integration is an uncontrollable mode at ``s = 0``
    (a strain offset makes ``theta_m`` drift through it, docs/paper-notes.md). It does not move the
    reference response, so it is left out of the reported closed-loop poles.
    """
    p = np.asarray(p)
    return p[np.abs(p) > tol]


def stage1_closed_loop_identified(
    ident: IdentifiedLink, servo: ServoParameters, outer: OuterLoopParameters
) -> ct.StateSpace:
    """Stage 1 on the identified model with exact decoupling: ``theta_t_ref -> [theta_m, gamma_coup]``.

    With eq. (12) the motor sees ``V_c`` only (eq. 13/14); the link answers
    ``theta_m`` through eq. (24).
    """
    k, p = ident.motor_gain, ident.motor_pole
    motor = ct.ss(
        [[0, 1], [0, -p]],
        [[0], [k]],
        [[1, 0], [0, -p]],
        [[0], [k]],
        inputs="V_c",
        outputs=["theta_m", "alpha_m"],
        name="motor",
    )
    link = ct.ss(ident.coupling_ss(), inputs="alpha_m", outputs="gamma_coup", name="link")
    return ct.interconnect(
        [motor, link, *stage1_controller_blocks(servo, outer)],
        inputs="theta_t_ref",
        outputs=["theta_m", "gamma_coup"],
    )


def stage1_closed_loop_plant(plant: FlexibleLinkPlant, params: ControllerParameters) -> ct.StateSpace:
    """Stage 1 on the rig model without friction: ``theta_t_ref -> [theta_m, gamma_coup, theta_t, v_tip, V_m]``.

    The decoupling term of eq. (12) uses the controller's gain, so an imperfect
    ``n K_m`` shows up here.
    """
    rig = plant.linear_ss(locked=False)
    rig = ct.ss(
        rig.A,
        rig.B[:, :1],
        rig.C,
        rig.D[:, :1],
        inputs="V_m",
        outputs=["theta_m", "gamma_coup", "theta_t", "v_tip"],
        name="rig",
    )
    dec = ct.summing_junction(inputs=["V_c", "dec"], output="V_m", name="decouple")
    dec_gain = ct.ss([], [], [], [[params.decoupling_V_per_N_m]], inputs="gamma_coup", outputs="dec", name="dec")
    return ct.interconnect(
        [rig, dec, dec_gain, *stage1_controller_blocks(params.servo, params.outer)],
        inputs="theta_t_ref",
        outputs=["theta_m", "gamma_coup", "theta_t", "v_tip", "V_m"],
    )


def filter_bank(piezo: PiezoParameters, kp: float | None = None) -> ct.StateSpace:
    """``kp sum_i F_i(s)`` as one state-space system (``v_tip -> u``)."""
    gain = piezo.kp if kp is None else kp
    total = None
    for num, den in piezo.filters:
        f = ct.ss(ct.tf(list(num), list(den)))
        total = f if total is None else ct.parallel(total, f)
    return gain * total


def stage2_plant_identified(ident: IdentifiedLink) -> ct.StateSpace:
    """Eq. (26), braked motor: ``V_p -> v_tip``."""
    return ident.piezo_ss()


def stage2_plant_rig(plant: FlexibleLinkPlant) -> ct.StateSpace:
    """The rig model with the motor braked: ``V_p -> v_tip`` (motor states removed)."""
    rig = plant.linear_ss(locked=True)
    keep = np.arange(2, plant.n_states)
    return ct.ss(rig.A[np.ix_(keep, keep)], rig.B[keep, 1:2], rig.C[3:4, keep], rig.D[3:4, 1:2])


def stage2_closed_loop(plant_v_tip: ct.StateSpace, piezo: PiezoParameters, kp: float | None = None) -> ct.StateSpace:
    """``V_p = -kp sum F_i v_tip`` closed around ``plant_v_tip`` (negative feedback, eq. 27)."""
    return ct.feedback(plant_v_tip, filter_bank(piezo, kp), sign=-1)


def stage2_closed_loop_unfiltered(plant_v_tip: ct.StateSpace, kp: float) -> ct.StateSpace:
    """Proportional feedback without the band-pass filters (Fig. 5a): ``V_p = -kp v_tip``."""
    return ct.feedback(plant_v_tip, kp, sign=-1)


def poles(sys: ct.StateSpace) -> np.ndarray:
    """Eigenvalues of the state matrix, sorted by imaginary then real part."""
    eig = np.linalg.eigvals(np.asarray(sys.A))
    return eig[np.lexsort((eig.real, eig.imag))]


def damping(p: np.ndarray) -> np.ndarray:
    """Damping ratio ``-Re/|p|`` of each pole (1 for poles at the origin)."""
    p = np.asarray(p)
    mag = np.abs(p)
    return np.where(mag > 0, -p.real / np.where(mag > 0, mag, 1.0), 1.0)


def upper_half(p: Sequence[complex], tol: float = 1e-9) -> np.ndarray:
    """One pole of each conjugate pair (``im >= 0``), sorted by magnitude."""
    p = np.asarray(p)
    keep = p[p.imag >= -tol]
    return keep[np.argsort(np.abs(keep))]


def min_modal_damping(p: np.ndarray, min_imag: float = 1e-6) -> float:
    """Smallest damping ratio among the oscillatory poles."""
    osc = p[np.abs(p.imag) > min_imag]
    return float(np.min(damping(osc))) if osc.size else 1.0


def stable_gain_range(
    closed_loop_at: callable, kp_probe: float, kp_max: float = 1e5, tol: float = 1e-6
) -> tuple[float, float]:
    """``[lo, hi]`` of the gain interval around ``kp_probe`` where the loop is stable.

    ``closed_loop_at(kp)`` returns a system; the boundaries are found by bisection on
    the sign of the largest real part of its poles (0 if the loop is stable down to
    zero gain, ``kp_max`` if it stays stable up to the cap).
    """

    def stable(kp: float) -> bool:
        return bool(np.max(poles(closed_loop_at(kp)).real) < 0)

    if not stable(kp_probe):
        raise ValueError(f"the loop is unstable at the probe gain {kp_probe}")

    def boundary(inside: float, outside: float) -> float:
        while abs(outside - inside) > tol * max(1.0, abs(inside)):
            mid = 0.5 * (inside + outside)
            if stable(mid):
                inside = mid
            else:
                outside = mid
        return inside

    lo = 0.0 if stable(1e-9) else boundary(kp_probe, 0.0)
    hi = kp_max if stable(kp_max) else boundary(kp_probe, kp_max)
    return lo, hi
