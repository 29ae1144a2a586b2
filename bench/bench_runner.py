"""Lock-step throughput of the whole stack (planner, agents, pymunk world, logs).

Ring topology (undirected), robot 1 the leader (code 3), the others simple followers (code 1);
robots placed by thesis algorithm 2.4 on a circle large enough for the team, formation radius
the same. Reports simulated seconds per wall second and the cost of one tick against N.

    python bench/bench_runner.py [--duration 360] [--sizes 4 16 64 256] [--breakdown]

Each figure is the best of three runs after a warm-up run. "fixed ms" is a whole run of one
tick (run folder, metadata, log worker start and finish): part of every run, it is counted in
"sim s / wall s" (a 360 s run, the length of the thesis's oscillator experiments) and left out
of "ms per tick", which is the difference of two run lengths.

--breakdown also reports the cost per tick of each stage of the loop (planner, observation,
agents, world, log rows and writers), timed by wrapping each call (about 1 µs of overhead
per wrapped call).
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from controllers.base import Gains
from gcs.experiment.edf import Experiment, Stage
from gcs.experiment.planner import Planner
from gcs.logbook import TeamLogWriter
from gcs.runner import RunConfig, Runner
from gcs.runner.bus import Bus
from gcs.runner.links import Fleet
from gcs.runner.team import Team
from sim.world import WorldConfig

STAGES = [
    ("planner", Planner, "sample"),
    ("observe", Fleet, "observe"),
    ("bus", Bus, "links"),
    ("agents", Team, "tick"),
    ("command", Fleet, "command"),
    ("log rows", Runner, "_robot_rows"),
    ("logs", TeamLogWriter, "commit"),
    ("world", Fleet, "advance"),
]


def ring_experiment(n: int) -> Experiment:
    matrix = np.zeros((n, n), dtype=int)
    for i in range(n):
        matrix[i, (i - 1) % n] = matrix[i, (i + 1) % n] = 1
    np.fill_diagonal(matrix, 0)
    codes = np.ones(n, dtype=int)
    codes[0] = 3
    return Experiment(f"ring{n}", [Stage(matrix, codes, (0, 0, 0, 0), (0.0,) * 6)])


def measure(n: int, duration: float, logs: Path) -> tuple[float, float]:
    """(simulated seconds per wall second, wall seconds per tick) of one whole run."""
    radius = max(1.0, n * 0.45 / (2 * math.pi))
    config = RunConfig(
        ring_experiment(n),
        path="circle",
        duration=duration,
        logs_dir=logs,
        gains=Gains(formation_radius=radius),
        placement_radius=radius,
        world=WorldConfig(arena=None),
    )
    runner = Runner(config)
    start = time.perf_counter()
    result = runner.run()
    wall = time.perf_counter() - start
    ticks = result.sim_time / config.gains.T
    return result.sim_time / wall, wall / ticks


@contextmanager
def timed_stages() -> Iterator[dict[str, int]]:
    """Wrap each stage's method to add its wall time (ns) to the yielded totals."""
    totals: dict[str, int] = {}
    saved = []
    for label, cls, name in STAGES:
        original = getattr(cls, name)
        saved.append((cls, name, original))

        def wrapper(*args, _f=original, _label=label, **kwargs):
            t0 = time.perf_counter_ns()
            try:
                return _f(*args, **kwargs)
            finally:
                totals[_label] = totals.get(_label, 0) + time.perf_counter_ns() - t0

        setattr(cls, name, wrapper)
    try:
        yield totals
    finally:
        for cls, name, original in saved:
            setattr(cls, name, original)


def breakdown(n: int, duration: float, logs: Path) -> None:
    with timed_stages() as totals:
        measure(n, duration, logs)
    ticks = duration / Gains().T
    parts = "  ".join(f"{k} {v / ticks / 1e3:.1f}" for k, v in totals.items())
    print(f"      µs per tick: {parts}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=360.0)
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 16, 64, 256])
    parser.add_argument("--breakdown", action="store_true", help="time each stage too")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as logs:
        print(
            f"{'N':>5} {'sim s / wall s':>15} {'ms per tick':>12} {'µs per robot-tick':>18} "
            f"{'fixed ms':>9}"
        )
        for n in args.sizes:
            measure(n, 1.0, Path(logs))  # warm-up: imports, caches, the first worker
            fixed = min(measure(n, Gains().T, Path(logs))[1] for _ in range(3))
            speed = max(measure(n, args.duration, Path(logs))[0] for _ in range(3))
            whole = args.duration / speed
            tick = (whole - fixed) / (args.duration / Gains().T - 1)
            print(
                f"{n:5d} {speed:15.0f} {tick * 1e3:12.3f} {tick * 1e6 / n:18.1f} {fixed * 1e3:9.1f}"
            )
            if args.breakdown:
                breakdown(n, args.duration, Path(logs))


if __name__ == "__main__":
    main()
