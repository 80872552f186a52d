"""CLI commands of the runtime: ``flexlink emulate`` and ``flexlink run``.

``flexlink.cli`` wires ``add_emulate_arguments/run_emulate`` and
``add_run_arguments/run_run``; ``python -m flexlink.runtime.commands {emulate,run} ...``
runs them without the main CLI. User errors are ``ValueError``s.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable

from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import ControllerParameters
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.runtime.loop import LOG_COLUMNS, OverrunPolicy, run_loop
from flexlink.sim.simulator import SensorModel, SetPoints


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="N",
        help="run under SCHED_FIFO priority N (1-99; needs CAP_SYS_NICE); default 0: normal scheduling",
    )


def add_emulate_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``flexlink emulate``."""
    parser.add_argument("--port", type=int, default=0, help="UDP port on 127.0.0.1 (0: a free port, printed)")
    parser.add_argument("--model", default="paper", help="plant: 'paper' (default) or a model file")
    parser.add_argument(
        "--truth",
        action="store_true",
        help="emulate the truth rig (flexlink.model.truth: 10 modes, friction, sensor noise)",
    )
    parser.add_argument("--sample-time", type=float, default=1e-3, dest="sample_time_s", help="seconds (1e-3)")
    parser.add_argument(
        "--hold-timeout",
        type=float,
        default=0.05,
        dest="hold_timeout_s",
        help="seconds the drive holds the last command when commands stop, then brakes (0.05)",
    )
    parser.add_argument("--duration", type=float, default=None, dest="duration_s", help="stop after S seconds")
    _add_common(parser)


def load_plant(model: str, truth: bool = False) -> tuple[FlexibleLinkPlant, SensorModel | None]:
    """The emulated plant and its sensor model: a model file or built-in name, or the truth rig.

    The truth rig (``flexlink.model.truth``: 10 modes, friction, sensor noise and
    quantisation) is emulated without its modelled computation delay: over UDP the loop's
    real delay takes its place.
    """
    if truth:
        if model != "paper":
            raise ValueError("--truth emulates the paper's truth rig; leave out --model")
        from flexlink.model.truth import truth_rig

        setup = truth_rig()
        return setup.plant, setup.sensors
    from flexlink.config.model_file import plant_from_model, resolve_model

    return plant_from_model(*resolve_model(model)), None


