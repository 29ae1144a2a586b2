"""Byte transports named by link URL (drivers/urls.py): TCP sockets and pyserial ports, one
blocking interface for every protocol client.

Every transport has ``write(data)``, ``read(timeout) -> bytes`` (b"" when nothing arrived within
`timeout` s), ``reset_input()``, ``close()``, ``name`` and ``is_serial``; failures raise
:class:`TransportError` with the URL in the message. A reader thread and a writer may use one
transport at the same time (the asyncio ARCOS client does: drivers/arcos/transport.py).
"""

from __future__ import annotations

import contextlib
import selectors
import socket
import threading

from drivers.urls import LinkUrl, parse_link_url

WRITE_TIMEOUT = 2.0
"""s a write may wait for the peer to take bytes before the link counts as failed."""


class TransportError(OSError):
    """A link that cannot be opened or has failed, with the URL in the message."""


class TcpTransport:
    is_serial = False

    def __init__(self, host: str, port: int, connect_timeout: float = 5.0) -> None:
        self.name = f"tcp://{host}:{port}"
        try:
            self.sock = socket.create_connection((host, port), timeout=connect_timeout)
        except OSError as exc:
            raise TransportError(f"cannot connect to {self.name}: {exc}") from exc
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(WRITE_TIMEOUT)  # fixed: reads wait on the selector instead
        self._selector = selectors.DefaultSelector()  # no descriptor-number limit, unlike select()
        self._selector.register(self.sock, selectors.EVENT_READ)
        self._write_lock = threading.Lock()
        self.closed = False

    def write(self, data: bytes) -> None:
        try:
            with self._write_lock:
                self.sock.sendall(data)
        except OSError as exc:
            raise TransportError(f"{self.name}: write failed: {exc}") from exc

    def read(self, timeout: float = 0.0) -> bytes:
        if self.closed:
            raise TransportError(f"{self.name}: closed")
        try:
            if not self._selector.select(max(timeout, 0.0)):
                return b""
            data = self.sock.recv(65536)
        except ConnectionError as exc:
            raise TransportError(f"{self.name}: connection lost: {exc}") from exc
        except (ValueError, OSError) as exc:  # ValueError: closed under us by another thread
            raise TransportError(f"{self.name}: read failed: {exc}") from exc
        if not data:
            raise TransportError(f"{self.name}: connection closed by the other end")
        return data

    def reset_input(self) -> None:
        while not self.closed and self.read(0.0):
            pass

    def close(self) -> None:
        self.closed = True
        with contextlib.suppress(OSError, ValueError, KeyError):
            self._selector.close()
        with contextlib.suppress(OSError):
            self.sock.close()


class SerialTransport:
    is_serial = True

    def __init__(self, url: str, baud: int) -> None:
        import serial

        self.name = url
        try:
            self.port = serial.serial_for_url(url, baudrate=baud, timeout=0, exclusive=None)
        except (serial.SerialException, ValueError, OSError) as exc:
            raise TransportError(f"cannot open {url}: {exc}") from exc
        self.port.write_timeout = WRITE_TIMEOUT
        self._read_lock = threading.Lock()

    def write(self, data: bytes) -> None:
        try:
            self.port.write(data)
        except Exception as exc:  # SerialException, SerialTimeoutException, OSError
            raise TransportError(f"{self.name}: write failed: {exc}") from exc

    def read(self, timeout: float = 0.0) -> bytes:
        try:
            with self._read_lock:
                n = self.port.in_waiting
                if n or timeout <= 0:
                    return self.port.read(n) if n else b""
                if self.port.timeout != timeout:  # reconfigures the port: only on a change
                    self.port.timeout = timeout
                data = self.port.read(1)
                n = self.port.in_waiting if data else 0
                return data + self.port.read(n) if n else data
        except Exception as exc:  # device unplugged, port closed under us
            raise TransportError(f"{self.name}: read failed: {exc}") from exc

    def reset_input(self) -> None:
        with contextlib.suppress(Exception):
            self.port.reset_input_buffer()

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.port.close()


Transport = TcpTransport | SerialTransport


def open_transport(
    url: str | LinkUrl, *, default_baud: int, connect_timeout: float = 5.0
) -> Transport:
    """Open the TCP or serial link `url`; raises TransportError (also for a malformed URL)."""
    try:
        link = url if isinstance(url, LinkUrl) else parse_link_url(url)
    except ValueError as exc:
        raise TransportError(str(exc)) from None
    if link.mavlink:
        raise TransportError(f"{link.text!r}: a MAVLink link, not a byte transport")
    if link.scheme == "tcp":
        return TcpTransport(link.host, link.port, connect_timeout)
    if link.is_serial:
        return SerialTransport(link.serial_target(), link.baud or default_baud)
    raise TransportError(f"{link.text!r}: not a TCP or serial link")
