"""The controllers' share of a tick: `Team.tick` alone against the team size N.

Run: python bench/bench_team.py [--sizes 4,256,1024,10000] [--ticks T] [--json FILE]

The leader/consensus-follower team of chapter 2 (robot 1 code 3, the others code 1; `--codes
2` for intelligent followers) on a sparse topology given as a `scipy.sparse.csr_array`: an
undirected ring, or each robot hearing its k nearest robots (`knn:K`). The robots stand on a
grid 0.6 m apart and move as ideal unicycles under their commands (the integration is not
timed). Every estimate is seeded with the virtual centre, so each timed tick is a steady-state
tick (on a ring of 10 000 the leader's data would take 5000 ticks to reach everyone). The
figure is the median over the timed ticks after 10 warm-up ticks of the thread's CPU time
(`--wall`: wall-clock time), in µs per tick and per robot-tick; only ratios measured in one
run on one machine mean anything.

It runs against any checkout that has `gcs.runner.team.Team` (run it with that checkout's
interpreter and `PYTHONPATH`), so the same file measures before and after a change.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers.base import Gains, Reference, Topology  # noqa: E402
from gcs.runner.team import Team  # noqa: E402

CLOCK = time.thread_time
"""CPU time of this thread: on a shared machine, wall time also counts the other users."""


def grid(n: int, spacing: float = 0.6) -> np.ndarray:
    """Poses (n, 3): a square grid, headings 0."""
    side = int(np.ceil(np.sqrt(n)))
    k = np.arange(n)
    return np.column_stack((spacing * (k % side), spacing * (k // side), np.zeros(n)))


def ring(n: int) -> sp.csr_array:
    """Undirected ring: robot i hears i − 1 and i + 1."""
    i = np.arange(n)
    rows = np.concatenate((i, i))
    cols = np.concatenate(((i + 1) % n, (i - 1) % n))
    a = sp.csr_array((np.ones(2 * n), (rows, cols)), shape=(n, n))
    a.setdiag(0.0)
    a.eliminate_zeros()
    a.data[:] = 1.0
    return a


def knn(pose: np.ndarray, k: int) -> sp.csr_array:
    """Each robot hears its k nearest robots (not itself)."""
    n = len(pose)
    k = min(k, n - 1)
    _, idx = cKDTree(pose[:, :2]).query(pose[:, :2], k + 1)
    rows = np.repeat(np.arange(n), k)
    return sp.csr_array((np.ones(n * k), (rows, idx[:, 1:].ravel())), shape=(n, n))


def reference(t: float) -> Reference:
    """A virtual centre moving at 0.1 m/s along x."""
    return Reference(
        np.array([0.1 * t, 0.0, 0.0]),
        np.array([0.1, 0.0, 0.0]),
        np.array([1.0, 1.0, 3.0, 0.0]),
        np.array([1.5, 0.0, 0.0, 0.1]),
        np.array([0.0044, 0.0044]),
        1,
    )


def unicycle(pose: np.ndarray, v: np.ndarray, omega: np.ndarray, T: float) -> np.ndarray:
    """Euler step of ideal unicycles (m, m, rad)."""
    x, y, th = pose.T
    return np.column_stack((x + v * T * np.cos(th), y + v * T * np.sin(th), th + omega * T))


def time_ticks(n: int, topology: str, follower: int, ticks: int, warm: int = 10) -> list[float]:
    """Seconds of each timed `Team.tick`."""
    gains = Gains()
    pose = grid(n)
    links = Topology(ring(n) if topology == "ring" else knn(pose, int(topology[4:])))
    codes = np.full(n, follower)
    codes[0] = 3
    team = Team(n, gains)
    team.messages["vc"] = np.tile(reference(0.0).vc, (n, 1))
    team.messages["vc_prev"] = np.tile(reference(0.0).vc, (n, 1))
    velocity = np.zeros((n, 2))
    samples = []
    for k in range(warm + ticks):
        t = k * gains.T
        ref = reference(t)
        t0 = CLOCK()
        out = team.tick(t, links, codes, pose, velocity, ref, k == 0)
        samples.append(CLOCK() - t0)
        velocity = np.column_stack((out.v, out.omega))
        pose = unicycle(pose, out.v, out.omega, gains.T)
    return samples[warm:]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="4,256,1024,10000")
    ap.add_argument("--topologies", default="ring,knn:6")
    ap.add_argument("--codes", type=int, default=1, help="follower code (1 or 2)")
    ap.add_argument("--ticks", type=int, default=0, help="timed ticks (default: by N)")
    ap.add_argument("--json", type=Path, help="also write the rows to this file")
    ap.add_argument("--wall", action="store_true", help="wall-clock time, not CPU time")
    args = ap.parse_args()
    global CLOCK
    if args.wall:
        CLOCK = time.perf_counter
    rows = []
    print(f"Team.tick alone, leader code 3 + followers code {args.codes} (median µs)")
    print(f"{'topology':>9} {'N':>6} {'edges':>7} {'us/tick':>9} {'us/robot-tick':>14}")
    for topology in args.topologies.split(","):
        for n in map(int, args.sizes.split(",")):
            ticks = args.ticks or max(30, min(300, 300_000 // n))
            samples = time_ticks(n, topology, args.codes, ticks)
            us = float(np.median(samples)) * 1e6
            edges = (ring(n) if topology == "ring" else knn(grid(n), int(topology[4:]))).nnz
            rows.append({"topology": topology, "n": n, "edges": edges, "us_per_tick": us})
            print(f"{topology:>9} {n:>6} {edges:>7} {us:>9.1f} {us / n:>14.3f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
