"""Packet definitions of the CommBox link: public Kestrel telemetry (248, 249) and our own
testbed-defined command packets (marked as such here and in docs/protocols/commbox.md).

Each packet class has `TYPE`, `encode() -> bytes` (the payload) and `decode(payload)`;
`decode_packet(frame)` turns a `Frame` into the right object. Multi-byte fields are
little-endian. Latitude/longitude of testbed-defined packets are int32 degrees x 1e7.
"""

from __future__ import annotations

import math
import struct
from dataclasses import asdict, dataclass, field, fields
from enum import IntEnum
from typing import ClassVar

from drivers.commbox.framing import CommBoxError, Frame, xor_check

GCS_ADDR = 0xF000
"""Address of the ground station (testbed-defined)."""
COMMBOX_ADDR = 0xF001
"""Address of the CommBox itself, for RC destination and transmitter packets (testbed-defined)."""


class PT(IntEnum):
    """Packet types. 1, 26, 27, 248, 249 are Kestrel's; the rest are testbed-defined."""

    ACK = 1
    REQ_STD = 26
    REQ_NAV = 27
    ZERO_PRESSURE = 80
    SENSOR_CHECK = 81
    SENSOR_REPORT = 82
    FAILSAFE = 83
    SET_HOME = 84
    MODE = 85
    WAYPOINT = 86
    WPLIST_BEGIN = 87
    WPLIST_COMMIT = 88
    WPLIST_INFO_REQ = 89
    WPLIST_INFO = 90
    WP_REQ = 91
    RC_DEST = 92
    RC_STICKS = 93
    BROADCAST = 94
    SESSION = 95
    NAV = 248
    STD = 249


class Mode(IntEnum):
    """UAV mode numbers of Kestrel packet 249 byte 41 (the subset the testbed uses)."""

    MANUAL = 0
    NAV = 2
    HOME = 3
    RALLY = 4
    LOITER = 5
    TAKEOFF = 6
    LAND = 7
    FOLLOW = 16
    LOSSCOMM_LAND_RALLY = 17


class Status(IntEnum):
    """Acknowledgement status codes (testbed-defined)."""

    OK = 0
    REFUSED = 1
    BAD_PACKET = 2
    INCOMPLETE = 3


class Sensor(IntEnum):
    """Bits of the sensor-check report (testbed-defined)."""

    GYROS = 0
    ACCELEROMETERS = 1
    ABS_PRESSURE = 2
    DIFF_PRESSURE = 3
    GPS = 4
    TEMPERATURE = 5
    ATTITUDE = 6


class Failsafe(IntEnum):
    """Bits of the failsafe configuration and of 249's failsafe status word (testbed-defined)."""

    GPS_LOSS = 0
    LOW_BATTERY = 1
    CRITICAL_BATTERY = 2
    COMM_LOSS = 3
    ALTITUDE = 4


class WpKind(IntEnum):
    """Waypoint record kinds (numbers follow Virtual Cockpit's command types)."""

    WAYPOINT = 0
    LOITER = 1
    TAKEOFF = 3
    LANDING = 4


class WpSlot(IntEnum):
    """Where a waypoint record goes on the autopilot (testbed-defined)."""

    LIST = 0
    TAKEOFF = 1
    LANDING = 2
    GOTO = 3


class CommLossAction(IntEnum):
    HOME_LOITER = 0
    LAND_RALLY = 1


# System status bits of 249 byte 22 (public).
SS_PRESSURE_INIT = 1 << 1
SS_GPS_HOME = 1 << 2
SS_GPS_LOCK = 1 << 3
SS_RC_MODE = 1 << 5
SS_GPS_COMM = 1 << 7
SS_COMM_BAD = 1 << 9
SS_LOW_BATTERY = 1 << 10
SS_WAYPOINTS = 1 << 13
SS_AIRBORNE = 1 << 14
# System flags of 249 byte 54 (public)
SF_BROADCAST = 1 << 0


def _e7(deg: float) -> int:
    """Degrees as int32 1e-7 degrees; raises ValueError/OverflowError for NaN/inf."""
    return int(round(deg * 1e7))


_E7_FIELDS = ("lat", "lon", "rally_lat", "rally_lon")


