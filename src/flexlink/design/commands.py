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
import re
import warnings
from dataclasses import replace
from pathlib import Path

from flexlink.analysis.moves import format_move_table, move_metrics
from flexlink.config.controller_file import (
    load_controller_model,
    load_controller_parameters,
    save_controller_parameters,
)
from flexlink.config.fingerprint import check_controller_model, model_tag
from flexlink.config.model_file import ModelExtras, plant_from_model, resolve_model, setpoint_range
from flexlink.config.paths import check_output_dir
from flexlink.config.setpoints import parse_setpoints
from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import ControllerParameters
from flexlink.design.design import DesignReport, design_controller
from flexlink.design.spec import KP_OBJECTIVES, OUTER_CONSTRAINTS, SPILLOVER
from flexlink.model.identified import IdentifiedLink
from flexlink.sim.metrics import run_metrics
from flexlink.sim.result import SimulationResult
from flexlink.sim.simulator import simulate
from flexlink.validation import FlexlinkWarning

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


def _given_options(args: argparse.Namespace) -> dict[str, str]:
    """DesignSpec field -> command-line option, for the options given on the command line."""
    return {f: "--" + o.replace("_", "-") for o, f in _SPEC_OPTIONS.items() if getattr(args, o, None) is not None}


def with_option_names(message: str, args: argparse.Namespace | None) -> str:
    """Name the command-line option (``--sample-time``) where the message names its field."""
    if args is None:
        return message
    for name, option in _given_options(args).items():
        message = re.sub(rf"\bdesign\.{name}\b", option, message)
        if "_" in name:  # an identifier such as sample_time_s, not a plain word such as "method"
            message = re.sub(rf"(?<![-.\w]){name}\b", f"{option} ({name})", message)
    return message


def _spec_from_args(extras: ModelExtras, args: argparse.Namespace):
    overrides = {f: getattr(args, o) for o, f in _SPEC_OPTIONS.items() if getattr(args, o, None) is not None}
    if any(f in overrides for f in _SPEED_FIELDS):
        # a speed option on the command line replaces the file's speed target
        overrides = {f: None for f in _SPEED_FIELDS} | overrides
    try:
        return replace(extras.design, **overrides)
    except ValueError as exc:
        raise ValueError(with_option_names(str(exc), args)) from None


def design_from_model(
    ident: IdentifiedLink, extras: ModelExtras, args: argparse.Namespace | None = None, progress=None
) -> DesignReport:
    """The design ``flexlink design`` computes for a loaded model."""
    spec = extras.design if args is None else _spec_from_args(extras, args)
    try:
        return design_controller(ident, plant_from_model(ident, extras), spec, name=extras.name, progress=progress)
    except ValueError as exc:
        message = with_option_names(str(exc), args)
        if message == str(exc):
            raise
        raise type(exc)(message) from None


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

    out = check_output_dir(args.out)
    ident, extras = resolve_model(args.model)
    bars = _DesignProgress()
    try:
        report = design_from_model(ident, extras, args, progress=bars)
    finally:
        bars.close()
    out.mkdir(parents=True, exist_ok=True)
    save_controller_parameters(
        report.parameters,
        out / "controller.toml",
        header=f"designed for model {extras.name}",
        model=model_tag(ident, extras),
    )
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


def add_simulate_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``flexlink simulate``."""
    _add_model_argument(parser)
    parser.add_argument(
        "--controller", metavar="FILE", help="controller.toml (default: design one in memory from the model)"
    )
    parser.add_argument(
        "--setpoints",
        metavar="RAD|T:RAD,...",
        help="tip set-point in rad (0.5), or time_s:angle_rad pairs such as '0:0.5,6:-0.2' (default: the model's step)",
    )
    parser.add_argument("--duration", type=float, metavar="S", help="simulated time [s] (default last set-point + 8)")
    parser.add_argument(
        "--strict", action="store_true", help="refuse a --controller designed for another model (default: warn)"
    )
    parser.add_argument("--stage1-only", action="store_true", help="never switch to stage 2 (the brake still engages)")
    parser.add_argument("--out", default="simulate-out", metavar="DIR", help="output directory (default simulate-out)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG plot")


def controller_for(
    ident: IdentifiedLink,
    extras: ModelExtras,
    controller_file: str | None,
    strict: bool = False,
    model_arg: str | None = None,
) -> ControllerParameters:
    """The controller file's parameters (checked against the model), or a design in memory."""
    if controller_file is None:
        return design_from_model(ident, extras).parameters
    params = load_controller_parameters(controller_file)
    message = check_controller_model(
        f"--controller {controller_file}", load_controller_model(controller_file), ident, extras, strict, model_arg
    )
    if message:
        warnings.warn(message, FlexlinkWarning, stacklevel=2)
    return params


def write_timeseries(result: SimulationResult, path: Path) -> None:
    """CSV of ``SimulationResult.as_columns()``; floats by ``repr`` (exact)."""
    cols = result.as_columns()
    names = list(cols)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*(cols[n].tolist() for n in names), strict=True):
            w.writerow([repr(v) if isinstance(v, float) else v for v in row])


def plot_simulation(result: SimulationResult, path: Path, title: str, done_v_tip_m_s: float | None = None) -> None:
    """``simulation.png`` (``flexlink.plot.timeseries.run_figure``)."""
    from flexlink.plot.timeseries import run_figure, trace_from_result

    plt = _pyplot()
    fig = run_figure(plt, trace_from_result(result), title, done_v_tip_m_s)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_simulate(args: argparse.Namespace) -> int:
    out = check_output_dir(args.out)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError(f"--duration must be a positive number of seconds, got {args.duration:g}")
    ident, extras = resolve_model(args.model)
    if args.setpoints:
        setpoints = parse_setpoints(args.setpoints, *setpoint_range(extras))
    else:
        setpoints = [(0.0, extras.design.step_rad)]
    duration = args.duration if args.duration is not None else max(t for t, _ in setpoints) + 8.0
    if setpoints[-1][0] >= duration:
        raise ValueError(
            f"--duration {duration:g} s ends before the last set-point at {setpoints[-1][0]:g} s; "
            "simulate longer or drop that set-point"
        )
    params = controller_for(ident, extras, args.controller, args.strict, args.model)
    plant = plant_from_model(ident, extras)
    controller = TwoStageController(params, stage2_enabled=not args.stage1_only)
    result = simulate(plant, controller, setpoints, duration)
    out.mkdir(parents=True, exist_ok=True)
    write_timeseries(result, out / "timeseries.csv")
    metrics = run_metrics(result, move_start_s=max(t for t, _ in setpoints))
    moves = move_metrics(result, setpoints)
    clean: dict[str, object] = {k: (v if math.isfinite(v) else None) for k, v in metrics.as_dict().items()}
    clean["moves"] = [m.as_dict() for m in moves]
    (out / "metrics.json").write_text(json.dumps(clean, indent=2) + "\n")
    if not args.no_figures:
        source = args.controller or "designed in memory"
        title = f"{extras.name}: controller {source}" + (" (stage 1 only: --stage1-only)" if args.stage1_only else "")
        plot_simulation(result, out / "simulation.png", title, params.switching.done_v_tip_m_s)
    print(f"simulated {duration:g} s of model {extras.name}; wrote {out}/timeseries.csv and metrics.json")
    print(format_move_table(moves))
    return 0


__all__ = ["add_design_arguments", "add_simulate_arguments", "run_design", "run_simulate"]
