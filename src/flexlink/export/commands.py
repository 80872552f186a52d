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
    parser.add_argument(
        "--model", default=None, metavar="FILE|paper", help="check that --controller was designed for this model"
    )
    parser.add_argument("--strict", action="store_true", help="with --model: refuse a controller of another model")


def load_parameters(path: Path | None, model: str | None = None, strict: bool = False) -> ControllerParameters:
    """The controller to export; says which one when ``--controller`` is left out."""
    if path is None:
        from flexlink.control.paper import paper_controller_parameters

        print("flexlink export-c: no --controller given: exporting the paper's controller (eqs. 22-27)", flush=True)
        return paper_controller_parameters()
    from flexlink.config.controller_file import load_controller_model, load_controller_parameters, warn_if_other_model

    if not Path(path).is_file():
        raise ValueError(f"--controller {path}: no such file; give a controller.toml written by `flexlink design`")
    if model is not None:
        return warn_if_other_model(path, model, strict)
    if strict:
        raise ValueError("--strict needs --model: the model the controller must have been designed for")
    params = load_controller_parameters(path)
    tag = load_controller_model(path)
    designed = f"designed for model {tag.name!r} ({tag.fingerprint})" if tag else "which records no model"
    print(f"flexlink export-c: exporting {path}, {designed}; --model FILE checks it", flush=True)
    return params


def run(args: argparse.Namespace) -> int:
    from flexlink.config.paths import check_output_dir
    from flexlink.export.c_export import export_c

    check_output_dir(args.out)
    params = load_parameters(args.controller, args.model, args.strict)
    files = export_c(params, args.out, stage2_enabled=not args.no_stage2)
    print(f"flexlink export-c: wrote {files.header}, {files.source} and {files.readme}")
    print(
        f"  Ts = {params.sample_time_s:g} s, switching rule {params.switching.rule!r}; "
        f"build with: cc -std=c99 -O2 -ffp-contract=off -c {files.source.name}"
    )
    return 0
