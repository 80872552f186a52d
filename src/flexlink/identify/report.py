"""The identification report: Bode fits over the empirical FRFs, held-out predictions, parameters.

``write_report(estimate, details, out_dir, plt)`` writes ``identification.json`` (every
parameter with its standard deviation and 95 % interval, figures of merit), ``report.md``
(the parameter table) and, with ``plt`` (matplotlib.pyplot), the figures
``bode_motor.png``, ``bode_coupling.png``, ``bode_piezo.png`` and ``prediction.png``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from flexlink.identify.api import IdentificationDetails
from flexlink.identify.frf import Frf
from flexlink.identify.result import Z95, IdentifiedLinkEstimate


def parameter_rows(est: IdentifiedLinkEstimate) -> list[tuple[str, float, float]]:
    """``(name, value, std)`` of every identified parameter."""
    u = est.uncertainty
    rows = [
        ("motor.gain [rad/s^2/V]", est.motor_gain, u.motor_gain),
        ("motor.pole [rad/s]", est.motor_pole, u.motor_pole),
    ]
    for i, (m, mu) in enumerate(zip(est.modes, u.modes, strict=True), start=1):
        w24 = float(np.sqrt(m.coupling_den[2]))
        rows += [
            (f"mode {i} coupling_gain k [N m/rad]", m.coupling_gain, mu.coupling_gain),
            (f"mode {i} eq.24 omega [rad/s]", w24, mu.coupling_omega_rad_s),
            (f"mode {i} eq.24 zeta", m.coupling_den[1] / (2 * w24), mu.coupling_zeta),
            (f"mode {i} piezo_gain n [m/s^2/V]", m.piezo_gain, mu.piezo_gain),
            (f"mode {i} eq.26 omega [rad/s]", m.omega_rad_s, mu.piezo_omega_rad_s),
            (f"mode {i} eq.26 zeta", m.damping_ratio, mu.piezo_zeta),
        ]
    return rows


def report_dict(est: IdentifiedLinkEstimate, details: IdentificationDetails) -> dict[str, object]:
    u = est.uncertainty
    return {
        "parameters": [
            {"name": n, "value": v, "std": s, "ci95": [v - Z95 * s, v + Z95 * s]} for n, v, s in parameter_rows(est)
        ],
        "fit_percent_held_out": u.fit_percent,
        "held_out_fraction": u.held_out_fraction,
        "command_delay_samples": {"motor": u.delay_samples, "piezo": details.piezo_delay_samples},
        "friction_N_m": u.friction_N_m,
        "motor_fit_terms": {
            k: {"value": v, "std": details.motor_fit.std(k)} for k, v in details.motor_fit.coefficients.items()
        },
        "strain_offset_N_m": u.strain_offset_N_m,
        "band_hz": list(details.band_hz),
        "logs": {"motor": details.motor.path, "piezo": details.piezo.path},
        "notes": list(u.notes),
    }


def markdown(data: dict, figures: list[str]) -> str:
    lines = [
        "# Identification report",
        "",
        f"Motor log `{data['logs']['motor']}`, piezo log `{data['logs']['piezo']}`; "
        f"excited band {data['band_hz'][0]:g}-{data['band_hz'][1]:g} Hz.",
        f"Command delay seen by the fits: motor {data['command_delay_samples']['motor']}, "
        f"piezo {data['command_delay_samples']['piezo']} sample(s); Coulomb friction "
        f"{data['friction_N_m']:.4g} N m (with the assumed J0); strain offset {data['strain_offset_N_m']:.4g} N m.",
        "",
        f"Fit on held-out data (last {100 * data['held_out_fraction']:.0f} % of each log, "
        "`100 (1 - |y - y_hat| / |y - mean y|)`): "
        + ", ".join(f"{k} {v:.2f} %" for k, v in data["fit_percent_held_out"].items()),
        "",
        "Motor fit terms (eq. 21 plus friction, bias and the coupling torque the decoupling leaves; "
        "the two coupling terms are near zero when `n K_m` is right and the rig has no delay): "
        + ", ".join(f"{k} {v['value']:.4g} +/- {v['std']:.2g}" for k, v in data["motor_fit_terms"].items()),
        "",
        "| parameter | value | std | 95 % interval |",
        "|---|---|---|---|",
    ]
    for p in data["parameters"]:
        lo, hi = p["ci95"]
        lines.append(f"| {p['name']} | {p['value']:.6g} | {p['std']:.2g} | [{lo:.6g}, {hi:.6g}] |")
    if data["notes"]:
        lines += ["", "Warnings:", *[f"- {n}" for n in data["notes"]]]
    lines += ["", *[f"![{f}]({f})" for f in figures], ""]
    return "\n".join(lines)


def _bode(plt, frf: Frf, model, title: str, y_label: str, path: Path, delay_s: float = 0.0) -> None:
    w = frf.omega_rad_s
    fitted = model(1j * w) * np.exp(-1j * w * delay_s)
    fig, (ax_m, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    ax_m.loglog(frf.freq_hz, np.abs(frf.response), ".", ms=2, color="0.55", label="empirical FRF (Welch H1)")
    ax_m.loglog(frf.freq_hz, np.abs(fitted), "-", lw=1.2, color="C0", label="fitted model")
    ax_m.set_ylabel(f"|{y_label}|")
    ax_m.legend(loc="best", fontsize=8)
    ax_m.set_title(title)
    ax_p.semilogx(frf.freq_hz, np.degrees(np.angle(frf.response)), ".", ms=2, color="0.55")
    ax_p.semilogx(frf.freq_hz, np.degrees(np.angle(fitted)), "-", lw=1.2, color="C0")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    ax_p.set_yticks([-180, -90, 0, 90, 180])
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _prediction(plt, est: IdentifiedLinkEstimate, d: IdentificationDetails, path: Path) -> None:
    ts = d.motor.sample_time_s
    theta = d.motor.theta_m - d.motor.theta_m[0]
    k0, kp0 = d.fit_rows
    th_hat = d.motor_fit.prediction - d.motor_fit.prediction[k0] + theta[k0]
    series = [
        (d.motor.t, theta, th_hat, k0, "theta_m [rad]"),
        (d.motor.t, d.motor.gamma_coup, d.coupling_fit.prediction, k0, "Gamma_coup [N m]"),
        (d.piezo.t, d.piezo.v_tip, d.piezo_fit.prediction, kp0, "v_tip [m/s]"),
    ]
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), gridspec_kw={"width_ratios": [2, 1]})
    for (t, y, y_hat, k, label), (ax, ax_r) in zip(series, axes, strict=True):
        seg = slice(k, min(y.size, k + round(2.0 / ts)))
        ax.plot(t[seg], y[seg], color="0.4", lw=1.0, label="measured")
        ax.plot(t[seg], y_hat[seg], "--", color="C1", lw=1.0, label="predicted")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        held = slice(k, y.size)
        ax_r.plot(t[held], y[held] - y_hat[held], color="C3", lw=0.5)
        ax_r.set_ylabel(f"residual {label.split()[0]}")
        ax_r.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[0, 0].set_title("held-out data, first 2 s: prediction from the logged inputs")
    axes[0, 1].set_title("residual over the held-out part")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(est: IdentifiedLinkEstimate, details: IdentificationDetails, out_dir: Path, plt=None) -> Path:
    """Write the report files (module docstring) to ``out_dir``; returns the markdown's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = report_dict(est, details)
    (out / "identification.json").write_text(json.dumps(data, indent=2) + "\n")
    figures: list[str] = []
    if plt is not None:
        ts = details.motor.sample_time_s
        # the drives hold each command over a sample: half a sample of delay besides the rig's
        delay_m = (est.uncertainty.delay_samples + 0.5) * ts
        delay_p = (details.piezo_delay_samples + 0.5) * ts
        plots = [
            (details.motor_frf, est.motor_tf(), "motor, eq. (21): theta_m / V_m^c", "theta_m/V_m^c [rad/V]",
             "bode_motor.png", delay_m),
            (details.coupling_frf, est.coupling_tf(), "coupling, eq. (24): Gamma_coup / theta_m",
             "Gamma_coup/theta_m [N m/rad]", "bode_coupling.png", 0.0),
            (details.piezo_frf, est.piezo_tf(), "PEA, eq. (26): v_tip / V_p, motor braked", "v_tip/V_p [m/s/V]",
             "bode_piezo.png", delay_p),
        ]  # fmt: skip
        for frf, model, title, label, name, delay in plots:
            if delay:
                title += f"\n(model with the rig's delay and the drive's hold: {delay * 1e3:g} ms)"
            _bode(plt, frf, model, title, label, out / name, delay)
        _prediction(plt, est, details, out / "prediction.png")
        figures = ["bode_motor.png", "bode_coupling.png", "bode_piezo.png", "prediction.png"]
    path = out / "report.md"
    path.write_text(markdown(data, figures))
    return path
