"""CLI commands ``flexlink design`` and ``flexlink simulate`` (the edge: files, plots, printing).

``flexlink design --model FILE|paper [--out DIR]`` writes ``controller.toml``,
``design.json``, ``design.md`` and PNG figures. ``flexlink simulate --model FILE|paper
[--controller controller.toml] [--setpoints "0:0.5,6:0.2"] [--duration S] [--out DIR]``
writes ``timeseries.csv``, ``metrics.json`` and ``simulation.png``. Without
``--controller`` the controller is designed in memory from the model, exactly as
``flexlink design`` would write it, so both give the same time series.

User errors raise ``ValueError`` (``DesignError`` for refused designs); the CLI prints
them as one line and exits non-zero.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from dataclasses import replace
from pathlib import Path

from flexlink.config.controller_file import load_controller_parameters, save_controller_parameters
from flexlink.config.model_file import ModelExtras, plant_from_model, resolve_model
from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import ControllerParameters
from flexlink.design.design import DesignReport, design_controller
from flexlink.design.spec import KP_OBJECTIVES, OUTER_CONSTRAINTS, SPILLOVER
from flexlink.model.identified import IdentifiedLink
from flexlink.sim.metrics import run_metrics
from flexlink.sim.result import SimulationResult
from flexlink.sim.simulator import simulate

_SPEC_OPTIONS = {
    "sample_time": "sample_time_s",
    "method": "method",
    "servo_fast_pole": "servo_fast_pole_rad_s",
    "servo_dominant_pole": "servo_dominant_pole_rad_s",
    "servo_settling_time": "servo_settling_time_s",
    "initial_voltage": "initial_voltage_V",
    "step": "step_rad",
    "outer_kc": "outer_Kc",
    "outer_lambda": "outer_lambda",
    "kp": "kp",
    "kp_objective": "kp_objective",
    "spillover": "spillover",
    "outer_constraint": "outer_constraint",
    "spillover_damping": "spillover_damping",
    "spillover_modes": "spillover_modes",
}
_SPEED_FIELDS = ("servo_dominant_pole_rad_s", "servo_settling_time_s", "initial_voltage_V")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _add_model_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--model",
        required=True,
        metavar="FILE|paper",
        help="model file or physical-parameter file (TOML), or 'paper' for the built-in platform",
    )


def add_design_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``flexlink design`` (they override the model file's ``[design]`` table)."""
    _add_model_argument(parser)
    parser.add_argument("--out", default="design-out", metavar="DIR", help="output directory (default design-out)")
    g = parser.add_argument_group("design targets (default: the model file's [design] table, then built-in rules)")
    g.add_argument("--sample-time", type=float, metavar="S", help="controller sample time [s] (default 0.001)")
    g.add_argument("--method", choices=("tustin", "zoh", "matched"), help="discretisation (default tustin)")
    g.add_argument("--servo-fast-pole", type=float, metavar="RAD_S", help="servo double fast pole a [rad/s]")
    g.add_argument("--servo-dominant-pole", type=float, metavar="RAD_S", help="servo double dominant pole b [rad/s]")
    g.add_argument("--servo-settling-time", type=float, metavar="S", help="servo 2 %% settling time (sets b)")
    g.add_argument("--initial-voltage", type=float, metavar="V", help="servo voltage at the start of a --step move")
    g.add_argument("--step", type=float, metavar="RAD", help="design move (voltage spec, switching) [rad]")
    g.add_argument("--outer-kc", type=float, metavar="KC", help="fix Kc instead of optimising (with --outer-lambda)")
    g.add_argument("--outer-lambda", type=float, metavar="L", help="fix lambda [1/s] (with --outer-kc)")
    g.add_argument("--kp", type=float, help="fix the stage-2 gain instead of choosing it on the root locus")
    g.add_argument("--kp-objective", choices=KP_OBJECTIVES, help="K_p criterion (default damping)")
    g.add_argument(
        "--outer-constraint",
        choices=OUTER_CONSTRAINTS,
        help="paper (default): the optimised C(s) overshoots the tip and drives the motor no more than the paper's "
        "pair; off: the first-mode criterion alone",
    )
    g.add_argument(
        "--spillover",
        choices=SPILLOVER,
        help="robust (default): stage 2 designed against beam-theory modes beyond the identified ones; off",
    )
    g.add_argument(
        "--spillover-damping", type=float, metavar="ZETA", help="damping ratio assumed for the unmodelled modes"
    )
    g.add_argument("--spillover-modes", type=int, metavar="N", help="modes of the extrapolated link (default >= 12)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


def _spec_from_args(extras: ModelExtras, args: argparse.Namespace):
    overrides = {f: getattr(args, o) for o, f in _SPEC_OPTIONS.items() if getattr(args, o, None) is not None}
    if any(f in overrides for f in _SPEED_FIELDS):
        # a speed option on the command line replaces the file's speed target
        overrides = {f: None for f in _SPEED_FIELDS} | overrides
    return replace(extras.design, **overrides)


def design_from_model(
    ident: IdentifiedLink, extras: ModelExtras, args: argparse.Namespace | None = None, progress=None
) -> DesignReport:
    """The design ``flexlink design`` computes for a loaded model."""
    spec = extras.design if args is None else _spec_from_args(extras, args)
    return design_controller(ident, plant_from_model(ident, extras), spec, name=extras.name, progress=progress)


class _DesignProgress:
    """A tqdm bar per design stage (outer-loop search, switching simulation), on stderr."""

    def __init__(self) -> None:
        self.bars: dict[str, object] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        from tqdm import tqdm

        bar = self.bars.get(stage)
        if bar is None:
            bar = self.bars[stage] = tqdm(total=total, desc=stage, leave=False)
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


def run_design(args: argparse.Namespace) -> int:
    from flexlink.design.report import write_report

    ident, extras = resolve_model(args.model)
    bars = _DesignProgress()
    try:
        report = design_from_model(ident, extras, args, progress=bars)
    finally:
        bars.close()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    save_controller_parameters(report.parameters, out / "controller.toml", header=f"designed for model {extras.name}")
    data = write_report(report, out, None if args.no_figures else _pyplot())
    p = report.parameters
    print(f"model {extras.name}: wrote controller.toml, design.json, design.md to {out}")
    v = data["verification"]
    if v.get("stable") is None:
        print(f"warning: not checked on an extended link ({v['status']})")
    elif v["stable"]:
        print(f"checked on the {v['n_modes']}-mode beam-theory extension of the model: both stages stable")
    else:
        print(
            f"WARNING: on the {v['n_modes']}-mode beam-theory extension of the model a stage is unstable "
            "(see design.md, 'Check on the extended link'); do not run this controller on the rig"
        )
    print(
        f"servo a = {report.servo.fast_pole_rad_s:.5g}, b = {report.servo.dominant_pole_rad_s:.5g} rad/s; "
        f"outer Kc = {p.outer.Kc:.4g}, lambda = {p.outer.lam:.4g} (criterion {report.outer.criterion_per_s:.3g} 1/s, "
        f"paper's {_fmt(report.outer.paper_criterion_per_s)}); "
        f"K_p = {p.piezo.kp:.4g} (min damping {report.piezo.min_damping:.4f}, 153: "
        f"{_fmt(report.piezo.paper_min_damping)}), stable K_p in [{_fmt(data['piezo']['stable_kp_range'][0])}, "
        f"{_fmt(data['piezo']['stable_kp_range'][1])}]; switching N = {p.switching.N}, mu = {p.switching.mu:.3g} V"
    )
    return 0


def _fmt(x: float | None) -> str:
    return "unbounded" if x is None or not math.isfinite(x) else f"{x:.4g}"


# ----------------------------------------------------------------------------- simulate


def parse_setpoints(text: str) -> list[tuple[float, float]]:
    """``"0:0.5,6:0.2"`` -> ``[(0.0, 0.5), (6.0, 0.2)]`` (time [s] : tip angle [rad])."""
    pairs = []
    for item in text.split(","):
        parts = item.strip().split(":")
        try:
            if len(parts) != 2:
                raise ValueError
            pairs.append((float(parts[0]), float(parts[1])))
        except ValueError:
            raise ValueError(
                f"--setpoints: expected TIME_S:ANGLE_RAD pairs separated by commas (e.g. '0:0.5,6:0.2'), got {item!r}"
            ) from None
    return pairs


def add_simulate_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``flexlink simulate``."""
    _add_model_argument(parser)
    parser.add_argument(
        "--controller", metavar="FILE", help="controller.toml (default: design one in memory from the model)"
    )
    parser.add_argument("--setpoints", metavar="T:RAD,...", help="set-points, e.g. '0:0.5,6:0.2' (default 0:step)")
    parser.add_argument("--duration", type=float, metavar="S", help="simulated time [s] (default last set-point + 8)")
    parser.add_argument("--stage1-only", action="store_true", help="never switch to stage 2 (the brake still engages)")
    parser.add_argument("--out", default="simulate-out", metavar="DIR", help="output directory (default simulate-out)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG plot")


def controller_for(ident: IdentifiedLink, extras: ModelExtras, controller_file: str | None) -> ControllerParameters:
    if controller_file is not None:
        return load_controller_parameters(controller_file)
    return design_from_model(ident, extras).parameters


def write_timeseries(result: SimulationResult, path: Path) -> None:
    """CSV of ``SimulationResult.as_columns()``; floats by ``repr`` (exact)."""
    cols = result.as_columns()
    names = list(cols)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*(cols[n].tolist() for n in names), strict=True):
            w.writerow([repr(v) if isinstance(v, float) else v for v in row])


def plot_simulation(result: SimulationResult, path: Path, title: str) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    axes[0].plot(result.t, result.reference, "k--", lw=1, label="set-point")
    axes[0].plot(result.t, result.theta_m, label="theta_m (motor)")
    axes[0].plot(result.t, result.theta_t, label="theta_t (tip)")
    axes[0].set_ylabel("angle [rad]")
    axes[1].plot(result.t, result.V_m, label="V_m")
    axes[1].plot(result.t, result.V_p, label="V_p", lw=0.8)
    axes[1].set_ylabel("voltage [V]")
    axes[2].plot(result.t, result.v_tip, color="tab:red", lw=0.7, label="v_tip")
    axes[2].set_ylabel("tip speed [m/s]")
    axes[3].step(result.t, result.stage, where="post", label="stage (1 stage 1, 2 brake, 3 stage 2, 4 done)")
    axes[3].set_ylabel("supervisor stage")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        for ts in result.switch_times_s:
            ax.axvline(ts, color="k", ls=":", lw=0.8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_simulate(args: argparse.Namespace) -> int:
    ident, extras = resolve_model(args.model)
    params = controller_for(ident, extras, args.controller)
    plant = plant_from_model(ident, extras)
    setpoints = parse_setpoints(args.setpoints) if args.setpoints else [(0.0, extras.design.step_rad)]
    duration = args.duration if args.duration is not None else max(t for t, _ in setpoints) + 8.0
    controller = TwoStageController(params, stage2_enabled=not args.stage1_only)
    result = simulate(plant, controller, setpoints, duration)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_timeseries(result, out / "timeseries.csv")
    metrics = run_metrics(result, move_start_s=max(t for t, _ in setpoints))
    clean = {k: (v if math.isfinite(v) else None) for k, v in metrics.as_dict().items()}
    (out / "metrics.json").write_text(json.dumps(clean, indent=2) + "\n")
    if not args.no_figures:
        source = args.controller or "designed in memory"
        plot_simulation(result, out / "simulation.png", f"{extras.name}: controller {source}")
    print(
        f"simulated {duration:g} s of model {extras.name}: switch {_fmt(metrics.switch_time_s)} s, settling "
        f"{_fmt(metrics.settling_time_s)} s, final error {metrics.final_error_rad:.3g} rad; wrote {out}/timeseries.csv"
    )
    return 0


__all__ = ["add_design_arguments", "add_simulate_arguments", "parse_setpoints", "run_design", "run_simulate"]
