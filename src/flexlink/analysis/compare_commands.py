"""``flexlink compare [--model FILE|paper] [--truth] [--payloads ...] [--controller FILE] [--out DIR]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flexlink.config.model_file import plant_from_model, resolve_model


def _floats(option: str, text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"{option}: expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise ValueError(f"{option}: give at least one number")
    return values


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from flexlink.analysis.compare import DEFAULT_MOVES_RAD, DEFAULT_PAYLOADS

    parser.add_argument("--model", default="paper", metavar="FILE|paper", help="link model (default paper)")
    parser.add_argument("--truth", action="store_true", help="also run the 12-mode truth rig (sensor noise, delay)")
    parser.add_argument(
        "--payloads",
        default=",".join(f"{f:g}" for f in DEFAULT_PAYLOADS),
        metavar="F,F,...",
        help="payload factors (x nominal) for the robustness runs (default %(default)s)",
    )
    parser.add_argument(
        "--moves",
        default=",".join(f"{m:g}" for m in DEFAULT_MOVES_RAD),
        metavar="RAD,...",
        help="moves on the nominal model; the first is the design move (default %(default)s)",
    )
    parser.add_argument("--controller", metavar="FILE", help="a tuned controller.toml to compare as 'tuned two-stage'")
    parser.add_argument("--duration", type=float, default=10.0, metavar="S", help="simulated time per run [s]")
    parser.add_argument("--workers", type=int, default=2, metavar="N", help="worker processes (default 2)")
    parser.add_argument("--out", default="compare-out", metavar="DIR", help="output directory (default compare-out)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from flexlink.analysis import compare_report
    from flexlink.analysis.compare import CompareSetup, compare, compare_cases
    from flexlink.config.controller_file import load_controller_parameters
    from flexlink.tune.commands import reference_controller

    payloads = _floats("--payloads", args.payloads)
    moves = _floats("--moves", args.moves)
    if not (args.duration > 0):
        raise ValueError(f"--duration must be a positive number of seconds, got {args.duration!r}")
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    ident, extras = resolve_model(args.model)
    _, paper = reference_controller(args.model, ident, extras)
    tuned = load_controller_parameters(args.controller) if args.controller else None
    cases = compare_cases(ident, extras, payloads, truth=args.truth)
    setup = CompareSetup(ident, plant_from_model(ident, extras), paper, tuned, tuple(cases), args.duration)
    bar = tqdm(desc="compare", unit="run", disable=args.no_progress, file=sys.stderr)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.update(done - bar.n)

    try:
        result = compare(setup, moves, args.workers, progress)
    finally:
        bar.close()
    plt = None
    if not args.no_figures:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    out = Path(args.out)
    data = compare_report.write(result, out, plt, args.duration)
    print(f"compare: {len(result.runs)} runs of {len(result.controllers)} controllers; wrote {out}/compare.md")
    for line in data["findings"]:
        print(f"  {line}")
    return 0


__all__ = ["add_arguments", "run"]
