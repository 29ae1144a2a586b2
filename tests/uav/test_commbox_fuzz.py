"""Must hold (issue 16): fuzzing the simulated CommBox endpoint with random and mutated frames
leaves it alive, serving a valid station, with memory, threads and descriptors flat.

In-process: 100 000 pieces of wire data (fixed seed) into the CommBox's station side, the radio
and the autopilot running in simulated time. Over TCP: a shorter run from several connections,
one that never reads and some that hang up at once, against the served endpoint.
"""

from __future__ import annotations

import os
import random
import socket
import threading
import time

from drivers.commbox import packets as P
from drivers.commbox.client import CommBoxClient
from drivers.commbox.packets import Mode
from gcs.uav.station import UavStation
from sim.uav.fuzz import Feed, frames, send_chunked
from sim.uav.link import WorldTransport, prepare
from sim.uav.world import UavWorld

FRAMES = 100_000


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def descriptors() -> int:
    return len(os.listdir("/proc/self/fd"))


def served_in_lockstep(world: UavWorld, t: float) -> tuple[int, P.Packet | None]:
    """A fresh station after the fuzz: telemetry polls answered, and a command answered."""
    now = [t]
    client = CommBoxClient(WorldTransport(world), clock=lambda: now[0], seed=5)
    client.set_polling([1])
    cmd = client.submit(1, P.ModeCmd(Mode.LOITER))
    end = now[0] + 5.0
    while now[0] < end and not (cmd.done and client.link_health(1).polls_answered >= 4):
        now[0] += 0.01
        world.advance(now[0])
        client.service(now=now[0])
    return client.link_health(1).polls_answered, cmd.reply


def test_fuzzed_endpoint_in_process_stays_up_and_flat():
    world = UavWorld(1, seed=1)
    prepare(world, "airborne")
    rng = random.Random(20261221)
    fed, rss = Feed(world), []
    for i in fed.run(frames(rng, FRAMES, aircraft=1)):
        if i % (FRAMES // 4) == 0:
            rss.append(rss_mb())
    stats = world._station_dec.stats
    # the fuzz reached every layer: framing errors, bad payloads, refusals, executions
    assert stats.frames > 50_000 and stats.bad_check > 1_000 and stats.junk_bytes > 10_000
    ap = world.autopilots[1]
    assert world.malformed > 100 and len(ap.executed) > 1_000 and ap.sessions > 100
    assert world.internal_errors == 0, list(world.malformed_notes)
    assert rss[-1] - rss[1] < 8.0, rss  # bounded logs, caches and buffers: no growth
    answered, reply = served_in_lockstep(world, fed.t)
    assert answered >= 4 and isinstance(reply, P.Ack)


def test_fuzzed_endpoint_over_tcp_stays_up_and_flat(served_world, tmp_path):
    srv = served_world(1, seed=2)
    with srv.world.lock:
        prepare(srv.world, "airborne")
    port = srv.port
    rng = random.Random(7)
    before = (threading.active_count(), descriptors())
    deaf = socket.create_connection(("127.0.0.1", port))  # sends, never reads
    deaf.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    for _ in range(3):
        with socket.create_connection(("127.0.0.1", port)) as s:
            send_chunked(s, frames(rng, 3_000, aircraft=1))
        for _ in range(20):  # connect and hang up at once
            socket.create_connection(("127.0.0.1", port)).close()
        for _ in range(20):
            deaf.sendall(b"\xff\x55\xaa" * 50)
    time.sleep(0.3)
    st = UavStation(srv.endpoints[0], poll=[1], logs_dir=tmp_path, seed=3)
    try:
        assert st.wait_until(lambda: st.client.link_health(1).polls_answered >= 4, 10)
        # The autopilot answers (acknowledges, or refuses: the fuzz may have made it fly).
        served = st.zero_pressure(1)
        assert served.ok or "refused:" in served.message, served.message
    finally:
        st.close()
    deaf.close()
    end = time.monotonic() + 5
    while len(srv.clients) > 0 and time.monotonic() < end:
        time.sleep(0.02)
    assert srv.clients == [] and srv.error is None
    assert srv.world.internal_errors == 0, list(srv.world.malformed_notes)
    assert (threading.active_count(), descriptors()) == before
