"""`gcs run`: run an experiment headless and print where its logs went."""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time

from gcs.commands import common
from gcs.commands.agent import add_distributed_options, run_distributed
from gcs.commands.common import UsageError, load_experiment
from gcs.experiment.paths import PATH_NAMES


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="run an experiment headless (lock-step on the simulator by default)",
        description="Run an experiment file headless. Lock-step on the embedded simulator by "
        "default (as fast as the CPU allows, deterministic for a seed); --realtime or any "
        "--robot link runs on the wall clock, with a progress line. Prints a summary and, as "
        "its last line, the run folder. Exit status: 0 ok, 1 failed or stopped early, 2 bad "
        "input, 3 degraded (a robot link was lost), 128+N stopped by signal N (130 Ctrl-C).",
    )
    p.add_argument(
        "experiment",
        metavar="EXPERIMENT.edf",
        help="experiment file, or the name of a shipped example (gcs edf examples)",
    )
    p.add_argument(
        "--path",
        choices=PATH_NAMES,
        help="virtual-centre path (default: the experiment's SIM path, else circle)",
    )
    p.add_argument(
        "--duration",
        type=common.DURATION,
        metavar="S",
        help="seconds to run, up to 1e6 (default: the nine 10-s stages, 90 s)",
    )
    p.add_argument(
        "--seed", type=common.SEED, default=0, help="random seed, 0 to 2^32-1 (default 0)"
    )
    p.add_argument(
        "--logs",
        type=common.logs_dir,
        default="logs",
        metavar="DIR",
        help="folder for run folders (default: ./logs)",
    )
    p.add_argument("--realtime", action="store_true", help="tick on the wall clock")
    p.add_argument(
        "--robots",
        type=common.robot_ranges,
        metavar="LIST",
        help="robot numbers to run, e.g. 1,2,4 or 1-3 (default: every robot with a "
        "non-zero leader code)",
    )
    p.add_argument(
        "--robot",
        action="append",
        type=common.robot_link,
        metavar="N=URL",
        help="drive robot N over a link: tcp://HOST:PORT, serial:///dev/ttyX?baud=9600, a "
        "/dev/ path or a pyserial URL (repeatable); the others stay on the embedded simulator",
    )
    p.add_argument(
        "--noise",
        type=common.ODOMETRY_NOISE,
        default=0.0,
        metavar="FRAC",
        help="odometry noise of the simulated robots, per metre and radian, 0 to 1 "
        "(e.g. 0.0075 as MobileSim; default 0)",
    )
    p.add_argument(
        "--loss",
        type=common.BUS_LOSS,
        default=0.0,
        metavar="P",
        help="probability in [0, 1) that the bus drops a message between robots (default 0)",
    )
    p.add_argument(
        "--delay",
        type=common.BUS_DELAY,
        default=0.0,
        metavar="SECONDS",
        help="delay of the bus between robots, 0 to 60 s, rounded to whole ticks of T = 0.1 s: "
        "a robot hears its neighbours' messages that much older than last tick's (default 0)",
    )
    p.add_argument(
        "--arena",
        type=common.arena,
        default=argparse.SUPPRESS,  # absent unless given: 'none' (no walls) parses to None
        metavar="WxH",
        help="walled arena of the simulator in metres (each side 1 to 10000), centred on the "
        "origin, or 'none' (default: the experiment's SIM arena, else 5x5)",
    )
    p.add_argument(
        "--obstacle",
        action="append",
        type=common.box,
        metavar="X0,Y0,X1,Y1",
        help="a box obstacle in the simulated arena, corners in metres (repeatable; replaces "
        "the experiment's SIM obstacles; default: those)",
    )
    p.add_argument(
        "--ghost",
        action=argparse.BooleanOptionalAction,
        help="simulated robots pass through each other (MobileSim's ghost mode), "
        "e.g. for oscillators that share one reference point (default: the experiment's "
        "SIM ghost setting, else off)",
    )
    p.add_argument(
        "--name",
        type=common.run_name,
        help="name of the run folder, up to 100 characters (default: the experiment's)",
    )
    p.add_argument(
        "--log-format",
        choices=("auto", "text", "team"),
        default="auto",
        help="robot logs: text (one ASCII file per robot), team (one team.npy) or auto "
        "(text up to 64 robots; default)",
    )
    add_distributed_options(p)
    p.set_defaults(func=run)


