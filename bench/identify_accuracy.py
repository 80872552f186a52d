"""Accuracy of ``flexlink identify`` on truth-rig experiments (every sensor effect on).

For three links (the paper-calibrated rig, a stiffer link with a heavier payload, a
5-mode link) this runs the motor and piezo experiments in-process on the truth rig
(quantisation, strain noise and offset, vibrometer noise, stick-slip friction, one-sample
delay), identifies, and prints per parameter the relative error against the truth
rig's own modal data, the "Done when" tolerance, and whether the 95 % interval covers
the truth. Run: ``python bench/identify_accuracy.py [--duration S]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from flexlink.identify import identify_details
from flexlink.identify.experiment import ExperimentSpec, run_experiment
from flexlink.identify.rigs import truth_sim_rig
from flexlink.model.calibrate import paper_physical_parameters
from flexlink.model.sensors import SensorParameters
from flexlink.model.truth import TruthRig, truth_rig
from flexlink.runtime.timing import VirtualClock

SENSORS = SensorParameters(strain_offset_N_m=0.01, seed=3)


def links() -> dict[str, tuple[TruthRig, int]]:
    paper = paper_physical_parameters()
    stiff = paper.replace(EI_N_m2=2.0 * paper.EI_N_m2)
    return {
        "paper-calibrated (10 modes, model 4)": (TruthRig(sensors=SENSORS), 4),
        "stiffer x2, payload mu 0.1 (10 modes, model 4)": (
            TruthRig(physical=stiff, tip_mass_ratio=0.1, sensors=SENSORS),
            4,
        ),
        "5-mode link (model 5)": (TruthRig(n_modes=5, sensors=SENSORS), 5),
    }


def truth_values(config: TruthRig) -> dict[str, np.ndarray]:
    plant = truth_rig(config).plant
    link = plant.link
    return {
        "gain": np.array([plant.motor.drive_gain_rad_s2_per_V]),
        "pole": np.array([plant.motor.viscous_per_s]),
        "omega": np.asarray(link.omega_rad_s),
        "zeta": np.asarray(link.zeta),
        "k": -np.asarray(link.coupling_N_m) * np.asarray(link.gamma),
        "n": np.asarray(link.phi_tip_m) * np.asarray(link.pea_gain_per_V),
    }


TOL = {"gain": 0.02, "pole": 0.02, "omega": 0.01, "k": 0.05, "n": 0.05, "zeta": 0.25}


def evaluate(name: str, config: TruthRig, n_modes: int, duration_s: float, work: Path) -> list[tuple]:
    t0 = time.perf_counter()
    logs = {}
    for kind in ("motor", "piezo"):
        path = work / f"{kind}.arrow"
        spec = ExperimentSpec.defaults(kind, duration_s=duration_s)
        run_experiment(truth_sim_rig(config), spec, str(path), VirtualClock())
        logs[kind] = path
    t1 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est, _ = identify_details(logs["motor"], logs["piezo"], n_modes)
    t2 = time.perf_counter()
    truth = truth_values(config)
    u = est.uncertainty
    rows = [
        ("gain", est.motor_gain, u.motor_gain, truth["gain"][0]),
        ("pole", est.motor_pole, u.motor_pole, truth["pole"][0]),
    ]
    for i, (m, mu) in enumerate(zip(est.modes, u.modes, strict=True)):
        j = int(np.argmin(np.abs(truth["omega"] - m.omega_rad_s)))
        w24 = float(np.sqrt(m.coupling_den[2]))
        rows += [
            (f"omega24[{i + 1}]", w24, mu.coupling_omega_rad_s, truth["omega"][j]),
            (f"omega26[{i + 1}]", m.omega_rad_s, mu.piezo_omega_rad_s, truth["omega"][j]),
            (f"zeta24[{i + 1}]", m.coupling_den[1] / (2 * w24), mu.coupling_zeta, truth["zeta"][j]),
            (f"zeta26[{i + 1}]", m.damping_ratio, mu.piezo_zeta, truth["zeta"][j]),
            (f"k[{i + 1}]", m.coupling_gain, mu.coupling_gain, truth["k"][j]),
            (f"n[{i + 1}]", m.piezo_gain, mu.piezo_gain, truth["n"][j]),
        ]
    print(f"\n== {name}: experiments {t1 - t0:.1f} s, identify {t2 - t1:.1f} s, held-out fit "
          + ", ".join(f"{k} {v:.1f} %" for k, v in u.fit_percent.items()))  # fmt: skip
    out = []
    for label, value, std, true in rows:
        key = label.split("[")[0].rstrip("0123456789").replace("omega", "omega").rstrip("2").rstrip("6")
        key = {"omega": "omega", "zeta": "zeta"}.get(key.rstrip("24"), key)
        tol = TOL["omega" if label.startswith("omega") else "zeta" if label.startswith("zeta") else key]
        err = value / true - 1.0
        covered = abs(value - true) <= 1.96 * std
        out.append((name, label, err, tol, covered))
        flag = "ok" if abs(err) <= tol else "FAIL"
        print(f"  {label:12s} {value:+.6g} (true {true:+.6g})  error {100 * err:+.3f} %  tol {100 * tol:g} % {flag}"
              f"  std {std:.2g}  95% covers: {covered}")  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds per experiment (60)")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, (config, n) in links().items():
            rows += evaluate(name, config, n, args.duration, Path(tmp))
    within = sum(abs(r[2]) <= r[3] for r in rows)
    covered = sum(r[4] for r in rows)
    print(f"\nwithin tolerance: {within}/{len(rows)}; 95 % interval covers the truth: {covered}/{len(rows)}")


if __name__ == "__main__":
    main()
