"""Random and mutated MAVLink wire data, for robustness tests of the simulated MAVLink vehicles.

`frames(rng, n)` yields byte strings of four kinds: random bytes (some starting with a MAVLink
start byte), well-formed MAVLink 2 frames of a message the vehicles handle with random fields
(commands the vehicles know, parameter names they have, and NaN, inf, huge, negative and zero
values where the field can carry them), frames of any message id of the dialect with a random
payload, and such frames mutated (bit flips, cut, extended, bytes inserted) with the CRC usually
recomputed so that the mutation gets past the framing.
"""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Iterator

from pymavlink.dialects.v20 import ardupilotmega as mav
from pymavlink.generator.mavcrc import x25crc

from sim.mavlink.vehicle import PARAMS
from sim.uav.fuzz import mutate_payload

HANDLED = [
    mav.MAVLink_heartbeat_message,
    mav.MAVLink_set_mode_message,
    mav.MAVLink_param_request_list_message,
    mav.MAVLink_param_request_read_message,
    mav.MAVLink_param_set_message,
    mav.MAVLink_rc_channels_override_message,
    mav.MAVLink_request_data_stream_message,
    mav.MAVLink_command_long_message,
    mav.MAVLink_command_int_message,
    mav.MAVLink_mission_count_message,
    mav.MAVLink_mission_item_message,
    mav.MAVLink_mission_item_int_message,
    mav.MAVLink_mission_request_list_message,
    mav.MAVLink_mission_request_message,
    mav.MAVLink_mission_request_int_message,
    mav.MAVLink_mission_clear_all_message,
    mav.MAVLink_mission_set_current_message,
    mav.MAVLink_mission_ack_message,
]
COMMANDS = [
    mav.MAV_CMD_COMPONENT_ARM_DISARM,
    mav.MAV_CMD_PREFLIGHT_CALIBRATION,
    mav.MAV_CMD_RUN_PREARM_CHECKS,
    mav.MAV_CMD_DO_SET_HOME,
    mav.MAV_CMD_DO_SET_MODE,
    mav.MAV_CMD_NAV_TAKEOFF,
    mav.MAV_CMD_DO_LAND_START,
    mav.MAV_CMD_MISSION_START,
    mav.MAV_CMD_DO_REPOSITION,
    mav.MAV_CMD_DO_CHANGE_SPEED,
    mav.MAV_CMD_REQUEST_MESSAGE,
    mav.MAV_CMD_GET_HOME_POSITION,
    mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    mav.MAV_CMD_SET_MESSAGE_INTERVAL,
    mav.MAV_CMD_NAV_WAYPOINT,
    mav.MAV_CMD_NAV_LAND,
    mav.MAV_CMD_NAV_LOITER_UNLIM,
    mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    mav.MAV_CMD_DO_JUMP,
]
SPECIAL_FLOATS = [math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 0.0, -1.0, 1.0, 1e-30]
INT_RANGES = {
    "uint8_t": (0, 0xFF),
    "int8_t": (-0x80, 0x7F),
    "uint16_t": (0, 0xFFFF),
    "int16_t": (-0x8000, 0x7FFF),
    "uint32_t": (0, 0xFFFFFFFF),
    "int32_t": (-0x80000000, 0x7FFFFFFF),
    "uint64_t": (0, 0xFFFFFFFFFFFFFFFF),
    "int64_t": (-0x8000000000000000, 0x7FFFFFFFFFFFFFFF),
}
ALL_IDS = sorted(mav.mavlink_map)


def _float(rng: random.Random) -> float:
    r = rng.random()
    if r < 0.3:
        return rng.choice(SPECIAL_FLOATS)
    if r < 0.6:
        return rng.uniform(-10.0, 200.0)
    return struct.unpack("<f", rng.randbytes(4))[0]  # any bit pattern, NaNs included