EXIT_OK, EXIT_FAILED, EXIT_DEGRADED = 0, 1, 3
"""Exit statuses of `gcs run` besides 2 (bad input) and 128 + N (signal N): README."""


def run(args: argparse.Namespace) -> int:
    from gcs.experiment.checks import run_warnings
    from gcs.runner import RunConfig, Runner
    from gcs.runner.links import LinkError
    from gcs.runner.runner import configuration_warnings
    from gcs.runner.team import UnknownCodeError
    from sim.world import WorldConfig

    experiment = load_experiment(args.experiment)
    robots = common.select_robots(args.robots, experiment) if args.robots else None
    links = common.robot_links(args.robot, experiment)
    idle = sorted(set(links) - set(robots)) if robots is not None else []
    if idle:
        raise UsageError(f"--robot {idle[0]}: robot {idle[0]} does not run (see --robots)")
    sim = experiment.sim
    arena = args.arena if "arena" in vars(args) else sim.arena
    obstacles = sim.obstacles if args.obstacle is None else args.obstacle
    ghost = sim.ghost if args.ghost is None else args.ghost
    path = args.path or sim.path or "circle"
    if args.distributed:
        return run_distributed(args, experiment, links, path)
    config = RunConfig(
        experiment=experiment,
        path=path,
        duration=args.duration,
        seed=args.seed,
        logs_dir=args.logs,
        realtime=args.realtime,
        robots=robots,
        links=links,
        world=WorldConfig(
            arena=arena,
            obstacles=tuple(obstacles),
            odometry_noise=args.noise,
            seed=args.seed,
            robot_collisions=not ghost,
        ),
        bus_loss=args.loss,
        bus_delay=args.delay,
        name=args.name,
        log_format=args.log_format,
    )
    warnings = configuration_warnings(config)
    warnings += run_warnings(experiment, config.robots, path, arena, ghost)
    for warning in warnings:
        print(f"warning: {warning}", file=sys.stderr)
    try:
        runner = Runner(config)
    except (UnknownCodeError, ValueError) as exc:
        raise UsageError(f"{experiment.source}: {exc}") from None
    clock = "real time" if runner.realtime else "lock-step"
    running = [int(r) + 1 for r in runner.rows]
    print(
        f"experiment {experiment.name}: {experiment.n} robots in the file, running "
        f"{', '.join(map(str, running))}; path {path}; seed {args.seed}; {clock}",
        flush=True,
    )
    progress = Progress(runner.duration) if runner.realtime else None
    config.on_tick = progress
    try:
        result = runner.run()
    except LinkError as exc:
        print(f"gcs: error: {exc}; no run folder written", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:
        print(f"gcs: error: cannot write the run's logs: {exc}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        if progress is not None:
            progress.close()
    events = getattr(result, "link_events", None)
    if events is None:  # a runner that does not record them: what the ticks showed
        events = progress.events if progress is not None else []
    for line in summary(result, runner.duration, events, bool(links)):
        print(line)
    print(result.run_dir, flush=True)
    if getattr(result, "stopped_early", False) and common.received_signal() is None:
        return EXIT_FAILED
    if any(kind == "lost" for _, _, kind in events):
        return EXIT_DEGRADED
    return EXIT_OK


def _metres(value: float, why: str) -> str:
    return f"{value:.3f} m" if math.isfinite(value) else f"n/a ({why})"


def summary(
    result, duration: float, events: list[tuple[float, int, str]], with_links: bool
) -> list[str]:
    """The one-screen summary of a run: no 'nan' anywhere, 'n/a' and why instead."""
    speed = (
        f"{result.sim_time / result.wall_time:.0f}x real time"
        if result.wall_time > 0 and math.isfinite(result.sim_time / result.wall_time)
        else "speed n/a: no wall time measured"
    )
    lines = [
        f"stages run: {result.stages_run} of 9   simulated time: {result.sim_time:.1f} s   "
        f"wall time: {result.wall_time:.2f} s ({speed})",
        "final formation error: "
        + _metres(result.formation_error, "no robot held a formation slot at the end")
        + "   worst virtual-centre estimate error: "
        + _metres(result.vc_error, "no robot estimated the virtual centre"),
    ]
    if events or with_links:
        lines.append("links: " + link_story(events))
    if getattr(result, "stopped_early", False):
        signum = common.received_signal()
        reason = (
            f"stopped by {signal.Signals(signum).name}"
            if signum is not None
            else getattr(result, "stop_reason", "") or "stopped"
        )
        lines.append(f"stopped early: {reason} at {result.sim_time:.1f} s of {duration:g} s")
    return lines


def link_story(events: list[tuple[float, int, str]]) -> str:
    """'none lost' or, per robot, when its link was lost and regained."""
    if not any(kind == "lost" for _, _, kind in events):
        return "none lost"
    by_robot: dict[int, list[str]] = {}
    state: dict[int, str] = {}
    for t, robot, kind in sorted(events):
        by_robot.setdefault(robot, []).append(f"{kind} at {t:.1f} s")
        state[robot] = kind
    parts = []
    for robot, story in sorted(by_robot.items()):
        tail = "" if state[robot] == "regained" else " (still lost at the end)"
        parts.append(f"robot {robot} " + ", ".join(story) + tail)
    lost = sum(1 for _, _, kind in events if kind == "lost")
    regained = sum(1 for _, _, kind in events if kind == "regained")
    return f"{lost} lost, {regained} regained: " + "; ".join(parts)


class Progress:
    """Progress of a wall-clock run on stderr: one line rewritten in place on a terminal,
    plain lines (every stage, every link change, every 10 s) when piped."""

    TTY_PERIOD, PIPE_PERIOD = 0.25, 10.0
    """Wall seconds between updates."""

    def __init__(self, duration: float, stream=None):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.duration = duration
        self.stage = 0
        self.lost: set[int] = set()
        self.last = -math.inf
        self.drawn = False
        self.events: list[tuple[float, int, str]] = []
        """(t, robot number, "lost" | "regained") as the ticks showed them."""

    def __call__(self, snap) -> None:
        now = time.monotonic()
        lost = set(snap.lost_links)
        changes = [(r, "lost") for r in sorted(lost - self.lost)]
        changes += [(r, "regained") for r in sorted(self.lost - lost)]
        self.events += [(snap.t, r, kind) for r, kind in changes]
        notes = [f"robot {r} link {kind}" for r, kind in changes]
        self.lost = lost
        changed = snap.stage != self.stage or bool(notes)
        self.stage = snap.stage
        period = self.TTY_PERIOD if self.tty else self.PIPE_PERIOD
        if not changed and now - self.last < period:
            return
        self.last = now
        links = "links ok" if not lost else "links lost: " + ", ".join(map(str, sorted(lost)))
        status = f"t {snap.t:6.1f} of {self.duration:g} s   stage {snap.stage}   {links}"
        if self.tty:
            for note in notes:
                self.stream.write(f"\r\x1b[K{snap.t:.1f} s: {note}\n")
            self.stream.write(f"\r\x1b[K{status}")
            self.drawn = True
        else:
            for note in notes:
                self.stream.write(f"{snap.t:.1f} s: {note}\n")
            self.stream.write(status + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.drawn:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
