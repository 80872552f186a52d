"""``flexlink sweep SPEC.toml [--out DIR] [--scheduler ADDRESS] [--resume]`` (the CLI edge)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from flexlink.sweep.runner import SweepReport

DEFAULT_OUT = Path("flexlink-out")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("spec", type=Path, metavar="SPEC.toml", help="sweep specification (see docs/sweeps.md)")
    parser.add_argument(
        "--out", type=Path, metavar="DIR", help=f"output directory (default: {DEFAULT_OUT}/sweep-<spec file name>)"
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on a Dask distributed cluster, e.g. tcp://127.0.0.1:8786 (default: local processes)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="require DIR to hold an interrupted sweep of this spec and finish it "
        "(without the flag, such a sweep is resumed automatically)",
    )
    parser.add_argument(
        "--workers", type=int, default=2, metavar="N", help="local processes (default 2; 1: in process)"
    )
    parser.add_argument(
        "--chunk-size", type=int, metavar="N", help="cases per chunk (default: spec, else ~1%% of cases)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


class _ProgressBar:
    """The runner's ``progress(done, total)`` callback drawn with tqdm (on stderr)."""

    def __init__(self, disable: bool) -> None:
        self.disable = disable
        self.bar = None

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="case", desc="sweep", disable=self.disable, file=sys.stderr)
        else:
            self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _report(report: SweepReport) -> str:
    s = report.summary
    lines = [
        f"sweep '{s['name']}': {report.n_cases} cases ({report.n_previously_done} already done, "
        f"{report.n_computed} computed, {report.n_failed} failed) in {report.elapsed_s:.1f} s on {report.executor}",
        f"results: {report.results_path}",
        f"summary: {report.out_dir / 'summary.md'}",
    ]
    for name, stats in s["metrics"].items():  # type: ignore[union-attr]
        if stats["n"]:
            lines.append(
                f"  {name:20s} median {stats['median']:.4g}  [p05 {stats['p05']:.4g}, p95 {stats['p95']:.4g}]"
                + (f"  ({stats['n_nan']} nan)" if stats["n_nan"] else "")
            )
        else:
            lines.append(f"  {name:20s} nan in every case")
    for item in s["failures"][:5]:  # type: ignore[index]
        lines.append(f"  failed {item['case_id']}: {item['error'].splitlines()[0][:200]}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from flexlink.config.paths import check_output_dir
    from flexlink.sweep.runner import SweepIncomplete, run_sweep
    from flexlink.sweep.spec import load_spec

    out = check_output_dir(args.out if args.out is not None else DEFAULT_OUT / f"sweep-{Path(args.spec).stem}")
    spec = load_spec(args.spec)
    bar = _ProgressBar(disable=args.no_progress)
    try:
        report = run_sweep(
            spec,
            out,
            scheduler=args.scheduler,
            n_workers=args.workers,
            chunk_size=args.chunk_size,
            resume=args.resume,
            progress=bar,
        )
    except SweepIncomplete as exc:
        bar.close()
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        bar.close()
        print(f"interrupted: finished chunks are saved in {out}; run the same command to resume", file=sys.stderr)
        return 130
    bar.close()
    print(_report(report))
    return 0
