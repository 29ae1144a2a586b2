"""Serve simulated aircraft behind a CommBox on a TCP port and/or a pty, on the wall clock.

The TCP side waits with a `selectors` selector (epoll where there is one), so descriptor numbers
above 1024 are fine, and serves at most `max_clients` stations at once: a connection beyond that
gets one line saying why and is closed. Bytes from the aircraft go to every connected station.
"""

from __future__ import annotations

import contextlib
import errno
import os
import selectors
import socket
import threading
import time
import tty
from collections.abc import Callable

from sim.uav.faults import FaultConfig
from sim.uav.world import UavWorld

MAX_CLIENTS = 32
"""Stations served at once on the CommBox TCP port (a console and a few `gcs uav` runs)."""


class CommBoxServer:
    """A UavWorld whose station side is a TCP listener and/or a pty (bytes go to every client)."""

    def __init__(
        self,
        world: UavWorld,
        commbox_port: int | None = None,
        commbox_pty: bool = False,
        host: str = "127.0.0.1",
        time_scale: float = 1.0,
        max_clients: int = MAX_CLIENTS,
    ) -> None:
        self.world = world
        self.time_scale = time_scale
        self.max_clients = max_clients
        self.refused_connections = 0
        self.endpoints: list[str] = []
        self.listener: socket.socket | None = None
        self.clients: list[socket.socket] = []
        self.master: int | None = None
        self.pty_path: str | None = None
        self.stop_event = threading.Event()
        self.error: Exception | None = None
        self.selector = selectors.DefaultSelector()
        if commbox_port is not None:
            ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            ls.bind((host, commbox_port))
            ls.listen(16)
            ls.setblocking(False)
            self.listener = ls
            self.port = ls.getsockname()[1]
            self.endpoints.append(f"tcp://{host}:{self.port}")
            self.selector.register(ls, selectors.EVENT_READ)
        if commbox_pty:
            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            self.master, self._slave = master, slave
            self.pty_path = os.ttyname(slave)
            self.endpoints.append(self.pty_path)
            self.selector.register(master, selectors.EVENT_READ)
        if not self.endpoints:
            self.selector.close()
            raise ValueError("serve at least one endpoint: a TCP port or a pty")
        self.t0 = time.monotonic()

    def now(self) -> float:
        return (time.monotonic() - self.t0) * self.time_scale

    def serve(self, stop: threading.Event | None = None) -> None:
        stop = stop or self.stop_event
        try:
            while not stop.is_set() and not self.stop_event.is_set():
                self.poll_once(0.002)
        except Exception as exc:  # kept for whoever joins the thread: a dead server freezes time
            self.error = exc
            raise
        finally:
            self.close()

    def poll_once(self, timeout: float) -> None:
        for key, _ in self.selector.select(timeout):
            r = key.fileobj
            if r is self.listener:
                self._accept()
            elif r == self.master:
                try:
                    data = os.read(self.master, 65536)  # type: ignore[arg-type]
                except OSError:
                    data = b""
                if data:
                    self.world.station_write(data)
            else:
                try:
                    data = r.recv(65536)  # type: ignore[union-attr]
                except OSError:
                    data = b""
                if data:
                    self.world.station_write(data)
                else:
                    self._drop(r)  # type: ignore[arg-type]
        self.world.advance(self.now())
        out = self.world.station_read()
        if out:
            for c in list(self.clients):
                try:
                    c.sendall(out)
                except OSError:  # gone, or not reading (its buffer is full): dropped
                    self._drop(c)
            if self.master is not None:
                try:
                    os.write(self.master, out)
                except OSError as exc:  # nobody reading the pty: drop, as a radio would
                    if exc.errno not in (errno.EAGAIN, errno.EIO):
                        raise

    def _accept(self) -> None:
        assert self.listener is not None
        try:
            c, _ = self.listener.accept()
        except OSError:  # the connection went away, or out of descriptors: try again later
            return
        if len(self.clients) >= self.max_clients:
            self.refused_connections += 1
            with contextlib.suppress(OSError):
                c.send(f"CommBox: busy, {self.max_clients} stations connected already\n".encode())
            c.close()
            return
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        c.setblocking(False)
        self.clients.append(c)
        self.selector.register(c, selectors.EVENT_READ)

    def _drop(self, c: socket.socket) -> None:
        if c in self.clients:
            self.clients.remove(c)
            with contextlib.suppress(KeyError, ValueError):
                self.selector.unregister(c)
        c.close()

    def close(self) -> None:
        for c in list(self.clients):
            self._drop(c)
        if self.listener is not None:
            self.listener.close()
            self.listener = None
        if self.master is not None:
            os.close(self.master)
            os.close(self._slave)
            self.master = None
        self.selector.close()


def serve_aircraft(
    n: int,
    commbox_port: int | None = None,
    commbox_pty: bool = False,
    host: str = "127.0.0.1",
    loss: float = 0.0,
    duplicate: float = 0.0,
    corrupt: float = 0.0,
    delay_ms: float = 0.0,
    seed: int = 0,
    ready: Callable[[list[str]], None] | None = None,
    stop: threading.Event | None = None,
) -> None:
    """Blocking: n aircraft (addresses 1..n) behind a CommBox on a TCP port and/or a pty.

    Calls ready([endpoint, ...]) once listening ("tcp://127.0.0.1:PORT", "/dev/pts/N") and runs
    on the wall clock until `stop` is set. Faults apply to both directions of the radio.
    """
    faults = FaultConfig(loss=loss, duplicate=duplicate, corrupt=corrupt, delay_ms=delay_ms)
    world = UavWorld(n, faults=faults, seed=seed)
    server = CommBoxServer(world, commbox_port, commbox_pty, host)
    if ready is not None:
        ready(list(server.endpoints))
    server.serve(stop)