class Packet:
    TYPE: ClassVar[int]
    FMT: ClassVar[str] = ""

    def encode(self) -> bytes:
        """The payload; raises CommBoxError naming the field a value does not fit."""
        try:
            return struct.pack("<" + self.FMT, *self._values())
        except (struct.error, OverflowError, ValueError, TypeError) as exc:
            raise CommBoxError(self._unfit(exc)) from None

    def _unfit(self, exc: Exception) -> str:
        """Which field cannot be carried, e.g. 'FailsafeConfig.low_battery_cv = 100000'."""
        codes = struct.Struct("<" + self.FMT).format.lstrip("<")
        for f, code in zip(fields(self), codes, strict=True):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            try:
                struct.pack("<" + code, *self._field_value(f.name, value))
            except (struct.error, OverflowError, ValueError, TypeError):
                return f"{type(self).__name__}.{f.name} = {value!r} does not fit the packet"
        return f"{type(self).__name__} cannot be encoded: {exc}"

    def _field_value(self, name: str, value) -> tuple:
        return (value,)

    def _values(self) -> tuple:
        return tuple(getattr(self, f.name) for f in fields(self))  # type: ignore[arg-type]

    @classmethod
    def decode(cls, payload: bytes) -> Packet:
        size = struct.calcsize("<" + cls.FMT)
        if len(payload) != size:
            raise CommBoxError(f"{cls.__name__} payload has {len(payload)} bytes, expected {size}")
        return cls(*struct.unpack("<" + cls.FMT, payload))  # type: ignore[call-arg]


@dataclass
class Empty(Packet):
    pass


@dataclass
class ReqStd(Empty):
    TYPE = PT.REQ_STD


@dataclass
class ReqNav(Empty):
    TYPE = PT.REQ_NAV


@dataclass
class ZeroPressure(Empty):
    TYPE = PT.ZERO_PRESSURE


@dataclass
class SensorCheck(Empty):
    TYPE = PT.SENSOR_CHECK


@dataclass
class SetHome(Empty):
    TYPE = PT.SET_HOME


@dataclass
class WpListInfoReq(Empty):
    TYPE = PT.WPLIST_INFO_REQ


@dataclass
class Ack(Packet):
    """Acknowledgement: the frame's packet ID echoes the command's (testbed-defined payload)."""

    TYPE = PT.ACK
    acked_type: int = 0
    status: int = Status.OK
    reason: str = ""

    def encode(self) -> bytes:
        text = self.reason.encode("ascii", "replace")[:80]
        return struct.pack("<BB", self.acked_type, self.status) + text

    @classmethod
    def decode(cls, payload: bytes) -> Ack:
        if len(payload) < 2:
            raise CommBoxError("Ack payload shorter than 2 bytes")
        return cls(payload[0], payload[1], payload[2:].decode("ascii", "replace"))


@dataclass
class SensorReport(Packet):
    TYPE = PT.SENSOR_REPORT
    FMT = "BB"
    tested: int = 0
    good: int = 0


@dataclass
class FailsafeConfig(Packet):
    """Failsafe set-up: enable bitmask (`Failsafe` bits) plus thresholds (testbed-defined)."""

    TYPE = PT.FAILSAFE
    FMT = "BBHHHHhh"
    enabled: int = 0
    comm_action: int = CommLossAction.HOME_LOITER
    gps_timeout_ds: int = 100  # tenths of a second without GPS fix
    low_battery_cv: int = 1050  # centivolts
    critical_battery_cv: int = 990
    comm_timeout_ds: int = 100  # tenths of a second without any packet
    alt_min_m: int = 20
    alt_max_m: int = 300


@dataclass
class ModeCmd(Packet):
    TYPE = PT.MODE
    FMT = "B"
    mode: int = Mode.LOITER


@dataclass
class Waypoint(Packet):
    """Waypoint record (testbed-defined). Altitude above home (m), airspeed (m/s), lat/lon (deg),
    radius (m); landing records also carry the descent rate (m/s) and the rally point."""

    TYPE = PT.WAYPOINT
    FMT = "BHBffiifffii"
    slot: int = WpSlot.LIST
    index: int = 0
    kind: int = WpKind.WAYPOINT
    alt: float = 80.0
    airspeed: float = 13.0
    lat: float = 0.0
    lon: float = 0.0
    radius: float = 50.0
    descent_rate: float = 0.0
    break_alt: float = 0.0
    rally_lat: float = 0.0
    rally_lon: float = 0.0

    def _values(self) -> tuple:
        return (
            self.slot,
            self.index,
            self.kind,
            self.alt,
            self.airspeed,
            _e7(self.lat),
            _e7(self.lon),
            self.radius,
            self.descent_rate,
            self.break_alt,
            _e7(self.rally_lat),
            _e7(self.rally_lon),
        )

    def _field_value(self, name: str, value) -> tuple:
        return (_e7(value),) if name in _E7_FIELDS else (value,)

    @classmethod
    def decode(cls, payload: bytes) -> Waypoint:
        size = struct.calcsize("<" + cls.FMT)
        if len(payload) != size:
            raise CommBoxError(f"Waypoint payload has {len(payload)} bytes, expected {size}")
        v = list(struct.unpack("<" + cls.FMT, payload))
        for i in (5, 6, 10, 11):
            v[i] = v[i] / 1e7
        return cls(*v)

    def canonical(self) -> Waypoint:
        """The record as it comes back from the wire (float32 and 1e-7 degree rounding)."""
        return Waypoint.decode(self.encode())


