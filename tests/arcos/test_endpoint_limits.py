"""The endpoint survives what a client sets and how a client behaves (issue 16 items 6 and 7):
values clamped like the firmware, silent and non-reading TCP clients dropped, the port freed."""

from __future__ import annotations

import asyncio
import socket

import pytest

from drivers.arcos import codec
from drivers.arcos.codec import Cmd
from sim.arcos_endpoint import (
    HANDSHAKE_TIMEOUT,
    IDLE_TIMEOUT,
    MAX_UNSENT,
    ArcosSimulator,
    build_world,
)
from tests.arcos.conftest import RawClient, wait_for

HANDSHAKE = b"".join(codec.command(n) for n in (0, 1, 2)) + codec.command_int(Cmd.OPEN, 1)


async def open_session(url: str) -> RawClient:
    c = await RawClient.connect(url)
    c.send(HANDSHAKE)
    await c.expect(lambda p: p.id in codec.SIP_TYPES)
    return c


async def served(url: str) -> None:
    """A well-behaved client gets a session with SIPs (the port is not held by anyone)."""
    c = await open_session(url)
    c.send(codec.command_int(Cmd.CLOSE, 1))
    assert await c.wait_eof(2.0)
    await c.close()


@pytest.mark.parametrize(("value", "battery"), [(300, 255), (32767, 255), (131, 131), (0, 125)])
async def test_battest_is_clamped_and_sips_keep_flowing(sim, value, battery):
    c = await open_session(sim.urls[0])
    c.send(codec.command_int(Cmd.BATTEST, value))
    for _ in range(3):  # three further SIPs, each carrying the clamped value
        start = len(c.log)
        sip = await c.expect(lambda p: p.id in codec.SIP_TYPES, timeout=1.0, start=start)
        parsed = codec.parse_sip(sip.payload)
    assert (parsed.battery, parsed.battery_x10) == (battery, battery)
    await c.close()


async def test_speed_limits_are_clamped_to_the_models_top_values(sim):
    c = await open_session(sim.urls[0])
    c.send(codec.command_int(Cmd.SETV, 32767) + codec.command_int(Cmd.SETRV, -30000))
    c.send(codec.command_int(Cmd.SETA, 32767) + codec.command_int(Cmd.SETRA, -32767))
    c.send(codec.command_int(Cmd.CONFIG, 1))
    cfg = codec.parse_config((await c.expect(lambda p: p.id == 0x20)).payload)
    assert (cfg.trans_vel_max, cfg.rot_vel_max) == (cfg.trans_vel_top, cfg.rot_vel_top)
    assert cfg.trans_vel_max == 750
    limits = sim.world.limits(0)
    assert limits["max_speed"] == pytest.approx(0.75)
    await c.close()


def test_defaults_are_arias_and_mobilesims():
    assert (IDLE_TIMEOUT, HANDSHAKE_TIMEOUT) == (8.0, 10.0)


async def test_silent_client_is_dropped_and_the_port_serves_the_next():
    async with ArcosSimulator(build_world(1), first_port=0, idle_timeout=0.3) as sim:
        ep = sim.endpoints[0]
        silent = await RawClient.connect(sim.urls[0])
        await wait_for(lambda: ep.busy, 1.0)
        assert await silent.wait_eof(1.5)  # the robot hung up on it
        assert ep.dropped_clients == 1
        await silent.close()
        await wait_for(lambda: not ep.busy and ep._server is not None, 1.0)
        await served(sim.urls[0])


async def test_a_client_that_never_opens_is_dropped():
    async with ArcosSimulator(build_world(1), first_port=0, handshake_timeout=0.4) as sim:
        ep = sim.endpoints[0]
        c = await RawClient.connect(sim.urls[0])
        for _ in range(40):  # PULSE every 50 ms for 2 s, never OPEN: not idle, but not a session
            c.send(codec.command(Cmd.PULSE))
            if c.eof:
                break
            await asyncio.sleep(0.05)
        assert c.eof and ep.dropped_clients == 1
        await c.close()
        await wait_for(lambda: not ep.busy and ep._server is not None, 1.0)
        await served(sim.urls[0])


async def test_client_that_never_reads_is_dropped_with_bounded_buffer(sim):
    ep = sim.endpoints[0]
    loop = asyncio.get_running_loop()
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.setblocking(False)
    host, port = sim.urls[0].removeprefix("tcp://").split(":")
    await loop.sock_connect(sock, (host, int(port)))
    await loop.sock_sendall(sock, HANDSHAKE)
    await wait_for(lambda: ep.is_open, 1.0)
    burst = codec.command_int(Cmd.CONFIG, 1) * 1000  # 1000 CONFIG replies of ~130 bytes
    peak = 0
    try:
        for _ in range(200):  # at most 26 MB of replies requested
            await loop.sock_sendall(sock, burst)
            await asyncio.sleep(0.005)
            if ep._writer is not None:
                peak = max(peak, ep._writer.transport.get_write_buffer_size())
            if ep.dropped_clients:
                break
    except (ConnectionResetError, BrokenPipeError):
        pass
    finally:
        sock.close()
    assert ep.dropped_clients == 1
    assert peak <= MAX_UNSENT + 256, peak
    await wait_for(lambda: not ep.busy and ep._server is not None, 2.0)
    await served(sim.urls[0])


async def test_each_connection_starts_from_the_models_limits(sim):
    """A client's SETV/SETA do not outlive its session (MobileSim's per-connection values)."""
    c = await open_session(sim.urls[0])
    c.send(codec.command_int(Cmd.SETV, 20) + codec.command_int(Cmd.SETA, 1))
    await wait_for(lambda: sim.world.limits(0)["max_speed"] < 0.05, 1.0)
    c.send(codec.command_int(Cmd.CLOSE, 1))
    assert await c.wait_eof(2.0)
    await c.close()
    ep = sim.endpoints[0]
    await wait_for(lambda: not ep.busy and ep._server is not None, 2.0)
    c = await open_session(sim.urls[0])
    assert sim.world.limits(0)["max_speed"] == pytest.approx(0.75)
    assert sim.world.limits(0)["accel"] == pytest.approx(0.3)
    await c.close()


def test_gcs_sim_keeps_serving_after_battest_out_of_range():
    """The reproduction of issue 16 item 6 against ``gcs sim --robots 1`` itself."""
    import subprocess
    import sys

    from drivers.arcos.codec import PacketDecoder
    from tests.arcos.test_tcp_process import ROOT

    sim = subprocess.Popen(
        [sys.executable, "-m", "gcs", "sim", "--robots", "1", "--port", "0"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        url = sim.stdout.readline().strip().split(": ")[1]
        host, port = url.removeprefix("tcp://").split(":")
        with socket.create_connection((host, int(port)), timeout=5.0) as conn:
            conn.sendall(HANDSHAKE + codec.command_int(Cmd.BATTEST, 256))
            decoder, sips = PacketDecoder(), []
            while len(sips) < 5:  # the SIPs before and after BATTEST
                data = conn.recv(4096)
                assert data, "gcs sim hung up"
                sips += [p for p in decoder.feed(data) if p.id in codec.SIP_TYPES]
        assert codec.parse_sip(sips[-1].payload).battery == 255
        assert sim.poll() is None
    finally:
        sim.kill()
        _, err = sim.communicate()
    assert "ubyte format" not in err and "Traceback" not in err
