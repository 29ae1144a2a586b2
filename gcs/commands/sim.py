"""`gcs sim`: the simulator alone, serving its endpoints until stopped.

AmigoBots speak ARCOS on TCP ports from 8101 (like MobileSim) or on ptys; aircraft sit behind
a simulated CommBox on a TCP port and/or a pty. Everything binds to 127.0.0.1 by default.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from gcs.commands import common
from gcs.commands.common import UsageError, Whole

MAX_ROBOTS = 256
"""AmigoBots one `gcs sim` serves, each on its own port or pty."""
MAX_AIRCRAFT = 16
"""Aircraft behind one simulated CommBox (addresses 1..N)."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sim",
        help="serve simulated AmigoBots (ARCOS) and aircraft (CommBox, MAVLink)",
        description="Run the simulator alone until Ctrl-C: AmigoBots on ARCOS TCP ports "
        "(first 8101, like MobileSim) or ptys, aircraft behind a CommBox on a TCP port or pty, "
        "or as ArduPlane-like MAVLink vehicles on a TCP port.",
    )
    p.add_argument(
        "--robots",
        type=Whole(0, MAX_ROBOTS, "a number of robots"),
        default=0,
        metavar="N",
        help=f"number of AmigoBots, 0 to {MAX_ROBOTS} (default 0)",
    )
    p.add_argument(
        "--port",
        type=Whole(0, 65535, "a TCP port"),
        default=8101,
        metavar="P",
        help="TCP port of robot 1; robot k gets P+k-1 (default 8101; 0: any free ports)",
    )
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to bind (default 127.0.0.1; other addresses expose the "
        "simulator to the network)",
    )
    p.add_argument(
        "--subclass",
        choices=("amigo-sh", "amigo"),
        default="amigo-sh",
        help="robot subclass reported in the handshake (default amigo-sh)",
    )
    p.add_argument(
        "--pty",
        action="store_true",
        help="serve each robot on a pty instead of TCP (prints the device paths)",
    )
    p.add_argument(
        "--aircraft",
        type=Whole(0, MAX_AIRCRAFT, "a number of aircraft"),
        default=0,
        metavar="N",
        help=f"number of aircraft (addresses 1..N), 0 to {MAX_AIRCRAFT} (default 0)",
    )
    p.add_argument(
        "--commbox-port",
        type=Whole(0, 65535, "a TCP port"),
        metavar="P",
        help="CommBox TCP port (0: any free port; default: none)",
    )
    p.add_argument(
        "--commbox-pty",
        action="store_true",
        help="serve the CommBox on a pty (prints the device path)",
    )
    p.add_argument(
        "--mavlink-port",
        type=Whole(0, 65535, "a TCP port"),
        metavar="P",
        help="serve the aircraft as ArduPlane-like MAVLink 2 vehicles on TCP port P "
        "(system id = address; same faults as the CommBox; default: none)",
    )
    p.add_argument(
        "--truth-log",
        metavar="FILE",
        help="append what the MAVLink vehicles did (commands executed, parameters set, "
        "missions stored, mode and arming changes) to FILE, one JSON object a line "
        "(the ground truth of bench/bench_mavlink_station.py; default: none)",
    )
    p.add_argument(
        "--time-scale",
        type=common.Real(0.0, 1000.0, lo_open=True),
        default=1.0,
        metavar="F",
        help="simulated seconds per wall-clock second of the MAVLink aircraft (default 1)",
    )
    for name, what in (("loss", "drop"), ("duplicate", "duplicate"), ("corrupt", "corrupt")):
        p.add_argument(
            f"--{name}",
            type=common.PROBABILITY,
            default=0.0,
            metavar="P",
            help=f"probability in [0, 1] that the CommBox link {what}s a packet, both "
            "directions (default 0)",
        )
    p.add_argument(
        "--delay",
        type=common.Real(0.0, 10_000.0, "ms"),
        default=0.0,
        metavar="MS",
        help="extra CommBox link delay in milliseconds, 0 to 10000, both directions (default 0)",
    )
    p.add_argument(
        "--seed", type=common.SEED, default=0, help="seed of the fault injector (default 0)"
    )
    p.add_argument(
        "--until-stdin-closes",
        action="store_true",
        help="also stop when standard input reaches its end: a parent holding the pipe "
        "(gcs run --distributed) may die, even by kill -9, without leaving the simulator on "
        "the ports of its next run",
    )
    p.set_defaults(func=serve)


