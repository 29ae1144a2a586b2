"""Byte transports for the CommBox link, named by URL.

- ``tcp://host:port``                    a TCP socket (the simulator's CommBox port)
- ``serial:///dev/ttyUSB0?baud=57600``   a serial port through pyserial
- ``/dev/pts/N`` or ``/dev/ttyUSB0``     a device path (pty or serial), 57600 baud
- ``socket://``, ``rfc2217://``, ``loop://``, ``spy://``   pyserial's own URLs

Every transport has ``write(bytes)``, ``read(timeout) -> bytes`` (b"" on timeout) and ``close()``.
"""

from __future__ import annotations

import contextlib
import socket

from drivers.urls import parse_link_url

DEFAULT_BAUD = 57600


class TransportError(OSError):
    """A link that cannot be opened or has failed, with the URL in the message."""


class TcpTransport:
    def __init__(self, host: str, port: int, connect_timeout: float = 5.0) -> None:
        self.name = f"tcp://{host}:{port}"
        try:
            self.sock = socket.create_connection((host, port), timeout=connect_timeout)
        except OSError as exc:
            raise TransportError(f"cannot connect to {self.name}: {exc}") from exc
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.closed = False

    def write(self, data: bytes) -> None:
        try:
            self.sock.sendall(data)
        except OSError as exc:
            raise TransportError(f"{self.name}: write failed: {exc}") from exc

    def read(self, timeout: float = 0.0) -> bytes:
        self.sock.settimeout(max(timeout, 0.0) or 0.0)
        try:
            data = self.sock.recv(65536)
        except (TimeoutError, BlockingIOError):
            return b""
        except OSError as exc:
            raise TransportError(f"{self.name}: read failed: {exc}") from exc
        if not data:
            raise TransportError(f"{self.name}: connection closed by the other end")
        return data

    def close(self) -> None:
        self.closed = True
        with contextlib.suppress(OSError):
            self.sock.close()


class SerialTransport:
    def __init__(self, url: str, baud: int = DEFAULT_BAUD) -> None:
        import serial

        self.name = url
        try:
            self.port = serial.serial_for_url(url, baudrate=baud, timeout=0, exclusive=None)
        except (serial.SerialException, ValueError) as exc:
            raise TransportError(f"cannot open {url}: {exc}") from exc

    def write(self, data: bytes) -> None:
        self.port.write(data)

    def read(self, timeout: float = 0.0) -> bytes:
        n = self.port.in_waiting
        if n:
            return self.port.read(n)
        if timeout <= 0:
            return b""
        self.port.timeout = timeout
        data = self.port.read(1)
        self.port.timeout = 0
        if data:
            n = self.port.in_waiting
            if n:
                data += self.port.read(n)
        return data

    def close(self) -> None:
        self.port.close()


def open_transport(url: str):
    """Open the link named by `url` (see the module docstring); raises TransportError."""
    try:
        link = parse_link_url(url)
    except ValueError as exc:
        raise TransportError(str(exc)) from None
    if link.scheme == "tcp" and not link.mavlink:
        return TcpTransport(link.host, link.port)
    if link.is_serial and not link.mavlink:
        return SerialTransport(link.serial_target(), link.baud or DEFAULT_BAUD)
    raise TransportError(f"{url!r}: a CommBox link is sim://, tcp://HOST:PORT or serial")
