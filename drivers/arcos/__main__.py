"""Small ARCOS client tool: ``python -m drivers.arcos COMMAND URL ...``

* ``info URL`` — handshake, print the identity and CONFIG maxima as JSON, close.
* ``square URL [--side 1] [--speed 0.4] [--turn 45] [--start x,y,th]`` — on a simulator, place
  the robot at the start pose (SIM_SET_POSE), SETO, drive a square with VEL/RVEL, stop, and
  print the final odometry as a JSON line.
* ``drive URL --v V --omega W`` — drive until killed; prints ``moving`` once a SIP shows it.

Output lines are JSON (one per event) so tests and scripts can read them.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys

from drivers.arcos.client import ArcosClient, normalize_angle
from drivers.arcos.codec import ArcosError
from drivers.urls import parse_robot_link_url


def _emit(**kw) -> None:
    print(json.dumps(kw), flush=True)


async def _settle(c: ArcosClient, timeout: float = 3.0) -> None:
    """Wait until two consecutive SIPs show the robot at rest."""
    still = 0
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while still < 1 and loop.time() < end:
        s = await c.wait_sip(1.0)
        still = still + 1 if abs(s.v) < 0.002 and abs(s.omega) < 0.002 else 0


async def _forward(c: ArcosClient, dist: float, speed: float) -> None:
    x0, y0, _ = c.pose
    decel = 0.7
    while True:
        s = await c.wait_sip(1.0)
        done = math.hypot(s.x - x0, s.y - y0)
        rem = dist - done
        if rem <= 0.003:
            break
        v = min(speed, math.sqrt(2 * decel * rem), 4.0 * rem + 0.02)
        c.set_velocity(v, 0.0)
    c.set_velocity(0.0, 0.0)
    await _settle(c)


async def _turn(c: ArcosClient, angle: float, rate_deg: float) -> None:
    target = normalize_angle(c.pose[2] + angle)
    rdecel = 2.0
    while True:
        s = await c.wait_sip(1.0)
        err = normalize_angle(target - s.th)
        if abs(err) < math.radians(0.6):
            break
        w = min(math.radians(rate_deg), math.sqrt(2 * rdecel * abs(err)), 4.0 * abs(err) + 0.02)
        c.set_velocity(0.0, math.copysign(w, err))
    c.set_velocity(0.0, 0.0)
    await _settle(c)


async def square(url: str, side: float, speed: float, turn: float, start) -> int:
    c = ArcosClient(url)
    ident = await c.connect()
    _emit(event="connected", name=ident.name, subclass=ident.subclass)
    await c.enable()
    if start is not None:
        x, y, th = start
        th = math.radians(round(math.degrees(th)))  # SIM_SET_POSE carries whole degrees
        x, y = round(x * 1000) / 1000, round(y * 1000) / 1000
        c.sim_set_pose(x, y, th)
        await c.set_odometry((x, y, th))
    for k in range(4):
        await _forward(c, side, speed)
        if k < 3:  # four sides, three corners: back where it started
            await _turn(c, math.pi / 2, turn)
    x, y, th = c.pose
    _emit(event="done", x=x, y=y, th=th, sips=c.sip_count)
    await c.close()
    return 0


async def drive(url: str, v: float, omega: float) -> int:
    c = ArcosClient(url)
    await c.connect()
    await c.enable()
    c.set_velocity(v, omega)
    await c.wait_sip(3.0, lambda s: abs(s.v) > 0.5 * abs(v) and abs(s.omega) >= 0.5 * abs(omega))
    _emit(event="moving")
    while c.healthy:
        await asyncio.sleep(0.2)
    return 1


async def info(url: str) -> int:
    c = ArcosClient(url)
    ident = await c.connect()
    cfg = c.config
    _emit(
        event="info",
        name=ident.name,
        robot_class=ident.robot_class,
        subclass=ident.subclass,
        serial=cfg.serial if cfg else None,
        trans_vel_max=cfg.trans_vel_max if cfg else None,
        rot_vel_max=cfg.rot_vel_max if cfg else None,
    )
    await c.close()
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m drivers.arcos")
    sub = p.add_subparsers(dest="cmd", required=True)
    pi = sub.add_parser("info")
    pi.add_argument("url")
    ps = sub.add_parser("square")
    ps.add_argument("url")
    ps.add_argument("--side", type=float, default=1.0)
    ps.add_argument("--speed", type=float, default=0.6)
    ps.add_argument("--turn", type=float, default=50.0, help="deg/s")
    ps.add_argument("--start", default=None, help="x,y,th (m, m, rad)")
    pd = sub.add_parser("drive")
    pd.add_argument("url")
    pd.add_argument("--v", type=float, default=0.2)
    pd.add_argument("--omega", type=float, default=0.0)
    a = p.parse_args(argv)
    try:
        parse_robot_link_url(a.url)
        start = tuple(float(t) for t in a.start.split(",")) if getattr(a, "start", None) else None
    except ValueError as exc:
        p.error(str(exc))  # one line, exit status 2
    try:
        if a.cmd == "info":
            return asyncio.run(info(a.url))
        if a.cmd == "square":
            return asyncio.run(square(a.url, a.side, a.speed, a.turn, start))
        return asyncio.run(drive(a.url, a.v, a.omega))
    except (ArcosError, ValueError) as exc:
        print(f"{p.prog}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
