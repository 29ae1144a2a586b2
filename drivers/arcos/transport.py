"""The ARCOS client's byte transport: drivers/transport.py's blocking TCP or serial transport,
handed to asyncio by one reader thread.

The adapter offers ``await read() -> bytes`` (waits for data; raises :class:`LinkClosed` at the
end of the stream or on failure), ``write(data)``, ``drain_input()`` and ``await close()``.
Why one blocking layer under both protocols: the CommBox client is synchronous and pyserial is
blocking anyway, so a thread per ARCOS link (a few per run) keeps one implementation of
connecting, reading, writing and failing for every URL (docs/protocols/arcos.md, "Transports").
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from typing import Protocol

from drivers import transport as blocking
from drivers.arcos.codec import ArcosError
from drivers.urls import parse_robot_link_url

DEFAULT_BAUD = 9600
POLL = 0.05  # s the reader thread waits per read: how soon close() ends it


class LinkClosed(ArcosError):
    """The byte stream ended (peer closed, device gone)."""


class ByteTransport(Protocol):
    is_serial: bool

    async def read(self) -> bytes: ...

    def write(self, data: bytes) -> None: ...

    def drain_input(self) -> None: ...

    async def close(self) -> None: ...


class AsyncTransport:
    """A blocking transport read by a daemon thread that hands bytes to the event loop."""

    def __init__(self, link: blocking.Transport) -> None:
        self._link = link
        self.is_serial = link.is_serial
        self._loop = asyncio.get_running_loop()
        self._queue: asyncio.Queue[bytes | str] = asyncio.Queue()
        self._closed = False
        self._thread = threading.Thread(target=self._pump, name=f"arcos-rx {link.name}")
        self._thread.daemon = True
        self._thread.start()

    def _pump(self) -> None:
        while not self._closed:
            try:
                data: bytes | str = self._link.read(POLL)
            except blocking.TransportError as exc:  # the reason, then the end
                data = str(exc).removeprefix(f"{self._link.name}: ")
            if self._closed:
                return
            if data:
                try:
                    self._loop.call_soon_threadsafe(self._queue.put_nowait, data)
                except RuntimeError:  # the loop is closed
                    return
            if isinstance(data, str):
                return

    async def read(self) -> bytes:
        if self._closed:
            raise LinkClosed("transport closed")
        data = await self._queue.get()
        if isinstance(data, str):
            self._queue.put_nowait(data)  # every later read fails the same way
            raise LinkClosed(data)
        return data

    def write(self, data: bytes) -> None:
        if self._closed:
            raise LinkClosed("transport closed")
        try:
            self._link.write(data)
        except blocking.TransportError as exc:
            raise LinkClosed(str(exc).removeprefix(f"{self._link.name}: ")) from None

    def drain_input(self) -> None:
        """Forget what arrived so far (ARIA drains input after the serial preamble)."""
        while not self._queue.empty():
            data = self._queue.get_nowait()
            if isinstance(data, str):
                self._queue.put_nowait(data)
                break
        with contextlib.suppress(blocking.TransportError):
            self._link.reset_input()

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        await asyncio.get_running_loop().run_in_executor(None, self._thread.join, 2 * POLL + 1)
        self._link.close()


async def open_transport(url: str, timeout: float = 3.0) -> AsyncTransport:
    """Connect to the robot at `url` (tcp://, serial://, a /dev path, pyserial URLs); raises
    ValueError for a malformed URL and LinkClosed when the link cannot be opened."""
    link = parse_robot_link_url(url)
    opening = asyncio.get_running_loop().run_in_executor(
        None,
        lambda: blocking.open_transport(link, default_baud=DEFAULT_BAUD, connect_timeout=timeout),
    )
    try:
        raw = await asyncio.shield(opening)
    except blocking.TransportError as exc:
        raise LinkClosed(str(exc)) from None
    except asyncio.CancelledError:  # gave up waiting: close the link if it opens after all
        opening.add_done_callback(_close_if_opened)
        raise
    return AsyncTransport(raw)


def _close_if_opened(opening: asyncio.Future) -> None:
    if not opening.cancelled() and opening.exception() is None:
        opening.result().close()
