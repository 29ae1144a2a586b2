"""ARCOS packet codec: framing, checksum, argument encodings, streaming decoder, and the
robot->client packets (SYNC replies, motor SIP, CONFIGpac, ENCODERpac).

Byte-level facts as in ARIA and the AmigoBot operations manual (docs/protocols/arcos.md;
"ref §n" below numbers the sections of the protocol notes this module was written from). Frame:
``FA FB N ID payload... CK_hi CK_lo`` with N = 1 + len(payload) + 2. Payload numbers are
little-endian, the checksum is big-endian.

The only exception this module raises for bad bytes is :class:`CodecError`. The streaming
:class:`PacketDecoder` never raises on input: it drops bad frames and counts them.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field, fields
from enum import IntEnum

HEADER = b"\xfa\xfb"
MAX_PACKET = 200
"""Largest whole packet we build (ref §1.1: keep every packet <= 200 bytes)."""
MAX_COUNT = 249
"""Largest count byte accepted by the decoder (AROS manual limit)."""

ARG_INT_POS = 0x3B
ARG_INT_NEG = 0x1B
ARG_STR = 0x2B


class ArcosError(Exception):
    """Base class of every ARCOS driver error."""


class CodecError(ArcosError, ValueError):
    """Bytes that do not form what the caller asked for (the codec's only error type)."""


class Cmd(IntEnum):
    """Client->robot command numbers (ref §3, ARIA ArCommands.h)."""

    PULSE = 0
    SYNC0 = 0
    OPEN = 1
    SYNC1 = 1
    CLOSE = 2
    SYNC2 = 2
    POLLING = 3
    ENABLE = 4
    SETA = 5
    SETV = 6
    SETO = 7
    MOVE = 8
    ROTATE = 9
    SETRV = 10
    VEL = 11
    HEAD = 12
    DHEAD = 13
    SAY = 15
    JOYINFO = 17
    CONFIG = 18
    ENCODER = 19
    SETRVDIR = 20
    RVEL = 21
    DCHEAD = 22
    SETRA = 23
    SONAR = 28
    STOP = 29
    DIGOUT = 30
    VEL2 = 32
    GRIPPER = 33
    IOREQUEST = 40
    BUMPSTALL = 44
    HOSTBAUD = 50
    ESTOP = 55
    BATTERYINFO = 62
    BATTEST = 250
    SIM_SET_POSE = 224
    SIM_RESET = 225
    SIM_LRF_ENABLE = 230
    SIM_CTRL = 236
    SIM_STAT = 237
    SIM_MESSAGE = 238
    SIM_EXIT = 239


class PacketType(IntEnum):
    """Robot->client packet types (ref §1.5)."""

    SYNC0 = 0
    SYNC1 = 1
    SYNC2 = 2
    CONFIG = 0x20
    SIP_STOPPED = 0x32
    SIP_MOVING = 0x33
    ENCODER = 0x90
    IO = 0xF0


SIP_TYPES = frozenset({0x32, 0x33})


# --------------------------------------------------------------------------------------------
# framing


def checksum(body: bytes | bytearray | memoryview) -> int:
    """ARCOS checksum over ID + payload (ref §1.2): big-endian 16-bit pairs summed mod 2**16,
    an odd last byte XORed into the low byte."""
    n = len(body)
    half = n >> 1
    total = sum(struct.unpack_from(f">{half}H", body)) & 0xFFFF if half else 0
    if n & 1:
        total ^= body[n - 1]
    return total


@dataclass(frozen=True, slots=True)
class Packet:
    """One ARCOS packet: the ID (command number or packet type) and its payload."""

    id: int
    payload: bytes = b""

    def to_bytes(self) -> bytes:
        return frame(self.id, self.payload)


def frame(pid: int, payload: bytes = b"") -> bytes:
    """The whole packet on the wire for ID ``pid`` and ``payload``."""
    if not 0 <= pid <= 255:
        raise CodecError(f"packet ID {pid} is not a byte")
    if len(payload) + 6 > MAX_PACKET:
        raise CodecError(f"payload of {len(payload)} bytes makes a packet over {MAX_PACKET} bytes")
    body = bytes((pid,)) + payload
    ck = checksum(body)
    return HEADER + bytes((len(body) + 2,)) + body + bytes((ck >> 8, ck & 0xFF))


def parse_frame(data: bytes) -> Packet:
    """Parse exactly one whole packet (header to checksum); raise CodecError otherwise."""
    if len(data) < 6 or data[:2] != HEADER:
        raise CodecError("not an ARCOS packet: needs FA FB, a count and at least 3 more bytes")
    count = data[2]
    if count < 3 or len(data) != count + 3:
        raise CodecError(f"count byte {count} does not match {len(data)} bytes on the wire")
    body = data[3:-2]
    ck = (data[-2] << 8) | data[-1]
    if checksum(body) != ck:
        raise CodecError(f"bad checksum {ck:04X}, expected {checksum(body):04X}")
    return Packet(body[0], bytes(body[1:]))


# --------------------------------------------------------------------------------------------
# client->robot argument encodings (ref §1.4)


def enc_int(value: int) -> bytes:
    """Integer argument: 0x3B + magnitude (v >= 0) or 0x1B + magnitude (v < 0), LE 16 bit."""
    value = int(value)
    mag = abs(value)
    if mag > 0xFFFF:
        raise CodecError(f"integer argument {value} does not fit in 16 bits of magnitude")
    return bytes((ARG_INT_NEG if value < 0 else ARG_INT_POS, mag & 0xFF, mag >> 8))


def two_bytes_value(high: int, low: int) -> int:
    """The signed 16-bit number ARIA's com2Bytes sends for (high, low) bytes."""
    word = ((int(high) & 0xFF) << 8) | (int(low) & 0xFF)
    return word - 0x10000 if word & 0x8000 else word


def split_two_bytes(value: int) -> tuple[int, int]:
    """Inverse of :func:`two_bytes_value`: (high, low) as signed chars."""
    word = int(value) & 0xFFFF
    high, low = word >> 8, word & 0xFF
    return (high - 256 if high & 0x80 else high, low - 256 if low & 0x80 else low)


def enc_str(text: str | bytes) -> bytes:
    """String argument: 0x2B, strlen, the characters, then a NUL the length does not count."""
    raw = text.encode("latin-1") if isinstance(text, str) else bytes(text)
    if len(raw) > 199:
        raise CodecError(f"string argument of {len(raw)} bytes (ARIA refuses more than 199)")
    if b"\x00" in raw:
        raise CodecError("string argument contains a NUL byte")
    return bytes((ARG_STR, len(raw))) + raw + b"\x00"


def enc_counted(buf: bytes) -> bytes:
    """Counted bytes (comStrN): 0x2B, n, exactly n bytes, no NUL."""
    if len(buf) > 255:
        raise CodecError(f"counted argument of {len(buf)} bytes does not fit a length byte")
    return bytes((ARG_STR, len(buf))) + bytes(buf)


def command(cmd: int) -> bytes:
    """Command with no argument (PULSE, SETO, STOP, ESTOP, SIM_RESET, ...)."""
    return frame(int(cmd))


def command_int(cmd: int, value: int) -> bytes:
    return frame(int(cmd), enc_int(value))


def command_two_bytes(cmd: int, high: int, low: int) -> bytes:
    """VEL2 / DIGOUT: ARIA sends (high << 8) + low as a signed int argument."""
    return frame(int(cmd), enc_int(two_bytes_value(high, low)))


def command_str(cmd: int, text: str | bytes) -> bytes:
    return frame(int(cmd), enc_str(text))


def command_counted(cmd: int, buf: bytes) -> bytes:
    return frame(int(cmd), enc_counted(buf))


def command_raw(cmd: int, data: bytes) -> bytes:
    """comDataN: 0x2B then raw bytes, no length byte (MTX only)."""
    return frame(int(cmd), bytes((ARG_STR,)) + bytes(data))


def sim_set_pose(x_mm: int, y_mm: int, th_deg: int) -> bytes:
    """SIM_SET_POSE (224), built by hand like ARIA's setSimTruePose: type byte 0x00 then three
    little-endian int32 (mm, mm, degrees)."""
    try:
        payload = b"\x00" + struct.pack("<iii", int(x_mm), int(y_mm), int(th_deg))
    except struct.error as exc:
        raise CodecError(f"SIM_SET_POSE argument out of range: {exc}") from None
    return frame(Cmd.SIM_SET_POSE, payload)


def vel2(left: int, right: int) -> bytes:
    """VEL2: high byte = left wheel, low byte = right wheel, each signed, in Vel2Divisor units."""
    for name, v in (("left", left), ("right", right)):
        if not -128 <= int(v) <= 127:
            raise CodecError(f"VEL2 {name} wheel value {v} is not a signed byte")
    return command_two_bytes(Cmd.VEL2, left, right)


# robot-side argument parsing (lenient, ref §1.4 "A robot-side parser should be lenient")


def arg_int(payload: bytes) -> int | None:
    """The int argument of a command payload, or None when there is none."""
    if not payload:
        return None
    kind = payload[0]
    if kind in (ARG_INT_POS, ARG_INT_NEG):
        if len(payload) < 3:
            raise CodecError(f"int argument needs 2 magnitude bytes, got {len(payload) - 1}")
        mag = payload[1] | (payload[2] << 8)
        return -mag if kind == ARG_INT_NEG else mag
    if kind == 0x00 and len(payload) == 1:
        return None
    raise CodecError(f"argument type byte 0x{kind:02X} is not an int type")


def arg_str(payload: bytes) -> bytes:
    """The string / counted-bytes argument (0x2B, length, bytes, optional trailing NUL)."""
    if not payload:
        return b""
    if payload[0] != ARG_STR:
        raise CodecError(f"argument type byte 0x{payload[0]:02X} is not a string type")
    if len(payload) < 2:
        return b""
    n = payload[1]
    data = payload[2 : 2 + n]
    if len(data) != n:
        raise CodecError(f"string argument claims {n} bytes, has {len(data)}")
    return bytes(data)


def arg_sim_pose(payload: bytes) -> tuple[int, int, int]:
    """(x mm, y mm, th deg) of a SIM_SET_POSE payload (type byte ignored, like MS)."""
    if len(payload) < 13:
        raise CodecError(f"SIM_SET_POSE needs 13 payload bytes, got {len(payload)}")
    return struct.unpack_from("<iii", payload, 1)


def arg_two_bytes(payload: bytes) -> tuple[int, int]:
    """(high, low) signed bytes of a VEL2/DIGOUT argument: undo the sign, split the word."""
    value = arg_int(payload)
    if value is None:
        raise CodecError("two-byte argument missing")
    return split_two_bytes(value)


# --------------------------------------------------------------------------------------------
# streaming decoder (ref §1.5 receive state machine)


@dataclass
class DecoderStats:
    packets: int = 0
    bad_checksums: int = 0
    bad_counts: int = 0
    skipped_bytes: int = 0


class PacketDecoder:
    """Incremental decoder: ``feed(bytes) -> list[Packet]``.

    Hunts for FA FB, reads the count, waits for the whole frame and verifies the checksum. On a
    bad checksum or an impossible count it skips only the first header byte and hunts again from
    the next one, so a good packet hidden inside a bad frame is not lost. ``flush()`` tells the
    decoder no more bytes are coming for now (ARIA gives up on a frame after 100 ms of silence):
    a pending incomplete frame is abandoned and any complete packet behind its header recovered.
    """

    __slots__ = ("_buf", "stats")

    def __init__(self) -> None:
        self._buf = bytearray()
        self.stats = DecoderStats()

    @property
    def pending(self) -> int:
        """Bytes held waiting for the rest of a frame."""
        return len(self._buf)

    def feed(self, data: bytes | bytearray | memoryview) -> list[Packet]:
        self._buf += data
        return self._drain(final=False)

    def flush(self) -> list[Packet]:
        """Abandon a pending incomplete frame, recovering complete packets behind it."""
        out = self._drain(final=True)
        self.stats.skipped_bytes += len(self._buf)
        self._buf.clear()
        return out

    def reset(self) -> None:
        self._buf.clear()

    def _drain(self, final: bool) -> list[Packet]:
        buf = self._buf
        out: list[Packet] = []
        pos = 0
        n = len(buf)
        stats = self.stats
        while True:
            start = buf.find(HEADER, pos)
            if start < 0:
                # keep a trailing 0xFA: it may be the first half of a header
                keep = n - 1 if n and buf[n - 1] == 0xFA else n
                stats.skipped_bytes += keep - pos if keep > pos else 0
                pos = max(pos, keep)
                break
            if start > pos:
                stats.skipped_bytes += start - pos
            pos = start
            if n - pos < 3:
                if final:
                    pos += 1
                    continue
                break
            count = buf[pos + 2]
            if count < 3 or count > MAX_COUNT:
                stats.bad_counts += 1
                stats.skipped_bytes += 1
                pos += 1
                continue
            end = pos + 3 + count
            if end > n:
                if final:
                    stats.skipped_bytes += 1
                    pos += 1
                    continue
                break
            body = buf[pos + 3 : end - 2]
            ck = (buf[end - 2] << 8) | buf[end - 1]
            if checksum(body) != ck:
                stats.bad_checksums += 1
                stats.skipped_bytes += 1
                pos += 1
                continue
            out.append(Packet(body[0], bytes(body[1:])))
            stats.packets += 1
            pos = end
        if pos:
            del buf[:pos]
        return out


# --------------------------------------------------------------------------------------------
# robot->client packets


def sync_reply(n: int) -> bytes:
    """Echo of SYNC0/SYNC1 (same bytes as the command)."""
    return frame(n)


def sync2_reply(name: str, robot_class: str, subclass: str) -> bytes:
    """SYNC2 reply: ID 2 and three NUL-terminated strings."""
    payload = b"".join(s.encode("latin-1") + b"\x00" for s in (name, robot_class, subclass))
    return frame(PacketType.SYNC2, payload)


def _cstrings(payload: bytes, count: int, offset: int = 0) -> tuple[list[str], int]:
    out = []
    for _ in range(count):
        end = payload.find(b"\x00", offset)
        if end < 0:
            raise CodecError("string field without its terminating NUL")
        out.append(payload[offset:end].decode("latin-1"))
        offset = end + 1
    return out, offset


@dataclass(frozen=True, slots=True)
class Identity:
    name: str
    robot_class: str
    subclass: str


def parse_sync2(payload: bytes) -> Identity:
    """Name, class and subclass of a SYNC2 reply payload. A missing last NUL is tolerated;
    an empty payload (our own SYNC2 echoed back, e.g. on a loopback) is not a reply."""
    if not payload:
        raise CodecError("empty SYNC2 reply (an echo, not a robot)")
    if payload.count(b"\x00") < 3:
        payload = payload + b"\x00" * (3 - payload.count(b"\x00"))
    (name, cls, sub), _ = _cstrings(payload, 3)
    return Identity(name, cls, sub)


# motor SIP (ref §4.1) ------------------------------------------------------------------------

_SIP_HEAD = struct.Struct("<HHhhhBHhHBB")  # XPOS..SONAR COUNT
_SONAR = struct.Struct("<BH")
# optional tail, in order; each read only if enough bytes remain (ARIA checks before each group)
_SIP_OPT: tuple[tuple[str, str], ...] = (
    ("grip_state", "B"),
    ("anport", "B"),
    ("analog", "B"),
    ("digin", "B"),
    ("digout", "B"),
    ("battery_x10", "H"),
    ("charge_state", "B"),
    ("rotvel", "h"),
    ("fault_flags", "H"),
    ("latvel", "h"),
    ("temperature", "b"),
    ("state_of_charge", "B"),
    ("uc_time", "I"),
    ("flags3", "I"),
)
_SIP_OPT_STRUCTS = tuple((name, struct.Struct("<" + f)) for name, f in _SIP_OPT)
SIP_OPTIONAL_FIELDS = tuple(name for name, _ in _SIP_OPT)

# flag bits
FLAG_MOTORS = 0x0001
FLAG_SONAR = 0x001E
FLAG_ESTOP = 0x0020
STALL_LEFT = 0x0001
STALL_RIGHT = 0x0100


@dataclass(slots=True)
class Sip:
    """A standard motor SIP in raw robot units (convert with the subclass's factors)."""

    x: int = 0  # XPOS, 15-bit counter (units of DistConvFactor)
    y: int = 0
    th: int = 0  # THPOS, angle units
    l_vel: int = 0  # wheel speeds, units of VelConvFactor
    r_vel: int = 0
    battery: int = 0  # decivolts
    stall_bumpers: int = 0
    control: int = 0
    flags: int = 0
    compass: int = 0
    sonar: tuple[tuple[int, int], ...] = ()  # (number, range units)
    ptype: int = 0x32
    grip_state: int | None = None
    anport: int | None = None
    analog: int | None = None
    digin: int | None = None
    digout: int | None = None
    battery_x10: int | None = None
    charge_state: int | None = None
    rotvel: int | None = None  # 0.1 deg/s
    fault_flags: int | None = None
    latvel: int | None = None
    temperature: int | None = None
    state_of_charge: int | None = None
    uc_time: int | None = None
    flags3: int | None = None

    @property
    def motors_enabled(self) -> bool:
        return bool(self.flags & FLAG_MOTORS)

    @property
    def left_stalled(self) -> bool:
        return bool(self.stall_bumpers & STALL_LEFT)

    @property
    def right_stalled(self) -> bool:
        return bool(self.stall_bumpers & STALL_RIGHT)


def encode_sip_payload(sip: Sip) -> bytes:
    """Payload of a motor SIP. Optional fields are written up to the last one that is set
    (earlier unset optional fields are written as 0)."""
    if len(sip.sonar) > 255:
        raise CodecError("more than 255 sonar readings")
    try:
        parts = [
            _SIP_HEAD.pack(
                sip.x & 0x7FFF,
                sip.y & 0x7FFF,
                sip.th,
                sip.l_vel,
                sip.r_vel,
                sip.battery,
                sip.stall_bumpers,
                sip.control,
                sip.flags,
                sip.compass,
                len(sip.sonar),
            )
        ]
        for num, rng in sip.sonar:
            parts.append(_SONAR.pack(num, rng))
        last = -1
        for k, (name, _) in enumerate(_SIP_OPT_STRUCTS):
            if getattr(sip, name) is not None:
                last = k
        for name, st in _SIP_OPT_STRUCTS[: last + 1]:
            v = getattr(sip, name)
            parts.append(st.pack(0 if v is None else v))
    except struct.error as exc:
        raise CodecError(f"SIP field out of range: {exc}") from None
    return b"".join(parts)


def encode_sip(sip: Sip) -> bytes:
    return frame(sip.ptype, encode_sip_payload(sip))


def parse_sip(payload: bytes, ptype: int = 0x32) -> Sip:
    """Decode a motor SIP payload; raise CodecError if the mandatory part is short."""
    n = len(payload)
    hs = _SIP_HEAD.size
    if n < hs:
        raise CodecError(f"SIP payload of {n} bytes is shorter than the {hs} mandatory bytes")
    (x, y, th, lv, rv, bat, stall, control, flags, compass, count) = _SIP_HEAD.unpack_from(
        payload, 0
    )
    off = hs
    if n < off + 3 * count:
        raise CodecError(f"SIP claims {count} sonar readings but has {(n - off) // 3}")
    sonar = tuple(_SONAR.unpack_from(payload, off + 3 * k) for k in range(count))
    off += 3 * count
    sip = Sip(x & 0x7FFF, y & 0x7FFF, th, lv, rv, bat, stall, control, flags, compass, sonar, ptype)
    for name, st in _SIP_OPT_STRUCTS:
        if n - off < st.size:
            break
        setattr(sip, name, st.unpack_from(payload, off)[0])
        off += st.size
    return sip


# CONFIGpac 0x20 (ref §4.4) -------------------------------------------------------------------

_CONFIG_LAYOUT: tuple[tuple[str, str], ...] = (
    ("robot_class", "s"),
    ("subclass", "s"),
    ("serial", "s"),
    ("reserved", "B"),
    ("rot_vel_top", "H"),
    ("trans_vel_top", "H"),
    ("rot_acc_top", "H"),
    ("trans_acc_top", "H"),
    ("pwm_max", "H"),
    ("name", "s"),
    ("sip_cycle", "B"),
    ("host_baud", "B"),
    ("aux1_baud", "B"),
    ("has_gripper", "H"),
    ("front_sonar", "H"),
    ("rear_sonar", "B"),
    ("low_battery", "H"),
    ("rev_count", "H"),
    ("watchdog", "H"),
    ("normal_mpacs", "B"),
    ("stall_val", "H"),
    ("stall_count", "H"),
    ("joy_vel", "H"),
    ("joy_rot_vel", "H"),
    ("rot_vel_max", "H"),
    ("trans_vel_max", "H"),
    ("rot_accel", "H"),
    ("rot_decel", "H"),
    ("rot_kp", "H"),
    ("rot_kv", "H"),
    ("rot_ki", "H"),
    ("trans_accel", "H"),
    ("trans_decel", "H"),
    ("trans_kp", "H"),
    ("trans_kv", "H"),
    ("trans_ki", "H"),
    ("front_bumps", "B"),
    ("rear_bumps", "B"),
    ("charger", "B"),
    ("sonar_cycle", "B"),
    ("autobaud", "B"),
    ("has_gyro", "B"),
    ("drift_factor", "h"),
    ("aux2_baud", "B"),
    ("aux3_baud", "B"),
    ("ticks_mm", "H"),
    ("shutdown_volts", "H"),
    ("firmware", "s"),
    ("gyro_cw", "H"),
    ("gyro_ccw", "H"),
    ("kinematics_delay", "B"),
    ("lat_vel_top", "H"),
    ("lat_acc_top", "H"),
    ("lat_vel_max", "H"),
    ("lat_accel", "H"),
    ("lat_decel", "H"),
    ("charge_threshold", "H"),
)
"""The MobileSim subset, in ARIA's reading order."""

_CONFIG_OPTIONAL: tuple[tuple[str, str], ...] = (
    ("pdb_port", "B"),
    ("gyro_rate_limit", "H"),
    ("high_temp_shutdown", "b"),
    ("power_bits", "H"),
    ("battery_type", "B"),
    ("soc_low", "H"),
    ("soc_shutdown", "H"),
    ("bootloader", "s"),
    ("config_flags", "I"),
    ("gyro_fw_version", "h"),
)


@dataclass(slots=True)
class RobotConfig:
    """CONFIGpac contents. Defaults are MobileSim's values for an AmigoBot-like robot."""

    robot_class: str = "Pioneer"
    subclass: str = "amigo-sh"
    serial: str = "SIM"
    reserved: int = 0
    rot_vel_top: int = 9999
    trans_vel_top: int = 9999
    rot_acc_top: int = 9999
    trans_acc_top: int = 9999
    pwm_max: int = 400
    name: str = "gcs-sim"
    sip_cycle: int = 100
    host_baud: int = 0
    aux1_baud: int = 0
    has_gripper: int = 0
    front_sonar: int = 1
    rear_sonar: int = 0
    low_battery: int = 110
    rev_count: int = 0
    watchdog: int = 2000
    normal_mpacs: int = 0
    stall_val: int = 0
    stall_count: int = 0
    joy_vel: int = 0
    joy_rot_vel: int = 0
    rot_vel_max: int = 100
    trans_vel_max: int = 750
    rot_accel: int = 100
    rot_decel: int = 100
    rot_kp: int = 0
    rot_kv: int = 0
    rot_ki: int = 0
    trans_accel: int = 300
    trans_decel: int = 300
    trans_kp: int = 0
    trans_kv: int = 0
    trans_ki: int = 0
    front_bumps: int = 0
    rear_bumps: int = 0
    charger: int = 0
    sonar_cycle: int = 0
    autobaud: int = 0
    has_gyro: int = 0
    drift_factor: int = 0
    aux2_baud: int = 0
    aux3_baud: int = 0
    ticks_mm: int = 0
    shutdown_volts: int = 0
    firmware: str = "S.0"
    gyro_cw: int = 0
    gyro_ccw: int = 0
    kinematics_delay: int = 0
    lat_vel_top: int = 0
    lat_acc_top: int = 0
    lat_vel_max: int = 0
    lat_accel: int = 0
    lat_decel: int = 0
    charge_threshold: int = 0
    extra: dict = field(default_factory=dict)  # ARIA-only optional tail, by field name


def encode_config_payload(cfg: RobotConfig) -> bytes:
    parts = []
    try:
        for name, f in _CONFIG_LAYOUT:
            v = getattr(cfg, name)
            parts.append(
                v.encode("latin-1") + b"\x00" if f == "s" else struct.pack("<" + f, int(v))
            )
        for name, f in _CONFIG_OPTIONAL:
            if name not in cfg.extra:
                break
            v = cfg.extra[name]
            parts.append(
                v.encode("latin-1") + b"\x00" if f == "s" else struct.pack("<" + f, int(v))
            )
    except struct.error as exc:
        raise CodecError(f"CONFIG field out of range: {exc}") from None
    return b"".join(parts)


def encode_config(cfg: RobotConfig) -> bytes:
    return frame(PacketType.CONFIG, encode_config_payload(cfg))


def parse_config(payload: bytes) -> RobotConfig:
    """Decode a CONFIGpac payload (MobileSim subset required, ARIA's optional tail read if
    present)."""
    off = 0
    values: dict = {}

    def read(f: str):
        nonlocal off
        if f == "s":
            end = payload.find(b"\x00", off)
            if end < 0:
                raise CodecError("CONFIG string field without its NUL")
            s = payload[off:end].decode("latin-1")
            off = end + 1
            return s
        st = struct.Struct("<" + f)
        if off + st.size > len(payload):
            raise CodecError(f"CONFIG packet ends at byte {len(payload)}")
        v = st.unpack_from(payload, off)[0]
        off += st.size
        return v

    for name, f in _CONFIG_LAYOUT:
        values[name] = read(f)
    extra = {}
    for name, f in _CONFIG_OPTIONAL:
        try:
            extra[name] = read(f)
        except CodecError:
            break
    return RobotConfig(**values, extra=extra)


CONFIG_FIELDS = tuple(f.name for f in fields(RobotConfig))


# ENCODERpac 0x90 -----------------------------------------------------------------------------


def encode_encoder(left: int, right: int) -> bytes:
    try:
        return frame(PacketType.ENCODER, struct.pack("<ii", int(left), int(right)))
    except struct.error as exc:
        raise CodecError(f"encoder count out of range: {exc}") from None


def parse_encoder(payload: bytes) -> tuple[int, int]:
    if len(payload) < 8:
        raise CodecError(f"ENCODER packet needs 8 payload bytes, got {len(payload)}")
    return struct.unpack_from("<ii", payload)