def _int(rng: random.Random, ftype: str, name: str, aircraft: int) -> int:
    lo, hi = INT_RANGES[ftype]
    if name == "target_system":
        return rng.choice((0, rng.randint(1, aircraft), rng.randint(lo, hi)))
    if name == "command":
        return rng.choice(COMMANDS) if rng.random() < 0.9 else rng.randint(lo, hi)
    r = rng.random()
    if r < 0.3:
        return rng.choice((lo, hi, 0, 1, 2))
    if r < 0.7:
        return rng.randint(max(lo, -5), min(hi, 30))
    return rng.randint(lo, hi)


def _field(rng: random.Random, ftype: str, name: str, aircraft: int):
    if ftype in ("float", "double"):
        return _float(rng)
    if ftype == "char":
        if name == "param_id" and rng.random() < 0.8:
            return rng.choice(list(PARAMS)).encode()
        return bytes(rng.randrange(32, 127) for _ in range(rng.randrange(0, 17)))
    return _int(rng, ftype, name, aircraft)


def _message(rng: random.Random, aircraft: int):
    cls = rng.choice(HANDLED)
    args = []
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # wire order
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = lengths[name]
        if n and ftype != "char":
            args.append([_field(rng, ftype, name, aircraft) for _ in range(n)])
        else:
            args.append(_field(rng, ftype, name, aircraft))
    return cls(*args)


def _wire(msgid: int, payload: bytes, seq: int, src: int, comp: int) -> bytes:
    """A MAVLink 2 frame with a good CRC for `payload` (whatever its length)."""
    payload = payload[:255]
    head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, src, comp,
                       msgid & 0xFFFF, msgid >> 16)  # fmt: skip
    extra = mav.mavlink_map[msgid].crc_extra if msgid in mav.mavlink_map else 0
    crc = x25crc(head[1:] + payload)
    crc.accumulate(bytes([extra]))
    return head + payload + struct.pack("<H", crc.crc)


def _encoded(rng: random.Random, link: mav.MAVLink, aircraft: int) -> bytes:
    msg = _message(rng, aircraft)
    link.srcSystem = 255 if rng.random() < 0.9 else rng.randrange(256)
    link.srcComponent = rng.choice((190, 0, rng.randrange(256)))
    try:
        return bytes(msg.pack(link))
    except (struct.error, OverflowError):  # a value its field cannot carry: send noise instead
        return rng.randbytes(rng.randrange(1, 60))


def _mutate(rng: random.Random, frame: bytes) -> bytes:
    if len(frame) < 12 or frame[0] != 0xFD:
        return frame
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    body = mutate_payload(rng, frame[10 : 10 + frame[1]])
    if rng.random() < 0.2:
        msgid = rng.choice(ALL_IDS)
    wire = _wire(msgid, bytes(body), frame[4], frame[5], frame[6])
    if rng.random() < 0.2:  # damage after the CRC: the parser must drop it
        raw = bytearray(wire)
        raw[rng.randrange(1, len(raw))] ^= 1 << rng.randrange(8)
        wire = bytes(raw)
    return wire


def frames(rng: random.Random, n: int, aircraft: int = 2) -> Iterator[bytes]:
    """`n` pieces of MAVLink wire data, each at most a few hundred bytes."""
    link = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    for _ in range(n):
        r = rng.random()
        if r < 0.15:
            data = rng.randbytes(rng.randrange(1, 120))
            yield data if rng.random() < 0.5 else bytes([rng.choice((0xFD, 0xFE))]) + data
        elif r < 0.6:
            yield _encoded(rng, link, aircraft)
        elif r < 0.75:
            msgid = rng.choice(ALL_IDS)
            size = mav.mavlink_map[msgid].unpacker.size
            if rng.random() < 0.3:
                size = rng.randrange(0, 80)
            seq = rng.randrange(256)
            yield _wire(msgid, rng.randbytes(size), seq, 255, 190)
        else:
            yield _mutate(rng, _encoded(rng, link, aircraft))
