"""MAVLink links named by URL, opened with pymavlink's mavutil, as byte transports.

- ``mavlink+tcp://HOST:PORT`` connects (ArduPilot SITL listens on TCP 5760);
- ``mavlink+udp://HOST:PORT`` listens when HOST is this machine (``udpin``, the ground-station
  convention, port 14550), sends to HOST otherwise (``udpout``);
- ``mavlink+serial:///dev/X?baud=N`` (default 57600, the telemetry radios' rate);
- ``mavlink:STRING`` passes STRING to pymavlink (``mavlink:udpin:0.0.0.0:14550``,
  ``mavlink:/dev/ttyACM0,115200``).
"""

from __future__ import annotations

import select
from urllib.parse import parse_qs, urlsplit

from pymavlink import mavutil

LOCAL_HOSTS = {"127.0.0.1", "localhost", "0.0.0.0", "::1", "::", ""}
DEFAULT_BAUD = 57600
SCHEMES = ("mavlink+tcp", "mavlink+udp", "mavlink+serial")


def is_mavlink_url(url: str) -> bool:
    return url.startswith("mavlink:") or url.split("://", 1)[0] in SCHEMES


def parse_mavlink_url(url: str) -> tuple[str, int]:
    """(pymavlink connection string, baud) for a link URL; ValueError with one line."""
    if url.startswith("mavlink:") and not url.startswith("mavlink://"):
        device, _, baud = url[len("mavlink:") :].partition(",")
        if not device:
            raise ValueError(f"{url}: empty pymavlink connection string after 'mavlink:'")
        return device, _baud(url, baud or str(DEFAULT_BAUD))
    u = urlsplit(url)
    if u.scheme not in SCHEMES:
        raise ValueError(
            f"{url}: not a MAVLink link; use mavlink+tcp://HOST:PORT, mavlink+udp://HOST:PORT, "
            "mavlink+serial:///dev/X?baud=N or mavlink:CONNECTION"
        )
    query = {k: v[-1] for k, v in parse_qs(u.query).items()}
    if u.scheme == "mavlink+serial":
        if not u.path.startswith("/dev/"):
            raise ValueError(f"{url}: expected mavlink+serial:///dev/X?baud=N")
        return u.path, _baud(url, query.get("baud", str(DEFAULT_BAUD)))
    try:
        port = u.port
    except ValueError as exc:
        raise ValueError(f"{url}: {exc}") from exc
    if port is None or not u.hostname:
        raise ValueError(f"{url}: expected {u.scheme}://HOST:PORT")
    if u.scheme == "mavlink+tcp":
        return f"tcp:{u.hostname}:{port}", DEFAULT_BAUD
    mode = "udpin" if u.hostname in LOCAL_HOSTS or u.hostname.startswith("127.") else "udpout"
    return f"{mode}:{u.hostname}:{port}", DEFAULT_BAUD


def _baud(url: str, text: str) -> int:
    try:
        baud = int(text)
    except ValueError:
        baud = 0
    if baud <= 0:
        raise ValueError(f"{url}: baud must be a positive integer, not {text!r}")
    return baud


class MavutilTransport:
    """Raw bytes in and out of a pymavlink connection (the parsing is the client's)."""

    def __init__(self, url: str) -> None:
        device, baud = parse_mavlink_url(url)
        self.name = url
        try:
            self.conn = mavutil.mavlink_connection(device, baud=baud, source_system=255)
        except OSError as exc:  # refused, no such device, address in use
            raise ConnectionError(f"{url}: {exc.strerror or exc}") from None

    def read(self, timeout: float = 0.0) -> bytes:
        fd = getattr(self.conn, "fd", None)
        if timeout > 0 and fd is not None:
            select.select([fd], [], [], timeout)
        data = self.conn.recv(65536)
        return bytes(data) if data else b""

    def write(self, data: bytes) -> None:
        self.conn.write(data)

    def close(self) -> None:
        self.conn.close()
