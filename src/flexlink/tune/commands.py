"""``flexlink tune``: search the scheme's parameters for the fastest robust tip settling; write controller.toml.

``flexlink tune [--model FILE|paper] [--objective settling] [--robust payloads|none]
[--seed N] [--generations G] [--popsize P] [--out DIR]`` writes ``controller.toml``
(loadable by ``simulate``, ``run``, ``export-c``), ``tune.json``, ``tune.md`` and two
figures. The reference is the paper's configuration on the paper's platform, else the
controller ``flexlink design`` makes for the model.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from flexlink.config.controller_file import save_controller_parameters
from flexlink.config.model_file import motor_from_model, resolve_model
from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import ControllerParameters
from flexlink.sim.settling import tip_settling_time_s
from flexlink.sim.simulator import simulate
from flexlink.tune.optimize import DEFAULT_GENERATIONS, DEFAULT_POPSIZE, TuneSettings, tune
from flexlink.tune.space import TuneSpace
from flexlink.tune.variants import robust_set

OBJECTIVES = ("settling",)
ROBUST_SETS = ("payloads", "none")
CHECK_DURATION_S = 10.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", default="paper", metavar="FILE|paper", help="link model (default paper)")
    parser.add_argument("--objective", default="settling", choices=OBJECTIVES, help="what to minimise (tip settling)")
    parser.add_argument(
        "--robust",
        default="payloads",
        choices=ROBUST_SETS,
        help="payloads: nominal, moves 0.4x and 2x, payloads 0.5x to 2x and the 12-mode truth rig (default); "
        "none: nominal only",
    )
    parser.add_argument("--seed", type=int, default=1, metavar="N", help="random seed of the search (default 1)")
    parser.add_argument("--generations", type=int, default=DEFAULT_GENERATIONS, metavar="G", help="CMA-ES generations")
    parser.add_argument("--popsize", type=int, default=DEFAULT_POPSIZE, metavar="P", help="candidates per generation")
    parser.add_argument("--step", type=float, default=0.5, metavar="RAD", help="the move to settle [rad] (default 0.5)")
    parser.add_argument("--workers", type=int, default=2, metavar="N", help="simulation threads (default 2)")
    parser.add_argument("--out", default="tune-out", metavar="DIR", help="output directory (default tune-out)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def reference_controller(model: str, ident, extras) -> tuple[str, ControllerParameters]:
    """The paper's configuration for ``paper``, else the controller ``flexlink design`` makes."""
    if model == "paper":
        from flexlink.control.paper import paper_controller_parameters

        return "paper", paper_controller_parameters(motor_from_model(ident, extras))
    from flexlink.design.commands import design_from_model

    return "designed", design_from_model(ident, extras).parameters


def _truth_check(cases, params: dict[str, ControllerParameters], step_rad: float) -> tuple[dict, dict]:
    """Each controller on the first truth case with its sensor model (``flexlink.simulate``)."""
    truth = next((c for c in cases if c.truth), None)
    checks, runs = {}, {}
    for name, p in params.items():
        if truth is not None:
            r = simulate(
                truth.plant,
                TwoStageController(p),
                step_rad,
                CHECK_DURATION_S,
                sensors=truth.sensors,
                command_delay_samples=truth.command_delay_samples,
            )
            checks[name] = {
                "settling_time_s": tip_settling_time_s(r.t, r.theta_t, r.v_tip, step_rad),
                "peak_V_m": float(abs(r.V_m).max()),
                "peak_V_p": float(abs(r.V_p).max()),
            }
        runs[name] = simulate(cases[0].plant, TwoStageController(p), step_rad, CHECK_DURATION_S)
    return checks, runs


def _seconds(t: float | None) -> str:
    if t is None:
        return f"not settled within {CHECK_DURATION_S:g} s"
    return f"{t:.4g} s"


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from flexlink.tune import report

    for option, value, low in (
        ("--generations", args.generations, 1),
        ("--popsize", args.popsize, 2),
        ("--seed", args.seed, 0),
        ("--workers", args.workers, 1),
    ):
        if value < low:
            raise ValueError(f"{option} must be an integer >= {low}, got {value}")
    if not (args.step != 0 and abs(args.step) < 10):
        raise ValueError(f"--step must be a non-zero move in rad (|step| < 10), got {args.step}")
    start = time.perf_counter()
    ident, extras = resolve_model(args.model)
    ref_name, reference = reference_controller(args.model, ident, extras)
    settings = TuneSettings(
        step_rad=args.step,
        popsize=args.popsize,
        generations=args.generations,
        seed=args.seed,
        n_workers=args.workers,
    )
    cases = robust_set(ident, extras) if args.robust == "payloads" else robust_set(ident, extras, (), None, ())
    space = TuneSpace(reference, ident.motor_gain, ident.motor_pole)
    bar = tqdm(total=settings.generations, desc="tune", unit="gen", disable=args.no_progress, file=sys.stderr)

    def progress(gen: int, best: float) -> None:
        bar.update(1)
        bar.set_postfix_str(f"best {best:.3f} s")

    try:
        result = tune(space, cases, settings, progress)
    finally:
        bar.close()
    checks, runs = _truth_check(cases, {"tuned": result.best_parameters, ref_name: reference}, args.step)
    elapsed = time.perf_counter() - start
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    header = f"tuned by flexlink tune for model {extras.name} (seed {args.seed}, {result.n_simulations} simulations)"
    from flexlink.config.fingerprint import model_tag

    save_controller_parameters(
        result.best_parameters, out / "controller.toml", header=header, model=model_tag(ident, extras)
    )
    data = report.report_dict(result, checks, elapsed)
    figures: list[str] = []
    if not args.no_figures:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        report.plot_history(result.history, out / "tune_history.png", plt)
        report.plot_steps(runs, out / "tune_step.png", plt)
        figures = ["tune_history.png", "tune_step.png"]
    report.write_json(data, out / "tune.json")
    (out / "tune.md").write_text(report.markdown(data, ref_name, figures))
    t_new = data["tuned"]["settling_time_s"][0]
    t_ref = data["reference"]["settling_time_s"][0]
    print(
        f"tune: {result.n_simulations} simulations in {elapsed:.1f} s; nominal tip settling "
        f"{_seconds(t_new)} (tuned) vs {_seconds(t_ref)} ({ref_name}); worst case / nominal "
        f"{report._num(data['tuned']['worst_over_nominal'], 3)}; wrote {out}/controller.toml, tune.md, tune.json"
    )
    for k, ok in data["targets"].items():
        print(f"  target {report.TARGET_LABELS[k]}: {'met' if ok else 'NOT met'}")
    return 0


__all__ = ["add_arguments", "run"]
