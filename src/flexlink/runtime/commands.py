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


def _add_key(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--key",
        default=None,
        metavar="FILE",
        help="shared session key (default: $FLEXLINK_KEY_FILE or ~/.config/flexlink/rig.key; "
        "`flexlink emulate` creates it, mode 0600)",
    )


def _add_safety(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--safety",
        default=None,
        metavar="FILE",
        help="safety limits: a [safety] table (default: the controller file's [safety] table, else the defaults)",
    )


def add_emulate_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``flexlink emulate``."""
    parser.add_argument("--port", type=int, default=0, help="UDP port on 127.0.0.1 (0: a free port, printed)")
    parser.add_argument("--model", default="paper", help="plant: 'paper' (default) or a model file")
    parser.add_argument(
        "--truth", action="store_true", help="emulate the truth rig of the model (modes, friction, sensor noise)"
    )
    parser.add_argument("--sample-time", type=float, default=1e-3, dest="sample_time_s", help="seconds (1e-3)")
    parser.add_argument(
        "--controller", default=None, help="controller file the rig-side loop runs (default: the paper's)"
    )
    parser.add_argument(
        "--strict", action="store_true", help="refuse a --controller designed for another --model (default: warn)"
    )
    parser.add_argument(
        "--hold-timeout",
        type=float,
        default=None,
        dest="hold_timeout_s",
        help="seconds the drive holds the last command when commands stop, then brakes "
        "(default: the [safety] table's hold_timeout_s, 0.05)",
    )
    parser.add_argument(
        "--rig-loop",
        choices=["c", "python"],
        default="c",
        help="rig-side loop: the exported C compiled at start and loaded with ctypes (default; falls back to "
        "python without a C compiler) or the Python controller",
    )
    parser.add_argument("--duration", type=float, default=None, dest="duration_s", help="stop after S seconds")
    _add_key(parser)
    _add_safety(parser)
    _add_common(parser)


def load_plant(model: str, truth: bool = False) -> tuple[FlexibleLinkPlant, SensorModel | None]:
    """The emulated plant and its sensor model: a model file or built-in name, or its truth rig.

    The truth rig (``flexlink.model.truth``: the model's modes plus unmodelled ones,
    friction, sensor noise and quantisation) is emulated without its modelled
    computation delay: over UDP the loop's real delay takes its place.
    """
    from flexlink.config.model_file import plant_from_model, resolve_model

    if truth:
        from flexlink.runtime.truth_plant import truth_plant

        return truth_plant(model)
    return plant_from_model(*resolve_model(model)), None


def load_safety(safety_path: str | None, controller_path: str | None):
    """``SafetySettings`` from ``--safety FILE``, else the controller file's ``[safety]`` table."""
    from flexlink.config.safety_file import SafetySettings, load_safety_settings

    if safety_path is not None:
        return load_safety_settings(safety_path)
    if controller_path is not None:
        return load_safety_settings(controller_path)
    return SafetySettings()


def _key(path: str | None, create: bool) -> bytes:
    from flexlink.runtime.keys import default_key_path, load_key, load_or_create_key

    key_path = path if path is not None else default_key_path()
    if not create:
        return load_key(key_path)
    key, created = load_or_create_key(key_path)
    if created:
        print(f"flexlink emulate: created the session key {key_path} (mode 0600)", flush=True)
    return key


def _controller_label(path: str | None, params: ControllerParameters) -> str:
    from pathlib import Path

    return Path(path).name if path else "paper controller"


