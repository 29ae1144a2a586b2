"""Modes (thesis 5.4.2): take-off and landing (waypoint, then the mode), loiter, navigation,
manual, and the RC transmitter."""

from __future__ import annotations

import math

from controllers.geodesy import offset_latlon
from drivers.commbox.packets import Mode, Waypoint, WpKind, WpSlot
from gcs.uav import limits
from gcs.uav.core import StationCore
from gcs.uav.results import OpResult


def set_mode(core: StationCore, addr: int, mode: Mode, wait: bool = True):
    """Command `mode`; the mode watch then counts the change as commanded. With wait=False
    returns the pending send (the follower's loiter on suspension)."""
    if int(mode) not in Mode._value2member_map_:
        return core.refuse(addr, "mode", limits.LimitError(f"unknown mode {mode}"))
    cmd = core.adapter.set_mode(addr, Mode(mode))
    core.watch.commanded(addr, int(mode), cmd)
    core.command(addr, cmd, wait=wait)
    if not wait:
        return cmd
    return core.result(cmd, f"aircraft {addr}: mode {Mode(mode).name.lower()}")


def _here(core: StationCore, addr: int) -> tuple[float, float] | None:
    """The aircraft's GPS position; raises LimitError for a position that is no position."""
    tel = core.fresh_telemetry(addr)
    if tel is None or not tel.nav or math.isnan(tel.lat):
        return None
    limits.check_position(tel.lat, tel.lon, f"aircraft {addr}'s reported position")
    return tel.lat, tel.lon


def takeoff(core, addr, alt=60.0, airspeed=13.0, radius=50.0, lat=None, lon=None) -> OpResult:
    """Send the take-off waypoint, and only once it is acknowledged, the take-off mode."""
    try:
        limits.check("takeoff_alt", alt)
        here = _here(core, addr) if lat is None or lon is None else (lat, lon)
    except limits.LimitError as exc:
        return core.refuse(addr, "take-off", exc)
    if here is None:
        return OpResult(
            False,
            f"aircraft {addr}: no GPS position for the take-off waypoint (give --lat/--lon)",
        )
    lat, lon = offset_latlon(*here, 0.0, 0.0)
    wp = Waypoint(WpSlot.TAKEOFF, 0, WpKind.TAKEOFF, alt, airspeed, lat, lon, radius)
    return _waypoint_then_mode(core, addr, wp, Mode.TAKEOFF, f"taking off to {alt:.0f} m")


def land(
    core: StationCore,
    addr: int,
    lat: float | None = None,
    lon: float | None = None,
    rally_lat: float | None = None,
    rally_lon: float | None = None,
    descent_rate: float = 1.5,
    radius: float = 50.0,
    break_alt: float = 15.0,
    airspeed: float = 12.0,
) -> OpResult:
    """Send the landing waypoint (touchdown, descent rate, rally point), then land mode."""
    if lat is None or lon is None:
        home = core.home(addr)
        if home is None:
            return OpResult(False, f"aircraft {addr}: no GPS home to land at (give --lat/--lon)")
        try:
            limits.check_position(*home, f"aircraft {addr}'s reported home")
        except limits.LimitError as exc:
            return core.refuse(addr, "landing", exc)
        lat, lon = home
    if rally_lat is None or rally_lon is None:
        rally_lat, rally_lon = offset_latlon(lat, lon, -120.0, 0.0)
    wp = Waypoint(
        WpSlot.LANDING,
        0,
        WpKind.LANDING,
        0.0,
        airspeed,
        lat,
        lon,
        radius,
        descent_rate,
        break_alt,
        rally_lat,
        rally_lon,
    )
    return _waypoint_then_mode(core, addr, wp, Mode.LAND, "landing")


def _waypoint_then_mode(
    core: StationCore, addr: int, wp: Waypoint, mode: Mode, doing: str
) -> OpResult:
    """Send a waypoint and, only once it is acknowledged, the mode that flies it."""
    what = "take-off" if mode == Mode.TAKEOFF else "landing"
    try:
        limits.check_waypoint(wp, f"{what} waypoint")
    except limits.LimitError as exc:
        return core.refuse(addr, what, exc)
    cmd = core.command(addr, core.adapter.send_waypoint(addr, wp))
    if not cmd.ok:
        return core.result(cmd, "")
    r = set_mode(core, addr, mode)
    if r:
        r.message = f"aircraft {addr}: {doing}"
    return r


def set_rc_destination(core: StationCore, addr: int) -> OpResult:
    try:
        limits.check_int("addr", addr)
    except limits.LimitError as exc:
        return core.refuse(0, "RC destination", exc)
    cmd = core.command(0, core.adapter.set_rc_destination(addr))
    if core.adapter.family == "mavlink":  # no modem: the station's own sticks are what moves
        return core.result(cmd, f"the station's sticks now drive aircraft {addr}")
    return core.result(cmd, f"RC transmitter now controls aircraft {addr}")


def set_rc_sticks(core: StationCore, aileron=0, elevator=0, throttle=0, rudder=0) -> OpResult:
    try:
        sticks = [
            limits.check_int(n, v)
            for n, v in (
                ("aileron", aileron),
                ("elevator", elevator),
                ("throttle", throttle),
                ("rudder", rudder),
            )
        ]
    except limits.LimitError as exc:
        return core.refuse(0, "RC sticks", exc)
    cmd = core.command(0, core.adapter.set_rc_sticks(*sticks))
    return core.result(cmd, "RC sticks set")
