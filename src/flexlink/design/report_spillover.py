"""The spillover section of ``design.md``: margins on the modelled and the unmodelled modes."""

from __future__ import annotations

import math


def _num(x: float | None, digits: int = 4) -> str:
    return "unbounded" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def _range(r: list[float | None]) -> str:
    return f"[{_num(r[0])}, {_num(r[1])}]"


def spillover_lines(sp: dict[str, object]) -> list[str]:
    """Markdown lines for ``design.json``'s ``spillover`` entry."""
    lines = ["## Unmodelled modes (spillover)", ""]
    if sp.get("status") != "robust":
        return [*lines, f"Stage 2 was designed on the identified modes only ({sp.get('status')}).", ""]
    ex = sp["extrapolation"]
    w = ", ".join(f"{v:.4g}" for v in ex["omega_rad_s"])
    lines += [
        f"Model of what lies beyond the identified modes: {ex['method']}, tip-mass ratio "
        f"{ex['tip_mass_ratio']:.4g}, {ex['n_modes']} modes at {w} rad/s; damping of the unmodelled modes "
        f"{ex['damping_assumption']} ({ex['damping'][-1]:.3g}).",
        "",
        f"Shaping beyond the last filter: {sp['shaping_filters']} narrow band-pass filter(s) "
        f"(B = {sp['shaping_bandwidth_ratio']:g} w) on the extrapolated modes, signed by their extrapolated piezo "
        f"gains. Margin required of K_p: {sp['margin']}.",
        "",
        "| on the extrapolated link | K_p | stable | min damping, modelled modes | min damping, unmodelled modes | "
        "stable K_p (sampled + 1 sample delay) | stable K_p (continuous) |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, key in (
        ("this design", "design"),
        ("same K_p without the shaping filters", "without_shaping"),
        ("paper (eq. 27, K_p = 153)", "paper_kp_153"),
    ):
        c = sp[key]
        lines.append(
            f"| {label} | {c['kp']:.4g} | {'yes' if c['stable'] else 'NO'} | {c['modelled_min_damping']:.4f} | "
            f"{c['unmodelled_min_damping']:.4f} | {_range(c['stable_kp_range_sampled_delayed'])} | "
            f"{_range(c['stable_kp_range_continuous'])} |"
        )
    d = sp["design"]
    lines += [
        "",
        "Damping of each mode of the extrapolated link under this design (sampled loop): "
        + ", ".join(f"{i + 1}: {z:.4f}" for i, z in enumerate(d["mode_damping"]))
        + ".",
        "",
    ]
    return lines


def verification_lines(v: dict[str, object]) -> list[str]:
    """Markdown lines for ``design.json``'s ``verification`` entry."""
    lines = ["## Check on the extended link", ""]
    if v.get("stable") is None:
        return [*lines, f"Not checked ({v.get('status')}).", ""]

    def yn(flag: bool) -> str:
        return "stable" if flag else "UNSTABLE"

    lines += [
        f"The designed controller on the {v['n_modes']}-mode beam-theory extension of the model: stage 1 "
        f"{yn(v['stage1_stable'])}; stage 2 {yn(v['stage2_stable_continuous'])} (continuous), "
        f"{yn(v['stage2_stable_sampled'])} (sampled), {yn(v['stage2_stable_sampled_delayed'])} (sampled, one "
        "sample of delay).",
        "",
        "| mode | w [rad/s] | open loop | stage 1 | stage 2 |",
        "|---|---|---|---|---|",
    ]
    for m in v["modes"]:
        lines.append(
            f"| {m['mode']} | {m['omega_rad_s']:.4g} | {m['open_loop']:.4f} | {m['stage1']:.4f} | {m['stage2']:.4f} |"
        )
    return [*lines, ""]
