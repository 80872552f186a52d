"""``flexlink studio``: the interactive designer in the browser."""

from __future__ import annotations

import argparse
import copy
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", default="paper", help="model file, physical-parameter file or 'paper' (default)")
    parser.add_argument("--controller", type=Path, default=None, help="controller.toml to start from (default: design)")
    parser.add_argument("--port", type=int, default=5006, help="TCP port (default 5006; 0 picks a free one)")
    parser.add_argument("--out", type=Path, default=Path("studio-out"), help="where Save and Export C write")
    parser.add_argument(
        "--allow-remote",
        action="store_true",
        help="listen on every interface (default: 127.0.0.1 only); the page then needs the printed token",
    )


def run(args: argparse.Namespace) -> int:
    from flexlink.studio.server import serve
    from flexlink.studio.session import load_designer

    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port must be 0-65535, got {args.port}")
    if args.controller is not None and not args.controller.is_file():
        raise ValueError(f"--controller: no such file {args.controller}")
    if args.out.exists() and not args.out.is_dir():
        raise ValueError(f"--out must be a directory, but {args.out} is a file")
    what = f"the controller in {args.controller}" if args.controller else "the design defaults"
    print(f"flexlink studio: loading model {args.model} with {what} ...", flush=True)
    base = load_designer(args.model, args.controller)

    def ready(url: str) -> None:
        print(f"flexlink studio: open {url}  (Ctrl-C stops)", flush=True)

    try:
        serve(lambda: copy.copy(base), args.out, port=args.port, allow_remote=args.allow_remote, on_ready=ready)
    except OSError as exc:
        raise ValueError(f"--port {args.port}: cannot listen ({exc.strerror}); choose another port") from None
    return 0
