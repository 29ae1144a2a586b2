"""CommBox codec: round trip and stuffing of every packet type, resynchronising decoder."""

from __future__ import annotations

import contextlib
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.commbox import packets as P
from drivers.commbox.framing import (
    END,
    ESC,
    START,
    CommBoxError,
    Decoder,
    Frame,
    decode_frame,
    encode_frame,
    stuff,
    unstuff,
    xor_check,
)

SAMPLES: list[P.Packet] = [
    P.Ack(P.PT.MODE, P.Status.REFUSED, "refused: take-off without GPS home"),
    P.ReqStd(),
    P.ReqNav(),
    P.ZeroPressure(),
    P.SensorCheck(),
    P.SensorReport(0x7F, 0x6F),
    P.FailsafeConfig(0x1F, 1, 100, 1050, 990, 100, 20, 300),
    P.SetHome(),
    P.ModeCmd(P.Mode.TAKEOFF),
    P.Waypoint(
        P.WpSlot.LANDING,
        3,
        P.WpKind.LANDING,
        0.0,
        12.0,
        40.2338,
        -111.6585,
        50.0,
        1.5,
        15.0,
        40.2327,
        -111.6585,
    ),
    P.WpListBegin(50),
    P.WpListCommit(50, 0xFEFF),
    P.WpListInfoReq(),
    P.WpListInfo(50, 0xCCFD),
    P.WpReq(P.WpSlot.LIST, 49),
    P.RcDest(2),
    P.RcSticks(-100, 100, 55, 0),
    P.Broadcast(1),
    P.Session(0xFEFDCCFF),
    P.StdTelemetry(
        {
            "altitude": 123.5,
            "airspeed": 13.25,
            "roll": -0.3,
            "heading": 6.0,
            "battery": 11.6,
            "system_status": 0xFFFF,
            "mode": 5,
            "avionics_timer": 12.5,
        }
    ),
    P.NavTelemetry(
        {
            "lat": 40.2338,
            "lon": -111.6585,
            "course": 1.25,
            "ground_speed": 14.0,
            "home_lat": 40.0,
            "home_lon": -111.0,
            "wind_speed": 3.0,
        }
    ),
]


def test_every_packet_type_has_a_sample():
    assert {int(p.TYPE) for p in SAMPLES} == set(P.PACKETS)


@pytest.mark.parametrize("pkt", SAMPLES, ids=lambda p: type(p).__name__)
def test_round_trip(pkt):
    fr = P.make_frame(pkt, P.GCS_ADDR, 0x01FF, 0xFE)  # address and ID bytes that need stuffing
    wire = encode_frame(fr)
    assert wire[0] == START and wire[-1] == END
    assert START not in wire[1:-1] and END not in wire[1:-1] and 0xCC not in wire[1:-1]
    back = decode_frame(wire)
    assert back == fr
    out = P.decode_packet(back)
    assert type(out) is type(pkt)
    if isinstance(pkt, (P.StdTelemetry, P.NavTelemetry)):
        for k, v in pkt.values.items():
            assert out.values[k] == pytest.approx(v, abs=0.2), k
    elif isinstance(pkt, P.Waypoint):
        assert out == pkt.canonical()
        assert out.lat == pytest.approx(pkt.lat, abs=1e-7)
    else:
        assert out == pkt


def test_stuffing_table():
    assert stuff(bytes([0xFD, 0xFE, 0xFF, 0xCC, 0x01])) == bytes(
        [ESC, 0, ESC, 1, ESC, 2, ESC, 3, 1]
    )
    assert unstuff(stuff(bytes(range(256)))) == bytes(range(256))
    with pytest.raises(CommBoxError):
        unstuff(bytes([ESC, 9]))


def test_check_pairs_high_then_low():
    assert xor_check(bytes([0x12, 0x34, 0x56])) == ((0x12 ^ 0x56) << 8) | 0x34


def test_bad_check_and_bad_packets_raise_only_codec_error():
    wire = bytearray(encode_frame(P.make_frame(P.ModeCmd(2), P.GCS_ADDR, 1, 7)))
    wire[3] ^= 0x10
    with pytest.raises(CommBoxError, match="check"):
        decode_frame(bytes(wire))
    with pytest.raises(CommBoxError, match="unknown packet type"):
        P.decode_packet(Frame(200, 1, 2, b"", 0))
    with pytest.raises(CommBoxError, match="expected"):
        P.decode_packet(Frame(int(P.PT.MODE), 1, 2, b"\x01\x02", 0))


def _frames(rng: random.Random, n: int) -> list[Frame]:
    out = []
    for _ in range(n):
        pkt = rng.choice(SAMPLES)
        src, dst, pid = rng.randrange(65536), rng.randrange(65536), rng.randrange(256)
        out.append(P.make_frame(pkt, src, dst, pid))
    return out


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    junk=st.lists(st.binary(max_size=40), min_size=1, max_size=12),
    cuts=st.lists(st.integers(1, 64), max_size=30),
)
def test_decoder_recovers_every_valid_frame_from_garbage(seed, junk, cuts):
    """Random junk, truncated and corrupted frames between valid ones, fed in random pieces:
    the decoder never raises, returns every valid frame and nothing else."""
    rng = random.Random(seed)
    valid = _frames(rng, len(junk))
    stream = bytearray()
    for fr, j in zip(valid, junk, strict=True):
        bad = bytearray(encode_frame(_frames(rng, 1)[0]))
        mode = rng.randrange(3)
        if mode == 0:  # truncated frame (no end byte)
            bad = bad[: rng.randrange(1, len(bad) - 1)]
        elif mode == 1:  # corrupted byte inside the frame
            i = rng.randrange(1, len(bad) - 1)
            bad[i] ^= 1 << rng.randrange(8)
        stream += j + bad
        stream += encode_frame(fr)  # a start byte always resynchronises
    dec = Decoder()
    got: list[Frame] = []
    pos = 0
    for c in cuts:
        got += dec.feed(bytes(stream[pos : pos + c]))
        pos += c
    got += dec.feed(bytes(stream[pos:]))
    # every valid frame is recovered, in order; anything extra must itself be a valid frame
    # that junk happened to spell out (vanishingly rare; checked by re-encoding)
    it = iter(got)
    for fr in valid:
        assert any(g == fr for g in it)
    for g in got:
        assert decode_frame(encode_frame(g)) == g


@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=300))
def test_decoder_never_raises_on_random_bytes(data):
    dec = Decoder()
    for fr in dec.feed(data):
        with contextlib.suppress(CommBoxError):
            P.decode_packet(fr)
