"""Figures, verdicts and the markdown report of the robustness study (no file I/O: callers save)."""

from __future__ import annotations

import math

import matplotlib

from flexlink.control.paper import paper_controller_parameters

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import SymLogNorm
from matplotlib.figure import Figure

from flexlink.analysis.loops import damping
from flexlink.analysis.robustness import RobustnessStudy, cases_by_modes

MARKERS = ("o", "s", "^", "D", "v", "P", "X")
LINESTYLES = ("-", "--", "-.", ":")


def _mu_axis(ax, mus: np.ndarray) -> None:
    ax.set_xscale("symlog", linthresh=0.01)
    ax.set_xlim(-0.002, 1.4 * max(float(np.max(mus)), 0.02))  # room for the markers at 0 and at the largest payload
    ax.set_xlabel("tip payload ratio m / (rho L) [-]")
    ax.grid(True, which="both", alpha=0.3)


def _dodge(mu: np.ndarray, k: int, count: int) -> np.ndarray:
    """Payloads shifted a little per mode count, so that curves with equal values stay visible side by side."""
    step = (k - (count - 1) / 2.0) * 0.07
    return np.where(mu > 0.01, mu * (1.0 + step), mu + 0.01 * step)


def _mode_style(k: int) -> dict[str, object]:
    return {"color": f"C{k}", "marker": MARKERS[k % len(MARKERS)], "ls": LINESTYLES[k % len(LINESTYLES)]}


def _note_coinciding(ax, series: dict[int, tuple[np.ndarray, np.ndarray]]) -> None:
    """Say in the axes which mode counts give the same curve (they are drawn shifted sideways)."""
    ns = sorted(series)
    for first in range(len(ns) - 1):
        group = ns[first:]
        vals = np.array([series[n][1] for n in group], dtype=float)
        if vals.shape[0] < 2 or not np.all(np.isfinite(vals)):
            continue
        scale = np.maximum(np.max(np.abs(vals), axis=0), 1e-300)
        spread = float(np.max((np.max(vals, axis=0) - np.min(vals, axis=0)) / scale))
        if spread < 0.02:
            text = f"{group[0]}-{group[-1]} modes agree within {100 * spread:.2g} %\n(points shifted sideways)"
            ax.text(0.02, 0.04, text, transform=ax.transAxes, fontsize=7, color="0.3", va="bottom")
            return


def _pad_symlog(ax, values: np.ndarray, linthresh: float) -> None:
    """y limits of a symlog damping axis that hold every value with a margin (no clipping)."""
    v = values[np.isfinite(values)]
    if not v.size:
        return
    hi, lo = float(np.max(v)), float(np.min(v))
    top = hi * 2.0 if hi > linthresh else hi + linthresh
    bottom = lo * 2.0 if lo < -linthresh else min(lo - linthresh, -linthresh)
    ax.set_ylim(bottom, top)


