"""The one parser of link URLs: robot links (ARCOS), the CommBox link and command-line checks.

Forms (DESIGN.md, "Links are named by URL"):

- ``sim://`` (+ ``?option=value...``)      the in-process simulator; options are the caller's
- ``tcp://HOST:PORT``                       a TCP socket
- ``serial:///dev/ttyUSB0?baud=9600``       a serial port (pyserial); ``baud`` optional
- ``/dev/ttyUSB0`` or ``/dev/pts/N``        a bare device path: the same as ``serial://``
- ``socket://``, ``rfc2217://``, ``loop://``, ``spy://``, ``alt://``, ``hwgrep://``,
  ``cp2110://``                             pyserial's own URLs, given to pyserial unchanged
  (except ``baud``, which is taken out and used as the baud rate)
- ``mavlink+tcp://HOST:PORT``, ``mavlink+udp://HOST:PORT``, ``mavlink+serial:///dev/X?baud=N``,
  ``mavlink:CONNECTION`` (a pymavlink connection string)

`parse_link_url` checks only the form; whether anything answers is the transport's business.
Errors are `ValueError` with one line naming the URL and the expected form.
"""

from __future__ import annotations

import urllib.parse
from dataclasses import dataclass, field

PYSERIAL_SCHEMES = frozenset({"socket", "rfc2217", "loop", "spy", "alt", "hwgrep", "cp2110"})
MAX_BAUD = 4_000_000  # the fastest UARTs Linux drivers accept; anything above is a typo

FORMS = "sim://, tcp://HOST:PORT, serial:///dev/DEVICE?baud=N, a /dev/ path, or a pyserial URL"


@dataclass(frozen=True)
class LinkUrl:
    """A parsed link URL. `scheme` is lower case; `mavlink` is True for MAVLink links, whose
    `scheme` is then the carrier (``tcp``, ``udp``, ``serial``, or ``pymavlink``)."""

    text: str
    scheme: str
    host: str = ""
    port: int | None = None
    path: str = ""  # serial device path, or the pymavlink connection string
    baud: int | None = None  # from ?baud=; None: the protocol's default
    query: dict[str, str] = field(default_factory=dict)  # every other ?key=value
    mavlink: bool = False

    @property
    def is_serial(self) -> bool:
        """Opened with pyserial (a device path or a pyserial URL)."""
        return self.scheme == "serial" or self.scheme in PYSERIAL_SCHEMES

    def serial_target(self) -> str:
        """What `serial.serial_for_url` takes: the device path, or the pyserial URL without baud."""
        if self.scheme == "serial":
            return self.path
        if self.scheme in PYSERIAL_SCHEMES:
            base = self.text.split("?", 1)[0]
            rest = urllib.parse.urlencode(self.query)
            return base + (f"?{rest}" if rest else "")
        raise ValueError(f"{self.text}: not a serial link")


def parse_link_url(text: str) -> LinkUrl:
    """The `LinkUrl` of `text`, or `ValueError` with a one-line message (see the module doc)."""
    text = text.strip() if isinstance(text, str) else text
    if not isinstance(text, str) or not text:
        raise ValueError(f"empty link URL: use {FORMS}")
    if text.startswith("/"):
        return _serial(text, text, "")
    scheme, sep, _ = text.partition(":")
    scheme = scheme.lower()
    if not sep or not scheme.replace("+", "").isalnum():
        raise ValueError(f"{text!r} is not a link URL: use {FORMS}" + _serial_hint(text))
    if scheme == "mavlink":
        rest = text[len("mavlink:") :]
        if not rest or rest.startswith("//"):
            raise ValueError(f"{text!r}: expected mavlink:CONNECTION (a pymavlink string)")
        return LinkUrl(text, "pymavlink", path=rest, mavlink=True)
    if scheme.startswith("mavlink+"):
        inner = _parse_plain(text[len("mavlink+") :], text, allow_udp=True)
        return LinkUrl(
            text, inner.scheme, inner.host, inner.port, inner.path, inner.baud, inner.query, True
        )
    return _parse_plain(text, text, allow_udp=False)