@dataclass
class WpListBegin(Packet):
    TYPE = PT.WPLIST_BEGIN
    FMT = "H"
    count: int = 0


@dataclass
class WpListCommit(Packet):
    TYPE = PT.WPLIST_COMMIT
    FMT = "HH"
    count: int = 0
    crc: int = 0


@dataclass
class WpListInfo(Packet):
    TYPE = PT.WPLIST_INFO
    FMT = "HH"
    count: int = 0
    crc: int = 0


@dataclass
class WpReq(Packet):
    TYPE = PT.WP_REQ
    FMT = "BH"
    slot: int = WpSlot.LIST
    index: int = 0


@dataclass
class RcDest(Packet):
    TYPE = PT.RC_DEST
    FMT = "H"
    addr: int = 1


@dataclass
class RcSticks(Packet):
    """RC transmitter channels in percent: aileron, elevator, rudder -100..100, throttle 0..100."""

    TYPE = PT.RC_STICKS
    FMT = "bbBb"
    aileron: int = 0
    elevator: int = 0
    throttle: int = 0
    rudder: int = 0


@dataclass
class Broadcast(Packet):
    TYPE = PT.BROADCAST
    FMT = "B"
    on: int = 0


@dataclass
class Session(Packet):
    """A station opens its session with an aircraft (testbed-defined): the autopilot forgets
    the remembered commands of the previous session from the same source address, so that
    only a resend within one session is taken for a repeat."""

    TYPE = PT.SESSION
    FMT = "I"
    epoch: int = 0


def waypoint_list_crc(wps: list[Waypoint]) -> int:
    return xor_check(b"".join(w.encode() for w in wps))


# --- public telemetry layouts -------------------------------------------------------------


def _lin(scale: float, offset: float = 0.0):
    return (lambda x: round((x + offset) * scale), lambda s: s / scale - offset)


_ID = (lambda x: int(x), lambda s: s)
_F = (lambda x: float(x), lambda s: s)
_ALT = _lin(6, 1000)
_SPD = _lin(20, 10)
_RAD = _lin(1000)


def _heading():
    return (lambda x: round((x % (2 * math.pi)) * 1000) % 6284, lambda s: s / 1000)


# (name, struct code, byte offset from the start byte, (encode, decode))
STD_LAYOUT = [
    ("altitude", "H", 6, _ALT),
    ("airspeed", "H", 8, _SPD),
    ("roll", "h", 10, _RAD),
    ("pitch", "h", 12, _RAD),
    ("heading", "H", 14, _heading()),
    ("turn_rate", "h", 16, _RAD),
    ("rssi", "B", 18, _ID),
    ("pps", "B", 19, _lin(2)),
    ("current", "B", 20, _lin(3)),
    ("battery", "B", 21, _lin(5)),
    ("system_status", "H", 22, _ID),
    ("gps_sats", "B", 24, _ID),
    ("alt_tracker_mode", "B", 25, _ID),
    ("desired_altitude", "H", 26, _ALT),
    ("desired_airspeed", "B", 28, _lin(2, 10)),
    ("desired_roll", "h", 29, _RAD),
    ("desired_pitch", "h", 31, _RAD),
    ("desired_heading", "H", 33, _heading()),
    ("desired_turn_rate", "h", 35, _RAD),
    ("aileron", "b", 37, _lin(70)),
    ("elevator", "b", 38, _lin(70)),
    ("throttle", "B", 39, _ID),
    ("rudder", "b", 40, _lin(70)),
    ("mode", "B", 41, _ID),
    ("failsafe_status", "H", 42, _ID),
    ("mag_heading", "H", 44, _heading()),
    ("airborne_timer", "f", 46, _F),
    ("avionics_timer", "f", 50, _F),
    ("system_flags", "H", 54, _ID),
    ("gimbal_azimuth", "H", 56, _RAD),
    ("gimbal_elevation", "H", 58, _RAD),
    ("p", "b", 60, _lin(80)),
    ("q", "b", 61, _lin(80)),
    ("r", "b", 62, _lin(80)),
    ("altitude_msl", "H", 63, _ALT),
    ("gimbal_lat", "f", 65, _F),
    ("gimbal_lon", "f", 69, _F),
]
NAV_LAYOUT = [
    ("ground_speed", "H", 6, _SPD),
    ("gps_altitude", "H", 8, _ALT),
    ("course", "H", 10, _heading()),
    ("dev_byte", "B", 12, _ID),
    ("gyro_temp", "B", 13, _lin(2.8, 10)),
    ("lat", "f", 14, _F),
    ("sys_flags1", "H", 18, _ID),
    ("lon", "f", 20, _F),
    ("home_lat", "f", 24, _F),
    ("home_lon", "f", 28, _F),
    ("current_command", "B", 32, _ID),
    ("nav_state", "B", 33, _ID),
    ("desired_lat", "f", 34, _F),
    ("desired_lon", "f", 38, _F),
    ("time_over_target", "f", 42, _F),
    ("distance_to_target", "f", 46, _F),
    ("heading_to_target", "H", 50, _heading()),
    ("flc", "H", 52, _ID),
    ("wind_heading", "H", 54, _heading()),
    ("wind_speed", "B", 56, _lin(6)),
    ("user_io", "H", 57, _ID),
    ("utc_yy", "B", 59, _ID),
    ("utc_mo", "B", 60, _ID),
    ("utc_dd", "B", 61, _ID),
    ("utc_hh", "B", 62, _ID),
    ("utc_mi", "B", 63, _ID),
    ("utc_ss", "B", 64, _ID),
    ("avionics_time", "f", 65, _F),
    ("home_alt_msl", "H", 69, _ALT),
]
_LIMITS = {"B": (0, 255), "b": (-128, 127), "H": (0, 65535), "h": (-32768, 32767)}


