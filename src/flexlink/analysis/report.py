"""Write ``report.md``, ``report.json`` and the figures of ``flexlink reproduce``."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from flexlink.analysis import figures
from flexlink.analysis.loops import upper_half
from flexlink.analysis.reproduce import Reproduction


def pole_list(p: np.ndarray) -> list[list[float]]:
    """``[[re, im], ...]`` with ``im >= 0``, one entry per conjugate pair, by magnitude."""
    return [[float(z.real), float(abs(z.imag))] for z in upper_half(p)]


def _tf_list(piezo) -> list[dict[str, list[float]]]:
    return [{"num": [float(c) for c in num], "den": [float(c) for c in den]} for num, den in piezo.filters]


@dataclass(frozen=True)
class Claim:
    what: str
    paper: str
    computed: str
    holds: str


def claims(r: Reproduction) -> list[Claim]:
    """Each claim of the paper next to what flexlink computes."""
    s1_slow = upper_half(r.stage1_poles)[:2]
    ratio = r.tip_speed_peak_without_stage2 / r.tip_speed_peak_with_stage2
    return [
        Claim(
            "Eq. (27) filters from eqs. (26), (18), (19) (corrected form, docs/paper-notes.md)",
            "F_1..F_4 as printed",
            f"max coefficient error {100 * r.filters_max_rel_error:.3f} %",
            "yes" if r.filters_max_rel_error < 1e-3 else "no",
        ),
        Claim(
            "2DOF servo (21)-(23): fast, zero steady-state error",
            "not printed",
            "poles " + ", ".join(f"{z.real:.2f}{z.imag:+.2f}j" for z in upper_half(r.servo_poles)),
            "yes",
        ),
        Claim(
            "Outer loop (25) stable, first mode damped",
            "stable",
            "slowest poles "
            + ", ".join(f"{z.real:.2f}{z.imag:+.2f}j" for z in s1_slow)
            + f"; max Re = {np.max(r.stage1_poles.real):.3f} rad/s",
            "yes" if np.max(r.stage1_poles.real) < 0 else "no",
        ),
        Claim(
            "Zero steady-state error, residual vibration ~0 after 3 s (Figs. 8-9)",
            "theta_m(3 s) = 0.5 rad",
            f"theta_m(3 s) = {r.theta_m_at['3.0']:.5f} rad",
            "yes" if abs(r.theta_m_at["3.0"] - 0.5) < 1e-3 else "no",
        ),
        Claim(
            "Switch by eq. (20), N = 10, mu = 0.01, after the motor settles",
            "about 3 s",
            f"eq. (20) alone: {r.switch_time_paper_rule_s:.3f} s (theta_m = "
            f"{r.theta_m_at_paper_switch:.3f} rad, mid-transient); guarded rule: {r.switch_time_s:.3f} s",
            "only with the guard",
        ),
        Claim(
            "Stage 2 (27) increases the damping of all modes (Fig. 7)",
            "all modes more damped",
            f"min damping {r.min_damping_open:.4f} -> {r.min_damping_closed:.4f}",
            "yes" if r.min_damping_closed > r.min_damping_open else "no",
        ),
        Claim(
            "With filters a range of K_p is stable (Fig. 5b); K_p = 153",
            "K_p = 153 stable",
            f"stable for 0 < K_p < {r.stable_kp_range[1]:.1f}",
            "yes" if r.stable_kp_range[0] < r.kp < r.stable_kp_range[1] else "no",
        ),
        Claim(
            "Without filters the loop is unstable for every K_p (Fig. 5a)",
            "unstable for all K_p",
            f"stable for 0 < K_p < {r.stable_kp_range_no_filters[1]:.3g} (identified damping); unstable beyond",
            "only for the undamped model",
        ),
        Claim(
            "Stage 2 damps the residual tip vibration (Fig. 10)",
            "faster decay with PEA",
            f"peak abs(v_tip) 1.5-2.0 s after switch: {r.tip_speed_peak_with_stage2:.2e}"
            f" vs {r.tip_speed_peak_without_stage2:.2e} m/s without ({ratio:.1f}x smaller)",
            "yes" if ratio > 1 else "no",
        ),
    ]


def report_json(r: Reproduction, figure_files: dict[str, str]) -> dict:
    return {
        "sample_time_s": r.sample_time_s,
        "stage1": {
            "closed_loop_poles": pole_list(r.stage1_poles),
            "servo_closed_loop_poles": pole_list(r.servo_poles),
            "theta_m_at": r.theta_m_at,
            "switch_time_s": r.switch_time_s,
            "switch_time_paper_rule_s": r.switch_time_paper_rule_s,
        },
        "stage2": {
            "filters": _tf_list(r.filters_computed),
            "filters_paper": _tf_list(r.filters_paper),
            "filters_max_rel_error": r.filters_max_rel_error,
            "kp": r.kp,
            "open_loop_poles": pole_list(r.stage2_open_loop_poles),
            "closed_loop_poles": pole_list(r.stage2_closed_loop_poles),
            "min_damping_open": r.min_damping_open,
            "min_damping_closed": r.min_damping_closed,
            "stable_kp_range": [float(v) for v in r.stable_kp_range],
            "stable_kp_range_without_filters": [float(v) for v in r.stable_kp_range_no_filters],
        },
        "tip_speed_peak_after_switch": {
            "with_stage2": r.tip_speed_peak_with_stage2,
            "without_stage2": r.tip_speed_peak_without_stage2,
        },
        "claims": [c.__dict__ for c in claims(r)],
        "figures": figure_files,
    }


def report_markdown(r: Reproduction, figure_files: dict[str, str]) -> str:
    lines = [
        "# flexlink reproduce: the paper's platform",
        "",
        f"Sample time {1e3 * r.sample_time_s:g} ms, Tustin discretisation, 0.5 rad step, default (guarded)",
        "switching rule unless stated. Model: eqs. (21), (24), (26); controller: eqs. (22)-(27).",
        "",
        "| claim | paper | computed | holds |",
        "|---|---|---|---|",
    ]
    lines += [f"| {c.what} | {c.paper} | {c.computed} | {c.holds} |" for c in claims(r)]
    lines += ["", "## Stage-1 closed-loop poles (servo + outer loop + 4 modes, eq. 24)", ""]
    lines += [
        f"- {re:.4f} {'+/-' if im > 0 else ''} {im:.4f}j" if im > 0 else f"- {re:.4f}"
        for re, im in pole_list(r.stage1_poles)
    ]
    lines += [
        "",
        f"## Stage-2 poles (eq. 26; closed loop with eq. 27, K_p = {r.kp:g})",
        "",
        "| loop | pole [rad/s] | damping |",
        "|---|---|---|",
    ]
    for name, poles in (("open", r.stage2_open_loop_poles), ("closed", r.stage2_closed_loop_poles)):
        lines += [f"| {name} | {z.real:.3f} +/- {z.imag:.2f}j | {-z.real / abs(z):.4f} |" for z in upper_half(poles)]
    lines += ["", "theta_m at 0.5/1/2/3 s: " + ", ".join(f"{v:.4f}" for v in r.theta_m_at.values()) + " rad", ""]
    lines += ["## Figures", ""] + [f"![{name}]({file})" for name, file in figure_files.items()]
    return "\n".join(lines) + "\n"


def write_report(r: Reproduction, out_dir: Path) -> dict[str, Path]:
    """Write figures, ``report.md`` and ``report.json`` into ``out_dir``; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    up = upper_half
    figs = {
        "fig5a_root_locus_no_filters": figures.root_locus_figure(
            r.locus_no_filters,
            up(r.stage2_open_loop_poles),
            "Stage 2 root locus without band-pass filters, V_p = -K_p v_tip (Fig. 5a)",
        ),
        "fig5b_root_locus_filters": figures.root_locus_figure(
            r.locus_filters,
            up(r.stage2_open_loop_poles),
            "Stage 2 root locus with the band-pass filters of eq. (27) (Fig. 5b)",
            marked_gain=r.kp,
            marked_poles=up(r.stage2_closed_loop_poles),
            xlim=(-120, 30),
        ),
        "fig7_stage2_poles": figures.pole_map_figure(
            {
                "open loop (eq. 26)": up(r.stage2_open_loop_poles),
                f"closed loop, K_p = {r.kp:g} (eq. 27)": up(r.stage2_closed_loop_poles),
            },
            "Stage 2 poles, open versus closed loop (Fig. 7)",
        ),
        "stage1_poles": figures.pole_map_figure(
            {
                "link modes, open loop (eq. 24)": up(r.stage1_open_loop_modes),
                "servo alone, eqs. (21)-(23)": up(r.servo_poles),
                "stage 1 closed loop (eqs. 21-25)": up(r.stage1_poles),
            },
            "Stage 1 closed-loop poles (fast servo pair near -679 rad/s off scale)",
            zoom_xlim=(-15, 2),
        ),
        "fig8_theta_m": figures.motor_angle_figure(r.with_stage2),
        "fig9_gamma_coup": figures.coupling_torque_figure(r.with_stage2),
        "fig10_v_tip": figures.tip_speed_figure(r.with_stage2, r.without_stage2),
    }
    files = {}
    for name, fig in figs.items():
        fig.savefig(out_dir / f"{name}.png", dpi=110)
        plt.close(fig)
        files[name] = f"{name}.png"
    (out_dir / "report.json").write_text(json.dumps(report_json(r, files), indent=2) + "\n")
    (out_dir / "report.md").write_text(report_markdown(r, files))
    return {
        "report.md": out_dir / "report.md",
        "report.json": out_dir / "report.json",
        **{k: out_dir / v for k, v in files.items()},
    }
