"""The ``flexlink`` command line: one subcommand per job, errors as one-line messages."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
import warnings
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
    "export-fmu": (
        "flexlink.export.fmu_commands",
        "add_arguments",
        "run",
        "export the controller and/or the rig as FMI 2.0 co-simulation FMUs",
    ),
    "studio": (
        "flexlink.studio.commands",
        "add_arguments",
        "run",
        "design both stages interactively in the browser (local web page)",
    ),
    "plot": (
        "flexlink.plot.commands",
        "add_arguments",
        "run",
        "draw a run or experiment log (stages, voltages, log |v_tip|, lateness, faults), optionally against simulation",
    ),
    "tune": (
        "flexlink.tune.commands",
        "add_arguments",
        "run",
        "optimise the two-stage controller for tip settling over payload and truth-rig variants",
    ),
    "compare": (
        "flexlink.analysis.compare_commands",
        "add_arguments",
        "run",
        "compare the two-stage scheme with baseline controllers (compare.md, compare.json, figures)",
    ),
    "experiment": (
        "flexlink.identify.commands",
        "add_experiment_arguments",
        "run_experiment_command",
        "run an identification experiment (motor or piezo) on a rig and log it",
    ),
    "identify": (
        "flexlink.identify.commands",
        "add_identify_arguments",
        "run_identify_command",
        "identify eqs. (21), (24), (26) from experiment logs and write a model file",
    ),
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
    from flexlink.config.paths import check_output_dir

    check_output_dir(args.out)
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


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("flexlink")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "unknown"


class _VersionAction(argparse.Action):
    """``--version``; the package metadata is read only when asked (it costs start-up time)."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, *args: object) -> None:
        print(f"flexlink {_version()}")
        parser.exit()


def _selected_command(argv: Sequence[str]) -> str | None:
    """The subcommand named on the command line (the first word that is not an option)."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in COMMANDS else None
    return None


def build_parser(
    argv: Sequence[str] | None = None,
) -> tuple[argparse.ArgumentParser, dict[str, Callable[[argparse.Namespace], int]]]:
    """The parser; only the module of the subcommand named in ``argv`` is imported.

    Every subcommand is listed (with its help line) without importing its module, so
    ``flexlink --help`` stays fast; ``argv=None`` imports every module (all arguments).
    """
    parser = argparse.ArgumentParser(
        prog="flexlink",
        description="Two-stage (DC motor + piezoelectric actuator) control of single-link flexible manipulators.",
    )
    parser.add_argument("--version", action=_VersionAction, help="print the installed version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    selected = _selected_command(argv) if argv is not None else None
    runners: dict[str, Callable[[argparse.Namespace], int]] = {}
    for name, (module_name, add_name, run_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if argv is not None and name != selected:
            continue
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if not exc.name or not exc.name.startswith("flexlink"):
                raise
            continue
        getattr(module, add_name)(p)
        runners[name] = getattr(module, run_name)
    return parser, runners


def _one_line_warning(command: str) -> Callable[..., None]:
    """``warnings.showwarning`` for the CLI: flexlink's own warnings as one line, no source line."""
    from flexlink.validation import FlexlinkWarning

    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        if issubclass(category, FlexlinkWarning):
            print(f"flexlink {command}: warning: {message}", file=sys.stderr)
        else:
            default(message, category, filename, lineno, file, line)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Run one subcommand; user errors print one line (``FLEXLINK_DEBUG=1`` shows the traceback)."""
    from flexlink.config.setpoints import join_option_values

    argv = join_option_values(sys.argv[1:] if argv is None else argv)
    parser, runners = build_parser(argv)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    if args.command not in runners:  # its module is not part of this installation
        print(f"flexlink {args.command}: error: this command is not available in this installation", file=sys.stderr)
        return 2
    from flexlink.sim.jit_cache import set_compile_notice

    set_compile_notice(lambda message: print(f"flexlink {args.command}: {message}", file=sys.stderr, flush=True))
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning(args.command)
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
    ) as exc:  # tomllib.TOMLDecodeError and UnicodeDecodeError are ValueErrors
        if os.environ.get("FLEXLINK_DEBUG"):
            raise
        print(f"flexlink {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
