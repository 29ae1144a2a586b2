"""What can be flown: every setpoint the station sends is checked here first.

One table, `FIELDS`, gives for each operator-settable quantity its unit and the closed range an
aircraft of the testbed can fly (always inside what the protocol field can carry). The station
API checks before anything is queued, so the console, `gcs uav` and the follower share it;
`gcs uav` also uses it to check options where they are parsed (exit 2). docs/uav.md lists the
table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drivers.commbox.packets import Waypoint, WpKind


class LimitError(ValueError):
    """A value that cannot be flown; the message names the field, the value and the range."""


@dataclass(frozen=True)
class Field:
    unit: str
    lo: float
    hi: float
    what: str


FIELDS: dict[str, Field] = {
    "alt": Field("m", 0.0, 1000.0, "waypoint altitude above home"),
    "takeoff_alt": Field("m", 20.0, 1000.0, "take-off altitude above home"),
    "airspeed": Field("m/s", 8.0, 30.0, "airspeed"),
    "radius": Field("m", 5.0, 5000.0, "orbit / acceptance radius"),
    "lat": Field("deg", -90.0, 90.0, "latitude"),
    "lon": Field("deg", -180.0, 180.0, "longitude"),
    "descent_rate": Field("m/s", 0.2, 10.0, "landing descent rate"),
    "break_alt": Field("m", 0.0, 200.0, "landing break-out altitude"),
    "gps_timeout": Field("s", 0.1, 6553.5, "GPS-loss failsafe timeout"),
    "comm_timeout": Field("s", 0.1, 6553.5, "loss-of-communication failsafe timeout"),
    "low_battery": Field("V", 3.0, 60.0, "low-battery failsafe threshold"),
    "critical_battery": Field("V", 3.0, 60.0, "critical-battery failsafe threshold"),
    "alt_min": Field("m", 0.0, 5000.0, "altitude failsafe floor"),
    "alt_max": Field("m", 1.0, 5000.0, "altitude failsafe ceiling"),
    "aileron": Field("%", -100, 100, "RC aileron"),
    "elevator": Field("%", -100, 100, "RC elevator"),
    "rudder": Field("%", -100, 100, "RC rudder"),
    "throttle": Field("%", 0, 100, "RC throttle"),
    "addr": Field("", 1, 0xEFFF, "aircraft address"),
    "follower_floor": Field("m", 20.0, 1000.0, "lowest follower altitude above home"),
    "behind": Field("m", -1000.0, 1000.0, "follower offset behind the leader"),
    "right": Field("m", -1000.0, 1000.0, "follower offset right of the leader's track"),
    "above": Field("m", -500.0, 500.0, "follower offset above the leader"),
    "poll_period": Field("s", 0.05, 60.0, "telemetry polling period"),
    "ack_timeout": Field("s", 0.01, 60.0, "acknowledgement timeout per try"),
    "retries": Field("", 0, 100, "resends per packet"),
    "duration": Field("s", 0.1, 86400.0, "duration"),
    "seconds": Field("s", 0.1, 86400.0, "duration"),
}


def check(name: str, value: float) -> float:
    """`value` as a float if finite and within FIELDS[name]; raises LimitError otherwise."""
    f = FIELDS[name]
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise LimitError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise LimitError(f"{name} {value}: must be a finite number ({f.what})")
    if not f.lo <= v <= f.hi:
        raise LimitError(
            f"{name} {v:g} {f.unit}: out of range {f.lo:g}..{f.hi:g} {f.unit}".rstrip()
            + f" ({f.what})"
        )
    return v


def check_int(name: str, value: float) -> int:
    v = check(name, value)
    if v != int(v):
        raise LimitError(f"{name} {v:g}: must be a whole number ({FIELDS[name].what})")
    return int(v)


def check_waypoint(wp: Waypoint, what: str = "waypoint") -> None:
    """Every field of a waypoint record; landing records also their descent and rally point."""
    try:
        check("alt", wp.alt)
        check("airspeed", wp.airspeed)
        check("lat", wp.lat)
        check("lon", wp.lon)
        check("radius", wp.radius)
        if wp.kind == WpKind.LANDING:
            check("descent_rate", wp.descent_rate)
            check("break_alt", wp.break_alt)
            check("lat", wp.rally_lat)
            check("lon", wp.rally_lon)
    except LimitError as exc:
        raise LimitError(f"{what}: {exc}") from None


def check_position(lat: float, lon: float, what: str) -> None:
    """A position reported by an aircraft (telemetry may carry anything: 1e30, inf)."""
    try:
        check("lat", lat)
        check("lon", lon)
    except LimitError as exc:
        raise LimitError(f"{what} is not a valid position ({exc})") from None


SIM_RANGES = {
    "aircraft": (1, 64),
    "loss": (0.0, 1.0),
    "duplicate": (0.0, 1.0),
    "corrupt": (0.0, 1.0),
    "delay": (0.0, 60000.0),
    "baud": (300.0, 1e7),
    "wind": (-50.0, 50.0),
}
"""sim:// options (aircraft count, fault probabilities, delay ms, baud, wind m/s per axis)."""


def check_sim_url(url: str) -> None:
    """Raises ValueError (one line naming the option) for a sim:// link whose options the
    simulator cannot run: NaN, inf, probabilities outside 0..1, thousands of aircraft."""
    from sim.uav.link import parse_sim_url

    spec = parse_sim_url(url)
    f = spec.faults
    values = {
        "aircraft": [spec.aircraft],
        "loss": [f.loss] if f else [],
        "duplicate": [f.duplicate] if f else [],
        "corrupt": [f.corrupt] if f else [],
        "delay": [f.delay_ms] if f else [],
        "baud": [] if spec.baud is None else [spec.baud],
        "wind": list(spec.wind),
    }
    for name, vs in values.items():
        lo, hi = SIM_RANGES[name]
        for v in vs:
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{url}: {name}={v:g} out of range {lo:g}..{hi:g}")


def argtype(name: str, integer: bool = False):
    """An argparse `type=` that checks the value against FIELDS[name] (argparse: exit 2)."""
    import argparse

    def parse(text: str):
        try:
            return check_int(name, float(text)) if integer else check(name, float(text))
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = name  # argparse names the type in its message
    return parse
