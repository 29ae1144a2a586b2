"""Benchmark: the thesis follower (controllers.follower) flown over MAVLink.

Lock-step `mavlink+sim://?aircraft=2&state=airborne&wind=2,1` with the MAVLink adapter
(gcs/uav/mavlink_adapter.py): the leader flies the rectangle of gcs.uav.follow in AUTO, the
follower gets one DO_REPOSITION per second (GUIDED), each only once the previous one was
acknowledged, computed from 2 Hz polled telemetry as tests/uav/test_follower.py does over the
CommBox (leader course rate and corner anticipation from the mission's current item; no
commanded course: MAVLink has none in the polled set). Station-keeping error = distance from
the follower to its slot, RMS over 5 minutes after a 60 s settling minute; separation sampled
at 5 Hz.

    python bench/bench_mavlink_follower.py [--loss 0.0] [--seed 4] [--right -20]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers.follower import FollowerParams, follower_waypoint, slot_position  # noqa: E402
from drivers.commbox import packets as P  # noqa: E402
from drivers.commbox.packets import Mode  # noqa: E402
from drivers.mavlink.client import MavlinkClient  # noqa: E402
from gcs.uav.follow import rectangle_plan, rms  # noqa: E402
from gcs.uav.mavlink_adapter import MavlinkAdapter  # noqa: E402
from gcs.uav.station import latlon_offset, offset_latlon  # noqa: E402
from sim.mavlink.link import open_mavlink_sim  # noqa: E402


def fly(loss: float, seed: int, right: float, minutes: float = 5.0) -> tuple[float, float, int]:
    url = f"mavlink+sim://?aircraft=2&state=airborne&wind=2,1&loss={loss}&seed={seed}"
    world, transport, _ = open_mavlink_sim(url)
    client = MavlinkClient(transport, clock=lambda: world.t)
    ad = MavlinkAdapter(client)
    nav_t: dict[int, float] = {}
    courses: list[tuple[float, float]] = []

    def on_nav(kind, addr, obj, t) -> None:
        if kind == "nav":
            nav_t[addr] = t
            if addr == 1:
                courses.append((t, obj["course"]))
                del courses[:-3]

    ad.listeners.append(on_nav)

    def course_rate() -> float:
        if len(courses) < 2:
            return 0.0
        (t0, c0), (t1, c1) = courses[0], courses[-1]
        return math.remainder(c1 - c0, 2 * math.pi) / max(t1 - t0, 1e-3)

    def corner(lnav) -> dict:
        """As gcs.uav.follow.FollowerMode._corner: the leader's target and the next waypoint."""
        if not math.isfinite(lnav["desired_lat"]):
            return {}
        target = (lnav["desired_lat"], lnav["desired_lon"])
        i = next(i for i, w in enumerate(plan) if (w.lat, w.lon) == target)
        nxt = plan[(i + 1) % len(plan)]
        here = (lnav["lat"], lnav["lon"])
        return {
            "leader_target_ne": latlon_offset(plan[i].lat, plan[i].lon, *here),
            "leader_next_ne": latlon_offset(nxt.lat, nxt.lon, *here),
            "leader_switch_radius": plan[i].radius,
        }

    def step(seconds: float) -> None:
        end = world.t + seconds
        while world.t < end - 1e-9:
            world.advance(world.t + 0.01)
            client.service()

    def run(pending) -> None:
        while not pending.done:
            step(0.01)

    fac = world.vehicles[2].ap  # the follower starts 150 m south of the leader, as over the
    fac.aircraft.n -= 170.0  # CommBox (gcs.uav.follow.start_formation climbs it out there)
    fac.loiter_center = (fac.loiter_center[0] - 170.0, fac.loiter_center[1])
    ad.set_polling([1, 2])
    step(2.0)
    run(client.request_message(1, 242))
    home = world.vehicles[1].ap.home_latlon
    plan = rectangle_plan(home, 80.0)
    ok, why = ad.upload_waypoints(1, plan, run)
    assert ok, why
    mode = ad.set_mode(1, Mode.NAV)
    run(mode)
    assert mode.ok, mode.reason
    params = FollowerParams(behind=30, right=right, above=10)
    L, F = world.vehicles[1].ap.aircraft, world.vehicles[2].ap.aircraft
    pending, sent, errs, dmin = None, 0, [], math.inf
    for k in range(int(60 + minutes * 60)):
        if pending is None or pending.done:
            lstd, lnav = ad.telemetry(1)
            _, fnav = ad.telemetry(2)
            fn, fe = latlon_offset(fnav["lat"], fnav["lon"], lnav["lat"], lnav["lon"])
            out = follower_waypoint(
                [0.0, 0.0], lstd["altitude"], lnav["course"], lnav["ground_speed"],
                lstd["airspeed"], world.t - nav_t[1], [fn, fe], params,
                leader_course_rate=course_rate(), **corner(lnav),
                follower_age=world.t - nav_t[2], follower_course=fnav["course"],
                follower_speed=fnav["ground_speed"],
                follower_airspeed=ad.telemetry(2)[0]["airspeed"],
            )  # fmt: skip
            la, lo = offset_latlon(lnav["lat"], lnav["lon"], float(out["n"][0]),
                                   float(out["e"][0]))  # fmt: skip
            wp = P.Waypoint(P.WpSlot.GOTO, 0, P.WpKind.WAYPOINT, float(out["alt"][0]),
                            float(out["airspeed"][0]), la, lo, float(out["radius"][0]))  # fmt: skip
            pending = ad.send_waypoint(2, wp)
            sent += 1
        for _ in range(5):
            step(0.2)
            dmin = min(dmin, math.hypot(F.n - L.n, F.e - L.e))
        slot = slot_position([L.n, L.e], L.chi, params)[0]
        if k >= 60:
            errs.append(math.hypot(F.n - slot[0], F.e - slot[1]))
    return rms(errs), dmin, sent


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--loss", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--right", type=float, default=-20.0)
    args = ap.parse_args()
    err, dmin, sent = fly(args.loss, args.seed, args.right)
    print(f"MAVLink follower, right={args.right:+.0f} m, loss {args.loss:.0%}: RMS error "
          f"{err:.1f} m, closest approach {dmin:.1f} m, {sent} repositions")  # fmt: skip


if __name__ == "__main__":
    main()
