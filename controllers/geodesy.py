"""North/east metres <-> latitude/longitude around a reference point (flat earth, WGS-84
equatorial radius): the one conversion of the project (the station and, below it, the
simulator may import it). Good to a few centimetres over the kilometres an aircraft of the
testbed flies from home. Angles wrap with `controllers.base.wrap_angle`."""

from __future__ import annotations

import math

EARTH_R = 6378137.0
"""m, WGS-84 equatorial radius."""


def latlon_offset(lat: float, lon: float, lat0: float, lon0: float) -> tuple[float, float]:
    """North/east metres of (lat, lon) from (lat0, lon0), degrees in."""
    return (
        math.radians(lat - lat0) * EARTH_R,
        math.radians(lon - lon0) * EARTH_R * math.cos(math.radians(lat0)),
    )


def offset_latlon(lat: float, lon: float, north: float, east: float) -> tuple[float, float]:
    """The point `north`/`east` metres from (lat, lon), degrees."""
    return (
        lat + math.degrees(north / EARTH_R),
        lon + math.degrees(east / (EARTH_R * math.cos(math.radians(lat)))),
    )