def _size(layout) -> int:
    name, code, off, _ = layout[-1]
    return off - 6 + struct.calcsize("<" + code)


_F32_MAX = 3.4028234663852886e38


def _field(code: str, enc, x) -> int | float:
    """One telemetry value as its field carries it: integers clamped to the field (NaN -> 0,
    +-inf -> the limits), float32 overflow -> +-inf; so any value an aircraft reports encodes."""
    if code in _LIMITS:
        lo, hi = _LIMITS[code]
        try:
            v = int(enc(x))
        except (ValueError, OverflowError):
            v = hi if x > 0 else lo if x < 0 else 0
        return min(max(v, lo), hi)
    v = float(enc(x))
    return math.copysign(math.inf, v) if abs(v) > _F32_MAX else v


def _pack(layout, values: dict) -> bytes:
    buf = bytearray(_size(layout))
    for name, code, off, (enc, _dec) in layout:
        struct.pack_into("<" + code, buf, off - 6, _field(code, enc, values.get(name, 0) or 0))
    return bytes(buf)


def _unpack(layout, payload: bytes, what: str) -> dict:
    if len(payload) != _size(layout):
        raise CommBoxError(f"{what} payload has {len(payload)} bytes, expected {_size(layout)}")
    return {
        name: dec(struct.unpack_from("<" + code, payload, off - 6)[0])
        for name, code, off, (_enc, dec) in layout
    }


@dataclass
class StdTelemetry(Packet):
    """Kestrel standard telemetry, packet 249 (public layout, Guide Table 3.78)."""

    TYPE = PT.STD
    values: dict = field(default_factory=dict)

    def encode(self) -> bytes:
        return _pack(STD_LAYOUT, self.values)

    @classmethod
    def decode(cls, payload: bytes) -> StdTelemetry:
        return cls(_unpack(STD_LAYOUT, payload, "standard telemetry (249)"))


@dataclass
class NavTelemetry(Packet):
    """Kestrel navigation telemetry, packet 248 (public layout, Guide Table 3.34)."""

    TYPE = PT.NAV
    values: dict = field(default_factory=dict)

    def encode(self) -> bytes:
        return _pack(NAV_LAYOUT, self.values)

    @classmethod
    def decode(cls, payload: bytes) -> NavTelemetry:
        return cls(_unpack(NAV_LAYOUT, payload, "navigation telemetry (248)"))


PACKETS: dict[int, type[Packet]] = {
    cls.TYPE: cls
    for cls in (
        Ack,
        ReqStd,
        ReqNav,
        ZeroPressure,
        SensorCheck,
        SensorReport,
        FailsafeConfig,
        SetHome,
        ModeCmd,
        Waypoint,
        WpListBegin,
        WpListCommit,
        WpListInfoReq,
        WpListInfo,
        WpReq,
        RcDest,
        RcSticks,
        Broadcast,
        Session,
        NavTelemetry,
        StdTelemetry,
    )
}


def decode_packet(frame: Frame) -> Packet:
    """The packet object a frame carries; raises CommBoxError for unknown types or sizes."""
    cls = PACKETS.get(frame.type)
    if cls is None:
        raise CommBoxError(f"unknown packet type {frame.type}")
    try:
        return cls.decode(frame.payload)
    except struct.error as exc:  # pragma: no cover - sizes are checked first
        raise CommBoxError(str(exc)) from exc


def make_frame(packet: Packet, src: int, dst: int, pid: int = 0) -> Frame:
    return Frame(int(packet.TYPE), src, dst, packet.encode(), pid & 0xFF)


def as_dict(packet: Packet) -> dict:
    return asdict(packet)  # type: ignore[call-overload]