def run_emulate(args: argparse.Namespace) -> int:
    """``flexlink emulate``: serve the plant on udp://127.0.0.1:PORT until SIGTERM/SIGINT."""
    from flexlink.runtime.emulator import Emulator
    from flexlink.runtime.timing import reduce_timer_slack, set_realtime_priority

    if not 0 <= args.port < 65536:
        raise ValueError(f"--port must be between 0 and 65535, got {args.port}")
    if args.duration_s is not None and not args.duration_s > 0:
        raise ValueError(f"--duration must be a positive number of seconds, got {args.duration_s}")
    if not (math.isfinite(args.sample_time_s) and args.sample_time_s > 0):
        raise ValueError(f"--sample-time must be a positive number of seconds (1e-3: 1 kHz), got {args.sample_time_s}")
    plant, sensors = load_plant(args.model, args.truth)
    try:
        emulator = Emulator(plant, args.sample_time_s, args.port, sensors=sensors, hold_timeout_s=args.hold_timeout_s)
    except OSError as exc:  # EADDRINUSE and friends: the port, not the plant
        raise ValueError(
            f"--port {args.port}: cannot listen on 127.0.0.1 ({exc.strerror}); "
            "stop the program using it, or pass --port 0 for a free port"
        ) from None
    try:
        set_realtime_priority(args.rt_priority)
        reduce_timer_slack()
        emulator.install_signal_handlers()
        host, port = emulator.address
        print(
            f"flexlink emulate: {plant.name} plant at {1 / emulator.sample_time_s:g} Hz on udp://{host}:{port}",
            flush=True,
        )
        report = emulator.serve(args.duration_s)
    finally:
        emulator.close()
    print(report.format(), flush=True)
    return 0


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``flexlink run``."""
    parser.add_argument("--rig", required=True, help="udp://127.0.0.1:PORT (a running emulator or rig) or sim")
    parser.add_argument("--controller", default=None, help="controller file (default: the paper's controller)")
    parser.add_argument(
        "--setpoints",
        default="0.5",
        help="tip set-point in rad (0.5), or time:angle pairs such as 0:0.5,10:0 (s:rad)",
    )
    parser.add_argument("--duration", type=float, default=8.0, dest="duration_s", help="seconds (8)")
    parser.add_argument("--log", default=None, help="write the experiment log (Arrow IPC stream) to FILE")
    parser.add_argument("--flush-interval", type=float, default=0.1, dest="flush_interval_s", help="log, s (0.1)")
    parser.add_argument(
        "--overrun", choices=[p.value for p in OverrunPolicy], default="skip", help="overrun policy (skip)"
    )
    parser.add_argument("--model", default="paper", help="plant of --rig sim: 'paper' or a model file")
    parser.add_argument("--fast", action="store_true", help="--rig sim only: as fast as possible, not real time")
    parser.add_argument("--spin", type=float, default=200.0, dest="spin_us", help="spin before each deadline, us")
    parser.add_argument(
        "--status",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="live status line (default: when stderr is a terminal)",
    )
    parser.add_argument("--allow-remote", action="store_true", help="allow a non-loopback rig address")
    parser.add_argument(
        "--strict", action="store_true", help="refuse a --controller designed for another --model (default: warn)"
    )
    _add_common(parser)


def parse_setpoints(text: str, model: str | None = None) -> SetPoints:
    """``"0.5"`` -> 0.5; ``"0:0.5,10:0"`` -> ``[(0, 0.5), (10, 0)]`` (``flexlink.config.setpoints``).

    With ``model``, angles beyond that model's set-point range are refused.
    """
    from flexlink.config.setpoints import parse_setpoints as parse

    if model is None:
        pairs = parse(text)
    else:
        from flexlink.config.model_file import resolve_model, setpoint_range

        pairs = parse(text, *setpoint_range(resolve_model(model)[1]))
    return pairs[0][1] if ":" not in text else pairs


def load_controller(path: str | None, model: str = "paper", strict: bool = False) -> ControllerParameters:
    """The ``--controller`` file (warned or, with ``strict``, refused if designed for another model)."""
    if path is None:
        from flexlink.control.paper import paper_controller_parameters

        print("flexlink: no --controller given: using the paper's controller (eqs. 22-27)", flush=True)
        return paper_controller_parameters()
    from flexlink.config.controller_file import warn_if_other_model

    return warn_if_other_model(path, model, strict)


def run_run(args: argparse.Namespace) -> int:
    """``flexlink run``: the controller against a rig in real time; prints the run's report."""
    from flexlink.runtime.adapters import SafetyController
    from flexlink.runtime.status import StatusLine
    from flexlink.runtime.timing import RealTimeClock, VirtualClock, set_realtime_priority

    setpoints = parse_setpoints(args.setpoints, args.model)
    params = load_controller(args.controller, args.model, args.strict)
    ts = params.sample_time_s
    if not (math.isfinite(args.duration_s) and args.duration_s > 0):
        raise ValueError(f"--duration must be a positive number of seconds, got {args.duration_s}")
    if args.rig == "sim":
        from flexlink.runtime.sim_rig import SimRig

        plant, sensors = load_plant(args.model)
        rig = SimRig(plant, ts, sensors)
    elif args.rig.startswith("udp://"):
        from flexlink.runtime.addresses import parse_udp_url
        from flexlink.runtime.udp_rig import UdpRig

        if args.fast:
            raise ValueError("--fast works with --rig sim only: a UDP rig runs in real time")
        rig = UdpRig(*parse_udp_url(args.rig, args.allow_remote), sample_time_s=ts)
    else:
        raise ValueError(f"--rig must be sim or udp://127.0.0.1:PORT, got {args.rig!r}")
    controller = SafetyController(TwoStageController(params))
    clock = VirtualClock() if args.fast else RealTimeClock(spin_s=args.spin_us * 1e-6)
    status = StatusLine() if StatusLine.wanted(args.status) else None
    log = None
    if args.log:
        from flexlink.runtime.log import ExperimentLog

        meta = {
            "flexlink.rig": rig.describe(),
            "flexlink.sample_time_s": repr(ts),
            "flexlink.setpoints": args.setpoints,
        }
        log = ExperimentLog(args.log, LOG_COLUMNS, args.flush_interval_s, metadata=meta)
    print(
        f"flexlink run: safety-supervised two-stage controller on {rig.describe()} for {args.duration_s:g} s",
        flush=True,
    )
    try:
        set_realtime_priority(args.rt_priority)
        report = run_loop(rig, controller, setpoints, args.duration_s, clock, args.overrun, log, status)
    except ConnectionError as exc:
        raise ValueError(str(exc)) from None
    finally:
        if log is not None and not log.closed:
            log.close()
    print(report.format(), flush=True)
    if args.log:
        print(f"log: {args.log} ({log.rows_written} rows)", flush=True)
    return 1 if report.fault or report.interrupted else 0


def run_parsed(
    parser: argparse.ArgumentParser, run: Callable[[argparse.Namespace], int], argv: list[str] | None
) -> int:
    """Parse ``argv`` and ``run``; a ``ValueError`` becomes a one-line message and exit code 2."""
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def main(argv: list[str] | None = None) -> int:
    """``python -m flexlink.runtime.commands emulate|run ...``: the two commands without the main CLI."""
    parser = argparse.ArgumentParser(prog="python -m flexlink.runtime.commands")
    sub = parser.add_subparsers(dest="command", required=True)
    add_emulate_arguments(sub.add_parser("emulate", help="serve the plant emulator on 127.0.0.1"))
    add_run_arguments(sub.add_parser("run", help="run the controller against a rig"))
    return run_parsed(parser, lambda args: run_emulate(args) if args.command == "emulate" else run_run(args), argv)


if __name__ == "__main__":
    sys.exit(main())
