"""Start-up time of the command line: ``python bench/cli_startup.py [--runs N]``.

Measures, in one run on this machine, the wall time of

1. ``python -c pass`` (the interpreter alone: the floor),
2. ``python -m flexlink.cli --help`` (what ``flexlink --help`` runs),
3. ``python -m flexlink.cli --version``,
4. ``python -c "import flexlink"`` (the package's lazy top level),

each as the median of ``--runs`` fresh processes, and prints the medians, the cost over
the interpreter, and whether ``flexlink --help`` is under the 0.5 s target.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

TARGET_S = 0.5
CASES = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "flexlink --help": [sys.executable, "-m", "flexlink.cli", "--help"],
    "flexlink --version": [sys.executable, "-m", "flexlink.cli", "--version"],
    "import flexlink": [sys.executable, "-c", "import flexlink"],
}


def wall_times(argv: list[str], runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - start)
    return times


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=9, help="processes per case (default 9)")
    args = parser.parse_args(argv)
    wall_times(CASES["flexlink --help"], 1)  # warm the file cache and the bytecode
    medians = {name: statistics.median(wall_times(cmd, args.runs)) for name, cmd in CASES.items()}
    floor = medians["python -c pass"]
    print(f"{'case':22s} {'median [s]':>10s} {'over python [s]':>16s}   ({args.runs} runs each)")
    for name, median in medians.items():
        print(f"{name:22s} {median:10.3f} {median - floor:16.3f}")
    help_s = medians["flexlink --help"]
    verdict = "met" if help_s < TARGET_S else "NOT met"
    print(f"flexlink --help: {help_s:.3f} s = {help_s / floor:.1f} x python -c pass; target < {TARGET_S} s {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
