"""Worked byte examples of reference §1.2, §1.4, §4.1 reproduced both ways, and round trips."""

from __future__ import annotations

import pytest

from drivers.arcos import codec
from drivers.arcos.codec import Cmd, CodecError, Packet, PacketDecoder, RobotConfig, Sip
from drivers.arcos.units import AMIGO, AMIGO_SH, factors_for


def hx(s: str) -> bytes:
    return bytes.fromhex(s)


# (bytes on the wire, builder, expected decoded packet)
EXAMPLES = [
    ("FA FB 03 00 00 00", lambda: codec.command(Cmd.PULSE), Packet(0, b"")),
    ("FA FB 03 01 00 01", lambda: codec.command(Cmd.SYNC1), Packet(1, b"")),
    ("FA FB 03 02 00 02", lambda: codec.command(Cmd.SYNC2), Packet(2, b"")),
    ("FA FB 06 01 3B 01 00 02 3B", lambda: codec.command_int(Cmd.OPEN, 1), Packet(1, hx("3B0100"))),
    (
        "FA FB 06 02 3B 01 00 03 3B",
        lambda: codec.command_int(Cmd.CLOSE, 1),
        Packet(2, hx("3B0100")),
    ),
    (
        "FA FB 06 0B 1B 64 00 6F 1B",
        lambda: codec.command_int(Cmd.VEL, -100),
        Packet(11, hx("1B6400")),
    ),
    (
        "FA FB 09 03 2B 03 01 02 03 00 08 2F",
        lambda: codec.command_str(Cmd.POLLING, b"\x01\x02\x03"),
        Packet(3, hx("2B0301020300")),
    ),
    (
        "FA FB 08 EE 2B 02 68 69 00 59 93",
        lambda: codec.command_str(Cmd.SIM_MESSAGE, "hi"),
        Packet(0xEE, hx("2B02686900")),
    ),
    (
        "FA FB 1B 02 4D 6F 62 69 6C 65 53 69 6D 00 50 69 6F 6E 65 65 72 00 61 6D 69 67 6F 00 BC AA",
        lambda: codec.sync2_reply("MobileSim", "Pioneer", "amigo"),
        Packet(2, b"MobileSim\x00Pioneer\x00amigo\x00"),
    ),
    (
        "FA FB 10 E0 00 E8 03 00 00 30 F8 FF FF 2D 00 00 00 25 FA",
        lambda: codec.sim_set_pose(1000, -2000, 45),
        Packet(0xE0, hx("00E803000030F8FFFF2D000000")),
    ),
    ("FA FB 03 07 00 07", lambda: codec.command(Cmd.SETO), Packet(7, b"")),
    ("FA FB 03 1D 00 1D", lambda: codec.command(Cmd.STOP), Packet(29, b"")),
    ("FA FB 03 37 00 37", lambda: codec.command(Cmd.ESTOP), Packet(55, b"")),
]

SIP_EXAMPLE = (
    "FA FB 28 32 E8 03 0C 7E 00 04 00 00 00 00 7D 00 00 00 00 1F 00 00 02 00 DC 05 01 FC 08 "
    "00 00 00 FF FF 7D 00 00 00 00 00 00 D9 D4"
)


@pytest.mark.parametrize("wire,build,packet", EXAMPLES)
def test_worked_examples_both_ways(wire, build, packet):
    data = hx(wire)
    assert build() == data
    assert packet.to_bytes() == data
    assert codec.parse_frame(data) == packet
    assert PacketDecoder().feed(data) == [packet]


def test_checksum_rules():
    assert codec.checksum(b"\x00") == 0
    assert codec.checksum(hx("013B0100")) == 0x023B
    assert codec.checksum(hx("032B0301020300")) == 0x082F  # odd: XOR of the last byte
    assert codec.checksum(hx("EE2B02686900")) == 0x5993  # 16-bit overflow dropped
    assert codec.checksum(b"") == 0


def test_int_arguments_are_sign_and_magnitude():
    assert codec.enc_int(250) == hx("3BFA00")
    assert codec.enc_int(-500) == hx("1BF401")
    assert codec.enc_int(0) == hx("3B0000")
    for v in (0, 1, -1, 250, -500, 32767, -32768, 65535, -65535):
        assert codec.arg_int(codec.enc_int(v)) == v
    assert codec.arg_int(b"") is None
    with pytest.raises(CodecError):
        codec.enc_int(70000)
    with pytest.raises(CodecError):
        codec.arg_int(hx("3BFA"))


def test_vel2_two_bytes_observed():
    assert codec.vel2(10, -5)[4:7] == hx("3BFB0A")
    assert codec.vel2(-3, 4)[4:7] == hx("1BFC02")
    assert codec.arg_two_bytes(hx("3BFB0A")) == (10, -5)
    assert codec.arg_two_bytes(hx("1BFC02")) == (-3, 4)
    for left in range(-128, 128, 7):
        for right in range(-128, 128, 11):
            pkt = codec.parse_frame(codec.vel2(left, right))
            assert codec.arg_two_bytes(pkt.payload) == (left, right)
    with pytest.raises(CodecError):
        codec.vel2(200, 0)


