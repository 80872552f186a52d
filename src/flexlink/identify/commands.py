"""CLI commands ``flexlink experiment`` and ``flexlink identify`` (files, printing, progress).

``flexlink experiment --rig ADDRESS --kind motor|piezo [--amplitude V] [--duration S] --out LOG``
runs an identification experiment (``experiment``) and writes its Arrow run log;
``flexlink identify --motor LOG --piezo LOG [--modes N] [--out model.toml] [--report DIR]``
fits eqs. (21), (24), (26) (``api``) and writes the model file that ``flexlink design``
reads, and a report (``report``). User errors are ``ValueError``s.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path


def add_experiment_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``flexlink experiment``."""
    parser.add_argument(
        "--rig",
        required=True,
        metavar="ADDRESS",
        help="udp://127.0.0.1:PORT (flexlink emulate or a rig), truth (the truth rig in-process) or sim",
    )
    parser.add_argument("--kind", required=True, choices=("motor", "piezo"), help="which experiment")
    parser.add_argument(
        "--key",
        default=None,
        metavar="FILE",
        help="shared session key of a UDP rig (default: $FLEXLINK_KEY_FILE or ~/.config/flexlink/rig.key)",
    )
    parser.add_argument("--out", required=True, metavar="LOG", help="Arrow run log to write")
    parser.add_argument("--amplitude", type=float, metavar="V", help="multisine peak [V] (motor 1, piezo 10)")
    parser.add_argument("--duration", type=float, metavar="S", help="seconds (60)")
    parser.add_argument(
        "--model",
        default="paper",
        metavar="FILE|paper",
        help="first estimate of the rig: n K_m = gain * J0 for the decoupling, voltage limits (paper)",
    )
    parser.add_argument("--band", type=float, nargs=2, metavar=("F_LO", "F_HI"), help="multisine band [Hz] (0.05 100)")
    parser.add_argument("--period", type=float, metavar="S", help="multisine period [s] (20)")
    parser.add_argument("--kp", type=float, metavar="V_PER_RAD", help="motor: position loop gain [V/rad] (2)")
    parser.add_argument("--angle-range", type=float, metavar="RAD", help="allowed excursion from the start [rad] (0.5)")
    parser.add_argument("--seed", type=int, help="multisine phases (1)")
    parser.add_argument("--sample-time", type=float, default=1e-3, dest="sample_time_s", help="seconds (0.001)")
    parser.add_argument("--allow-remote", action="store_true", help="allow a non-loopback rig address")


def experiment_spec(args: argparse.Namespace):
    """The ``ExperimentSpec`` of the command line (defaults from the model file)."""
    from flexlink.config.model_file import resolve_model
    from flexlink.identify.experiment import ExperimentSpec

    ident, extras = resolve_model(args.model)
    n_km = ident.motor_gain * extras.physical.J0_kg_m2
    return ExperimentSpec.defaults(
        args.kind,
        duration_s=args.duration,
        amplitude_V=args.amplitude,
        band_hz=tuple(args.band) if args.band else None,
        period_s=args.period,
        kp_V_per_rad=args.kp,
        angle_range_rad=args.angle_range,
        seed=args.seed,
        decoupling_V_per_N_m=1.0 / n_km,
        V_m_max=extras.limits.V_m_max,
        V_p_max=extras.limits.V_p_max,
    )