def run_emulate(args: argparse.Namespace) -> int:
    """``flexlink emulate``: serve the plant on udp://127.0.0.1:PORT until SIGTERM/SIGINT."""
    from flexlink.runtime.emulator import Emulator
    from flexlink.runtime.rig_loop import RigLoop
    from flexlink.runtime.timing import reduce_timer_slack, set_realtime_priority

    if not 0 <= args.port < 65536:
        raise ValueError(f"--port must be between 0 and 65535, got {args.port}")
    if args.duration_s is not None and not args.duration_s > 0:
        raise ValueError(f"--duration must be a positive number of seconds, got {args.duration_s}")
    if not (math.isfinite(args.sample_time_s) and args.sample_time_s > 0):
        raise ValueError(f"--sample-time must be a positive number of seconds (1e-3: 1 kHz), got {args.sample_time_s}")
    plant, sensors = load_plant(args.model, args.truth)
    params = load_controller(args.controller, args.model, args.strict)
    settings = load_safety(args.safety, args.controller)
    hold = settings.hold_timeout_s if args.hold_timeout_s is None else args.hold_timeout_s
    label = _controller_label(args.controller, params)
    key = _key(args.key, create=True)

    def rig_loop() -> RigLoop:
        return RigLoop(params, settings.config, label)

    rig_loop_ok = math.isclose(params.sample_time_s, args.sample_time_s, rel_tol=1e-9)
    factory, engine = rig_loop, "Python"
    if rig_loop_ok and args.rig_loop == "c":
        from flexlink.runtime.rig_loop_c import compile_c_rig_loop

        try:
            factory, engine = compile_c_rig_loop(params, settings.config, label, plant), "exported C"
        except RuntimeError as exc:
            print(f"flexlink emulate: {exc}; the rig-side loop runs in Python", flush=True)
    try:
        emulator = Emulator(
            plant, args.sample_time_s, args.port, sensors=sensors, hold_timeout_s=hold, key=key,
            session_timeout_s=settings.session_timeout_s, rig_loop=factory if rig_loop_ok else None,
        )  # fmt: skip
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
            f"flexlink emulate: {plant.name} plant at {1 / emulator.sample_time_s:g} Hz on udp://{host}:{port}"
            + (f", rig-side loop: {label} ({engine})" if rig_loop_ok else ", host-side loops only"),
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
    parser.add_argument("--duration", type=float, default=None, dest="duration_s",
                        help="seconds (default: 8 s after the last set-point)")  # fmt: skip
    parser.add_argument(
        "--loop",
        choices=["rig", "host"],
        default=None,
        help="rig: the rig runs the 1 kHz loop, the host streams set-points (default for udp://); "
        "host: the host runs the loop and sends a command per sample (the only choice for --rig sim)",
    )
    parser.add_argument("--log", default=None, help="write the experiment log (Arrow IPC stream) to FILE")
    parser.add_argument("--flush-interval", type=float, default=0.1, dest="flush_interval_s", help="log, s (0.1)")
    parser.add_argument(
        "--overrun", choices=[p.value for p in OverrunPolicy], default="skip", help="host loop: overrun policy (skip)"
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
    _add_key(parser)
    _add_safety(parser)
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


def _open_log(args: argparse.Namespace, columns, meta: dict[str, str]):
    if not args.log:
        return None
    try:
        from flexlink.runtime.log import ExperimentLog
    except ImportError:
        raise ValueError("--log needs pyarrow: pip install pyarrow (or flexlink[sweep])") from None
    if not (math.isfinite(args.flush_interval_s) and args.flush_interval_s > 0):
        raise ValueError(f"--flush-interval must be a positive number of seconds, got {args.flush_interval_s}")
    return ExperimentLog(args.log, columns, args.flush_interval_s, metadata=meta)


def _run_logged(run, args: argparse.Namespace, log):
    """``run()`` at the requested real-time priority, the log closed whatever happens; prints the report."""
    from flexlink.runtime.timing import set_realtime_priority

    try:
        set_realtime_priority(args.rt_priority)
        report = run()
    except ConnectionError as exc:
        raise ValueError(str(exc)) from None
    finally:
        if log is not None and not log.closed:
            log.close()
    print(report.format(), flush=True)
    if log is not None:
        print(f"log: {args.log} ({log.rows_written} rows)", flush=True)
    return report


def _duration(args: argparse.Namespace, setpoints: SetPoints) -> float:
    if args.duration_s is None:
        from flexlink.sim.simulator import normalise_setpoints

        return normalise_setpoints(setpoints)[-1][0] + 8.0
    if not (math.isfinite(args.duration_s) and args.duration_s > 0):
        raise ValueError(f"--duration must be a positive number of seconds, got {args.duration_s}")
    return float(args.duration_s)


def run_run(args: argparse.Namespace) -> int:
    """``flexlink run``: the controller against a rig in real time; prints the run's report."""
    from flexlink.runtime.status import StatusLine

    setpoints = parse_setpoints(args.setpoints, args.model)
    duration_s = _duration(args, setpoints)
    params = load_controller(args.controller, args.model, args.strict)
    settings = load_safety(args.safety, args.controller)
    loop = args.loop or ("host" if args.rig == "sim" else "rig")
    if args.rig == "sim" and loop == "rig":
        raise ValueError("--loop rig needs a rig that runs the loop (udp://...); --rig sim runs --loop host")
    status = StatusLine() if StatusLine.wanted(args.status) else None
    label = _controller_label(args.controller, params)
    if loop == "rig":
        if not args.rig.startswith("udp://"):
            raise ValueError(f"--rig must be sim or udp://127.0.0.1:PORT, got {args.rig!r}")
        if args.fast:
            raise ValueError("--fast works with --rig sim only: a UDP rig runs in real time")
        from flexlink.runtime.addresses import parse_udp_url
        from flexlink.runtime.remote import REMOTE_LOG_COLUMNS, run_remote
        from flexlink.runtime.udp_rig import UdpSession

        link = UdpSession(*parse_udp_url(args.rig, args.allow_remote), key=_key(args.key, create=False))
        meta = {"flexlink.rig": args.rig, "flexlink.loop": "rig", "flexlink.setpoints": args.setpoints,
                "flexlink.sample_time_s": repr(params.sample_time_s)}  # fmt: skip
        log = _open_log(args, REMOTE_LOG_COLUMNS, meta)
        print(f"flexlink run: set-points to the rig-side loop on {args.rig} for {duration_s:g} s", flush=True)
        report = _run_logged(
            lambda: run_remote(
                link, params.sample_time_s, setpoints, duration_s, log, status, decimation=settings.telemetry_decimation
            ),
            args,
            log,
        )
        return 0 if report.ok else 1
    return _run_host_loop(args, params, settings, setpoints, duration_s, status, label)


def _run_host_loop(args, params, settings, setpoints, duration_s, status, label) -> int:
    from flexlink.runtime.adapters import SafetyController
    from flexlink.runtime.timing import RealTimeClock, VirtualClock

    ts = params.sample_time_s
    if args.rig == "sim":
        from flexlink.runtime.sim_rig import SimRig

        plant, sensors = load_plant(args.model)
        rig = SimRig(plant, ts, sensors)
    elif args.rig.startswith("udp://"):
        from flexlink.runtime.addresses import parse_udp_url
        from flexlink.runtime.udp_rig import UdpRig

        if args.fast:
            raise ValueError("--fast works with --rig sim only: a UDP rig runs in real time")
        rig = UdpRig(*parse_udp_url(args.rig, args.allow_remote), sample_time_s=ts, key=_key(args.key, create=False))
    else:
        raise ValueError(f"--rig must be sim or udp://127.0.0.1:PORT, got {args.rig!r}")
    controller = SafetyController(
        TwoStageController(params), settings.config, settings.theta_m_rate_max_rad_s, settings.theta_m_accel_max_rad_s2
    )
    clock = VirtualClock() if args.fast else RealTimeClock(spin_s=args.spin_us * 1e-6)
    meta = {"flexlink.rig": rig.describe(), "flexlink.loop": "host", "flexlink.sample_time_s": repr(ts),
            "flexlink.setpoints": args.setpoints, "flexlink.controller": label}  # fmt: skip
    log = _open_log(args, LOG_COLUMNS, meta)
    print(
        f"flexlink run: safety-supervised two-stage controller ({label}) on {rig.describe()} for {duration_s:g} s",
        flush=True,
    )
    report = _run_logged(
        lambda: run_loop(rig, controller, setpoints, duration_s, clock, args.overrun, log, status, label=label),
        args,
        log,
    )
    return 1 if report.fault or report.interrupted or report.safe_stops else 0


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
