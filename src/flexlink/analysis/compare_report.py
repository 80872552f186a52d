"""``compare.md`` / ``compare.json`` and the figures of ``flexlink compare``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from flexlink.analysis.compare import Comparison, summary

PAPER = "paper two-stage"
TWO_STAGE_NAMES = ("paper two-stage", "tuned two-stage")


def _num(x: object, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{digits}g}"


def _rank_key(v: float | None) -> float:
    return math.inf if v is None or not math.isfinite(v) else v


def findings(c: Comparison) -> list[str]:
    """Plain statements: who settles fastest, where each two-stage controller is beaten, and on what."""
    s = summary(c)
    lines = []
    settle = {n: s[n]["design_move"]["settling_time_s"] for n in c.controllers}
    order = sorted(c.controllers, key=lambda n: _rank_key(settle[n]))
    best = order[0]
    if settle[best] is None:
        lines.append("No controller settles the design move within the simulated time on the nominal model.")
    else:
        lines.append(f"Fastest tip settling on the nominal model: {best} ({_num(settle[best])} s).")
    for name in TWO_STAGE_NAMES:
        if name not in s:
            continue
        mine = s[name]
        beaten = [n for n in c.controllers if n != name and _rank_key(settle[n]) < _rank_key(settle[name])]
        if beaten:
            lines.append(f"{name} is beaten on nominal settling time by: {', '.join(beaten)}.")
        less_vm = [n for n in c.controllers if s[n]["peak_V_m_over_all"] < mine["peak_V_m_over_all"] - 1e-9]
        if less_vm:
            lines.append(f"{name} needs more motor voltage than: {', '.join(less_vm)}.")
        e = mine["design_move"]
        cheaper = [
            n
            for n in c.controllers
            if s[n]["design_move"]["effort_V_m_V2_s"] + s[n]["design_move"]["effort_V_p_V2_s"]
            < e["effort_V_m_V2_s"] + e["effort_V_p_V2_s"]
        ]
        if cheaper:
            lines.append(f"{name} spends more effort (int V^2 dt) than: {', '.join(cheaper)}.")
        truth = mine["worst_settling_on_truth_s"]
        if truth is not None and not math.isfinite(truth):
            lines.append(f"{name} does not settle every truth-rig run within the simulated time.")
        worse_truth = [
            n
            for n in c.controllers
            if n != name
            and s[n]["worst_settling_on_truth_s"] is not None
            and _rank_key(s[n]["worst_settling_on_truth_s"]) < _rank_key(truth)
        ]
        if worse_truth:
            lines.append(f"{name} is beaten on the truth rig (worst case) by: {', '.join(worse_truth)}.")
    for two_stage, alone in (("paper two-stage", "stage 1 only"), ("tuned two-stage", "tuned stage 1 only")):
        if two_stage in s and alone in s:
            lines.append(
                f"What the PEA adds to {two_stage}: nominal settling {_num(settle[two_stage])} s with it, "
                f"{_num(settle[alone])} s without; worst case on the truth rig "
                f"{_num(s[two_stage]['worst_settling_on_truth_s'])} s with it, "
                f"{_num(s[alone]['worst_settling_on_truth_s'])} s without."
            )
    return lines


def comparison_dict(c: Comparison) -> dict[str, object]:
    clean = {
        n: {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}
        for n, d in summary(c).items()
    }
    return {
        "controllers": list(c.controllers),
        "cases": list(c.case_names),
        "moves_rad": list(c.moves_rad),
        "summary": clean,
        "findings": findings(c),
        "runs": [r.as_dict() for r in c.runs],
    }


def markdown(c: Comparison, figures: list[str]) -> str:
    s = summary(c)
    lines = [
        "# flexlink compare",
        "",
        f"Every controller from rest, same plant and drive limits. Design move {c.design_move_rad:g} rad; "
        f"moves {', '.join(f'{m:g}' for m in c.moves_rad)} rad on the nominal model; cases: {', '.join(c.case_names)}.",
        "Settled: |theta_t - theta_t*| <= 1 mrad and |v_tip| <= 3e-4 m/s from then on (— = not settled in the run).",
        "",
        "## Design move on the nominal model",
        "",
        "| controller | settling [s] | angle only [s] | overshoot [mrad] | residual v_tip RMS [mm/s] "
        "| peak V_m [V] | peak V_p [V] | saturated [s] | effort V_m [V²s] | effort V_p [V²s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n in c.controllers:
        d = s[n]["design_move"]
        lines.append(
            f"| {n} | {_num(d['settling_time_s'])} | {_num(d['angle_settling_time_s'])} | "
            f"{_num(1e3 * d['overshoot_rad'])} | "
            f"{_num(1e3 * d['residual_v_tip_rms_m_s'])} | {_num(d['peak_V_m'])} | {_num(d['peak_V_p'])} | "
            f"{_num(d['saturation_time_s'])} | {_num(d['effort_V_m_V2_s'])} | {_num(d['effort_V_p_V2_s'])} |"
        )
    lines += [
        "",
        "## Robustness (worst case)",
        "",
        "| controller | over moves [s] | over payloads [s] | on the truth rig [s] | peak V_m [V] | peak V_p [V] |",
        "|---|---|---|---|---|---|",
    ]
    for n in c.controllers:
        d = s[n]
        lines.append(
            f"| {n} | {_num(d['worst_settling_over_moves_s'])} | {_num(d['worst_settling_over_payloads_s'])} | "
            f"{_num(d['worst_settling_on_truth_s'])} | {_num(d['peak_V_m_over_all'])} | "
            f"{_num(d['peak_V_p_over_all'])} |"
        )
    lines += ["", "## Findings", "", *[f"- {f}" for f in findings(c)], ""]
    lines += [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


RMS_WINDOW_S = 0.05


def _moving_rms(x: np.ndarray, n: int) -> np.ndarray:
    """RMS over the last ``n`` samples (fewer at the start)."""
    c = np.concatenate([[0.0], np.cumsum(x * x)])
    k = np.arange(1, x.size + 1)
    lo = np.maximum(0, k - n)
    return np.sqrt((c[k] - c[lo]) / (k - lo))


def plot_overlay(c: Comparison, path: Path, plt) -> None:
    """Tip angle error (zoomed), tip speed and voltages of every controller on the design move."""
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    for name, r in c.series.items():
        target = r.reference[-1]
        axes[0].plot(r.t, r.theta_t, lw=1, label=name)
        axes[1].plot(r.t, (r.theta_t - target) * 1e3, lw=1, label=name)
        axes[2].semilogy(r.t, _moving_rms(r.v_tip, round(RMS_WINDOW_S / r.sample_time_s)), lw=1, label=name)
        axes[3].plot(r.t, r.V_m, lw=1, label=f"{name}")
    axes[0].set_ylabel("theta_t [rad]")
    axes[1].axhspan(-1, 1, color="tab:green", alpha=0.15)
    axes[1].set_ylim(-10, 10)
    axes[1].set_ylabel("theta_t - theta_t* [mrad]")
    axes[2].axhline(3e-4, color="tab:green", lw=1.5, ls="--")
    axes[2].set_ylim(1e-5, 1.0)
    axes[2].set_ylabel(f"v_tip RMS over {RMS_WINDOW_S * 1e3:g} ms [m/s]")
    axes[3].set_ylabel("V_m [V]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="lower right", ncol=2)
    fig.suptitle(f"{c.design_move_rad:g} rad move, nominal model (green: settling tolerances)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_payload(c: Comparison, path: Path, plt, duration_s: float) -> None:
    """Tip settling time against the payload factor; runs that never settle are drawn at the top."""
    fig, ax = plt.subplots(figsize=(8, 5))
    for n in c.controllers:
        runs = sorted(
            (r for r in c.runs if r.controller == n and r.case.startswith("payload")), key=lambda r: r.payload_factor
        )
        if not runs:
            continue
        f = np.array([r.payload_factor for r in runs])
        t = np.array([r.settling_time_s for r in runs])
        ax.plot(f, np.where(np.isfinite(t), t, duration_s), marker="o", label=n)
    ax.axhline(duration_s, color="k", ls=":", lw=0.8)
    ax.text(ax.get_xlim()[0], duration_s, " not settled within the run", va="bottom", fontsize=8)
    ax.set_xscale("log", base=2)
    ax.set_xticks(sorted({r.payload_factor for r in c.runs if r.case.startswith("payload")}))
    ax.xaxis.set_major_formatter(plt.matplotlib.ticker.ScalarFormatter())
    ax.xaxis.set_minor_formatter(plt.matplotlib.ticker.NullFormatter())
    ax.set_xlabel("payload / nominal payload")
    ax.set_ylabel("tip settling time [s]")
    ax.set_ylim(0, duration_s * 1.08)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center right")
    ax.set_title(f"{c.design_move_rad:g} rad move: settling time vs payload")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(c: Comparison, out: Path, plt, duration_s: float) -> dict[str, object]:
    out.mkdir(parents=True, exist_ok=True)
    figures = []
    if plt is not None:
        plot_overlay(c, out / "compare_timeseries.png", plt)
        plot_payload(c, out / "compare_payload.png", plt, duration_s)
        figures = ["compare_timeseries.png", "compare_payload.png"]
    data = comparison_dict(c)
    (out / "compare.json").write_text(json.dumps(data, indent=2) + "\n")
    (out / "compare.md").write_text(markdown(c, figures))
    return data


__all__ = ["comparison_dict", "findings", "markdown", "plot_overlay", "plot_payload", "write"]
