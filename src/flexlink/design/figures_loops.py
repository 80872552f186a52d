"""``margins.png``: each loop's frequency response, continuous and as sampled, and its Nyquist plot.

Loops as in ``flexlink.design.margins`` (broken at one point, negative feedback
``1 + L``). The phase is unwrapped (continuous along frequency, its low-frequency value
taken in (-360, 0]), so a crossing of -180 deg (dashed lines, +-360 k) shows as one.
The sampled loop is what runs: the ZOH plant and the controller's discrete blocks, ``L(e^{j w Ts})`` up to Nyquist
(servo: ``(C1(z) + C2(z)) P_zoh(z)``; stage 2: ``K_p sum F_i(z) P_zoh(z)``); the outer
loop is shown continuous only.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from flexlink.control.stages import Stage1
from flexlink.design import margins as mg
from flexlink.design.stage2_loops import discrete_bank


def _sampled_servo(report, w: np.ndarray) -> np.ndarray:
    p, ts = report.parameters, report.parameters.sample_time_s
    st = Stage1.from_continuous(p.servo, p.outer, p.decoupling_V_per_N_m, ts, p.method)
    plant = ct.c2d(ct.tf([report.ident.motor_gain], [1.0, report.ident.motor_pole, 0.0]), ts, "zoh")
    loop = (st.c1.as_tf(ts) + st.c2.as_tf(ts)) * plant
    return np.asarray(loop(np.exp(1j * w * ts))).ravel()


def _sampled_stage2(report, w: np.ndarray) -> np.ndarray:
    p, ts = report.parameters, report.parameters.sample_time_s
    plant = ct.c2d(report.ident.piezo_ss(), ts, "zoh")
    loop = ct.series(plant, p.piezo.kp * discrete_bank(p.piezo, ts, p.method))
    return np.asarray(loop(np.exp(1j * w * ts))).ravel()


def _unwrapped_deg(resp: np.ndarray) -> np.ndarray:
    ph = np.degrees(np.unwrap(np.angle(resp)))
    return ph - 360.0 * np.ceil(ph[0] / 360.0 - 1e-9)


def fig_margins(report, plt):
    """Magnitude, unwrapped phase, Nyquist plot, S and T of the servo, outer and stage-2 loops."""
    p = report.parameters
    loops = [
        ("servo (at V_c)", mg.servo_loop(p.servo, report.ident.motor_gain, report.ident.motor_pole), _sampled_servo),
        ("outer (at theta_m*)", mg.outer_loop(report.ident, p.servo, p.outer), None),
        ("stage 2 (at V_p)", mg.stage2_loop(report.ident, p.piezo), _sampled_stage2),
    ]
    nyquist = math.pi / p.sample_time_s
    fig, axes = plt.subplots(4, 3, figsize=(14, 13.5))
    for col, ((name, loop, sampled), m) in enumerate(zip(loops, report.margins, strict=True)):
        w = mg.frequency_grid(loop)
        resp = mg.frequency_response(loop, w)
        ax_m, ax_p, ax_n, ax_s = axes[:, col]
        sens = 1.0 / (1.0 + resp)
        ax_s.semilogx(w, 20 * np.log10(np.abs(sens)), lw=0.9, label=f"|S|, peak {m.sensitivity_peak:.2f}")
        ax_s.semilogx(
            w, 20 * np.log10(np.abs(resp * sens)), lw=0.9, label=f"|T|, peak {m.complementary_sensitivity_peak:.2f}"
        )
        ax_s.axhline(0, color="k", lw=0.6)
        ax_s.set_xlabel("frequency [rad/s]")
        ax_s.set_ylabel("sensitivity [dB]")
        ax_s.set_title(
            f"S = 1/(1+L), T = L/(1+L); disk margin {m.disk_margin:.2f} "
            f"(+/-{m.disk_gain_margin_db:.1f} dB, +/-{m.disk_phase_margin_deg:.0f} deg)",
            fontsize=9,
        )
        ax_s.legend(fontsize=7, loc="lower left")
        ax_m.semilogx(w, 20 * np.log10(np.abs(resp)), lw=0.9, label="continuous")
        ax_p.semilogx(w, _unwrapped_deg(resp), lw=0.9, label="continuous")
        if sampled is not None:
            ws = w[w < 0.999 * nyquist]
            rs = sampled(report, ws)
            ax_m.semilogx(ws, 20 * np.log10(np.abs(rs)), lw=0.9, ls="--", label=f"sampled, Ts = {p.sample_time_s:g} s")
            ax_p.semilogx(ws, _unwrapped_deg(rs), lw=0.9, ls="--", label="sampled")
            ax_n.plot(rs.real, rs.imag, lw=0.8, ls="--", color="tab:orange", label="sampled")
        for ax in (ax_m, ax_p):
            ax.axvline(nyquist, color="0.5", lw=0.8, ls="-.", label="Nyquist frequency")
        ax_m.axhline(0, color="k", lw=0.6)
        ph = _unwrapped_deg(resp)
        for k in range(int(np.floor((ph.min() + 180) / 360)), int(np.ceil((ph.max() + 180) / 360)) + 1):
            ax_p.axhline(-180 + 360 * k, color="0.6", lw=0.7, ls="--")
        if math.isfinite(m.crossover_rad_s):
            for ax in (ax_m, ax_p):
                ax.axvline(m.crossover_rad_s, color="r", ls=":", lw=1, label="gain crossover (PM)")
        gm = "unbounded" if not math.isfinite(m.gain_margin_db) else f"{m.gain_margin_db:.1f} dB"
        ax_m.set_title(f"{name}\nPM {m.phase_margin_deg:.1f} deg at {m.crossover_rad_s:.3g} rad/s, GM {gm}", fontsize=9)
        ax_m.set_ylabel("|L| [dB]")
        ax_p.set_ylabel("phase of L [deg], unwrapped")
        ax_p.set_xlabel("frequency [rad/s]")
        ax_m.legend(fontsize=7, loc="lower left")
        ax_n.plot(resp.real, resp.imag, lw=0.8, label="L(jw), w > 0")
        ax_n.plot(resp.real, -resp.imag, lw=0.5, color="tab:blue", alpha=0.4, label="w < 0")
        ax_n.plot([-1], [0], "r+", ms=12, mew=2, label="-1")
        circle = np.exp(1j * np.linspace(0, 2 * np.pi, 200))
        ax_n.plot(
            -1 + m.stability_margin * circle.real,
            m.stability_margin * circle.imag,
            "r:",
            lw=0.8,
            label=f"min |1 + L| = {m.stability_margin:.2f}",
        )
        ax_n.set_xlim(-3, 3)
        ax_n.set_ylim(-3, 3)
        ax_n.set_aspect("equal")
        ax_n.set_xlabel("Re L")
        ax_n.set_ylabel("Im L")
        ax_n.set_title("Nyquist plot (zoom on -1)", fontsize=9)
        ax_n.legend(fontsize=7, loc="upper right")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3, which="both")
    fig.suptitle("Loop frequency responses: continuous (solid) and as sampled (dashed); sensitivities (bottom)")
    fig.tight_layout()
    return fig
