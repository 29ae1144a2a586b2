"""Byte transports for the CommBox link, named by URL (drivers/urls.py, drivers/transport.py).

- ``tcp://host:port``                    a TCP socket (the simulator's CommBox port)
- ``serial:///dev/ttyUSB0?baud=57600``   a serial port through pyserial
- ``/dev/pts/N`` or ``/dev/ttyUSB0``     a device path (pty or serial), 57600 baud
- ``socket://``, ``rfc2217://``, ``loop://``, ``spy://``   pyserial's own URLs

Every transport has ``write(bytes)``, ``read(timeout) -> bytes`` (b"" on timeout) and ``close()``.
"""

from __future__ import annotations

from drivers import transport as _transport
from drivers.transport import SerialTransport, TcpTransport, TransportError

DEFAULT_BAUD = 57600

__all__ = ["DEFAULT_BAUD", "SerialTransport", "TcpTransport", "TransportError", "open_transport"]


def open_transport(url: str) -> _transport.Transport:
    """Open the link named by `url` (see the module docstring); raises TransportError."""
    return _transport.open_transport(url, default_baud=DEFAULT_BAUD)
