"""Real-time loop benchmark: ``flexlink emulate`` + the run loop over UDP on loopback at 1 kHz.

Starts the emulator as its own process on 127.0.0.1 (a free port), runs the
safety-supervised paper controller against it for ``--duration`` seconds (default 60:
four 0.5 rad moves, each with both stages) and prints the loop's lateness and
execution-time statistics next to the 500 us p99 target, the emulator's own tick
statistics, and the conditions: load average and how busy the cores were (our two
processes and everything else).

    python bench/rt_loop.py                     # 60 s, normal scheduling
    python bench/rt_loop.py --rt-priority 10    # both processes under SCHED_FIFO
    python bench/rt_loop.py --duration 6        # one move
    python bench/rt_loop.py --keep-running      # timing only: overruns and lost packets do not fault
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time

from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.control.safety import SafetyConfig
from flexlink.runtime.adapters import SafetyController
from flexlink.runtime.commands import parse_setpoints
from flexlink.runtime.log import ExperimentLog
from flexlink.runtime.loop import LOG_COLUMNS, run_loop
from flexlink.runtime.timing import RealTimeClock, set_realtime_priority
from flexlink.runtime.udp_rig import UdpRig

TARGET_P99_S = 500e-6


def cpu_ticks() -> tuple[int, int]:
    """(busy, total) jiffies of all cores from /proc/stat."""
    with open("/proc/stat") as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    idle = fields[3] + fields[4]
    return sum(fields) - idle, sum(fields)


def process_ticks(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as f:
        parts = f.read().rsplit(")", 1)[1].split()
    return int(parts[11]) + int(parts[12])  # utime + stime


def start_emulator(rt_priority: int) -> tuple[subprocess.Popen, int]:
    cmd = [sys.executable, "-m", "flexlink.runtime.emulator", "--port", "0", "--rt-priority", str(rt_priority)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = proc.stdout.readline()
    match = re.search(r"udp://127\.0\.0\.1:(\d+)", line)
    if not match:
        proc.kill()
        raise SystemExit(f"emulator did not start: {line!r}{proc.stdout.read()}")
    return proc, int(match.group(1))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds (60)")
    parser.add_argument("--setpoints", default=None, help="default: 0.5 rad moves every 15 s, back and forth")
    parser.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority of both processes (0: off)")
    parser.add_argument("--log", default=None, help="also write the experiment log to FILE")
    parser.add_argument(
        "--keep-running",
        action="store_true",
        help="timing only: the safety supervisor tolerates any number of overruns and lost packets "
        "and a fault does not end the run (default: the real safety limits)",
    )
    args = parser.parse_args()
    if args.setpoints is None:
        moves = [f"{t:g}:{0.5 if i % 2 == 0 else 0.0}" for i, t in enumerate(range(0, int(args.duration), 15))]
        args.setpoints = ",".join(moves) if len(moves) > 1 else "0.5"
    params = paper_controller_parameters()
    emulator, port = start_emulator(args.rt_priority)
    try:
        set_realtime_priority(args.rt_priority)
        rig = UdpRig("127.0.0.1", port, params.sample_time_s)
        config = SafetyConfig(max_lost=10**9, max_overruns=10**9) if args.keep_running else None
        controller = SafetyController(TwoStageController(params), config)
        log = ExperimentLog(args.log, LOG_COLUMNS) if args.log else None
        load0 = os.getloadavg()
        busy0, total0 = cpu_ticks()
        own0 = process_ticks(os.getpid()) + process_ticks(emulator.pid)
        t_start = time.monotonic()
        report = run_loop(
            rig,
            controller,
            parse_setpoints(args.setpoints),
            args.duration,
            RealTimeClock(),
            log=log,
            fault_hold_s=1e9 if args.keep_running else 0.1,
        )
        wall = time.monotonic() - t_start
        busy1, total1 = cpu_ticks()
        own1 = process_ticks(os.getpid()) + process_ticks(emulator.pid)
        load1 = os.getloadavg()
    finally:
        emulator.terminate()
        try:
            emu_out, _ = emulator.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            emulator.kill()
            emu_out, _ = emulator.communicate()
    ncpu = os.cpu_count() or 1
    busy = (busy1 - busy0) / max(1, total1 - total0) * 100
    own = (own1 - own0) / os.sysconf("SC_CLK_TCK") / wall / ncpu * 100
    s = report.stats
    rate = 1 / params.sample_time_s
    print(f"rt_loop: {args.duration:g} s over UDP loopback at {rate:g} Hz, setpoints {args.setpoints}")
    print(
        f"conditions: {ncpu} cores, load average {load0[0]:.2f} -> {load1[0]:.2f}, cores {busy:.0f} % busy "
        f"(this benchmark {own:.0f} %, others {busy - own:.0f} %), "
        f"scheduling {'SCHED_FIFO ' + str(args.rt_priority) if args.rt_priority else 'normal (CFS)'}"
    )
    print(report.format())
    print(emu_out.strip())
    ran_s = (s.cycles + s.skipped) * params.sample_time_s
    ratio = s.lateness_p99_s / TARGET_P99_S
    if ran_s < 0.999 * args.duration:
        verdict = f"run ended after {ran_s:.3f} s of {args.duration:g} s: no verdict"
    else:
        verdict = "met" if ratio < 1 else "NOT met"
    print(f"p99 lateness {s.lateness_p99_s * 1e6:.1f} us vs target 500 us: ratio {ratio:.3f} ({verdict})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
