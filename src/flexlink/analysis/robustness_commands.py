"""``flexlink robustness [--out DIR] [--quick] [--workers N]``: the payload / spillover study.

Writes ``robustness.json``, ``robustness.md``, ``robustness_poles.png`` and
``robustness_settling.png`` to ``--out`` (default ``robustness``).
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
    grid = quick_grid() if args.quick else default_grid()
    bar = tqdm(total=len(grid.cases) + 1, desc="robustness", unit="case", disable=args.no_progress)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.update(done - bar.n)

    start = time.perf_counter()
    study = run_study(grid, workers=args.workers, progress=progress)
    runtime = time.perf_counter() - start
    bar.close()
    (out / "robustness.json").write_text(
        json.dumps(_json_clean(study.as_dict() | {"runtime_s": runtime}), indent=1), encoding="utf-8"
    )
    for name, fig in (
        ("robustness_poles.png", poles_figure(study)),
        ("robustness_settling.png", settling_figure(study)),
    ):
        fig.savefig(out / name, dpi=110)
    (out / "robustness.md").write_text(markdown_report(study, runtime), encoding="utf-8")
    print(f"robustness study: {len(study.cases)} cases in {runtime:.1f} s -> {out}/robustness.md")
    return 0


def main() -> int:  # pragma: no cover - the CLI wires run() in
    parser = argparse.ArgumentParser(prog="flexlink robustness", description=__doc__)
    add_arguments(parser)
    return run(parser.parse_args())


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
