"""The run-at-a-time framing code gives byte for byte what the byte-at-a-time definition gives
(docs/protocols/commbox.md §1): the same check, stuffing, frames and error counts."""

from __future__ import annotations

import random

from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.commbox.framing import (
    END,
    ESC,
    MAX_BODY,
    RSSI,
    START,
    CommBoxError,
    Decoder,
    Frame,
    decode_body,
    encode_frame,
    stuff,
    unstuff,
    xor_check,
)

_CODE = {ESC: 0, END: 1, START: 2, RSSI: 3}


def ref_check(data: bytes) -> int:
    hi = lo = 0
    for i in range(0, len(data) - 1, 2):
        hi ^= data[i]
        lo ^= data[i + 1]
    if len(data) % 2:
        hi ^= data[-1]
    return (hi << 8) | lo


def ref_stuff(data: bytes) -> bytes:
    out = bytearray()
    for b in data:
        out += bytes([ESC, _CODE[b]]) if b in _CODE else bytes([b])
    return bytes(out)


def ref_frames(stream: bytes) -> tuple[list[Frame], tuple[int, ...]]:
    """The decoder of the protocol text, one byte at a time: frames and (frames, bad check,
    bad escape, short, overlong, junk bytes)."""
    out, buf, in_frame = [], bytearray(), False
    n = {"frames": 0, "check": 0, "escape": 0, "short": 0, "overlong": 0, "junk": 0}
    for b in stream:
        if b == START:
            n["short"] += in_frame and bool(buf)
            in_frame, buf = True, bytearray()
        elif not in_frame:
            n["junk"] += 1
        elif b == END:
            in_frame = False
            try:
                out.append(decode_body(bytes(buf)))
                n["frames"] += 1
            except CommBoxError as exc:
                msg = str(exc)
                key = (
                    "check" if msg.startswith("check") else "escape" if "escape" in msg else "short"
                )
                n[key] += 1
            buf = bytearray()
        else:
            buf.append(b)
            if len(buf) > 2 * MAX_BODY:
                n["overlong"] += 1
                in_frame, buf = False, bytearray()
    return out, tuple(n.values())


@settings(max_examples=300, deadline=None)
@given(data=st.binary(max_size=200))
def test_check_and_stuffing_match_the_definition(data):
    assert xor_check(data) == ref_check(data)
    assert stuff(data) == ref_stuff(data)
    assert unstuff(stuff(data)) == data


def _stream(rng: random.Random) -> bytes:
    out = bytearray()
    for _ in range(rng.randrange(1, 12)):
        r = rng.random()
        fr = Frame(
            rng.randrange(256),
            rng.randrange(65536),
            rng.randrange(65536),
            rng.randbytes(rng.randrange(40)),
            rng.randrange(256),
        )
        wire = bytearray(encode_frame(fr))
        if r < 0.2:
            wire = wire[: rng.randrange(1, len(wire))]
        elif r < 0.4:
            wire[rng.randrange(len(wire))] ^= 1 << rng.randrange(8)
        elif r < 0.5:
            wire = bytearray([START]) + rng.randbytes(
                rng.randrange(2 * MAX_BODY - 5, 2 * MAX_BODY + 5)
            )
            wire = wire.replace(bytes([START]), b"").replace(bytes([END]), b"") + bytes([END])
        elif r < 0.6:
            wire = bytearray(rng.choice([b"\xfd", b"\xfd\xfd", b"\xfd\x09", b"\xcc", b""])) + wire
            wire[1:1] = rng.choice([b"\xfd\x07", b"\xcc", b"\xfd"])
        out += rng.randbytes(rng.randrange(5)) + wire
    return bytes(out)


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), cuts=st.lists(st.integers(1, 300), max_size=20))
def test_decoder_matches_the_definition(seed, cuts):
    stream = _stream(random.Random(seed))
    want, counts = ref_frames(stream)
    dec, got, pos = Decoder(), [], 0
    for c in cuts + [len(stream)]:
        got += dec.feed(stream[pos : pos + c])
        pos += c
    s = dec.stats
    assert got == want
    assert (s.frames, s.bad_check, s.bad_escape, s.short, s.overlong, s.junk_bytes) == counts
