"""``flexlink export-fmu``: the controller and/or the rig as FMI 2.0 co-simulation FMUs.

    flexlink export-fmu --controller FILE|paper --out DIR     # DIR/FlexlinkController.fmu
    flexlink export-fmu --model FILE|paper [--truth] --out DIR  # DIR/FlexlinkRig.fmu

Both options together write both FMUs, with the rig stepping at the controller's
sample time.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from tqdm import tqdm

from flexlink.control.parameters import ControllerParameters
from flexlink.model.plant import FlexibleLinkPlant


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--controller",
        default=None,
        metavar="FILE|paper",
        help="controller file, or 'paper' for the paper's controller: writes FlexlinkController.fmu",
    )
    parser.add_argument(
        "--model",
        default=None,
        metavar="FILE|paper",
        help="model file or 'paper' (the identified platform): writes FlexlinkRig.fmu",
    )
    parser.add_argument(
        "--truth",
        action="store_true",
        help="the rig FMU is the truth rig's plant (10 modes, friction, saturation; sensors ideal, no delay)",
    )
    parser.add_argument(
        "--sample-time-s",
        type=float,
        default=None,
        dest="sample_time_s",
        help="internal step of the rig FMU [s] (default: the controller's, or 0.001 without --controller)",
    )
    parser.add_argument("--no-stage2", action="store_true", help="controller without stage 2 (ends braked)")
    parser.add_argument(
        "--source-only", action="store_true", help="do not compile a binary (a source FMU for another platform)"
    )
    parser.add_argument("--out", type=Path, required=True, help="directory for the .fmu files")


def _controller(spec: str) -> ControllerParameters:
    from flexlink.export.commands import load_parameters

    return load_parameters(None if spec == "paper" else Path(spec))


def _rig(model: str, truth: bool) -> FlexibleLinkPlant:
    if truth:
        if model != "paper":
            raise ValueError("--truth exports the paper's truth rig; use --model paper (or leave out --truth)")
        from flexlink.model.truth import truth_rig

        return truth_rig().plant
    from flexlink.config.model_file import plant_from_model, resolve_model

    return plant_from_model(*resolve_model(model))


def run(args: argparse.Namespace) -> int:
    from flexlink.export.fmu_controller import export_controller_fmu
    from flexlink.export.fmu_rig import export_rig_fmu

    if args.controller is None and args.model is None:
        raise ValueError("export-fmu needs --controller FILE|paper and/or --model FILE|paper")
    if args.truth and args.model is None:
        args.model = "paper"
    if args.out.exists() and not args.out.is_dir():
        raise ValueError(f"--out must be a directory, but {args.out} is a file")
    if args.sample_time_s is not None and not args.sample_time_s > 0:
        raise ValueError(f"--sample-time-s must be a positive number of seconds, got {args.sample_time_s}")
    params = _controller(args.controller) if args.controller is not None else None
    if params is not None and args.sample_time_s is not None and args.sample_time_s != params.sample_time_s:
        raise ValueError(
            f"--sample-time-s {args.sample_time_s} differs from the controller's {params.sample_time_s} s; leave it out"
        )
    plant = _rig(args.model, args.truth) if args.model is not None else None
    build = not args.source_only
    jobs: list[Callable[[], str]] = []
    if params is not None:
        p = params

        def controller_job() -> str:
            path = export_controller_fmu(p, args.out, stage2_enabled=not args.no_stage2, build_binary=build)
            return f"wrote {path} (Ts = {p.sample_time_s:g} s, {p.switching.rule} rule)"

        jobs.append(controller_job)
    if plant is not None:
        rig = plant
        ts = params.sample_time_s if params is not None else (args.sample_time_s or 1e-3)

        def rig_job() -> str:
            path = export_rig_fmu(rig, ts, args.out, build_binary=build)
            return f"wrote {path} ({rig.name}, {rig.link.n_modes} modes, step {ts:g} s)"

        jobs.append(rig_job)
    for job in tqdm(jobs, desc="export-fmu (compiling)", unit="FMU", leave=False):
        tqdm.write(f"flexlink export-fmu: {job()}")
    return 0