def poles_figure(study: RobustnessStudy) -> Figure:
    """Damping vs frequency of every closed-loop pole (most modes, coloured by payload) and min damping vs payload."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5), constrained_layout=True)
    n_max = max(study.grid.n_modes)
    mus = np.array(study.grid.tip_mass_ratios)
    norm = SymLogNorm(linthresh=0.01, vmin=0.0, vmax=max(mus.max(), 0.02))
    cmap = plt.get_cmap("viridis")
    for ax, key, title in (
        (axes[0, 0], "stage1_poles", f"Stage 1 (Fig. 3), {n_max}-mode truth rig"),
        (axes[0, 1], "stage2_poles", f"Stage 2 (Fig. 4, braked), {n_max}-mode truth rig"),
    ):
        shown: list[np.ndarray] = []
        for c in study.cases:
            if c["n_modes"] != n_max:
                continue
            p = np.array([complex(re, im) for re, im in c[key]])
            p = p[np.abs(p.imag) > 1e-6]
            z = damping(p)
            shown.append(z)
            ax.scatter(np.abs(p), z, s=14, color=cmap(norm(c["tip_mass_ratio"])), edgecolor="none")
        ax.axhline(0.0, color="red", lw=1, ls="--", label="stability limit (damping 0)")
        ax.set_xscale("log")
        ax.set_yscale("symlog", linthresh=0.01)
        _pad_symlog(ax, np.concatenate(shown) if shown else np.array([]), 0.01)
        ax.legend(fontsize=8, loc="lower left")
        ax.set_xlabel("|pole| [rad/s]")
        ax.set_ylabel("damping ratio [-] (< 0: unstable)")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=axes[0, :], label="tip payload ratio m / (rho L)", shrink=0.9)
    for ax, key, title in (
        (axes[1, 0], "stage1_min_damping", "Stage 1: minimum modal damping"),
        (axes[1, 1], "stage2_min_damping", "Stage 2: minimum modal damping"),
    ):
        series = cases_by_modes(study, key)
        for k, (n, (mu, val)) in enumerate(series.items()):
            ax.plot(_dodge(mu, k, len(series)), val, ms=6, mfc="none", lw=1.1, label=f"{n} modes", **_mode_style(k))
        ax.axhline(0.0, color="red", lw=1, ls="--", label="stability limit (damping 0)")
        ax.axvline(study.nominal_tip_mass_ratio, color="gray", ls=":", label="nominal payload")
        _mu_axis(ax, mus)
        _note_coinciding(ax, series)
        values = np.concatenate([v for _, v in series.values()])
        if key == "stage2_min_damping":
            ax.set_yscale("symlog", linthresh=1e-3)
            _pad_symlog(ax, values, 1e-3)
        else:
            v = values[np.isfinite(values)]
            if v.size:
                span = max(float(np.max(v)) - min(float(np.min(v)), 0.0), 1e-6)
                ax.set_ylim(min(float(np.min(v)), 0.0) - 0.08 * span, float(np.max(v)) + 0.08 * span)
        ax.set_ylabel("min damping ratio [-] (< 0: unstable)")
        ax.set_title(title)
        ax.legend(fontsize=8)
    return fig


def settling_figure(study: RobustnessStudy) -> Figure:
    """Switch time, settling time, final error and residual vibration against payload."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5), constrained_layout=True)
    panels = (
        (axes[0, 0], "switch_time_s", "switch time stage 1 -> 2 [s]", "linear"),
        (axes[0, 1], "settling_time_s", "tip settling time [s] (solid 1 mrad, dashed 5 mrad)", "linear"),
        (axes[1, 0], "final_error_rad", "|final tip error| [rad]", "log"),
        (axes[1, 1], "residual_v_tip_m_s", "residual |v_tip| over the last 1 s [m/s]", "log"),
    )
    mus = np.array(study.grid.tip_mass_ratios)
    for ax, key, label, yscale in panels:
        series = cases_by_modes(study, key)
        for k, (n, (mu, val)) in enumerate(series.items()):
            style = _mode_style(k)
            x = _dodge(mu, k, len(series))
            if key == "settling_time_s":
                style["ls"] = "-"
            ax.plot(x, np.abs(val) if yscale == "log" else val, ms=6, mfc="none", lw=1.1, label=f"{n} modes", **style)
            if key == "settling_time_s":
                mu5, val5 = cases_by_modes(study, "settling_time_5mrad_s")[n]
                ax.plot(
                    _dodge(mu5, k, len(series)),
                    val5,
                    color=style["color"],
                    marker=style["marker"],
                    ls="--",
                    ms=4,
                    alpha=0.6,
                )
        _note_coinciding(ax, series)
        if key == "settling_time_s":
            ax.plot([], [], color="0.3", ls="-", label="1 mrad band (solid)")
            ax.plot([], [], color="0.3", ls="--", alpha=0.6, label="5 mrad band (dashed)")
        if key == "final_error_rad":
            ax.axhline(1e-3, color="red", lw=1, ls="--", label="1 mrad settling band")
        ax.axvline(study.nominal_tip_mass_ratio, color="gray", ls=":", label="nominal payload")
        _mu_axis(ax, mus)
        ax.set_yscale(yscale)
        ax.set_ylabel(label)
        ax.margins(y=0.08)
        ax.legend(fontsize=7, ncols=2)
    fig.suptitle(
        f"{study.grid.reference_rad} rad move on the truth rig, paper controllers fixed (missing points: never settled)"
    )
    return fig


