"""Stability margins of the three loops of the scheme.

Each loop is broken at one point and written as a SISO state-space ``L = (A, B, C, D)``
with negative feedback ``u = -L u`` closing it:

* servo (inner loop of Fig. 3, broken at the motor input ``V_c``):
  ``L = K/(s(s+p)) (C1 + C2)``;
* outer loop (broken at ``theta_m*``): ``L = C(s) G(s) T(s)`` with ``T = theta_m/theta_m*``
  of the servo and ``G = Gamma_coup/theta_m`` (eq. 24). ``C G`` is realised as
  ``Kc sum_i k_i/den_i`` driven by ``theta_m'' + lambda theta_m'`` (the integrator of
  ``C`` cancels one ``s`` of eq. 24 exactly), so the realisation is minimal;
* stage 2 (broken at ``V_p``): ``L = K_p sum_i F_i(s) v_tip/V_p(s)`` (eq. 26).

Reported: the range of loop-gain multipliers ``k`` keeping ``A - k B (1 + k D)^-1 C``
stable (exact, eigenvalues and bisection; the gain margins), the phase margin at the
gain crossovers and the stability margin ``min |1 + L(jw)|`` (``1/||S||_inf``) from a
dense frequency grid that resolves each lightly damped mode; on the same grid the peaks of
the sensitivity ``S = 1/(1 + L)`` and the complementary sensitivity ``T = L/(1 + L)``
(``Ms``, ``Mt``) and the balanced disk margin ``alpha = 1/||(S - T)/2||_inf`` with the
simultaneous gain and phase variations it guarantees, ``[(1 - alpha/2)/(1 + alpha/2),
(1 + alpha/2)/(1 - alpha/2)]`` and ``+/- 2 atan(alpha/2)`` (Seiler, Packard and Gahinet's
disk margins; python-control's ``disk_margins`` with ``skew = 0``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexlink.control.parameters import OuterLoopParameters, PiezoParameters, ServoParameters
from flexlink.design.piezo import _filter_ss
from flexlink.model.identified import IdentifiedLink

Loop = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
K_MAX = 1e4


@dataclass(frozen=True)
class LoopMargins:
    """Margins of one loop (module docstring); ``inf`` where a bound does not exist."""

    name: str
    gain_range: tuple[float, float]
    gain_margin_db: float
    gain_reduction_margin_db: float
    phase_margin_deg: float
    crossover_rad_s: float
    stability_margin: float
    sensitivity_peak: float = math.nan
    complementary_sensitivity_peak: float = math.nan
    disk_margin: float = math.nan
    disk_gain_margin_db: float = math.nan
    disk_phase_margin_deg: float = math.nan

    def as_dict(self) -> dict[str, object]:
        return {
            "gain_range": list(self.gain_range),
            "gain_margin_db": self.gain_margin_db,
            "gain_reduction_margin_db": self.gain_reduction_margin_db,
            "phase_margin_deg": self.phase_margin_deg,
            "crossover_rad_s": self.crossover_rad_s,
            "stability_margin": self.stability_margin,
            "sensitivity_peak": self.sensitivity_peak,
            "complementary_sensitivity_peak": self.complementary_sensitivity_peak,
            "disk_margin": self.disk_margin,
            "disk_gain_margin_db": self.disk_gain_margin_db,
            "disk_phase_margin_deg": self.disk_phase_margin_deg,
        }


def _servo_blocks(servo: ServoParameters, K: float, p: float) -> tuple[np.ndarray, ...]:
    """Motor + servo states ``[theta, omega, w1, w2]`` with ``V_c`` as a row vector on them."""
    a = np.zeros((4, 4))
    a[0, 1] = 1.0
    a[1, 1] = -p
    g = servo.g
    a[2, 2], a[2, 3] = -g, 1.0
    return a, np.array([1.0, 0.0, 0.0, 0.0]), g


def servo_loop(servo: ServoParameters, K: float, p: float) -> Loop:
    """``K/(s(s+p)) (C1 + C2)`` broken at ``V_c``."""
    a, theta, g = _servo_blocks(servo, K, p)
    # servo inputs: e = -theta, theta; output V_c = w1 - (a2 + b1) theta
    a[2] += (servo.a1 - g * servo.a2) * -theta + (g * servo.b1 - servo.b0) * theta
    a[3] += servo.a0 * -theta
    b = np.array([[0.0], [K], [0.0], [0.0]])
    c = -np.array([[-(servo.a2 + servo.b1), 0.0, 1.0, 0.0]])
    return a, b, c, np.zeros((1, 1))


def outer_loop(ident: IdentifiedLink, servo: ServoParameters, outer: OuterLoopParameters) -> Loop:
    """``C G T`` broken at ``theta_m*`` (module docstring)."""
    K, p = ident.motor_gain, ident.motor_pole
    n = ident.n_modes
    size = 4 + 2 * n
    a = np.zeros((size, size))
    b = np.zeros((size, 1))
    a4, _, g = _servo_blocks(servo, K, p)
    a[:4, :4] = a4
    # e = u - theta; V_c = w1 + a2 e - b1 theta
    vc_x = np.zeros(size)
    vc_x[0], vc_x[2] = -(servo.a2 + servo.b1), 1.0
    vc_u = servo.a2
    a[1] += K * vc_x
    b[1, 0] += K * vc_u
    a[2, 0] += -(servo.a1 - g * servo.a2) + (g * servo.b1 - servo.b0)
    b[2, 0] += servo.a1 - g * servo.a2
    a[3, 0] += -servo.a0
    b[3, 0] += servo.a0
    # drive of the link filter: nu = alpha + lambda omega = a[1] x + b[1] u + lambda omega
    nu_x = a[1].copy()
    nu_x[1] += outer.lam
    nu_u = b[1, 0]
    c = np.zeros((1, size))
    for i, m in enumerate(ident.modes):
        q, dq = 4 + 2 * i, 5 + 2 * i
        a[q, dq] = 1.0
        a[dq] += nu_x
        a[dq, q] -= m.coupling_den[2]
        a[dq, dq] -= m.coupling_den[1]
        b[dq, 0] += nu_u
        c[0, q] = outer.Kc * m.coupling_gain
    return a, b, c, np.zeros((1, 1))


def stage2_loop(ident: IdentifiedLink, piezo: PiezoParameters) -> Loop:
    """``K_p sum F_i P`` broken at ``V_p``."""
    plant = ident.piezo_ss()
    ap, bp, cp = (np.asarray(m) for m in (plant.A, plant.B, plant.C))
    af, bf, cf, df = _filter_ss(piezo)
    a = np.block([[ap, np.zeros((ap.shape[0], af.shape[0]))], [bf @ cp, af]])
    b = np.vstack([bp, np.zeros((af.shape[0], 1))])
    c = piezo.kp * np.hstack([df @ cp, cf])
    return a, b, c, np.zeros((1, 1))


def closed_loop_matrix(loop: Loop, k: float = 1.0) -> np.ndarray:
    a, b, c, d = loop
    return a - k * b @ c / (1.0 + k * float(d[0, 0]))


def _stable(loop: Loop, k: float) -> bool:
    return bool(np.max(np.linalg.eigvals(closed_loop_matrix(loop, k)).real) < 0)


def gain_range(loop: Loop, k_max: float = K_MAX, rel_tol: float = 1e-6) -> tuple[float, float]:
    """Multipliers ``(lo, hi)`` around 1 for which the closed loop stays stable."""
    if not _stable(loop, 1.0):
        return (math.nan, math.nan)

    def edge(inside: float, outside: float) -> float:
        while abs(outside - inside) > rel_tol * inside:
            mid = math.sqrt(inside * outside)
            inside, outside = (mid, outside) if _stable(loop, mid) else (inside, mid)
        return inside

    lo = 0.0 if _stable(loop, 1.0 / k_max) else edge(1.0, 1.0 / k_max)
    hi = math.inf if _stable(loop, k_max) else edge(1.0, k_max)
    return lo, hi


def frequency_grid(loop: Loop, points: int = 3000) -> np.ndarray:
    """Log grid over the loop's poles, refined around every lightly damped pole."""
    p = np.linalg.eigvals(loop[0])
    mags = np.abs(p[np.abs(p) > 1e-9])
    lo = 0.01 * (mags.min() if mags.size else 1.0)
    hi = 100.0 * (mags.max() if mags.size else 1.0)
    grid = [np.geomspace(lo, hi, points)]
    for z in p:
        if z.imag > 0 and -z.real < 0.2 * abs(z):
            width = max(-z.real, 1e-6 * z.imag)
            grid.append(z.imag + width * np.linspace(-8, 8, 161))
    w = np.unique(np.concatenate(grid))
    w = w[w > 0]
    # an undamped mode (zero damping is allowed) has a pole on the axis: L(jw) is infinite there
    undamped = p[np.abs(p.real) <= 1e-12 * np.maximum(np.abs(p), 1.0)]
    if undamped.size:
        w = w[np.min(np.abs(1j * w[:, None] - undamped[None, :]), axis=1) > 1e-9 * w]
    return w


