"""`gcs run`: run an experiment headless and print where its logs went."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs.cli import UsageError
from gcs.commands.agent import add_distributed_options, run_distributed
from gcs.commands.common import load_experiment, parse_robot_links, parse_robot_list
from gcs.experiment.paths import PATH_NAMES


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="run an experiment headless (lock-step on the simulator by default)",
        description="Run an experiment file headless. Lock-step on the embedded simulator by "
        "default (as fast as the CPU allows, deterministic for a seed); --realtime or any "
        "--robot link runs on the wall clock. Prints a summary and, as its last line, the run "
        "folder.",
    )
    p.add_argument(
        "experiment",
        metavar="EXPERIMENT.edf",
        help="experiment file, or the name of a shipped example (gcs edf examples)",
    )
    p.add_argument(
        "--path", choices=PATH_NAMES, default="circle", help="virtual-centre path (default: circle)"
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="seconds to run (default: the nine 10-s stages, 90 s)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--logs",
        type=Path,
        default=Path("logs"),
        metavar="DIR",
        help="folder for run folders (default: ./logs)",
    )
    p.add_argument("--realtime", action="store_true", help="tick on the wall clock")
    p.add_argument(
        "--robots",
        metavar="LIST",
        help="robot numbers to run, e.g. 1,2,4 or 1-3 (default: every robot with a "
        "non-zero leader code)",
    )
    p.add_argument(
        "--robot",
        action="append",
        metavar="N=URL",
        help="drive robot N over a link: tcp://HOST:PORT or serial:///dev/ttyX "
        "(repeatable); the others stay on the embedded simulator",
    )
    p.add_argument(
        "--noise",
        type=float,
        default=0.0,
        metavar="FRAC",
        help="odometry noise of the simulated robots, per metre and radian "
        "(e.g. 0.0075 as MobileSim; default 0)",
    )
    p.add_argument(
        "--loss",
        type=float,
        default=0.0,
        metavar="P",
        help="probability that the bus drops a message between robots (default 0)",
    )
    p.add_argument(
        "--delay",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="delay of the bus between robots, rounded to whole ticks of T = 0.1 s: a robot "
        "hears its neighbours' messages that much older than last tick's (default 0)",
    )
    p.add_argument(
        "--arena",
        default="5x5",
        metavar="WxH",
        help="walled arena of the simulator in metres, centred on the origin, or "
        "'none' (default 5x5; the dynamic_formation example needs 14x14)",
    )
    p.add_argument(
        "--obstacle",
        action="append",
        metavar="X0,Y0,X1,Y1",
        help="a box obstacle in the simulated arena, corners in metres (repeatable)",
    )
    p.add_argument(
        "--ghost",
        action="store_true",
        help="simulated robots pass through each other (MobileSim's ghost mode), "
        "e.g. for oscillators that share one reference point",
    )
    p.add_argument("--name", help="name of the run folder (default: the experiment's)")
    add_distributed_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gcs.runner import RunConfig, Runner
    from gcs.runner.links import LinkError
    from gcs.runner.runner import configuration_warnings
    from gcs.runner.team import UnknownCodeError
    from sim.world import WorldConfig

    experiment = load_experiment(args.experiment)
    robots = parse_robot_list(args.robots) if args.robots else None
    links = parse_robot_links(args.robot)
    if args.distributed:
        return run_distributed(args, experiment, links)
    if not 0.0 <= args.loss < 1.0:
        raise UsageError("--loss: expected a probability in [0, 1)")
    if not 0.0 <= args.delay < float("inf"):  # also refuses nan
        raise UsageError(f"--delay: expected a delay >= 0 in seconds, not {args.delay:g}")
    if args.duration is not None and args.duration <= 0:
        raise UsageError("--duration: expected a positive number of seconds")
    config = RunConfig(
        experiment=experiment,
        path=args.path,
        duration=args.duration,
        seed=args.seed,
        logs_dir=args.logs,
        realtime=args.realtime,
        robots=robots,
        links=links,
        world=WorldConfig(
            arena=parse_arena(args.arena),
            obstacles=tuple(parse_box(text) for text in args.obstacle or ()),
            odometry_noise=args.noise,
            seed=args.seed,
            robot_collisions=not args.ghost,
        ),
        bus_loss=args.loss,
        bus_delay=args.delay,
        name=args.name,
    )
    for warning in configuration_warnings(config):
        print(f"warning: {warning}", file=sys.stderr)
    try:
        runner = Runner(config)
    except (UnknownCodeError, ValueError) as exc:
        raise UsageError(f"{experiment.source}: {exc}") from None
    clock = "real time" if runner.realtime else "lock-step"
    running = [int(r) + 1 for r in runner.rows]
    print(
        f"experiment {experiment.name}: {experiment.n} robots in the file, running "
        f"{', '.join(map(str, running))}; path {args.path}; seed {args.seed}; {clock}"
    )
    try:
        result = runner.run()
    except LinkError as exc:
        print(f"gcs: error: {exc}; no run folder written", file=sys.stderr)
        return 1
    speed = result.sim_time / result.wall_time if result.wall_time > 0 else float("inf")
    print(
        f"stages run: {result.stages_run} of 9   simulated time: {result.sim_time:.1f} s   "
        f"wall time: {result.wall_time:.2f} s ({speed:.0f}x real time)"
        + ("   stopped early" if result.stopped_early else "")
    )
    print(
        f"final formation error: {result.formation_error:.3f} m   "
        f"worst virtual-centre estimate error: {result.vc_error:.3f} m"
    )
    print(result.run_dir)
    return 0


def parse_arena(text: str) -> tuple[float, float] | None:
    """'5x5' → (5.0, 5.0); 'none' → None (no walls)."""
    if text.lower() == "none":
        return None
    try:
        width, height = (float(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(
            f"--arena: expected WxH in metres (e.g. 5x5) or none, found {text!r}"
        ) from None
    if width <= 0 or height <= 0:
        raise UsageError("--arena: the width and height must be positive")
    return width, height


def parse_box(text: str) -> tuple[float, float, float, float]:
    """'x0,y0,x1,y1' → (xmin, ymin, xmax, ymax)."""
    try:
        x0, y0, x1, y1 = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--obstacle: expected X0,Y0,X1,Y1 in metres, found {text!r}") from None
    if x0 == x1 or y0 == y1:
        raise UsageError(f"--obstacle: the box {text!r} has no area")
    return min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)
