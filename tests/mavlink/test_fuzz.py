"""Must hold (issue 16) for the simulator's MAVLink endpoint (`gcs sim --mavlink-port`): random
and mutated MAVLink frames leave it alive, serving a valid station, with memory, threads and
descriptors flat; one frame with a value a handler cannot use never ends the process.

In-process: 100 000 pieces of wire data (sim/mavlink/fuzz.py, fixed seed) into the vehicles'
station side, radio and vehicles in simulated time. End to end: the frames that ended
`gcs sim --mavlink-port` on main (REQUEST_DATA_STREAM at rate 0, DO_SET_MODE with NaN, a
float MISSION_ITEM at NaN latitude), then a valid command answered.

A longer run by hand: ``python -m tests.mavlink.test_fuzz --frames 1000000 --seed 7``.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import socket
import subprocess
import sys
import threading
import time

from pymavlink.dialects.v20 import ardupilotmega as mav

from drivers.mavlink.client import open_client
from sim.mavlink.fuzz import frames
from sim.mavlink.link import prepare
from sim.mavlink.world import MavWorld
from sim.uav.fuzz import Feed, send_chunked

FRAMES = 100_000


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def footprint() -> tuple[int, int]:
    return threading.active_count(), len(os.listdir("/proc/self/fd"))


def acks(data: bytes) -> list:
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    return [m for m in parser.parse_buffer(data) or [] if m.get_type() == "COMMAND_ACK"]


def served_in_lockstep(world: MavWorld, t: float) -> list:
    """A fresh station after the fuzz: a read (REQUEST_MESSAGE of HEARTBEAT) and a pre-arm
    check, each resent every 0.5 s until its COMMAND_ACK comes (as a station does: the last
    fuzz frame may have been a header whose length swallows the station's first bytes)."""
    link = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    world.station_read()
    wanted = {mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_RUN_PREARM_CHECKS}
    got: list = []
    for _ in range(10):
        for cmd in wanted - {a.command for a in got}:
            msg = link.command_long_encode(1, 1, cmd, 1, 0, 0, 0, 0, 0, 0, 0)
            world.station_write(msg.pack(link))
        for _ in range(10):
            t += 0.05
            world.advance(t)
            got += acks(world.station_read())
        if wanted <= {a.command for a in got}:
            break
    return got


def test_fuzzed_vehicles_in_process_stay_up_and_flat():
    world = MavWorld(2, seed=1)
    prepare(world, "airborne")
    rng = random.Random(20261224)
    fed, rss = Feed(world), []
    before = footprint()
    for i in fed.run(frames(rng, FRAMES, aircraft=2)):
        if i % (FRAMES // 4) == 0:
            rss.append(rss_mb())
    # the fuzz reached the handlers: frames parsed, commands executed, parameters, missions
    v1 = world.vehicles[1]
    assert world.uplink_frames > 40_000
    assert len(v1.executed) > 1_000 and v1.foreign > 1_000
    assert world.internal_errors == 0, list(world.error_notes)
    assert rss[-1] - rss[1] < 8.0, rss  # bounded logs and caches: no growth
    assert footprint() == before
    got = served_in_lockstep(world, fed.t)
    assert {a.command for a in got} >= {mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_RUN_PREARM_CHECKS}


def start_sim() -> tuple[subprocess.Popen, str, str, int]:
    """`gcs sim --aircraft 1 --mavlink-port 0`: the process, its URL, host and port."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", "sim", "--aircraft", "1", "--mavlink-port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    url = proc.stdout.readline().split(": ", 1)[1].strip()  # mavlink 1: mavlink+tcp://H:P
    host, port = url.rsplit("/", 1)[1].split(":")
    return proc, url, host, int(port)


def test_gcs_sim_mavlink_survives_frames_its_handlers_cannot_use():
    proc, _, host, port = start_sim()
    try:
        link = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        bad = [
            link.request_data_stream_encode(1, 1, 0, 0, 1),  # rate 0, start: 1/0 on main
            link.command_long_encode(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, math.nan, 0, 0, 0, 0, 0, 0),
            link.mission_item_encode(1, 1, 0, 3, 16, 2, 1, 0, 0, 0, 0, math.nan, 0, 50),
            link.param_set_encode(1, 1, b"AIRSPEED_CRUISE", math.inf, 9),
        ]
        good = link.command_long_encode(1, 1, mav.MAV_CMD_RUN_PREARM_CHECKS, 0, 0, 0, 0, 0, 0, 0, 0)
        with socket.create_connection((host, port), timeout=5.0) as s:
            s.sendall(b"".join(m.pack(link) for m in bad))
            s.sendall(good.pack(link))
            data, end = b"", time.monotonic() + 10
            while time.monotonic() < end:
                chunk = s.recv(65536)
                assert chunk, "gcs sim hung up"
                data += chunk
                got = [a.command for a in acks(data)]
                if mav.MAV_CMD_RUN_PREARM_CHECKS in got:
                    break
        assert got == [mav.MAV_CMD_DO_SET_MODE, mav.MAV_CMD_RUN_PREARM_CHECKS], got
        assert acks(data)[0].result == mav.MAV_RESULT_DENIED
        assert proc.poll() is None
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert "Traceback" not in err and "error" not in err, err


def process_footprint(pid: int) -> tuple[float, int, int]:
    """(RSS MB, threads, descriptors) of process `pid`."""
    with open(f"/proc/{pid}/statm") as f:
        rss = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
    return rss, len(os.listdir(f"/proc/{pid}/task")), len(os.listdir(f"/proc/{pid}/fd"))


def test_gcs_sim_mavlink_over_tcp_stays_up_and_flat():
    """`gcs sim --mavlink-port` fuzzed over TCP from several connections, one that never
    reads and some that hang up at once; then a station is served, and the process has the
    threads and descriptors it had, and about its memory."""
    proc, url, host, port = start_sim()
    try:
        served_and_flat(proc.pid, url, host, port)
        assert proc.poll() is None
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert "Traceback" not in err and "error" not in err, err


def served_and_flat(pid: int, url: str, host: str, port: int) -> None:
    before = process_footprint(pid)
    rng = random.Random(11)
    deaf = socket.create_connection((host, port))
    deaf.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    for _ in range(3):
        with socket.create_connection((host, port)) as s:
            send_chunked(s, frames(rng, 5_000, aircraft=1))
        for _ in range(20):
            socket.create_connection((host, port)).close()
        deaf.sendall(b"\xfd\x00" * 100)
    deaf.close()
    client = open_client(url)
    try:
        op = client.command(1, mav.MAV_CMD_RUN_PREARM_CHECKS)
        assert op.wait(10) and op.ok, op
    finally:
        client.close()
    end = time.monotonic() + 5
    while time.monotonic() < end and process_footprint(pid)[2] != before[2]:
        time.sleep(0.05)
    after = process_footprint(pid)
    assert after[1:] == before[1:], (before, after)
    assert after[0] - before[0] < 8.0, (before, after)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--frames", type=int, default=1_000_000)
    p.add_argument("--seed", type=int, default=7)
    args = p.parse_args()
    world = MavWorld(2, seed=1)
    prepare(world, "airborne")
    rng, fed, step, t0 = (
        random.Random(args.seed),
        Feed(world),
        max(args.frames // 10, 1),
        time.perf_counter(),
    )
    print(f"{'frames':>9} {'frames/s':>9} {'RSS MB':>7} {'threads':>8} {'fds':>5}")
    for i in fed.run(frames(rng, args.frames, aircraft=2)):
        if i % step == 0:
            rate = i / (time.perf_counter() - t0)
            threads, fds = footprint()
            print(f"{i:9d} {rate:9.0f} {rss_mb():7.1f} {threads:8d} {fds:5d}")
    served = {a.command for a in served_in_lockstep(world, fed.t)}
    print(
        f"uplink frames {world.uplink_frames}, internal errors {world.internal_errors}, executed "
        f"{[len(v.executed) for v in world.vehicles.values()]}, foreign "
        f"{[v.foreign for v in world.vehicles.values()]}, served afterwards: "
        f"{sorted(served) == sorted({mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_RUN_PREARM_CHECKS})}"
    )


if __name__ == "__main__":
    main()