def _fmt(x: float | None, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "never"
    return f"{x:.{digits}g}"


def verdicts(study: RobustnessStudy) -> list[tuple[str, str, str]]:
    """``(claim, verdict, evidence)`` for the paper's robustness claims."""
    cases = study.cases
    mu0 = min(study.grid.tip_mass_ratios, key=lambda m: abs(m - study.nominal_tip_mass_ratio))
    v_p_max = study.V_p_max
    out = []
    s1_all = all(c["stage1_stable"] for c in cases)
    worst1 = max(cases, key=lambda c: c["stage1_max_real_per_s"])
    nominal4 = min(cases, key=lambda c: (c["n_modes"], abs(c["tip_mass_ratio"] - mu0)))
    heavy = max((c for c in cases if c["n_modes"] == nominal4["n_modes"]), key=lambda c: c["tip_mass_ratio"])
    out.append(
        (
            "Stage 1 is robust to large payload changes (passivity, Section III-A)",
            "holds" if s1_all else "does not hold",
            f"stage 1 stable in {sum(c['stage1_stable'] for c in cases)}/{len(cases)} cases "
            f"(payload ratio {min(study.grid.tip_mass_ratios)}-{max(study.grid.tip_mass_ratios)}, "
            f"{min(study.grid.n_modes)}-{max(study.grid.n_modes)} modes); largest real part "
            f"{worst1['stage1_max_real_per_s']:.3f} 1/s "
            f"(mu = {worst1['tip_mass_ratio']:.4g}, {worst1['n_modes']} modes). "
            f"Stability is not performance: the switch comes at {_fmt(nominal4['switch_time_s'])} s nominally and "
            f"{_fmt(heavy['switch_time_s'])} s at mu = {heavy['tip_mass_ratio']}; the tip settles to 1 mrad in "
            f"{_fmt(nominal4['settling_time_s'])} s nominally and {_fmt(heavy['settling_time_s'])} at the heaviest "
            f"payload (final error {heavy['final_error_rad'] * 1e3:.2f} mrad: the switch brakes the creeping motor).",
        )
    )
    spill = [c for c in cases if c["n_modes"] > 4 and abs(c["tip_mass_ratio"] - mu0) < 1e-9]
    s2_ok = all(c["stage2_stable"] for c in spill)
    worst2 = max(spill, key=lambda c: c["stage2_max_real_per_s"]) if spill else None
    ranges = {r["n_modes"]: r for r in study.stage2_kp_ranges}
    if worst2 is not None:
        r4, rmax = ranges.get(4), ranges.get(max(ranges))
        evidence = (
            f"at the nominal payload stage 2 is {'stable' if s2_ok else 'unstable'} with more than 4 modes: "
            f"rightmost pole Re = {worst2['stage2_max_real_per_s']:.2f} 1/s at {worst2['stage2_worst_pole_rad_s']:.0f} "
            f"rad/s ({worst2['n_modes']} modes; mode 5 of the beam is at "
            f"{worst2['omega_rad_s'][4]:.0f} rad/s). "
            f"Stable K_p range: {_fmt(r4['kp_min'] if r4 else None)}-{_fmt(r4['kp_max'] if r4 else None)} "
            "with 4 modes, "
            f"{_fmt(rmax['kp_min'])}-{_fmt(rmax['kp_max'])} with {rmax['n_modes']} modes (paper K_p = "
            f"{study.controller_kp:g}). The band-pass filters roll off only as 1/w above their band, while the "
            "PEA residues n_i of the beam grow up to mode 6 (|n_5| > |n_4|), so F_4 feeds mode 5 with the wrong phase. "
            f"Sampled at {study.grid.truth.command_delay_samples}-sample delay the loop is "
            f"{'stable' if worst2['stage2_sampled_stable'] else 'unstable'} too "
            f"(max |z| = {worst2['stage2_sampled_max_abs_z']:.5f}); over the whole grid the sampled loop is unstable "
            f"in {sum(not c['stage2_sampled_stable'] for c in cases)} of {len(cases)} cases, the continuous one in "
            f"{sum(not c['stage2_stable'] for c in cases)}."
        )
        out.append(
            (
                "Stage 2 is robust to spillover (band-pass filters, Section III-B)",
                "holds" if s2_ok else "does not hold",
                evidence,
            )
        )
    s2_payload = [c for c in cases if c["n_modes"] == 4]
    worst_pay = min(s2_payload, key=lambda c: c["stage2_min_damping"])
    out.append(
        (
            "(not claimed) Stage 2 under payload changes, 4 modes",
            "stable" if all(c["stage2_stable"] for c in s2_payload) else "unstable somewhere",
            f"minimum damping falls from {nominal4['stage2_min_damping']:.3f} (nominal) to "
            f"{worst_pay['stage2_min_damping']:.4f} at mu = {worst_pay['tip_mass_ratio']}: the filters are tuned "
            "to the nominal frequencies.",
        )
    )
    sims = study.simultaneous
    rows = []
    for sim in sims:
        both, dist = sim["both_no_distortion"], sim["both_with_distortion"]
        parts = [
            f"mu = {sim['tip_mass_ratio']:.4g}, {sim['n_modes']} modes: sequential stage 1 "
            f"{'stable' if sim['stage1_alone']['stable'] else 'unstable'} / stage 2 "
            f"{'stable' if sim['stage2_alone']['stable'] else 'unstable'}; both at once "
            f"{'stable' if both['stable'] else 'unstable'} without and "
            f"{'stable' if dist['stable'] else 'unstable'} with the strain distortion "
            f"(max Re {both['max_real_per_s']:.2f} / {dist['max_real_per_s']:.2f} 1/s)"
        ]
        if dist.get("peak_V_p") is not None:
            parts.append(f"peak PEA demand during the move {dist['peak_V_p']:.0f} V (amplifier limit {v_p_max:g} V)")
        if "slow_poles_with_distortion" in sim:
            a = sim["slow_poles_no_distortion"][1:3]
            b = sim["slow_poles_with_distortion"][1:3]
            parts.append(
                "the distortion moves the slow poles "
                + ", ".join(f"{re:.2f}{im:+.2f}j" for re, im in a)
                + " to "
                + ", ".join(f"{re:.2f}{im:+.2f}j" for re, im in b)
            )
        rows.append("; ".join(parts) + ".")
    sequential_ok = [s for s in sims if s["stage1_alone"]["stable"] and s["stage2_alone"]["stable"]]
    breaks = [s for s in sequential_ok if not s["both_with_distortion"]["stable"]]
    saturates = [s for s in sims if (s["both_with_distortion"].get("peak_V_p") or 0.0) > v_p_max]
    by_distortion = [s for s in sims if s["both_no_distortion"]["stable"] and not s["both_with_distortion"]["stable"]]
    verdict = "holds" if breaks or saturates else "does not hold"
    verdict += (
        " (the strain distortion itself destabilises)"
        if by_distortion
        else " (but not through the strain distortion alone: it moves the poles, destabilises no checked case)"
    )
    out.append(
        (
            "The two stages must not run at once: the PEA moment distorts the strain reading (Section III)",
            verdict,
            "<br>".join(rows),
        )
    )
    return out


def markdown_report(study: RobustnessStudy, runtime_s: float | None = None) -> str:
    """The study's findings as markdown (figures referenced by their default file names)."""
    g = study.grid
    lines = [
        "# Robustness of the paper's two-stage controller",
        "",
        f"Controllers of eqs. (22)-(27) held fixed (K_p = {study.controller_kp:g}); truth rig "
        f"(`flexlink.model.truth`) with payload ratio m/(rho L) in {list(g.tip_mass_ratios)} "
        f"(nominal {study.nominal_tip_mass_ratio:.4f}) and {list(g.n_modes)} modes; one {g.reference_rad} rad "
        f"move of {g.duration_s:g} s per case. Linear loops: continuous time, no friction, no delay "
        "(stage 2 also sampled, with the delay). "
        "Simulations: the full truth rig (sensors, friction, saturation, "
        f"{g.truth.command_delay_samples}-sample delay).",
        "",
    ]
    if runtime_s is not None:
        lines += [f"Run time: {runtime_s:.1f} s.", ""]
    switching = paper_controller_parameters().switching
    lines += ["## Claims", "", "| claim | verdict | evidence |", "| --- | --- | --- |"]
    lines += [f"| {c} | **{v}** | {e} |" for c, v, e in verdicts(study)]
    lines += [
        "",
        "Reading the settling figures: where stage 2 is unstable the PEA pumps the fifth mode until the stage-2 "
        f"timeout ({switching.stage2_timeout_s:g} s) ends it; the tip then settles only after that mode's natural "
        "decay, hence the long settling times. The guarded switch (eq. 20 plus a "
        f"{1e3 * switching.position_tol_rad:g} mrad motor-error guard) brakes the motor once it is within that "
        "guard: the final-error column shows what is left.",
        "",
        "![poles and damping vs payload](robustness_poles.png)",
        "",
        "![settling vs payload](robustness_settling.png)",
        "",
        "## Cases",
        "",
        "| mu | modes | stage 1 stable | stage 1 min damping | stage 2 stable | stage 2 min damping "
        "| stage 2 sampled max abs(z) | switch [s] "
        "| settling 1 mrad [s] | settling 5 mrad [s] | final error [mrad] | residual v_tip [m/s] "
        "| peak V_m | peak V_p |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c in study.cases:
        lines.append(
            f"| {c['tip_mass_ratio']:.4g} | {c['n_modes']} | {c['stage1_stable']} | {c['stage1_min_damping']:.4f} | "
            f"{c['stage2_stable']} | {c['stage2_min_damping']:.4f} | {c['stage2_sampled_max_abs_z']:.5f} | "
            f"{_fmt(c['switch_time_s'], 4)} | "
            f"{_fmt(c['settling_time_s'], 4)} | {_fmt(c['settling_time_5mrad_s'], 4)} | "
            f"{c['final_error_rad'] * 1e3:.3f} | {c['residual_v_tip_m_s']:.2e} | "
            f"{c['peak_V_m']:.2f} | {c['peak_V_p']:.2f} |"
        )
    return "\n".join(lines) + "\n"
