"""What a design writes: ``design.json``, ``design.md`` and the figures.

``report_dict`` is plain data (JSON-safe: ``inf``/``nan`` become ``null``);
``markdown`` turns it into the report; ``write_figures`` draws root loci, pole maps,
step responses and the loops' frequency responses (matplotlib, non-interactive
backend chosen by the caller).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np

from flexlink.control.bandpass import discrete_band
from flexlink.control.blocks import SecondOrderSection
from flexlink.control.parameters import ServoParameters
from flexlink.control.stages import Stage1, Stage2
from flexlink.design.design import DesignReport
from flexlink.design.outer import PAPER_OUTER
from flexlink.design.report_spillover import spillover_lines, verification_lines
from flexlink.design.sampled import fast_pole_damping
from flexlink.design.servo import fit_servo_poles
from flexlink.design.tracking import as_pairs

PAPER_SERVO_COEFFS = {"a2": 2.06, "a1": 2801.7, "a0": 950000.0, "g": 1371.8, "b1": 12218.0, "b0": 210000.0}
CRITERION = (
    "min |Re p| over the four stage-1 poles that start (Kc = 0) at the servo's dominant pair -b, -b and at "
    "mode 1's pair, followed by continuity along Kc: 0 -> Kc; every pole stable"
)


def _clean(value: object) -> object:
    """JSON-safe copy: numpy scalars to floats, ``inf``/``nan`` to ``None``."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_clean(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


def paper_servo_errors(report: DesignReport) -> dict[str, float] | None:
    """Relative error of each servo coefficient against eqs. (22)-(23) (paper's motor only)."""
    ident = report.ident
    if not (math.isclose(ident.motor_gain, 39.26) and math.isclose(ident.motor_pole, 4.24)):
        return None
    s = report.parameters.servo
    return {k: getattr(s, k) / v - 1.0 for k, v in PAPER_SERVO_COEFFS.items()}


def _discrete_blocks(p) -> dict[str, object]:
    """The second-order sections the controller runs (``b0, b1, b2, a1, a2``), as in ``controller.toml``."""
    s1 = Stage1.from_continuous(p.servo, p.outer, p.decoupling_V_per_N_m, p.sample_time_s, p.method)
    s2 = Stage2.from_continuous(p.piezo, p.sample_time_s, p.method)

    def sos(b: SecondOrderSection) -> dict[str, float]:
        return {k: getattr(b, k) for k in ("b0", "b1", "b2", "a1", "a2")}

    return {
        "outer": sos(s1.outer),
        "c1": sos(s1.c1),
        "c2": sos(s1.c2),
        "filters": [sos(f) | {"band": asdict(discrete_band(f, p.sample_time_s))} for f in s2.filters],
    }


def _move(report: DesignReport) -> dict[str, object] | None:
    """The outer-loop move constraint: this design's and the paper's pair's linear move, and the bounds."""
    if report.move is None:
        return None
    m, c = report.move
    return {
        "tip_overshoot_rad": m.tip_overshoot_rad,
        "peak_V_m": m.peak_V_m,
        "paper_tip_overshoot_rad": c.paper.tip_overshoot_rad,
        "paper_peak_V_m": c.paper.peak_V_m,
        "max_tip_overshoot_rad": c.max_overshoot,
        "max_peak_V_m": c.max_V_m,
    }


def _identified_model(report: DesignReport) -> dict[str, object]:
    """The model the design was computed on (eqs. 21, 24, 26)."""
    ident = report.ident
    return {
        "motor_gain": ident.motor_gain,
        "motor_pole": ident.motor_pole,
        "modes": [
            {
                "coupling_gain": m.coupling_gain,
                "coupling_den": list(m.coupling_den),
                "piezo_gain": m.piezo_gain,
                "piezo_den": list(m.piezo_den),
            }
            for m in ident.modes
        ],
    }


