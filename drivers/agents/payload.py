"""Agent payloads: a versioned, self-describing binary layout (docs/protocols/agents.md).

Every payload is a header and named float64 fields, little-endian, so a client in any language
decodes it from the documentation alone: no pickle, no schema files. One layout serves the
agents' messages, the planner's reference and the stage schedule; `kind` says which.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

MAGIC = b"GCSA"
VERSION = 1
HEADER = struct.Struct("<4sBBHidH")
"""magic, version, kind, robot (1-based, 0 = the planner), tick k (signed: -1 before
the run starts), t (s), field count."""
MAX_FIELDS = 64
MAX_DIMS = 4
MAX_VALUES = 1 << 24
"""Limits a decoder enforces, so that a corrupt or hostile payload cannot ask for gigabytes."""


class Kind(IntEnum):
    MESSAGE = 1
    """An agent's published message of one tick (its row of every message field)."""
    REFERENCE = 2
    """The planner's reference for leaders: virtual centre, its rate, shape, oscillator."""
    SCHEDULE = 3
    """The run's clock and stage: start time, period, stage number, the stage's matrix row."""
    STATUS = 4
    """An agent's liveness report (hello on start, bye on stop)."""


class PayloadError(ValueError):
    """A payload that does not follow the layout (named: what was wrong, at which byte)."""


@dataclass
class Payload:
    kind: Kind
    robot: int
    k: int
    t: float
    fields: dict[str, np.ndarray] = field(default_factory=dict)


def encode(p: Payload) -> bytes:
    """The bytes of `p`; every field as float64 in C order."""
    if len(p.fields) > MAX_FIELDS:
        raise PayloadError(f"{len(p.fields)} fields, at most {MAX_FIELDS}")
    parts = [HEADER.pack(MAGIC, VERSION, int(p.kind), p.robot, p.k, p.t, len(p.fields))]
    for name, value in p.fields.items():
        raw = name.encode("ascii")
        arr = np.asarray(value, dtype="<f8", order="C")  # keeps 0-d scalars 0-d
        if not 0 < len(raw) < 256 or arr.ndim > MAX_DIMS:
            raise PayloadError(f"field {name!r}: name of 1-255 ASCII bytes, at most 4 dims")
        parts.append(struct.pack(f"<B{len(raw)}sB{arr.ndim}I", len(raw), raw, arr.ndim, *arr.shape))
        parts.append(arr.tobytes())
    return b"".join(parts)


def decode(data: bytes) -> Payload:
    """The payload in `data`, or `PayloadError` naming the first thing that is wrong."""
    if len(data) < HEADER.size:
        raise PayloadError(f"{len(data)} bytes, the header alone has {HEADER.size}")
    magic, version, kind, robot, k, t, count = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise PayloadError(f"magic {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise PayloadError(f"layout version {version}, this station reads {VERSION}")
    try:
        kind = Kind(kind)
    except ValueError:
        raise PayloadError(f"unknown kind {kind}") from None
    if count > MAX_FIELDS:
        raise PayloadError(f"{count} fields, at most {MAX_FIELDS}")
    at = HEADER.size
    fields: dict[str, np.ndarray] = {}
    try:
        for _ in range(count):
            (n,) = struct.unpack_from("<B", data, at)
            name = data[at + 1 : at + 1 + n].decode("ascii")
            at += 1 + n
            (ndim,) = struct.unpack_from("<B", data, at)
            if ndim > MAX_DIMS:
                raise PayloadError(f"field {name!r} at byte {at}: {ndim} dims, at most {MAX_DIMS}")
            shape = struct.unpack_from(f"<{ndim}I", data, at + 1)
            at += 1 + 4 * ndim
            size = int(np.prod(shape, dtype=np.int64))
            if size > MAX_VALUES or at + 8 * size > len(data):
                raise PayloadError(f"field {name!r} at byte {at}: {size} values do not fit")
            fields[name] = np.frombuffer(data, "<f8", size, at).reshape(shape).copy()
            at += 8 * size
    except (struct.error, UnicodeDecodeError) as exc:
        raise PayloadError(f"truncated or corrupt at byte {at}: {exc}") from None
    if at != len(data):
        raise PayloadError(f"{len(data) - at} bytes after the last field")
    return Payload(kind, robot, k, t, fields)
