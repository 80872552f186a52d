"""``flexlink robustness [--model FILE|paper] [--controller FILE|paper|designed] [--out DIR] [--quick]``.

The payload / spillover study of one controller on the truth rig of a link (default:
the paper's controller on the paper's link; with a user's ``--model``, flexlink's
robust design of it), plus a side-by-side table of the paper's controller and
flexlink's robust design (``flexlink.analysis.robustness_compare``). Writes
``robustness.json``, ``robustness.md``, ``robustness_poles.png`` and
``robustness_settling.png`` to ``--out`` (default ``robustness-out``).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from tqdm import tqdm


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="robustness-out", help="output directory (default: ./robustness-out)")
    parser.add_argument("--quick", action="store_true", help="small grid (4 payloads x 2 mode counts, 15 s moves)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--model",
        default="paper",
        metavar="FILE|paper",
        help="link of the truth rig: model file or physical-parameter file (TOML), or 'paper' (default)",
    )
    parser.add_argument(
        "--controller",
        metavar="FILE|paper|designed",
        help="controller studied: controller.toml, 'paper' (eqs. 22-27) or 'designed' (flexlink's robust design "
        "of --model); default 'paper' for the paper's link, 'designed' otherwise",
    )


def _json_clean(value: object) -> object:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_clean(v) for v in value]
    return value


def run(args: argparse.Namespace) -> int:
    from flexlink.analysis.robustness import default_grid, quick_grid, run_study
    from flexlink.analysis.robustness_report import markdown_report, poles_figure, settling_figure

    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    from flexlink.analysis.robustness_compare import side_by_side, side_by_side_lines, truth_physical
    from flexlink.config.controller_file import load_controller_parameters
    from flexlink.config.model_file import plant_from_model
    from flexlink.control.paper import paper_controller_parameters
    from flexlink.design.design import design_controller

    physical, ident, extras = truth_physical(args.model)
    designed = design_controller(ident, plant_from_model(ident, extras), extras.design, with_switching=False)
    choice = args.controller or ("paper" if args.model == "paper" else "designed")
    if choice == "paper":
        studied = paper_controller_parameters()
    elif choice == "designed":
        studied = designed.parameters
    else:
        studied = load_controller_parameters(choice)
    physical_arg = None if args.model == "paper" else physical
    grid = (quick_grid if args.quick else default_grid)(physical_arg, studied)
    controllers = {"paper (eqs. 22-27)": paper_controller_parameters(), "flexlink robust design": designed.parameters}
    if choice not in ("paper", "designed"):
        controllers[f"--controller {choice}"] = studied
    compare = side_by_side(physical, ident.n_modes, controllers)
    bar = tqdm(total=len(grid.cases) + 1, desc="robustness", unit="case", disable=args.no_progress)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.update(done - bar.n)

    start = time.perf_counter()
    study = run_study(grid, workers=args.workers, progress=progress)
    runtime = time.perf_counter() - start
    bar.close()
    (out / "robustness.json").write_text(
        json.dumps(
            _json_clean(study.as_dict() | {"runtime_s": runtime, "model": args.model, "controller": choice})
            | {"side_by_side": _json_clean(compare)},
            indent=1,
        ),
        encoding="utf-8",
    )
    for name, fig in (
        ("robustness_poles.png", poles_figure(study)),
        ("robustness_settling.png", settling_figure(study)),
    ):
        fig.savefig(out / name, dpi=110)
    text = markdown_report(study, runtime) + "\n" + "\n".join(side_by_side_lines(compare))
    (out / "robustness.md").write_text(text, encoding="utf-8")
    print(f"robustness study: {len(study.cases)} cases in {runtime:.1f} s -> {out}/robustness.md")
    return 0


def main() -> int:  # pragma: no cover - the CLI wires run() in
    parser = argparse.ArgumentParser(prog="flexlink robustness", description=__doc__)
    add_arguments(parser)
    return run(parser.parse_args())


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