def parse_robot_link_url(text: str) -> LinkUrl:
    """`parse_link_url`, refusing what cannot carry ARCOS to a robot (``sim://``, MAVLink):
    for ``--robot N=URL`` and the robot links themselves."""
    url = parse_link_url(text)
    if url.mavlink or not (url.scheme == "tcp" or url.is_serial):
        raise ValueError(
            f"{url.text!r}: a robot link is tcp://HOST:PORT, serial:///dev/DEVICE?baud=N, "
            "a /dev/ path or a pyserial URL"
        )
    return url


def _parse_plain(url: str, text: str, *, allow_udp: bool) -> LinkUrl:
    parts = urllib.parse.urlsplit(url)
    scheme = parts.scheme.lower()
    if parts.fragment:
        raise ValueError(f"{text!r}: a link URL has no '#' part")
    if scheme == "sim" and not allow_udp:
        return LinkUrl(text, "sim", query=_query(parts.query, text))
    if scheme == "tcp" or (scheme == "udp" and allow_udp):
        return _network(parts, text, scheme)
    if scheme == "serial":
        if not url.lower().startswith("serial:///"):
            raise ValueError(f"{text!r}: expected serial:///dev/DEVICE?baud=N" + _serial_hint(text))
        return _serial(text, parts.path, parts.query)
    if scheme in PYSERIAL_SCHEMES and not allow_udp:
        query = _query(parts.query, text)
        baud = _baud(query.pop("baud", None), text)
        return LinkUrl(text, scheme, parts.hostname or "", None, "", baud, query)
    raise ValueError(f"{text!r}: unknown link scheme {scheme + ':'!r}; use {FORMS}")


def _network(parts: urllib.parse.SplitResult, text: str, scheme: str) -> LinkUrl:
    form = f"{scheme}://HOST:PORT"
    try:
        port = parts.port
    except ValueError:
        raise ValueError(f"{text!r}: the port must be a number 1-65535 ({form})") from None
    if not parts.hostname or port is None:
        raise ValueError(f"{text!r}: expected {form}")
    if not 1 <= port <= 65535:
        raise ValueError(f"{text!r}: the port must be a number 1-65535 ({form})")
    if parts.username is not None or parts.path not in ("", "/"):
        raise ValueError(f"{text!r}: expected {form}, nothing else")
    query = _query(parts.query, text)
    if query:
        raise ValueError(f"{text!r}: {scheme}:// takes no options, found {sorted(query)}")
    return LinkUrl(text, scheme, parts.hostname, port)


def _serial(text: str, path: str, query_text: str) -> LinkUrl:
    if path in ("", "/") or path.endswith("/"):
        raise ValueError(f"{text!r}: expected serial:///dev/DEVICE?baud=N")
    query = _query(query_text, text)
    baud = _baud(query.pop("baud", None), text)
    if query:
        raise ValueError(f"{text!r}: serial:// takes only ?baud=N, found {sorted(query)}")
    return LinkUrl(text, "serial", path=path, baud=baud)


def _query(query_text: str, text: str) -> dict[str, str]:
    try:
        pairs = urllib.parse.parse_qsl(query_text, keep_blank_values=True, strict_parsing=True)
    except ValueError:
        if not query_text:
            return {}
        raise ValueError(f"{text!r}: options must read ?key=value&key=value") from None
    query: dict[str, str] = {}
    for key, value in pairs:
        if key in query:
            raise ValueError(f"{text!r}: option {key!r} given twice")
        query[key] = value
    return query


def _baud(value: str | None, text: str) -> int | None:
    if value is None:
        return None
    if not value.isdigit() or not 1 <= int(value) <= MAX_BAUD:
        raise ValueError(f"{text!r}: baud must be a whole number 1-{MAX_BAUD}, found {value!r}")
    return int(value)


def _serial_hint(text: str) -> str:
    """'; did you mean serial:///dev/X?' for the usual slips (serial:/dev/X, serial://dev/X)."""
    for prefix in ("serial://", "serial:", ""):
        if text.lower().startswith(prefix):
            rest = text[len(prefix) :].lstrip("/")
            if rest.startswith("dev/") or rest.startswith("tty"):
                device = rest if rest.startswith("dev/") else f"dev/{rest}"
                return f"; did you mean serial:///{device}?"
    return ""
