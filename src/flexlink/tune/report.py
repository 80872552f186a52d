"""``tune.md`` / ``tune.json`` and the figures of ``flexlink tune``: the tuned controller against the reference."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from flexlink.sim.result import SimulationResult
from flexlink.tune.objective import ROBUST_RATIO, worst_ratio
from flexlink.tune.optimize import TuneResult

TARGET_RATIO = 0.5
"""The tuned nominal settling time must be at most this fraction of the reference's."""
ROBUST_TARGET = 1.5
TIME_TARGET_S = 120.0
"""``flexlink tune`` with its default budget should finish within this on 2 cores."""
TARGET_LABELS = {
    "nominal_settling_at_most_half_of_reference": "nominal settling at most half the reference's",
    "peak_V_m_within_limit": "peak |V_m| within the drive limit",
    "peak_V_p_within_limit": "peak |V_p| within the drive limit",
    "robust_set_within_1_5x_nominal": f"every case of the robust set within {ROBUST_TARGET:g}x nominal",
    "stage2_decays_on_every_case": "stage 2 decays on every case (spillover check)",
    "finished_within_2_minutes": f"finished within {TIME_TARGET_S:g} s",
}


def _num(x: float | None, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "not settled"
    return f"{x:.{digits}g}"


def _clean(x: object) -> object:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.ndarray):
        return [_clean(float(v)) for v in x.ravel()]
    return x


def report_dict(result: TuneResult, checks: dict[str, dict[str, float]], elapsed_s: float) -> dict[str, object]:
    """Plain numbers of the run (what ``tune.json`` holds)."""
    best = result.best_evaluation
    ref = result.reference_evaluation
    t_best = float(best.settling_time_s[0, 0])
    t_ref = float(ref.settling_time_s[0, 0])
    ratio = worst_ratio(best.settling_time_s[0])
    targets = {
        # a reference that does not settle within the run takes longer than the run
        "nominal_settling_at_most_half_of_reference": bool(
            math.isfinite(t_best)
            and t_best <= TARGET_RATIO * (t_ref if math.isfinite(t_ref) else result.settings.duration_s)
        ),
        "peak_V_m_within_limit": bool(np.max(best.peak_V_m) <= result.best_parameters.V_m_max + 1e-9),
        "peak_V_p_within_limit": bool(np.max(best.peak_V_p) <= result.best_parameters.V_p_max + 1e-9),
        "robust_set_within_1_5x_nominal": bool(ratio <= ROBUST_TARGET),
        "stage2_decays_on_every_case": bool(np.max(best.stage2_radius) <= best.radius_limit),
        "finished_within_2_minutes": bool(elapsed_s <= TIME_TARGET_S),
    }
    return {
        "settings": {k: getattr(result.settings, k) for k in result.settings.__dataclass_fields__},
        "cases": list(result.case_names),
        "n_simulations": result.n_simulations,
        "elapsed_s": elapsed_s,
        "tuned_values": result.best_values,
        "score": {"tuned": result.best_score, "reference": result.reference_score},
        "history_best_score": result.history,
        "tuned": {
            "settling_time_s": _clean(best.settling_time_s[0]),
            "peak_V_m": _clean(best.peak_V_m[0]),
            "peak_V_p": _clean(best.peak_V_p[0]),
            "stage2_spectral_radius": _clean(best.stage2_radius[0]),
            "worst_over_nominal": _clean(ratio),
        },
        "reference": {
            "settling_time_s": _clean(ref.settling_time_s[0]),
            "peak_V_m": _clean(ref.peak_V_m[0]),
            "peak_V_p": _clean(ref.peak_V_p[0]),
            "stage2_spectral_radius": _clean(ref.stage2_radius[0]),
            "worst_over_nominal": _clean(worst_ratio(ref.settling_time_s[0])),
        },
        "stage2_radius_limit": best.radius_limit,
        "truth_rig_with_sensor_noise": {k: {n: _clean(v) for n, v in d.items()} for k, d in checks.items()},
        "targets": targets,
    }


