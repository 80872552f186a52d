"""The studio's move table and stability badges as HTML (what the page's two text panels show)."""

from __future__ import annotations

import math

from flexlink.studio.live import LiveResult


def fmt(value: float, unit: str = "", digits: int = 3, never: str = "—") -> str:
    if value is None or not math.isfinite(value):
        return never
    return f"{value:.{digits}f}{(' ' + unit) if unit else ''}"


def moves_html(r: LiveResult) -> str:
    rows = []
    for i, m in enumerate(r.moves):
        settled = fmt(m.settling_time_s, never="never settled")
        rows.append(
            f"<tr><td>{i + 1}</td><td>{m.start_s:g}</td><td>{m.target_rad:g}</td>"
            f"<td>{fmt(m.switch_time_s, never='no switch')}</td><td class='settled'>{settled}</td>"
            f"<td>{1e3 * m.final_error_rad:.2f}</td><td>{m.peak_V_m:.2f}</td><td>{m.peak_V_p:.2f}</td></tr>"
        )
    head = (
        "<tr><th>move</th><th>at [s]</th><th>theta_t* [rad]</th><th>switch [s]</th><th>settled [s]</th>"
        "<th>error [mrad]</th><th>|V_m| [V]</th><th>|V_p| [V]</th></tr>"
    )
    style = "font-size:9pt;border-collapse:collapse"
    return f"<table id='moves' style='{style}' border='1' cellpadding='2'>{head}{''.join(rows)}</table>"


def _badge(ok: bool | None, label: str) -> str:
    if ok is None:
        return f"<span style='color:gray'>{label}: n/a</span>"
    color, word = ("#006400", "stable") if ok else ("#b00020", "UNSTABLE")
    return f"<span style='color:{color};font-weight:bold'>{label}: {word}</span>"


def badges_html(r: LiveResult, band) -> str:
    b = r.badges
    parts = [
        _badge(b.model_stage1, "model stage 1"),
        _badge(b.model_stage2, "model stage 2"),
        f"min damping: stage 1 {r.min_damping_stage1:.4f}, stage 2 {r.min_damping_stage2:.4f}; "
        f"stage-2 stable for K_p &lt; {r.locus.stable_kp_max:.4g}",
    ]
    if band is not None and band.truth is not None:
        t = band.truth
        parts += [
            _badge(t.truth_stage1, f"truth rig ({t.truth_modes} modes) stage 1"),
            _badge(t.truth_stage2, f"truth rig ({t.truth_modes} modes) stage 2")
            + f" (min damping {t.truth_stage2_min_damping:.4f})",
        ]
    elif band is not None:
        parts.append("<span style='color:gray'>truth rig: needs a physical model</span>")
    if band is not None:
        worst = max((s for s in band.settling_s if math.isfinite(s)), default=math.nan)
        never = sum(not math.isfinite(s) for s in band.settling_s)
        scales = ", ".join(f"{s:g}" for s in band.scales)
        parts.append(
            f"payload band x({scales}): slowest settling {fmt(worst, 's')}"
            + (f", {never} never settled" if never else "")
        )
    return "<div style='font-size:9pt' id='badges'>" + "<br>".join(parts) + "</div>"
