"""drivers/transport.py: the one URL -> byte transport layer under the CommBox client (blocking)
and the ARCOS client (asyncio, through drivers/arcos/transport.py), over real TCP and ptys."""

from __future__ import annotations

import asyncio
import os
import resource
import socket
import threading
import tty

import pytest

from drivers.arcos.transport import LinkClosed
from drivers.arcos.transport import open_transport as open_async
from drivers.commbox.transport import open_transport as open_commbox
from drivers.transport import TransportError, open_transport


@pytest.fixture
def echo_server():
    """A TCP peer on 127.0.0.1 that echoes every byte back."""
    srv = socket.create_server(("127.0.0.1", 0))

    def serve():
        conn, _ = srv.accept()
        with conn:
            while data := conn.recv(65536):
                conn.sendall(data)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    srv.close()


def test_reader_thread_and_writer_share_one_tcp_transport(echo_server):
    link = open_transport(echo_server, default_baud=9600)
    got = bytearray()

    def reader():
        while len(got) < 100_000:
            got.extend(link.read(1.0))

    thread = threading.Thread(target=reader)
    thread.start()
    for k in range(100):  # writes interleaved with the other thread's reads
        link.write(bytes([k]) * 1000)
    thread.join(5.0)
    link.close()
    assert bytes(got) == b"".join(bytes([k]) * 1000 for k in range(100))


def test_descriptor_numbers_above_1024_work(echo_server):
    """select() fails above descriptor 1023; the transport's selector must not."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard != resource.RLIM_INFINITY and hard < 1200:
        pytest.skip("the hard descriptor limit is below 1200")
    resource.setrlimit(resource.RLIMIT_NOFILE, (max(soft, 1200), hard))
    fillers = [os.open(os.devnull, os.O_RDONLY) for _ in range(1100)]
    try:
        link = open_transport(echo_server, default_baud=9600)
        assert link.sock.fileno() > 1024
        link.write(b"ping")
        assert link.read(2.0) == b"ping"
        assert link.read(0.05) == b""  # a timeout, not an error
        link.close()
    finally:
        for fd in fillers:
            os.close(fd)
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


def test_pty_through_pyserial_for_both_protocol_sides():
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    try:
        commbox = open_commbox(path)  # a bare device path, 57600 baud
        assert commbox.is_serial and commbox.port.baudrate == 57600
        os.write(master, b"\x01\x02")
        assert commbox.read(1.0) == b"\x01\x02"
        commbox.write(b"ok")
        assert os.read(master, 16) == b"ok"
        commbox.close()

        async def arcos():
            link = await open_async(f"serial://{path}?baud=19200")
            assert link.is_serial and link._link.port.baudrate == 19200
            os.write(master, b"\xfa\xfb")
            assert await asyncio.wait_for(link.read(), 2.0) == b"\xfa\xfb"
            await link.close()

        asyncio.run(arcos())
    finally:
        os.close(master)
        os.close(slave)


def test_failures_name_the_url_in_one_line():
    with pytest.raises(TransportError, match=r"cannot connect to tcp://127\.0\.0\.1:1: "):
        open_commbox("tcp://127.0.0.1:1")
    with pytest.raises(TransportError, match="did you mean serial:///dev/ttyUSB0"):
        open_commbox("serial:/dev/ttyUSB0")
    with pytest.raises(TransportError, match="cannot open /dev/nonexistent-tty"):
        open_commbox("/dev/nonexistent-tty")

    async def arcos():
        with pytest.raises(LinkClosed, match=r"cannot connect to tcp://127\.0\.0\.1:1: "):
            await open_async("tcp://127.0.0.1:1")
        with pytest.raises(ValueError, match="expected tcp://HOST:PORT"):
            await open_async("tcp://127.0.0.1")

    asyncio.run(arcos())


def test_end_of_stream_is_one_reason(echo_server):
    async def main():
        link = await open_async(echo_server)
        link._link.sock.shutdown(socket.SHUT_RDWR)  # the stream ends under the reader
        with pytest.raises(LinkClosed) as first:
            await asyncio.wait_for(link.read(), 2.0)
        with pytest.raises(LinkClosed) as again:
            await asyncio.wait_for(link.read(), 2.0)
        assert str(first.value) == str(again.value) and "tcp://" not in str(first.value)
        await link.close()

    asyncio.run(main())


@pytest.mark.parametrize(
    ("url", "status", "says"),
    [
        ("serial:/dev/ttyUSB0", 2, "did you mean serial:///dev/ttyUSB0?"),
        ("tcp://127.0.0.1:1", 1, "cannot connect to tcp://127.0.0.1:1"),
        ("/dev/no-such-tty", 1, "cannot open /dev/no-such-tty"),
    ],
)
def test_arcos_tool_says_what_is_wrong_in_one_line(url, status, says):
    import subprocess
    import sys

    from tests.arcos.test_tcp_process import ROOT

    out = subprocess.run(
        [sys.executable, "-m", "drivers.arcos", "info", url],
        cwd=ROOT, capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert out.returncode == status
    assert says in out.stderr and "Traceback" not in out.stderr
    assert len([line for line in out.stderr.splitlines() if "usage:" not in line]) == 1