def run_experiment_command(args: argparse.Namespace) -> int:
    """``flexlink experiment``."""
    from flexlink.identify.experiment import run_experiment
    from flexlink.identify.rigs import open_rig
    from flexlink.runtime.timing import RealTimeClock, VirtualClock

    try:
        import pyarrow  # noqa: F401  (the run log is an Arrow stream)
    except ImportError:
        raise ValueError("flexlink experiment writes an Arrow log: pip install pyarrow") from None

    spec = experiment_spec(args)
    if not (math.isfinite(args.sample_time_s) and args.sample_time_s > 0):
        raise ValueError(f"--sample-time must be a positive number of seconds, got {args.sample_time_s}")
    rig, realtime = open_rig(args.rig, args.sample_time_s, args.allow_remote, args.key)
    clock = RealTimeClock() if realtime else VirtualClock()
    print(
        f"flexlink experiment: {spec.kind} on {rig.describe()}: multisine {spec.band_hz[0]:g}-{spec.band_hz[1]:g} Hz, "
        f"peak {spec.amplitude_V:g} V, {spec.duration_s:g} s",
        flush=True,
    )
    try:
        outcome = run_experiment(rig, spec, args.out, clock)
    except ConnectionError as exc:
        raise ValueError(str(exc)) from None
    print(outcome.report, flush=True)
    print(f"log: {args.out} ({outcome.rows} rows)", flush=True)
    if outcome.vibrometer_lost_samples:
        print(
            f"warning: the tip left the vibrometer's window in {outcome.vibrometer_lost_samples} samples; "
            "lower --amplitude if identify refuses the log",
            file=sys.stderr,
        )
    return 1 if outcome.fault != "none" else 0


def add_identify_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``flexlink identify``."""
    parser.add_argument("--motor", required=True, metavar="LOG", help="motor experiment log (CSV or Arrow)")
    parser.add_argument("--piezo", required=True, metavar="LOG", help="piezo experiment log (CSV or Arrow)")
    parser.add_argument("--modes", type=int, metavar="N", help="number of modes (default: every resolved mode)")
    parser.add_argument("--out", default="model.toml", metavar="FILE", help="model file to write (model.toml)")
    parser.add_argument("--report", default=None, metavar="DIR", help="write report.md, JSON and figures to DIR")
    parser.add_argument(
        "--prior",
        default="paper",
        metavar="FILE|paper",
        help="model file whose [limits], [physical] (J0, length) and [design] tables are copied (paper)",
    )
    parser.add_argument("--name", default="identified", help="model name written to the file (identified)")


def run_identify_command(args: argparse.Namespace) -> int:
    """``flexlink identify``."""
    from dataclasses import replace

    from tqdm import tqdm

    from flexlink.config.model_file import resolve_model, save_model
    from flexlink.identify.api import identify_details

    if args.modes is not None and args.modes < 1:
        raise ValueError(f"--modes must be a positive integer, got {args.modes}")
    _, prior = resolve_model(args.prior)
    with tqdm(total=1, desc="identify", file=sys.stderr, disable=None, bar_format="{desc}: {elapsed}") as bar:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            est, details = identify_details(args.motor, args.piezo, args.modes, prior.physical.J0_kg_m2)
        bar.update(1)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    u = est.uncertainty
    physical = replace(prior.physical, coulomb_friction_N_m=max(0.0, u.friction_N_m), tip_participation=None)
    extras = replace(prior, name=args.name, physical=physical, rig=None)
    save_model(args.out, est.plain(), extras)
    print(
        f"motor: gain {est.motor_gain:.5g} +/- {u.motor_gain:.2g} rad/s^2/V, pole {est.motor_pole:.5g} +/- "
        f"{u.motor_pole:.2g} rad/s; command delay {u.delay_samples} sample(s)"
    )
    for i, (m, mu) in enumerate(zip(est.modes, u.modes, strict=True), start=1):
        print(
            f"mode {i}: w {m.omega_rad_s:.6g} +/- {mu.piezo_omega_rad_s:.2g} rad/s, zeta {m.damping_ratio:.4g}, "
            f"k {m.coupling_gain:.5g} +/- {mu.coupling_gain:.2g}, n {m.piezo_gain:.5g} +/- {mu.piezo_gain:.2g}"
        )
    print("held-out fit: " + ", ".join(f"{k} {v:.1f} %" for k, v in u.fit_percent.items()))
    print(f"wrote {args.out}")
    if args.report:
        import matplotlib

        from flexlink.identify.report import write_report

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        path = write_report(est, details, Path(args.report), plt)
        print(f"wrote {path} and figures")
    return 0