def markdown(data: dict, reference_name: str, figures: list[str]) -> str:
    """``tune.md``: the run, the tuned values, both controllers on every case, the targets."""
    s = data["settings"]
    lines = [
        "# flexlink tune",
        "",
        f"CMA-ES over {len(data['tuned_values'])} parameters of the two-stage scheme, population {s['popsize']}, "
        f"{s['generations']} generations, seed {s['seed']}: {data['n_simulations']} simulations of a "
        f"{s['step_rad']:g} rad move ({s['duration_s']:g} s each) in {data['elapsed_s']:.1f} s.",
        f"Score: tuned {data['score']['tuned']:.4g}, {reference_name} {data['score']['reference']:.4g} "
        "(nominal tip settling time unless a variant is slower than "
        f"{ROBUST_RATIO:g}x nominal or stage 2 fails the spillover check).",
        "",
        "Settled: |theta_t - theta_t*| <= 1 mrad and |v_tip| <= 3e-4 m/s from then on.",
        "",
        "| case | tuned settling [s] | " + reference_name + " settling [s] | tuned peak V_m / V_p [V] | "
        "tuned stage-2 radius |",
        "|---|---|---|---|---|",
    ]
    tuned, ref = data["tuned"], data["reference"]
    for k, name in enumerate(data["cases"]):
        lines.append(
            f"| {name} | {_num(tuned['settling_time_s'][k])} | {_num(ref['settling_time_s'][k])} | "
            f"{tuned['peak_V_m'][k]:.3g} / {tuned['peak_V_p'][k]:.3g} | {tuned['stage2_spectral_radius'][k]:.6f} |"
        )
    lines += [
        "",
        f"Stage-2 loops must have a spectral radius <= {data['stage2_radius_limit']:.6f} (every mode decays).",
        "",
        "## Truth rig with its sensor noise, quantisation and delay (flexlink.simulate)",
        "",
        "| controller | settling [s] | peak V_m [V] | peak V_p [V] |",
        "|---|---|---|---|",
    ]
    for name, d in data["truth_rig_with_sensor_noise"].items():
        lines.append(f"| {name} | {_num(d['settling_time_s'])} | {d['peak_V_m']:.3g} | {d['peak_V_p']:.3g} |")
    lines += ["", "## Tuned parameters", "", "| parameter | value |", "|---|---|"]
    lines += [f"| {k} | {v:.6g} |" for k, v in data["tuned_values"].items()]
    lines += ["", "## Targets", ""]
    for k, ok in data["targets"].items():
        lines.append(f"- {TARGET_LABELS[k]}: {'met' if ok else 'NOT met'}")
    lines += ["", *[f"![{f}]({f})" for f in figures], ""]
    return "\n".join(lines)


def plot_history(history: list[float], path: Path, plt) -> None:
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(np.arange(1, len(history) + 1), history, marker=".")
    ax.set_xlabel("generation")
    ax.set_ylabel("best score [s]")
    ax.set_title("CMA-ES: best score so far")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_steps(runs: dict[str, SimulationResult], path: Path, plt) -> None:
    """Tip angle error, tip speed and voltages of the tuned and the reference controller."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for name, r in runs.items():
        target = r.reference[-1]
        axes[0].plot(r.t, (r.theta_t - target) * 1e3, label=name, lw=1)
        axes[1].plot(r.t, r.v_tip * 1e3, label=name, lw=0.7)
        axes[2].plot(r.t, r.V_m, label=f"{name}: V_m", lw=1)
        axes[2].plot(r.t, r.V_p / 10.0, label=f"{name}: V_p / 10", lw=0.7, ls="--")
    axes[0].axhspan(-1, 1, color="tab:green", alpha=0.15, label="±1 mrad")
    axes[0].set_ylim(-20, 20)
    axes[0].set_ylabel("theta_t - theta_t* [mrad]")
    axes[1].axhspan(-0.3, 0.3, color="tab:green", alpha=0.15, label="±0.3 mm/s")
    axes[1].set_ylim(-5, 5)
    axes[1].set_ylabel("v_tip [mm/s]")
    axes[2].set_ylabel("voltage [V]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle("0.5 rad move on the nominal model (zoomed around the set-point)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_json(data: dict, path: Path) -> None:
    path.write_text(json.dumps(data, indent=2) + "\n")


__all__ = ["ROBUST_TARGET", "TARGET_RATIO", "markdown", "plot_history", "plot_steps", "report_dict", "write_json"]
