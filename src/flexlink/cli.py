"""The ``flexlink`` command line: one subcommand per job, errors as one-line messages."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path

# subcommand -> (module, add_arguments function, run function, help)
COMMANDS: dict[str, tuple[str, str, str, str]] = {
    "reproduce": (
        "flexlink.cli",
        "add_reproduce_arguments",
        "run_reproduce",
        "reproduce the paper's results on its platform (figures, report.md, report.json)",
    ),
    "design": (
        "flexlink.design.commands",
        "add_design_arguments",
        "run_design",
        "design every controller of the scheme for a link model",
    ),
    "simulate": (
        "flexlink.design.commands",
        "add_simulate_arguments",
        "run_simulate",
        "simulate a scenario and write the time series (CSV) and plots",
    ),
    "robustness": (
        "flexlink.analysis.robustness_commands",
        "add_arguments",
        "run",
        "payload and spillover robustness study on the truth rig",
    ),
    "sweep": ("flexlink.sweep.commands", "add_arguments", "run", "parameter sweep from a TOML spec (Parquet)"),
    "emulate": (
        "flexlink.runtime.commands",
        "add_emulate_arguments",
        "run_emulate",
        "run a rig emulator on 127.0.0.1 (hardware-in-the-loop)",
    ),
    "run": (
        "flexlink.runtime.commands",
        "add_run_arguments",
        "run_run",
        "run the controller in real time against a rig",
    ),
    "export-c": ("flexlink.export.commands", "add_arguments", "run", "export the controller to C"),
}


class UserError(Exception):
    """A problem the user can fix; printed without a traceback."""


def add_reproduce_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", type=Path, default=Path("flexlink-out"), help="output directory (default: ./flexlink-out)"
    )


def run_reproduce(args: argparse.Namespace) -> int:
    from flexlink.analysis.report import write_report
    from flexlink.analysis.reproduce import reproduce_paper

    start = time.perf_counter()
    print("flexlink reproduce: computing loops, root loci and the 0.5 rad step ...", flush=True)
    result = reproduce_paper()
    paths = write_report(result, args.out)
    ratio = result.tip_speed_peak_without_stage2 / result.tip_speed_peak_with_stage2
    print(
        f"  stage-2 stable for 0 < K_p < {result.stable_kp_range[1]:.1f}; min damping "
        f"{result.min_damping_open:.4f} -> {result.min_damping_closed:.4f}"
    )
    print(
        f"  switch at {result.switch_time_s:.3f} s (eq. 20 alone: {result.switch_time_paper_rule_s:.3f} s); "
        f"tip speed 1.5-2 s after the switch {ratio:.1f}x smaller with stage 2"
    )
    print(f"  wrote {paths['report.md']} and {len(paths) - 2} figures in {time.perf_counter() - start:.1f} s")
    return 0


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, Callable[[argparse.Namespace], int]]]:
    parser = argparse.ArgumentParser(
        prog="flexlink",
        description="Two-stage (DC motor + piezoelectric actuator) control of single-link flexible manipulators.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    runners: dict[str, Callable[[argparse.Namespace], int]] = {}
    for name, (module_name, add_name, run_name, help_text) in COMMANDS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if not exc.name or not exc.name.startswith("flexlink"):
                raise
            continue
        p = sub.add_parser(name, help=help_text, description=help_text)
        getattr(module, add_name)(p)
        runners[name] = getattr(module, run_name)
    return parser, runners


def main(argv: Sequence[str] | None = None) -> int:
    """Run one subcommand; user errors print one line (``FLEXLINK_DEBUG=1`` shows the traceback)."""
    parser, runners = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    from flexlink.sim.jit_cache import set_compile_notice

    set_compile_notice(lambda message: print(f"flexlink {args.command}: {message}", file=sys.stderr, flush=True))
    try:
        return int(runners[args.command](args) or 0)
    except KeyboardInterrupt:
        print("flexlink: interrupted", file=sys.stderr)
        return 130
    except (
        UserError,
        ValueError,
        FileNotFoundError,
        IsADirectoryError,
        PermissionError,
        tomllib.TOMLDecodeError,
    ) as exc:
        if os.environ.get("FLEXLINK_DEBUG"):
            raise
        print(f"flexlink {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