def report_dict(report: DesignReport) -> dict[str, object]:
    """Everything ``design.json`` holds (headline keys first)."""
    p = report.parameters
    sv, od, pz = report.servo, report.outer, report.piezo
    out: dict[str, object] = {
        "model": report.name,
        "sample_time_s": p.sample_time_s,
        "method": p.method,
        "servo": {k: getattr(p.servo, k) for k in ("a2", "a1", "a0", "g", "b1", "b0")},
        "outer": {"Kc": p.outer.Kc, "lambda": p.outer.lam},
        "piezo": {
            "filters": [{"num": list(n), "den": list(d)} for n, d in p.piezo.filters],
            "kp": p.piezo.kp,
            "stable_kp_range": list(pz.stable_kp_range),
            "stable_kp_range_continuous": list(pz.continuous_stable_kp_range),
        },
        "discrete_blocks": _discrete_blocks(p),
        "identified_model": _identified_model(report),
        "stage1_closed_loop_poles": as_pairs(report.stage1_poles),
        "stage2_closed_loop_poles": as_pairs(report.stage2_poles),
        "decoupling_V_per_N_m": p.decoupling_V_per_N_m,
        "servo_design": {
            "fast_pole_rad_s": sv.fast_pole_rad_s,
            "dominant_pole_rad_s": sv.dominant_pole_rad_s,
            "dominant_pole_from": sv.b_from,
            "fast_pole_times_Ts": sv.fast_pole_rad_s * p.sample_time_s,
            "settling_time_s": sv.settling_time_s,
            "initial_voltage_V": sv.initial_voltage_per_rad * report.spec.step_rad,
            "step_rad": report.spec.step_rad,
        },
        "outer_design": {
            "criterion": CRITERION,
            "criterion_per_s": od.criterion_per_s,
            "fixed": od.fixed,
            "first_mode_poles": as_pairs(report.first_mode_poles),
            "paper": {"Kc": PAPER_OUTER.Kc, "lambda": PAPER_OUTER.lam, "criterion_per_s": od.paper_criterion_per_s},
            "move_constraint": _move(report),
        },
        "piezo_design": {
            "objective": pz.kp_objective,
            "objective_value": pz.objective_value,
            "min_damping": pz.min_damping,
            "fixed": pz.fixed,
            "filter_signs_from": "sign of each mode's piezo_gain n_i (negative feedback per mode)",
            "paper": {
                "kp": pz.paper_kp,
                "min_damping": pz.paper_min_damping,
                "objective_value": pz.paper_objective_value,
            },
        },
        "mode_damping": [asdict(m) for m in report.mode_damping],
        "verification": (
            report.verification.as_dict()
            if report.verification is not None
            else {"stable": None, "status": report.verification_note}
        ),
        "spillover": (
            {"status": report.spillover_note} | report.spillover.as_dict()
            if report.spillover is not None
            else {"status": report.spillover_note}
        ),
        "margins": {m.name: m.as_dict() for m in report.margins},
        "sampled_loops": {
            loop.name: {"spectral_radius": loop.spectral_radius, "min_damping": loop.min_damping()}
            for loop in report.sampled
        },
    }
    out["sampled_loops"]["stage 1"]["fast_pole_damping"] = fast_pole_damping(report.sampled[0], sv.fast_pole_rad_s)
    errors = paper_servo_errors(report)
    if errors is not None:
        a, b, worst = fit_servo_poles(ServoParameters(**PAPER_SERVO_COEFFS), 39.26, 4.24)
        out["servo_design"]["paper"] = {
            "relative_error": errors,
            "fitted_fast_pole_rad_s": a,
            "fitted_dominant_pole_rad_s": b,
            "fit_worst_relative_error": worst,
        }
    sw = report.switching
    switching = asdict(p.switching)
    if sw is not None:
        run = sw.check_run
        switching |= {
            "ready_time_s": sw.ready_time_s,
            "predicted_switch_s": sw.predicted_switch_s,
            "longest_false_spell_s": sw.longest_false_spell_s,
            "paper_eq20_fires_s": sw.paper_eq20_fires_s,
            "candidates": [asdict(c) for c in sw.candidates],
            "reasoning": list(sw.reasoning),
            "check_run": sw.check_metrics.as_dict()
            | {"tip_overshoot_rad": float(np.max(np.sign(report.spec.step_rad) * (run.theta_t - run.reference)))},
        }
    out["switching"] = switching
    return _clean(out)


def write_json(report: DesignReport, path: Path) -> dict[str, object]:
    data = report_dict(report)
    path.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    return data


