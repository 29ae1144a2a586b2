"""Random and mutated CommBox wire data, for robustness tests and the fuzz benchmark.

`frames(rng, n)` yields byte strings of four kinds: random bytes (mostly junk between frames),
well-formed frames of a known type with a random payload of the right length (reaching the
autopilot's handlers with NaN, inf and out-of-range fields), the same with a wrong length, and
valid frames mutated (bit flips, cut, extended, bytes inserted) with the check usually
recomputed so that the mutation gets past the framing. Destinations: the aircraft, the CommBox,
and random addresses.
"""

from __future__ import annotations

import random
import struct
from collections.abc import Iterable, Iterator

from drivers.commbox import packets as P
from drivers.commbox.framing import START, Frame, encode_frame
from drivers.commbox.packets import COMMBOX_ADDR, GCS_ADDR

_SIZES = {int(t): struct.calcsize("<" + cls.FMT) for t, cls in P.PACKETS.items()}
_SIZES.update({int(P.PT.STD): 67, int(P.PT.NAV): 65, int(P.PT.ACK): 2})  # not FMT-packed
TYPES = sorted(_SIZES)


def _payload(rng: random.Random, ptype: int, right_length: bool) -> bytes:
    n = _SIZES.get(ptype, 0) if right_length else rng.randrange(0, 90)
    return rng.randbytes(n)


def _dst(rng: random.Random, aircraft: int) -> int:
    r = rng.random()
    if r < 0.75:
        return rng.randint(1, aircraft)
    if r < 0.9:
        return COMMBOX_ADDR
    return rng.randrange(0x10000)


def mutate_payload(rng: random.Random, payload: bytes) -> bytearray:
    """One mutation of a valid payload: a flipped bit, a cut, junk appended or inserted (the
    mutations both simulators' fuzzers use)."""
    body = bytearray(payload)
    kind = rng.randrange(4)
    if kind == 0 and body:
        i = rng.randrange(len(body))
        body[i] ^= 1 << rng.randrange(8)
    elif kind == 1:
        del body[rng.randrange(len(body) + 1) :]
    elif kind == 2:
        body += rng.randbytes(rng.randrange(1, 40))
    else:
        i = rng.randrange(len(body) + 1)
        body[i:i] = rng.randbytes(rng.randrange(1, 4))
    return body


def _mutate(rng: random.Random, fr: Frame) -> bytes:
    body = mutate_payload(rng, fr.payload)
    ptype = fr.type if rng.random() < 0.8 else rng.randrange(256)
    wire = encode_frame(Frame(ptype, fr.src, fr.dst, bytes(body[:400]), fr.pid))
    if rng.random() < 0.2:  # damage after the check: the framing must drop it
        raw = bytearray(wire)
        raw[rng.randrange(1, len(raw) - 1)] ^= 1 << rng.randrange(8)
        wire = bytes(raw)
    return wire


def frames(rng: random.Random, n: int, aircraft: int = 2) -> Iterator[bytes]:
    """`n` pieces of wire data, each at most a few hundred bytes."""
    for _ in range(n):
        r = rng.random()
        src = GCS_ADDR if rng.random() < 0.9 else rng.randrange(0x10000)
        fr = Frame(rng.choice(TYPES), src, _dst(rng, aircraft), b"", rng.randrange(256))
        if r < 0.15:
            data = rng.randbytes(rng.randrange(1, 120))
            yield data if rng.random() < 0.5 else bytes([START]) + data
        elif r < 0.6:
            fr = Frame(fr.type, fr.src, fr.dst, _payload(rng, fr.type, True), fr.pid)
            yield encode_frame(fr)
        elif r < 0.75:
            fr = Frame(fr.type, fr.src, fr.dst, _payload(rng, fr.type, False), fr.pid)
            yield encode_frame(fr)
        else:
            fr = Frame(fr.type, fr.src, fr.dst, _payload(rng, fr.type, True), fr.pid)
            yield _mutate(rng, fr)


class Feed:
    """Fuzz data written into a lock-step world's station side (a CommBox or a MAVLink one):
    every `per_step` pieces its radio and aircraft advance `dt` simulated seconds and what
    they send back is drained; `t` is the simulated time reached."""

    def __init__(self, world, per_step: int = 50, dt: float = 0.05) -> None:
        self.world, self.per_step, self.dt = world, per_step, dt
        self.t = world.t

    def run(self, data: Iterable[bytes]) -> Iterator[int]:
        """Write each piece; yields the count written so far."""
        for i, piece in enumerate(data, start=1):
            self.world.station_write(piece)
            if i % self.per_step == 0:
                self.t += self.dt
                self.world.advance(self.t)
                self.world.station_read()
            yield i


def send_chunked(sock, data: Iterable[bytes], size: int = 2_000) -> None:
    """Send fuzz data over a socket in chunks of about `size` bytes (pieces straddle chunk
    boundaries, as a byte stream would cut them)."""
    chunk = bytearray()
    for piece in data:
        chunk += piece
        if len(chunk) > size:
            sock.sendall(chunk)
            chunk.clear()
    sock.sendall(chunk)
