"""Serve simulated aircraft as MAVLink vehicles on a TCP port, on the wall clock."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable

from sim.mavlink.world import MavWorld
from sim.uav.faults import FaultConfig
from sim.uav.serve import CommBoxServer


def serve_mavlink(
    n: int,
    mavlink_port: int,
    host: str = "127.0.0.1",
    loss: float = 0.0,
    duplicate: float = 0.0,
    corrupt: float = 0.0,
    delay_ms: float = 0.0,
    seed: int = 0,
    time_scale: float = 1.0,
    truth_log: str | None = None,
    ready: Callable[[list[str]], None] | None = None,
    stop: threading.Event | None = None,
) -> None:
    """Blocking: n ArduPlane-like vehicles (system ids 1..n) on TCP `host:mavlink_port`.

    Calls ready(["mavlink+tcp://HOST:PORT"]) once listening and runs until `stop` is set.
    The server is the CommBox one (bytes of every client into one radio, replies to all).
    `truth_log`: a file the vehicles' ground truth is appended to (`MavWorld.write_truth`).
    """
    faults = FaultConfig(loss=loss, duplicate=duplicate, corrupt=corrupt, delay_ms=delay_ms)
    world = MavWorld(n, faults=faults, seed=seed, time_scale=time_scale)
    truth = open(truth_log, "a", encoding="ascii") if truth_log else contextlib.nullcontext()  # noqa: SIM115
    with truth:
        if truth_log:
            world.write_truth(truth)
        server = CommBoxServer(world, commbox_port=mavlink_port, host=host, time_scale=time_scale)  # type: ignore[arg-type]
        if ready is not None:
            ready([f"mavlink+tcp://{host}:{server.port}"])
        server.serve(stop)
