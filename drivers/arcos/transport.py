"""Byte transports for the ARCOS client: TCP (asyncio streams) and serial/pty/pyserial URLs.

Every transport offers the same small asyncio interface: ``await read() -> bytes`` (waits for
data; raises :class:`LinkClosed` at end of stream), ``write(data)``,
``drain_input()`` and ``await close()``.

URLs: ``tcp://HOST:PORT``; ``serial:///dev/ttyX?baud=9600`` (or a bare device path);
pyserial's own URLs (``socket://``, ``rfc2217://``, ``loop://``).
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from typing import Protocol

from drivers.arcos.codec import ArcosError
from drivers.urls import parse_link_url

DEFAULT_BAUD = 9600


class LinkClosed(ArcosError):
    """The byte stream ended (peer closed, device gone)."""


class ByteTransport(Protocol):
    is_serial: bool

    async def read(self) -> bytes: ...

    def write(self, data: bytes) -> None: ...

    def drain_input(self) -> None: ...

    async def close(self) -> None: ...


class TcpTransport:
    is_serial = False

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._reader = reader
        self._writer = writer
        self._closed = False

    @classmethod
    async def connect(cls, host: str, port: int, timeout: float = 3.0) -> TcpTransport:
        try:
            reader, writer = await asyncio.wait_for(asyncio.open_connection(host, port), timeout)
        except (OSError, TimeoutError) as exc:
            raise LinkClosed(f"cannot connect to tcp://{host}:{port}: {exc}") from None
        return cls(reader, writer)

    async def read(self) -> bytes:
        # no wait_for here: cancelling wait_for(StreamReader.read) can hang on Python 3.11
        if self._closed:
            raise LinkClosed("transport closed")
        try:
            data = await self._reader.read(4096)
        except (OSError, asyncio.IncompleteReadError) as exc:
            raise LinkClosed(f"connection lost: {exc}") from None
        if not data:
            raise LinkClosed("connection closed by the robot")
        return data

    def write(self, data: bytes) -> None:
        if self._closed or self._writer.is_closing():
            raise LinkClosed("connection closed")
        self._writer.write(data)

    def drain_input(self) -> None:
        buf = getattr(self._reader, "_buffer", None)
        if isinstance(buf, bytearray):
            buf.clear()

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._writer.close()
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self._writer.wait_closed(), 1.0)


class SerialTransport:
    """A pyserial port read by a daemon thread that hands bytes to the event loop."""

    is_serial = True

    def __init__(self, port) -> None:
        self._port = port
        self._loop = asyncio.get_running_loop()
        self._queue: asyncio.Queue[bytes | None] = asyncio.Queue()
        self._closed = False
        self._thread = threading.Thread(target=self._pump, name="arcos-serial-rx", daemon=True)
        self._thread.start()

    @classmethod
    async def open(cls, url: str, baud: int = DEFAULT_BAUD) -> SerialTransport:
        import serial

        try:
            port = serial.serial_for_url(
                url, baudrate=baud, bytesize=8, parity="N", stopbits=1, timeout=0.05
            )
        except (OSError, ValueError, serial.SerialException) as exc:
            raise LinkClosed(f"cannot open serial port {url}: {exc}") from None
        return cls(port)

    def _pump(self) -> None:
        port = self._port
        while not self._closed:
            try:
                data = port.read(max(1, min(4096, port.in_waiting or 1)))
            except Exception:  # device gone, port closed under us
                data = None
            if self._closed:
                return
            if data is None:
                self._loop.call_soon_threadsafe(self._queue.put_nowait, None)
                return
            if data:
                try:
                    self._loop.call_soon_threadsafe(self._queue.put_nowait, data)
                except RuntimeError:  # loop closed
                    return

    async def read(self) -> bytes:
        if self._closed:
            raise LinkClosed("transport closed")
        data = await self._queue.get()
        if data is None:
            raise LinkClosed("serial device lost")
        return data

    def write(self, data: bytes) -> None:
        if self._closed:
            raise LinkClosed("transport closed")
        try:
            self._port.write(data)
        except Exception as exc:
            raise LinkClosed(f"serial write failed: {exc}") from None

    def drain_input(self) -> None:
        while not self._queue.empty():
            if self._queue.get_nowait() is None:
                self._queue.put_nowait(None)
                break
        with contextlib.suppress(Exception):
            self._port.reset_input_buffer()

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(Exception):
            self._port.close()
        await asyncio.get_running_loop().run_in_executor(None, self._thread.join, 1.0)


async def open_transport(url: str, timeout: float = 3.0) -> TcpTransport | SerialTransport:
    """Connect to the robot at `url` (parsed by drivers.urls); ValueError for a malformed URL."""
    link = parse_link_url(url)
    if link.scheme == "tcp" and not link.mavlink:
        return await TcpTransport.connect(link.host, link.port, timeout)
    if link.is_serial and not link.mavlink:
        return await SerialTransport.open(link.serial_target(), link.baud or DEFAULT_BAUD)
    raise ValueError(f"{url!r}: a robot link is tcp://HOST:PORT, serial:///dev/DEVICE or pyserial")
