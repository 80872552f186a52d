"""``flexlink export-c [--controller FILE] --out DIR``: the controller as C source."""

from __future__ import annotations

import argparse
from pathlib import Path

from flexlink.control.parameters import ControllerParameters


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--controller", type=Path, default=None, help="controller file (default: the paper's controller, eqs. 22-27)"
    )
    parser.add_argument("--out", type=Path, required=True, help="directory for flexlink_controller.h/.c and README.md")
    parser.add_argument(
        "--no-stage2",
        action="store_true",
        help="export without stage 2 (the move ends braked, as stage2_enabled=False)",
    )


def load_parameters(path: Path | None) -> ControllerParameters:
    if path is None:
        from flexlink.control.paper import paper_controller_parameters

        return paper_controller_parameters()
    try:
        from flexlink.config.controller_file import load_controller_parameters
    except ImportError as exc:  # the controller-file module is written by another task
        raise ValueError(
            f"--controller needs flexlink.config.controller_file, which is not installed ({exc}); "
            "omit --controller to export the paper's controller"
        ) from None
    if not Path(path).is_file():
        raise ValueError(f"--controller: no such file {path}")
    return load_controller_parameters(path)


def run(args: argparse.Namespace) -> int:
    from flexlink.export.c_export import export_c

    params = load_parameters(args.controller)
    files = export_c(params, args.out, stage2_enabled=not args.no_stage2)
    print(f"flexlink export-c: wrote {files.header}, {files.source} and {files.readme}")
    print(
        f"  Ts = {params.sample_time_s:g} s, switching rule {params.switching.rule!r}; "
        f"build with: cc -std=c99 -O2 -ffp-contract=off -c {files.source.name}"
    )
    return 0