def frequency_response(loop: Loop, w: np.ndarray) -> np.ndarray:
    a, b, c, d = loop
    n = a.shape[0]
    mats = 1j * w[:, None, None] * np.eye(n)[None] - a[None]
    x = np.linalg.solve(mats, np.broadcast_to(b, (w.size, n, 1)))
    return (c @ x)[:, 0, 0] + d[0, 0]


def margins(name: str, loop: Loop) -> LoopMargins:
    lo, hi = gain_range(loop)
    w = frequency_grid(loop)
    resp = frequency_response(loop, w)
    mag = np.abs(resp)
    cross = np.flatnonzero((mag[:-1] - 1.0) * (mag[1:] - 1.0) <= 0)
    pm, wc = math.inf, math.nan
    for i in cross:
        # interpolate the crossing in log |L|
        f = (0.0 - np.log(mag[i])) / (np.log(mag[i + 1]) - np.log(mag[i])) if mag[i + 1] != mag[i] else 0.0
        val = resp[i] + f * (resp[i + 1] - resp[i])
        margin = 180.0 + math.degrees(np.angle(val))
        margin = (margin + 180.0) % 360.0 - 180.0
        if abs(margin) < abs(pm):
            pm, wc = margin, float(w[i] + f * (w[i + 1] - w[i]))
    sens = 1.0 / (1.0 + resp)
    comp = resp * sens
    alpha = 1.0 / float(np.max(np.abs(0.5 * (sens - comp))))
    disk_gm, disk_pm = disk_variations(alpha)
    return LoopMargins(
        name=name,
        gain_range=(lo, hi),
        gain_margin_db=20.0 * math.log10(hi) if hi > 0 else math.nan,
        gain_reduction_margin_db=(-20.0 * math.log10(lo) if lo > 0 else math.inf),
        phase_margin_deg=float(pm),
        crossover_rad_s=wc,
        stability_margin=float(np.min(np.abs(1.0 + resp))),
        sensitivity_peak=float(np.max(np.abs(sens))),
        complementary_sensitivity_peak=float(np.max(np.abs(comp))),
        disk_margin=alpha,
        disk_gain_margin_db=disk_gm,
        disk_phase_margin_deg=disk_pm,
    )


def disk_variations(alpha: float) -> tuple[float, float]:
    """Gain [dB] and phase [deg] variations a balanced disk margin ``alpha`` guarantees (module docstring)."""
    if alpha >= 2.0:
        return math.inf, 90.0 if alpha == 2.0 else math.degrees(2.0 * math.atan(alpha / 2.0))
    gain = (1.0 + alpha / 2.0) / (1.0 - alpha / 2.0)
    return 20.0 * math.log10(gain), math.degrees(2.0 * math.atan(alpha / 2.0))