def test_string_and_counted_arguments():
    assert codec.enc_str("hi") == hx("2B02686900")
    assert codec.command_counted(Cmd.SAY, bytes([10, 50, 20, 60]))[3:10] == hx("0F2B040A32143C")
    assert codec.arg_str(hx("2B02686900")) == b"hi"  # trailing NUL tolerated
    assert codec.arg_str(hx("2B040A32143C")) == bytes([10, 50, 20, 60])
    assert codec.arg_str(hx("2B00")) == b""
    with pytest.raises(CodecError):
        codec.enc_str("x" * 200)
    with pytest.raises(CodecError):
        codec.arg_str(hx("2B0568"))
    assert (
        codec.command_raw(1, b"\x01\x02")[3:]
        == hx("012B0102") + codec.command_raw(1, b"\x01\x02")[-2:]
    )


def test_sim_set_pose_argument():
    pkt = codec.parse_frame(codec.sim_set_pose(1000, -2000, 45))
    assert codec.arg_sim_pose(pkt.payload) == (1000, -2000, 45)
    with pytest.raises(CodecError):
        codec.arg_sim_pose(b"\x00\x01")


def test_sip_example_both_ways():
    sip = Sip(
        x=1000,
        y=-500 & 0x7FFF,
        th=1024,
        battery=125,
        flags=0x1F,
        sonar=((0, 1500), (1, 2300)),
        grip_state=0,
        anport=0,
        analog=0,
        digin=0xFF,
        digout=0xFF,
        battery_x10=125,
        charge_state=0,
        rotvel=0,
        fault_flags=0,
    )
    assert codec.encode_sip(sip) == hx(SIP_EXAMPLE)
    pkt = codec.parse_frame(hx(SIP_EXAMPLE))
    assert pkt.id == 0x32 and len(hx(SIP_EXAMPLE)) == 43
    back = codec.parse_sip(pkt.payload, pkt.id)
    assert back == sip
    assert back.motors_enabled and back.y == 0x7E0C
    assert back.latvel is None and back.temperature is None  # absent optional fields


def test_sip_optional_prefixes_and_errors():
    full = Sip(x=5, y=6, th=-7, l_vel=-100, r_vel=120, rotvel=-55, temperature=-127, flags3=9)
    back = codec.parse_sip(codec.encode_sip_payload(full))
    assert back.rotvel == -55 and back.temperature == -127 and back.flags3 == 9
    assert back.grip_state == 0  # earlier unset optional fields are written as 0
    minimal = Sip(x=1, y=2, th=3)
    assert len(codec.encode_sip_payload(minimal)) == 19
    assert codec.parse_sip(codec.encode_sip_payload(minimal)).rotvel is None
    with pytest.raises(CodecError):
        codec.parse_sip(b"\x00" * 10)
    with pytest.raises(CodecError):
        codec.parse_sip(codec.encode_sip_payload(minimal)[:-1] + b"\x05")  # 5 sonar, none sent


def test_config_round_trip_and_aria_tail():
    cfg = RobotConfig(subclass="amigo", trans_vel_max=750, rot_vel_max=100, name="gcs-sim")
    data = codec.encode_config(cfg)
    assert data[3] == 0x20 and len(data) <= codec.MAX_PACKET
    back = codec.parse_config(codec.parse_frame(data).payload)
    assert back == cfg
    cfg.extra = {"pdb_port": 1, "gyro_rate_limit": 300, "high_temp_shutdown": -5}
    back = codec.parse_config(codec.encode_config_payload(cfg))
    assert back.extra == cfg.extra
    with pytest.raises(CodecError):
        codec.parse_config(codec.encode_config_payload(cfg)[:30])


def test_encoder_and_sync2():
    assert codec.parse_encoder(codec.parse_frame(codec.encode_encoder(-5, 123456)).payload) == (
        -5,
        123456,
    )
    ident = codec.parse_sync2(b"MobileSim\x00Pioneer\x00amigo\x00")
    assert (ident.name, ident.robot_class, ident.subclass) == ("MobileSim", "Pioneer", "amigo")
    assert codec.parse_sync2(b"a\x00b\x00c").subclass == "c"
    with pytest.raises(CodecError):
        codec.parse_encoder(b"\x00")


def test_frame_limits_and_parse_errors():
    with pytest.raises(CodecError):
        codec.frame(1, b"\x00" * 195)
    with pytest.raises(CodecError):
        codec.frame(300)
    for bad in (b"", hx("FAFB0300"), hx("FAFB03000001"), hx("FAFB0400010000")):
        with pytest.raises(CodecError):
            codec.parse_frame(bad)


def test_subclass_factors():
    assert factors_for("amigo") is AMIGO and AMIGO.dist == 0.5083 and AMIGO.vel == 0.6154
    assert factors_for("AMIGO-SH") is AMIGO_SH and AMIGO_SH.dist == 1.0
    assert factors_for("p3dx-sh").known
    unknown = factors_for("pyamigo")
    assert not unknown.known and unknown.dist == 1.0


async def test_client_over_pyserial_loop_url_times_out_cleanly():
    """loop:// echoes our own SYNCs back: SYNC0 and SYNC1 'succeed', SYNC2 echoes an empty
    identity; the client must finish or fail with its own errors, never hang."""
    from drivers.arcos.client import ArcosClient, HandshakeError

    c = ArcosClient("loop://", sync_timeout=0.2, max_sync_misses=1)
    with pytest.raises(HandshakeError):
        await c.connect()