def _stop_at_end_of_stdin(stop: threading.Event) -> None:
    """Read standard input to its end (the parent's end of the pipe closed), then stop."""

    def watch() -> None:
        sys.stdin.buffer.read()
        if not stop.is_set():
            print("gcs sim: standard input closed: stopping", file=sys.stderr, flush=True)
            stop.set()

    threading.Thread(target=watch, daemon=True, name="stdin watch").start()


def serve(args: argparse.Namespace) -> int:
    if args.robots <= 0 and args.aircraft <= 0:
        raise UsageError("nothing to serve: give --robots N and/or --aircraft N")
    if (
        args.aircraft > 0
        and args.commbox_port is None
        and not args.commbox_pty
        and args.mavlink_port is None
    ):
        raise UsageError("--aircraft needs --commbox-port P, --commbox-pty or --mavlink-port P")
    if args.robots and not args.pty and args.port and args.port + args.robots - 1 > 65535:
        raise UsageError(f"--port {args.port}: robots 1-{args.robots} need ports up to 65535")
    stop = threading.Event()
    threads: list[threading.Thread] = []
    errors: list[str] = []

    def server(target, kind: str, **kwargs) -> None:
        """A daemon thread running one blocking server; a failure to start stops them all."""

        def report(endpoints: list[str]) -> None:
            for i, endpoint in enumerate(endpoints, start=1):
                print(f"{kind} {i}: {endpoint}", flush=True)

        def run() -> None:
            try:
                target(ready=report, stop=stop, **kwargs)
            except Exception as exc:  # a server that cannot start (port in use, no pty)
                errors.append(f"{exc}")
                stop.set()

        threads.append(threading.Thread(target=run, daemon=True, name=f"{kind} server"))

    if args.robots > 0:
        from sim.arcos_endpoint import serve_robots

        server(
            serve_robots,
            "robot",
            n=args.robots,
            first_port=args.port,
            host=args.host,
            subclass=args.subclass,
            pty=args.pty,
        )
    faults = dict(
        loss=args.loss,
        duplicate=args.duplicate,
        corrupt=args.corrupt,
        delay_ms=args.delay,
        seed=args.seed,
    )
    if args.aircraft > 0 and args.mavlink_port is not None:
        from sim.mavlink.serve import serve_mavlink

        server(
            serve_mavlink, "mavlink", n=args.aircraft, mavlink_port=args.mavlink_port,
            host=args.host, time_scale=args.time_scale, truth_log=args.truth_log, **faults,
        )  # fmt: skip
    if args.aircraft > 0 and (args.commbox_port is not None or args.commbox_pty):
        from sim.uav.serve import serve_aircraft

        server(
            serve_aircraft,
            "commbox",
            n=args.aircraft,
            commbox_port=args.commbox_port,
            commbox_pty=args.commbox_pty,
            host=args.host,
            loss=args.loss,
            duplicate=args.duplicate,
            corrupt=args.corrupt,
            delay_ms=args.delay,
            seed=args.seed,
        )
    for thread in threads:
        thread.start()
    if args.until_stdin_closes:
        _stop_at_end_of_stdin(stop)
    try:  # Ctrl-C, SIGTERM and SIGHUP all arrive as KeyboardInterrupt (gcs.cli)
        while any(t.is_alive() for t in threads) and not errors:
            for thread in threads:
                thread.join(timeout=0.5)
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        for thread in threads:
            thread.join(timeout=3)
    signum = common.received_signal()
    if signum is not None:
        print(f"gcs sim: stopped by {signal.Signals(signum).name}", file=sys.stderr)
    for error in errors:
        print(f"gcs: error: {error}", file=sys.stderr)
    return 1 if errors else 0