def _fmt_pole(z: list[float]) -> str:
    return f"{z[0]:.4g}" if z[1] == 0 else f"{z[0]:.4g} ± {z[1]:.4g}j"


def _num(x: object, digits: int = 4) -> str:
    return "unbounded" if x is None else f"{x:.{digits}g}"


def markdown(data: dict, figures: list[str]) -> str:
    """``design.md`` from ``report_dict`` output."""
    sd, od, pd_ = data["servo_design"], data["outer_design"], data["piezo_design"]
    pz, sw = data["piezo"], data["switching"]
    lines = [
        f"# Two-stage controller design: {data['model']}",
        "",
        f"Sample time {data['sample_time_s']:g} s, discretisation `{data['method']}`. "
        "Written by `flexlink design`; `controller.toml` holds every coefficient.",
        "",
        "## Servo C1, C2 (eq. 15)",
        "",
        f"Closed-loop characteristic polynomial (s + a)^2 (s + b)^2 with a = {sd['fast_pole_rad_s']:.5g} rad/s "
        f"(a Ts = {sd['fast_pole_times_Ts']:.3g}) and b = {sd['dominant_pole_rad_s']:.5g} rad/s "
        f"({sd['dominant_pole_from']}); C1's zeros cancel the fast pair, so theta_m/theta_m* = b^2/(s+b)^2, "
        f"2 % settling {sd['settling_time_s']:.3g} s, first voltage of a {sd['step_rad']:g} rad step "
        f"{sd['initial_voltage_V']:.3g} V.",
        "",
        "| a2 | a1 | a0 | g | b1 | b0 |",
        "|---|---|---|---|---|---|",
        "| " + " | ".join(f"{data['servo'][k]:.6g}" for k in ("a2", "a1", "a0", "g", "b1", "b0")) + " |",
    ]
    if "paper" in sd:
        err = sd["paper"]["relative_error"]
        lines += [
            "| " + " | ".join(f"{100 * err[k]:+.2f} %" for k in ("a2", "a1", "a0", "g", "b1", "b0")) + " |",
            "",
            f"Second row: error against eqs. (22)-(23). Fitting the design law to eqs. (22)-(23) gives "
            f"a = {sd['paper']['fitted_fast_pole_rad_s']:.2f}, b = {sd['paper']['fitted_dominant_pole_rad_s']:.4f} "
            f"(worst coefficient {100 * sd['paper']['fit_worst_relative_error']:.2f} %).",
        ]
    lines += [
        "",
        "## Outer loop C = Kc (s + lambda)/s (eq. 17)",
        "",
        f"Criterion: {od['criterion']}.",
        "",
        "| | Kc | lambda | criterion [1/s] |",
        "|---|---|---|---|",
        f"| {'fixed' if od['fixed'] else 'optimum'} | {data['outer']['Kc']:.4g} | {data['outer']['lambda']:.4g} | "
        f"{od['criterion_per_s']:.4g} |",
        f"| paper (eq. 25) | {od['paper']['Kc']:g} | {od['paper']['lambda']:g} | "
        f"{_num(od['paper']['criterion_per_s'])} |",
        "",
        "First-mode poles: " + ", ".join(_fmt_pole(z) for z in od["first_mode_poles"]) + ".",
        "",
        "## Stage 2: filters (eqs. 18-19) and K_p",
        "",
        "| mode | F_i(s) |",
        "|---|---|",
    ]
    n_modes = len(data["mode_damping"])
    for i, f in enumerate(pz["filters"]):
        n, d = f["num"], f["den"]
        label = str(i + 1) if i < n_modes else f"shaping ({math.sqrt(d[2]):.4g} rad/s)"
        lines.append(f"| {label} | {n[0]:.5g} s / (s^2 + {d[1]:.5g} s + {d[2]:.6g}) |")
    lines += [
        "",
        f"Signs: {pd_['filter_signs_from']}. "
        + (
            f"K_p was fixed by the user; the table gives its {pd_['objective']} objective on the root locus."
            if pd_["fixed"]
            else f"K_p maximises the {pd_['objective']} objective on the root locus."
        ),
        "",
        "| | K_p | min damping | objective |",
        "|---|---|---|---|",
        f"| {'fixed' if pd_['fixed'] else 'optimum'} | {pz['kp']:.4g} | {pd_['min_damping']:.4g} | "
        f"{pd_['objective_value']:.4g} |",
        f"| paper (eq. 27) | {pd_['paper']['kp']:g} | {_num(pd_['paper']['min_damping'])} | "
        f"{_num(pd_['paper']['objective_value'])} |",
        "",
        f"Stable for K_p in [{_num(pz['stable_kp_range'][0])}, {_num(pz['stable_kp_range'][1])}].",
        "",
        "## Damping of each mode",
        "",
        "| mode | w [rad/s] | open loop (braked) | stage 1 | stage 2 |",
        "|---|---|---|---|---|",
    ]
    for m in data["mode_damping"]:
        lines.append(
            f"| {m['mode']} | {m['omega_rad_s']:.4g} | {m['open_loop']:.4f} | {m['stage1']:.4f} | {m['stage2']:.4f} |"
        )
    lines += [
        "",
        "Stage 1's value for mode 1 is the least damped of the four first-mode poles.",
        "",
        *spillover_lines(data["spillover"]),
        *verification_lines(data["verification"]),
        "## Margins",
        "",
        "| loop | stable gain multipliers | gain margin [dB] | phase margin [deg] at [rad/s] | min abs(1 + L) "
        "| peak abs(S) | peak abs(T) | disk margin (gain dB, phase deg) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, m in data["margins"].items():
        lo, hi = m["gain_range"]
        lines.append(
            f"| {name} | [{_num(lo)}, {_num(hi)}] | {_num(m['gain_margin_db'], 3)} | "
            f"{_num(m['phase_margin_deg'], 3)} at {_num(m['crossover_rad_s'], 4)} | {m['stability_margin']:.3f} | "
            f"{_num(m['sensitivity_peak'], 3)} | {_num(m['complementary_sensitivity_peak'], 3)} | "
            f"{_num(m['disk_margin'], 3)} (+/-{_num(m['disk_gain_margin_db'], 3)}, "
            f"+/-{_num(m['disk_phase_margin_deg'], 3)}) |"
        )
    s1, s2 = data["sampled_loops"]["stage 1"], data["sampled_loops"]["stage 2"]
    lines += [
        "",
        f"Sampled loops (ZOH rig, the controller's discrete blocks): stage 1 spectral radius "
        f"{s1['spectral_radius']:.6f} (fast pair damping {_num(s1['fast_pole_damping'], 3)}), stage 2 "
        f"{s2['spectral_radius']:.6f} (min damping {s2['min_damping']:.3g}).",
        "",
        "## Switching",
        "",
        f"N = {sw['N']}, mu = {sw['mu']:.4g} V, rule `{sw['rule']}`, position_tol_rad = {sw['position_tol_rad']:g}, "
        f"hold_s = {sw['hold_s']:g}, stage2_timeout_s = {sw['stage2_timeout_s']:g}.",
        "",
    ]
    lines += [f"- {r}" for r in sw.get("reasoning", [])]
    if "check_run" in sw:
        cr = sw["check_run"]
        lines += [
            "",
            f"Check run: switch {_num(cr['switch_time_s'])} s, settling {_num(cr['settling_time_s'])} s, "
            f"final error {_num(cr['final_error_rad'], 3)} rad, tip overshoot {cr['tip_overshoot_rad']:.3g} rad, "
            f"peak V_m {cr['peak_V_m']:.3g} V, "
            f"peak V_p {cr['peak_V_p']:.3g} V.",
        ]
    if figures:
        lines += ["", "## Figures", ""]
        lines += [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def write_report(report: DesignReport, out_dir: Path, plt=None) -> dict[str, object]:
    """``design.json``, ``design.md`` and (if ``plt`` is given) the figures."""
    from flexlink.design.figures import remove_figures, write_figures

    out_dir.mkdir(parents=True, exist_ok=True)
    remove_figures(out_dir)  # a run without figures must not leave an earlier run's behind
    data = write_json(report, out_dir / "design.json")
    figures = write_figures(report, out_dir, plt) if plt is not None else []
    (out_dir / "design.md").write_text(markdown(data, figures))
    return data


__all__ = ["markdown", "report_dict", "write_json", "write_report"]
