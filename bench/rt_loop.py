"""Real-time benchmark: ``flexlink emulate`` + ``flexlink run`` over UDP on 127.0.0.1, repeated.

Each run starts the emulator (its own process, a free port, a temporary key) and
``flexlink run --setpoints 0:0.5,8:0.2,16:-0.3`` (three moves, 24 s) against it, with
the rig-side loop (default) or the host-side loop (``--loop host``), and reads both
processes' reports: moves completed with both stages, the rig-side loop's tick
lateness (the emulator's tick statistics), the host's telemetry loss, both sides'
rejected counters. ``--load-pytest`` keeps a parallel pytest run going the whole time
(the load the acceptance test asks for); the load average is printed per run.

    python bench/rt_loop.py                    # 10 runs, rig-side loop
    python bench/rt_loop.py --runs 3 --loop host --load-pytest
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

SETPOINTS = "0:0.5,8:0.2,16:-0.3"
ROOT = Path(__file__).resolve().parent.parent


def start_emulator(key: Path, extra: list[str]) -> tuple[subprocess.Popen, int]:
    cmd = [sys.executable, "-m", "flexlink.runtime.emulator", "--port", "0", "--key", str(key), *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for _ in range(3):
        line = proc.stdout.readline()
        match = re.search(r"udp://127\.0\.0\.1:(\d+)", line)
        if match:
            return proc, int(match.group(1))
    proc.kill()
    raise SystemExit(f"emulator did not start: {line!r}")


def one_run(loop: str, key: Path, duration_s: float | None, extra: list[str]) -> dict[str, object]:
    emulator, port = start_emulator(key, extra)
    cmd = [sys.executable, "-m", "flexlink.runtime.commands", "run", "--rig", f"udp://127.0.0.1:{port}",
           "--key", str(key), "--setpoints", SETPOINTS, "--loop", loop, "--no-status"]  # fmt: skip
    if duration_s is not None:
        cmd += ["--duration", str(duration_s)]
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    finally:
        emulator.send_signal(signal.SIGTERM)
        emu_out = emulator.communicate(timeout=30)[0]
    out = run.stdout + run.stderr
    result: dict[str, object] = {"rc": run.returncode, "load": os.getloadavg()[0]}
    if m := re.search(r"moves completed (\d+) of (\d+)", out):
        result["moves"] = (int(m.group(1)), int(m.group(2)))
    elif m := re.search(r"stages: (.*)", out):
        result["moves"] = (m.group(1).count("DONE"), 3)
    if m := re.search(r"loss ([\d.]+) %, longest gap ([\d.]+) ms", out):
        result["telemetry_loss_pct"], result["gap_ms"] = float(m.group(1)), float(m.group(2))
    if m := re.search(r"lateness median ([\d.]+) us, p99 ([\d.]+) us, max ([\d.]+) us", emu_out):
        result["tick_us"] = tuple(float(x) for x in m.groups())
    if m := re.search(r"rejected datagrams: (.*)", out):
        result["rejected"] = m.group(1)
    if run.returncode != 0:
        result["error"] = " | ".join(out.strip().splitlines()[-9:])
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--loop", choices=["rig", "host"], default="rig")
    parser.add_argument("--duration", type=float, default=None, help="seconds per run (default: 24)")
    parser.add_argument("--load-pytest", action="store_true", help="keep a parallel pytest run going")
    parser.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority of the emulator")
    args = parser.parse_args()
    extra = ["--rt-priority", str(args.rt_priority)] if args.rt_priority else []
    load = None
    if args.load_pytest:
        tests = "tests/test_safety.py tests/test_kernel.py tests/test_blocks.py"
        loop = f"while true; do {sys.executable} -m pytest -q -x -p no:cacheprovider {tests}; done"
        load = subprocess.Popen(
            ["bash", "-c", loop],
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
        )  # fmt: skip
    ok = 0
    try:
        with tempfile.TemporaryDirectory() as tmp:
            key = Path(tmp) / "rig.key"
            for i in range(args.runs):
                r = one_run(args.loop, key, args.duration, extra)
                done, total = r.get("moves", (0, 3))
                ok += done == total == 3 and r["rc"] == 0
                tick = r.get("tick_us", (float("nan"),) * 3)
                print(
                    f"run {i + 1}: rc {r['rc']}, moves {done}/{total}, load {r['load']:.1f}, "
                    f"rig tick lateness median/p99/max {tick[0]:.0f}/{tick[1]:.0f}/{tick[2]:.0f} us, "
                    f"telemetry loss {r.get('telemetry_loss_pct', float('nan')):.1f} % "
                    f"(longest gap {r.get('gap_ms', float('nan')):.0f} ms), rejected: {r.get('rejected', '?')}"
                    + (f", error: {r['error']}" if "error" in r else ""),
                    flush=True,
                )
    finally:
        if load is not None:
            os.killpg(load.pid, signal.SIGTERM)
            load.wait(timeout=30)
    print(f"{args.loop}-side loop: {ok} of {args.runs} runs completed all three moves with both stages")
    return 0


if __name__ == "__main__":
    sys.exit(main())
