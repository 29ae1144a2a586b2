"""Benchmarks of the CommBox link: list transfer time, acknowledgements, fuzzing.

upload (default): upload and download of a 50-waypoint list at an emulated 57600 baud vs loss.
  Lock-step simulated time (1 ms steps), polling off, seeded faults in both directions. The
  stop-and-wait lower bound is the air time of every request and its reply, back to back, for
  the same packets (what a lossless stop-and-wait link needs at this baud rate).
acks: does an exit-0 `gcs uav` operation mean the autopilot executed it? Per seed, two aircraft
  behind the CommBox TCP server `gcs sim --aircraft 2 --commbox-port P [--loss --duplicate
  --corrupt] --seed S` runs (the same server, in this process, so that the autopilot's own
  execution log and mode are the ground truth), airborne with a flight plan; then `--ops`
  alternating `gcs uav ... nav` / `loiter` commands, each from a fresh process. Counted: exit-0
  operations, those not executed, and those that left the aircraft in another mode.
fuzz: random and mutated frames (sim/uav/fuzz.py) into the CommBox's station side in process,
  the radio and autopilot in simulated time: frames/s, resident memory, threads, descriptors.

    python bench/bench_commbox.py [upload] [--seeds 5] [--min-timeout S]
    python bench/bench_commbox.py acks [--seeds 20] [--ops 10]
    python bench/bench_commbox.py fuzz [--frames 1000000]
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drivers.commbox import packets as P  # noqa: E402
from drivers.commbox.framing import encode_frame  # noqa: E402
from drivers.commbox.packets import PT, Mode  # noqa: E402
from gcs.uav.station import UavStation, offset_latlon  # noqa: E402
from sim.uav.faults import FaultConfig  # noqa: E402
from sim.uav.link import prepare  # noqa: E402
from sim.uav.serve import CommBoxServer  # noqa: E402
from sim.uav.world import UavWorld  # noqa: E402

BAUD = 57600


def plan(home, n=50):
    return [
        P.Waypoint(alt=50 + i, airspeed=13, lat=la, lon=lo, radius=25)
        for i in range(n)
        for la, lo in [offset_latlon(*home, 100.0 * (i % 5), 80.0 * i)]
    ]


def airtime(frames) -> float:
    return sum(len(encode_frame(f)) for f in frames) * 10.0 / BAUD


def bound(wps, addr=1) -> tuple[float, float]:
    items = [
        P.Waypoint(P.WpSlot.LIST, i, w.kind, w.alt, w.airspeed, w.lat, w.lon, w.radius)
        for i, w in enumerate(wps)
    ]
    G = P.GCS_ADDR

    def ack(t):
        return P.make_frame(P.Ack(t), addr, G)

    up = [P.make_frame(P.WpListBegin(len(items)), G, addr), ack(P.PT.WPLIST_BEGIN)]
    for w in items:
        up += [P.make_frame(w, G, addr), ack(P.PT.WAYPOINT)]
    up += [P.make_frame(P.WpListCommit(len(items), 0), G, addr), ack(P.PT.WPLIST_COMMIT)]
    down = [P.make_frame(P.WpListInfoReq(), G, addr), P.make_frame(P.WpListInfo(50, 0), addr, G)]
    for i, w in enumerate(items):
        down += [P.make_frame(P.WpReq(0, i), G, addr), P.make_frame(w, addr, G)]
    return airtime(up), airtime(down)


def run(loss: float, seed: int, min_timeout: float | None) -> tuple[float, float, int]:
    st = UavStation(
        f"sim://?aircraft=1&state=airborne&loss={loss}&baud={BAUD}&seed={seed}",
        retries=30,
        seed=seed,
        logs_dir="/tmp/gcs-bench-logs",
    )
    st.step_dt = 0.001
    if min_timeout is not None:
        st.client.min_timeout = min_timeout
    wps = plan(st.world.autopilots[1].home_latlon)
    # warm the round-trip estimate with one command, as a real session would have
    assert st.set_broadcast(1, False).ok
    t0 = st.now()
    up = st.upload_waypoints(1, wps, retries=30)
    t1 = st.now()
    down = st.download_waypoints(1, retries=30)
    t2 = st.now()
    assert up.ok and down.ok and down.data == up.data, (up.message, down.message)
    resends = st.client.link_health(1).retries
    st.close()
    return t1 - t0, t2 - t1, resends


FAULTS = {"none": FaultConfig(), "loss 0.3, dup 0.1, corrupt 0.05": FaultConfig(0.3, 0.1, 0.05)}


def flying(world: UavWorld) -> None:
    """Both aircraft airborne (loitering), aircraft 1 with a two-waypoint flight plan."""
    with world.lock:
        prepare(world, "airborne")
        ap = world.autopilots[1]
        ap.waypoints = [
            P.Waypoint(
                P.WpSlot.LIST,
                i,
                P.WpKind.WAYPOINT,
                70.0,
                13.0,
                *offset_latlon(*ap.home_latlon, n, 300.0),
            )
            for i, n in enumerate((0.0, 400.0))
        ]


def executions(world: UavWorld) -> tuple[int, int]:
    with world.lock:
        ap = world.autopilots[1]
        return sum(1 for e in ap.executed if e.type == PT.MODE), int(ap.mode)


def acks_one_seed(faults: FaultConfig, seed: int, ops: int) -> tuple[int, int, int, int]:
    """(operations, exit 0, exit 0 but not executed, exit 0 but in another mode)."""
    world = UavWorld(2, faults=faults, seed=seed)
    flying(world)
    srv = CommBoxServer(world, commbox_port=0)
    thread = threading.Thread(target=srv.serve, daemon=True)
    thread.start()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    ok = not_executed = wrong_mode = 0
    try:
        for k in range(ops):
            mode = Mode.NAV if k % 2 == 0 else Mode.LOITER
            before, _ = executions(world)
            rc = subprocess.run(
                [sys.executable, "-m", "gcs", "uav", "--link", f"tcp://127.0.0.1:{srv.port}"]
                + ["--addr", "1", "--logs", "/tmp/gcs-bench-logs", mode.name.lower()],
                env=env,
                capture_output=True,
                timeout=60,
            ).returncode
            if rc != 0:
                continue
            after, now_mode = executions(world)
            ok += 1
            not_executed += after != before + 1
            wrong_mode += now_mode != mode
    finally:
        srv.stop_event.set()
        thread.join(5)
    return ops, ok, not_executed, wrong_mode


def acks(seeds: int, ops: int) -> None:
    print(f"fresh `gcs uav` processes, alternating nav/loiter, {seeds} seeds x {ops} operations")
    print(f"{'faults':32s} {'ops':>5} {'exit 0':>7} {'not executed':>13} {'wrong mode':>11}")
    for name, faults in FAULTS.items():
        tot = [0, 0, 0, 0]
        for seed in range(seeds):
            for i, v in enumerate(acks_one_seed(faults, seed, ops)):
                tot[i] += v
        print(f"{name:32s} {tot[0]:5d} {tot[1]:7d} {tot[2]:13d} {tot[3]:11d}")


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def fuzz(count: int, seed: int = 20261221) -> None:
    from sim.uav.fuzz import Feed, frames

    world = UavWorld(2, seed=1)
    prepare(world, "airborne")
    rng = random.Random(seed)
    t0 = time.perf_counter()
    step = max(count // 10, 1)
    print(f"{'frames':>9} {'frames/s':>9} {'RSS MB':>7} {'threads':>8} {'fds':>5}")
    for i in Feed(world).run(frames(rng, count, aircraft=2)):
        if i % step == 0:
            rate = i / (time.perf_counter() - t0)
            fds = len(os.listdir("/proc/self/fd"))
            print(f"{i:9d} {rate:9.0f} {rss_mb():7.1f} {threading.active_count():8d} {fds:5d}")
    st = world._station_dec.stats
    print(
        f"decoded {st.frames}, bad check {st.bad_check}, bad escape {st.bad_escape}, short "
        f"{st.short}, overlong {st.overlong}, junk bytes {st.junk_bytes}; malformed dropped "
        f"{world.malformed}, internal errors {world.internal_errors}; executed "
        f"{[len(a.executed) for a in world.autopilots.values()]}, radio log {len(world.radio_log)}"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", nargs="?", choices=("upload", "acks", "fuzz"), default="upload")
    ap.add_argument("--seeds", type=int, default=None, help="seeds (upload 5, acks 20)")
    ap.add_argument("--ops", type=int, default=10, help="acks: operations per seed (10)")
    ap.add_argument("--frames", type=int, default=1_000_000, help="fuzz: frames (1 000 000)")
    ap.add_argument(
        "--min-timeout",
        type=float,
        default=None,
        help="floor of the adaptive ack timeout (default: the client's, 0.02 s)",
    )
    args = ap.parse_args()
    if args.what == "acks":
        acks(args.seeds or 20, args.ops)
        return 0
    if args.what == "fuzz":
        fuzz(args.frames)
        return 0
    args.seeds = args.seeds or 5
    b_up, b_down = bound(plan((40.2338, -111.6585)))
    if args.min_timeout is None:
        from drivers.commbox.client import CommBoxClient

        args.min_timeout = CommBoxClient(None).min_timeout
    print(
        f"50 waypoints at {BAUD} baud; stop-and-wait lower bound: upload {b_up:.3f} s, "
        f"download {b_down:.3f} s; min timeout {args.min_timeout} s; {args.seeds} seeds"
    )
    print(
        f"{'loss':>5} {'upload s':>9} {'x bound':>8} {'download s':>11} {'x bound':>8} "
        f"{'resends':>8}"
    )
    for loss in (0.0, 0.1, 0.3):
        res = [run(loss, s, args.min_timeout) for s in range(1, args.seeds + 1)]
        u = statistics.mean(r[0] for r in res)
        d = statistics.mean(r[1] for r in res)
        rs = statistics.mean(r[2] for r in res)
        print(f"{loss:5.0%} {u:9.3f} {u / b_up:8.2f} {d:11.3f} {d / b_down:8.2f} {rs:8.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
