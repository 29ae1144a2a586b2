"""`gcs agent` (one robot's agent over Zenoh) and the `--distributed` form of `gcs run`.

See docs/protocols/agents.md for the key space, the payloads and the timing.
"""

from __future__ import annotations

import argparse
import logging
import os
import shlex
import sys

from drivers.urls import parse_robot_link_url
from gcs.commands.common import MAX_ROBOTS, PORT, UsageError, Whole


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "agent",
        help="one robot's controller in its own process, over Zenoh",
        description="Run robot N's agent of a distributed run: it ticks on the station's "
        "schedule, commands its robot over LINK and talks to its neighbours over Zenoh.",
    )
    p.add_argument("--run", required=True, help="the run's name (the station prints it)")
    p.add_argument(
        "--robot", required=True, type=Whole(1, MAX_ROBOTS, "a robot number"), metavar="N",
        help="robot number, 1-based",
    )  # fmt: skip
    p.add_argument(
        "--link",
        required=True,
        type=_robot_link_url,
        metavar="URL",
        help="the robot's ARCOS link: tcp://HOST:PORT, serial:///dev/ttyX?baud=9600",
    )
    p.add_argument(
        "--zenoh",
        action="append",
        metavar="ENDPOINT",
        help="Zenoh endpoint to connect to, repeatable (default tcp/127.0.0.1:7447)",
    )
    p.set_defaults(func=agent)


def _robot_link_url(text: str) -> str:
    try:
        parse_robot_link_url(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def add_distributed_options(p: argparse.ArgumentParser) -> None:
    """The options `gcs run` takes for a distributed run."""
    g = p.add_argument_group("distributed run (agents over Zenoh)")
    g.add_argument(
        "--distributed",
        action="store_true",
        help="run each robot's controller as its own `gcs agent` process over Zenoh",
    )
    g.add_argument(
        "--agents",
        choices=("local", "external"),
        default="local",
        help="start the agents here (local, default) or wait for agents started by hand",
    )
    g.add_argument(
        "--host",
        action="append",
        metavar="N=USER@HOST",
        help="start agent N on another machine over OpenSSH (keys only; repeatable); HOST as "
        "ssh takes it: user@host, a Host of ~/.ssh/config, ssh://user@host:port. The ssh "
        "client is $GCS_SSH_COMMAND when set (e.g. 'ssh -F lab.cfg'), else ssh",
    )
    g.add_argument(
        "--remote-gcs",
        default="gcs",
        metavar="COMMAND",
        help="how the --host machines' shell runs gcs (default gcs, found on the PATH there), "
        "e.g. /opt/gcs/.venv/bin/gcs",
    )
    g.add_argument(
        "--zenoh",
        metavar="ENDPOINT",
        default=None,
        help="the station's Zenoh endpoint to listen on (default tcp/127.0.0.1:7447)",
    )
    g.add_argument(
        "--sim-port",
        type=PORT,
        default=8101,
        metavar="P",
        help="first ARCOS port of the robots the station simulates (default 8101)",
    )


def _robot_of(n: int, text: str, option: str) -> int:
    try:
        robot = int(text)
    except ValueError:
        raise UsageError(f"{option}: expected a robot number, found {text!r}") from None
    if not 1 <= robot <= n:
        raise UsageError(f"{option}: robot {robot} is not in this experiment's 1..{n}")
    return robot


def parse_hosts(items: list[str] | None, n: int) -> dict[int, str]:
    """`N=DESTINATION` → {N: DESTINATION}, the destination as ssh takes it (passed on as is:
    user@host, a Host alias of the ssh configuration, ssh://user@host:port)."""
    hosts = {}
    for item in items or ():
        number, sep, host = item.partition("=")
        if not sep or not host or host.startswith("-") or any(c.isspace() for c in host):
            raise UsageError(f"--host: expected N=USER@HOST, found {item!r}")
        hosts[_robot_of(n, number, "--host")] = host
    return hosts


def ssh_command(environ=os.environ) -> tuple[str, ...]:
    """The ssh client and its options: `GCS_SSH_COMMAND` (split as a shell would, like git's
    GIT_SSH_COMMAND) or plain `ssh`, which reads the user's ~/.ssh/config."""
    text = environ.get("GCS_SSH_COMMAND", "").strip()
    try:
        words = shlex.split(text)
    except ValueError as exc:
        raise UsageError(f"GCS_SSH_COMMAND: {exc}: {text!r}") from None
    return tuple(words) or ("ssh",)


def run_distributed(args: argparse.Namespace, experiment, links: dict[int, str], path: str) -> int:
    """`gcs run EXPERIMENT --distributed`: planner and logbook here, agents over Zenoh."""
    from drivers.agents.session import DEFAULT_ENDPOINT
    from gcs.agents.station import DistributedConfig, DistributedRun

    if not args.remote_gcs.strip():
        raise UsageError("--remote-gcs: expected a command, found ''")
    cfg = DistributedConfig(
        experiment=experiment,
        path=path,
        duration=args.duration,
        logs_dir=args.logs,
        name=args.name or "",
        endpoint=args.zenoh or DEFAULT_ENDPOINT,
        agents=args.agents,
        hosts=parse_hosts(args.host, experiment.n),
        ssh_command=ssh_command(),
        remote_gcs=args.remote_gcs,
        links=links,
        sim_port=args.sim_port,
        on_event=lambda text: print(text, file=sys.stderr, flush=True),
    )
    run = DistributedRun(cfg)
    print(
        f"experiment {experiment.name}: {len(run.robots)} agents over Zenoh at {cfg.endpoint}, "
        f"run {run.run_name}; path {path}; real time",
        flush=True,
    )
    if cfg.agents == "external":
        for robot in run.robots:
            print("  " + " ".join(run.agent_command(robot)), flush=True)
    result = run.run()
    missing = sum(result.missing.values())
    delivered = [rx / exp for exp, rx in result.link_stats.values() if exp]
    print(
        f"ticks: {result.ticks}   wall time: {result.wall_time:.1f} s   "
        f"agent messages missing at the station: {missing}"
        + ("   stopped early" if result.stopped else "")
    )
    if delivered:
        print(
            f"neighbour messages delivered in time: worst link {min(delivered):.1%}, "
            f"mean {sum(delivered) / len(delivered):.1%} over {len(delivered)} links"
        )
    timing = result.timing
    if timing["latency_p50"] is not None:
        print(
            f"agent → station latency p50 {timing['latency_p50'] * 1e3:.1f} ms, p99 "
            f"{timing['latency_p99'] * 1e3:.1f} ms; agents published p50 "
            f"{timing['lateness_p50'] * 1e3:.1f} ms, p99 {timing['lateness_p99'] * 1e3:.1f} ms "
            "after the tick's start"
        )
    print(result.run_dir)
    return 1 if result.stopped else 0


def agent(args: argparse.Namespace) -> int:
    from gcs.agents import keys
    from gcs.agents.agent import Agent
    from gcs.runner.links import open_link

    try:
        keys.check_run(args.run)
    except ValueError as exc:
        raise UsageError(f"--run: {exc}") from None
    logging.basicConfig(level=logging.WARNING, format="agent %(message)s")
    link = open_link(args.link)
    node = Agent(args.run, args.robot, link, args.zenoh or ["tcp/127.0.0.1:7447"])
    try:
        status = node.run_forever()
    except KeyboardInterrupt:
        status = 130
    finally:
        node.close()
    if node.late:
        print(f"agent {args.robot}: {node.late} ticks missed", file=sys.stderr)
    return status
