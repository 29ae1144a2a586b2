"""Client and simulator endpoint in separate processes over real TCP on 127.0.0.1: the client
process (``python -m drivers.arcos square``) handshakes, places the robot (SIM_SET_POSE),
drives a 1 m square with VEL/RVEL, and its odometry must match the world's true pose."""

from __future__ import annotations

import asyncio
import json
import math
import sys
from pathlib import Path

from sim.arcos_endpoint import ArcosSimulator, build_world

ROOT = Path(__file__).resolve().parents[2]
START = (0.5, -0.5, 0.3)


SIDE = 0.5
"""m: half the script's default side, so that the run takes seconds, not twenty."""


async def run_square(url: str, timeout: float = 20.0) -> dict:
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-m",
        "drivers.arcos",
        "square",
        url,
        "--start",
        ",".join(map(str, START)),
        "--side",
        str(SIDE),
        "--turn",
        "120",
        cwd=ROOT,
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
    )
    try:
        out, err = await asyncio.wait_for(proc.communicate(), timeout)
    finally:
        if proc.returncode is None:
            proc.kill()
    assert proc.returncode == 0, err.decode()
    events = [json.loads(line) for line in out.decode().splitlines()]
    return {e["event"]: e for e in events}


def angle_diff(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


async def test_square_over_tcp_between_processes():
    world = build_world(1)
    async with ArcosSimulator(world, first_port=0) as sim:
        events = await run_square(sim.urls[0])
        await asyncio.sleep(0.05)
        true = world.true_poses()[0]
    done = events["done"]
    assert events["connected"]["subclass"] == "amigo-sh"
    err_xy = math.hypot(done["x"] - true[0], done["y"] - true[1])
    err_th = math.degrees(angle_diff(done["th"], true[2]))
    print(f"TCP square: odometry vs true pose {err_xy * 1000:.2f} mm, {err_th:.3f} deg")
    assert err_xy < 0.02 and err_th < 2.0
    # it really drove a square: back near the start after 4 m
    assert math.hypot(true[0] - START[0], true[1] - START[1]) < 0.15
    assert done["sips"] > 150
