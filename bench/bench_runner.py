"""Lock-step throughput of the whole stack (planner, agents, pymunk world, logs) against N.

Ring topology (undirected), robot 1 the leader (code 3), the others consensus followers
(code 1); robots on the thesis circle widened for the team (``sim.placement``), formation
radius the same, collisions on, the arena widened to hold them, logs on (ASCII per robot up
to 64 robots, ``team.npy`` beyond: the runner's default). Each size runs in its own process,
so that its peak memory is its own.

    python bench/bench_runner.py [--sizes 4 256 1000 10000] [--duration 10]
        [--base /tmp/base]          # N = 4 side by side with another checkout (its .venv)

Reports simulated seconds per wall second of the loop (the set-up, which builds the world
and the run folder once, is reported apart), microseconds per robot-tick, peak memory per
robot (peak RSS of the process less that of a 4-robot process, over N - 4) and the cost of
each stage of a tick (``--breakdown``). "sim s/CPU s" divides by the CPU time the process
used in its loop (all its threads): on a machine shared with other work, the speed it would
have on cores of its own. Only ratios measured in one run on one machine mean
anything: the figures in ``bench/README.md`` say what else ran.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD = r"""
import json, math, resource, sys, time
from pathlib import Path
import numpy as np
from controllers.base import Gains
from gcs.experiment.edf import Experiment, Stage
from gcs.runner import RunConfig, Runner

n, duration, logs, breakdown = int(sys.argv[1]), float(sys.argv[2]), Path(sys.argv[3]), sys.argv[4]
log_format = {"log_format": sys.argv[5]} if sys.argv[5] != "auto" else {}
try:
    from gcs.experiment.topology import ring
    matrix = ring(n)
except ImportError:  # a checkout without the sparse form: a dense ring
    matrix = np.zeros((n, n), dtype=int)
    for i in range(n):
        matrix[i, (i - 1) % n] = matrix[i, (i + 1) % n] = 1
codes = np.ones(n, dtype=int)
codes[0] = 3
exp = Experiment(f"ring{n}", [Stage(matrix, codes, (0, 0, 0, 0), (0.0,) * 6)])
radius = max(1.0, 0.5 / (2 * math.sin(math.pi / n)))
config = RunConfig(exp, path="circle", duration=duration, logs_dir=logs,
                   gains=Gains(formation_radius=radius), placement_radius=radius, **log_format)
totals = {}
if breakdown == "1":
    from gcs.experiment.planner import Planner
    from gcs.runner.bus import Bus
    from gcs.runner.links import Fleet
    from gcs.runner.team import Team
    import gcs.runner.runner as rr
    for label, cls, name in [("planner", Planner, "sample"), ("observe", Fleet, "observe"),
                             ("bus", Bus, "links"), ("agents", Team, "tick"),
                             ("command", Fleet, "command"), ("log rows", rr.Runner, "_robot_rows"),
                             ("world", Fleet, "advance")]:
        original = getattr(cls, name)
        def wrapper(*a, _f=original, _l=label, **k):
            t0 = time.perf_counter_ns()
            try:
                return _f(*a, **k)
            finally:
                totals[_l] = totals.get(_l, 0) + time.perf_counter_ns() - t0
        setattr(cls, name, wrapper)
runner = Runner(config)
original_run = runner.planner.sample
cpu = []
def first_sample(_f=original_run):  # CPU time from the first tick on (set-up excluded)
    if not cpu:
        cpu.append(time.process_time())
    return _f()
runner.planner.sample = first_sample
t0 = time.perf_counter()
result = runner.run()
whole = time.perf_counter() - t0
cpu_loop = time.process_time() - cpu[0]
ticks = round(result.sim_time / config.gains.T)
print(json.dumps({"n": n, "loop": result.wall_time, "setup": whole - result.wall_time,
                  "cpu": cpu_loop,
                  "sim": result.sim_time, "ticks": ticks,
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "stages": {k: v / ticks / 1e3 for k, v in totals.items()}}))
"""


def measure(
    python: str, root: Path, n: int, duration: float, breakdown: bool = False, logs: str = "auto"
) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        out = subprocess.run(
            [python, "-c", CHILD, str(n), str(duration), folder, "1" if breakdown else "0", logs],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 256, 1000, 10000])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated s (N > 4)")
    parser.add_argument("--duration4", type=float, default=90.0, help="simulated s (N = 4)")
    parser.add_argument("--repeat", type=int, default=3, help="best of (N <= 1000)")
    parser.add_argument("--base", type=Path, help="another checkout with its own .venv")
    parser.add_argument("--breakdown", action="store_true", help="µs per tick of each stage")
    parser.add_argument(
        "--log-format", default="auto", choices=("auto", "text", "team"), help="robot logs"
    )
    args = parser.parse_args()
    here = Path(__file__).resolve().parent.parent
    me = sys.executable
    base4 = None
    if args.base is not None:
        base_py = str(args.base / ".venv" / "bin" / "python")
        runs = [
            (measure(base_py, args.base, 4, args.duration4), measure(me, here, 4, args.duration4))
            for _ in range(args.repeat)
        ]  # interleaved: the same load on both
        base4 = min(r[0]["loop"] for r in runs), min(r[1]["loop"] for r in runs)
        print(
            f"N = 4, {args.duration4:g} s, best of {args.repeat} interleaved: base "
            f"{args.duration4 / base4[0]:.0f}x real time, this {args.duration4 / base4[1]:.0f}x"
            f" (this / base speed = {base4[0] / base4[1]:.2f})"
        )
    small = measure(me, here, 4, 1.0)["rss_mb"]
    print(
        f"{'N':>6} {'sim s/wall s':>12} {'sim s/CPU s':>11} {'µs/robot-tick':>14} "
        f"{'setup s':>8} {'peak MB':>8} {'kB/robot':>9}"
    )
    for n in args.sizes:
        duration = args.duration4 if n == 4 else args.duration
        repeat = args.repeat if n <= 1000 else 1
        runs = [measure(me, here, n, duration, logs=args.log_format) for _ in range(repeat)]
        best = min(runs, key=lambda r: r["loop"])
        per = best["loop"] / best["ticks"] / n * 1e6
        kb = (best["rss_mb"] - small) * 1024 / (n - 4) if n > 4 else math.nan
        print(
            f"{n:6d} {best['sim'] / best['loop']:12.2f} {best['sim'] / best['cpu']:11.2f} "
            f"{per:14.2f} {best['setup']:8.2f} {best['rss_mb']:8.0f} {kb:9.1f}"
        )
        if args.breakdown:
            stages = measure(me, here, n, min(duration, 5.0), breakdown=True)["stages"]
            print("       µs per tick: " + "  ".join(f"{k} {v:.0f}" for k, v in stages.items()))
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(f"(measured {started})")


if __name__ == "__main__":
    main()
