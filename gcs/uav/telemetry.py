"""Telemetry store (latest per aircraft) and per-aircraft telemetry loggers."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from drivers.commbox import packets as P
from gcs.logbook import LogWriter

NAN = float("nan")
TELEMETRY_COLUMNS = [
    "t",
    "lat",
    "lon",
    "alt",
    "airspeed",
    "course",
    "mode",
    "ground_speed",
    "heading",
    "roll",
    "pitch",
    "gps_alt",
    "battery",
    "current",
    "throttle",
    "status",
    "failsafe",
    "sats",
    "desired_alt",
    "desired_airspeed",
]


@dataclass
class Telemetry:
    """Latest telemetry of one aircraft, from packets 249 and 248 (units: m, m/s, rad, deg, V)."""

    addr: int
    t: float = NAN
    t_std: float = NAN
    t_nav: float = NAN
    std: dict = field(default_factory=dict)
    nav: dict = field(default_factory=dict)

    def get(self, name: str) -> float:
        return float(self.std.get(name, self.nav.get(name, NAN)))

    @property
    def lat(self) -> float:
        return float(self.nav.get("lat", NAN))

    @property
    def lon(self) -> float:
        return float(self.nav.get("lon", NAN))

    @property
    def alt(self) -> float:
        return float(self.std.get("altitude", NAN))

    @property
    def airspeed(self) -> float:
        return float(self.std.get("airspeed", NAN))

    @property
    def course(self) -> float:
        return float(self.nav.get("course", NAN))

    @property
    def ground_speed(self) -> float:
        return float(self.nav.get("ground_speed", NAN))

    @property
    def mode(self) -> int:
        m = self.std.get("mode")
        return -1 if m is None else int(m)

    @property
    def mode_name(self) -> str:
        m = self.mode
        return P.Mode(m).name.lower() if m in P.Mode._value2member_map_ else str(m)

    def status(self, bit: int) -> bool:
        return bool(int(self.std.get("system_status", 0)) & bit)

    @property
    def airborne(self) -> bool:
        return self.status(P.SS_AIRBORNE)

    @property
    def pressure_zeroed(self) -> bool:
        return self.status(P.SS_PRESSURE_INIT)

    @property
    def home_set(self) -> bool:
        return self.status(P.SS_GPS_HOME)

    def row(self, t: float) -> list[float]:
        s, n = self.std, self.nav
        g = lambda d, k: d.get(k, NAN)  # noqa: E731
        lat, lon = g(n, "lat"), g(n, "lon")
        return [
            t,
            lat,
            lon,
            g(s, "altitude"),
            g(s, "airspeed"),
            g(n, "course"),
            g(s, "mode"),
            g(n, "ground_speed"),
            g(s, "heading"),
            g(s, "roll"),
            g(s, "pitch"),
            g(n, "gps_altitude"),
            g(s, "battery"),
            g(s, "current"),
            g(s, "throttle"),
            g(s, "system_status"),
            g(s, "failsafe_status"),
            g(s, "gps_sats"),
            g(s, "desired_altitude"),
            g(s, "desired_airspeed"),
        ]


class TelemetryStore:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self._latest: dict[int, Telemetry] = {}

    def update(self, addr: int, kind: str, values: dict, t: float) -> Telemetry:
        with self.lock:
            tel = self._latest.get(addr)
            if tel is None:
                tel = self._latest[addr] = Telemetry(addr)
            if kind == "std":
                tel.std = dict(values)
                tel.t_std = t
            else:
                tel.nav = {
                    k: (NAN if isinstance(v, float) and math.isnan(v) else v)
                    for k, v in values.items()
                }
                tel.t_nav = t
            tel.t = t
            return tel

    def latest(self, addr: int) -> Telemetry | None:
        with self.lock:
            return self._latest.get(addr)

    def addrs(self) -> list[int]:
        with self.lock:
            return sorted(self._latest)


class TelemetryLogger:
    """One ASCII telemetry log per aircraft and role, date in the name."""

    def __init__(self, folder: Path, addr: int, role: str = "", meta: list[str] | None = None):
        stamp = time.strftime("%Y%m%d-%H%M%S")
        role_part = f"-{role}" if role else ""
        self.path = Path(folder) / f"aircraft{addr}{role_part}-telemetry-{stamp}.txt"
        self.addr = addr
        comments = [
            f"gcs UAV telemetry, aircraft {addr}{' (' + role + ')' if role else ''}",
            f"started {time.strftime('%Y-%m-%d %H:%M:%S')}",
            "units: t s (station clock), lat/lon deg, alt m above the pressure reference, "
            "airspeed/ground_speed m/s, course/heading/roll/pitch rad, gps_alt m MSL, battery V, "
            "current A, throttle %, status/failsafe bitmasks (249 bytes 22 and 42), mode = "
            "Kestrel UAV mode number",
            *(meta or []),
        ]
        self.writer = LogWriter(self.path, TELEMETRY_COLUMNS, comments)
        self.lines = 0

    def write(self, tel: Telemetry, t: float) -> None:
        self.write_row(tel.row(t))
        self.lines += 1

    def write_row(self, row: list[float]) -> None:
        """One line as given (the station counts `lines` when it hands the row over)."""
        self.writer.write_row(row)

    def close(self) -> None:
        self.writer.close()
