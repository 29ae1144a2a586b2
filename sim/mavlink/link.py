"""In-process `mavlink+sim://` link: a MavWorld behind a byte transport, lock-step or wall clock.

URL: ``mavlink+sim://?aircraft=2&loss=0.1&duplicate=0.05&corrupt=0.01&delay=20&seed=1&wind=2,1
&clock=sim|wall&state=fresh|ready|airborne``, the options of the CommBox `sim://` link but
``baud`` (the MAVLink radio has no air time).
``clock=sim`` (default): the owner advances simulated time (`world.advance(t)`).
"""

from __future__ import annotations

import math

from drivers.commbox.packets import Mode
from sim.mavlink.world import MavWorld
from sim.uav.faults import FaultConfig
from sim.uav.link import SimSpec, WorldTransport, parse_sim_url

SCHEME = "mavlink+sim"


def parse_mavlink_sim_url(url: str) -> SimSpec:
    if not url.startswith(SCHEME + ":"):
        raise ValueError(f"{url}: not a {SCHEME}:// URL")
    spec = parse_sim_url("sim" + url[len(SCHEME) :])
    if spec.baud is not None:
        raise ValueError(f"{url}: the MAVLink simulator has no baud option (no air time)")
    return spec


def prepare(world: MavWorld, state: str) -> None:
    """`ready`: pressure zeroed and home set; `airborne`: also armed and loitering."""
    if state == "fresh":
        return
    for v in world.vehicles.values():
        ap, ac = v.ap, v.ap.aircraft
        ac.zero_pressure()
        ap.home_set = True
        ap.home_latlon = ac.gps_latlon()
        if state == "airborne":
            ac.on_ground = False
            ac.h = 60.0 + 10 * v.sysid
            ac.va = 13.0
            ac.psi = ac.chi = math.pi / 2
            ap.mode = Mode.LOITER
            ap.loiter_center = (ac.n, ac.e + 60.0)
            ap.hold_alt = ac.h
            v.armed = True
            v.custom_mode = 12


def open_mavlink_sim(url: str) -> tuple[MavWorld, WorldTransport, SimSpec]:
    spec = parse_mavlink_sim_url(url)
    world = MavWorld(spec.aircraft, faults=spec.faults or FaultConfig(), seed=spec.seed,
                     wind=spec.wind)  # fmt: skip
    prepare(world, spec.state)
    transport = WorldTransport(world, wall=spec.clock == "wall")  # type: ignore[arg-type]
    transport.name = url
    return world, transport, spec
