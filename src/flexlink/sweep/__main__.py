"""``python -m flexlink.sweep SPEC.toml ...``: the sweep command without the main CLI."""

from __future__ import annotations

import argparse
import sys

from flexlink.sweep.commands import add_arguments, run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m flexlink.sweep", description="Run a parameter sweep.")
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
