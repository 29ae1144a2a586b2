"""Shared helpers of the ARCOS tests."""

from __future__ import annotations

import asyncio
import contextlib
import time

import pytest

from drivers.arcos import codec
from drivers.arcos.codec import Packet, PacketDecoder
from sim.arcos_endpoint import ArcosSimulator, build_world


class RawClient:
    """A byte-level TCP client that records every packet the robot sends, with arrival times."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter):
        self.reader, self.writer = reader, writer
        self.decoder = PacketDecoder()
        self.log: list[tuple[float, Packet]] = []
        self.eof = False
        self._new = asyncio.Event()
        self._task = asyncio.create_task(self._pump())

    @classmethod
    async def connect(cls, url: str) -> RawClient:
        host, port = url.removeprefix("tcp://").split(":")
        r, w = await asyncio.open_connection(host, int(port))
        return cls(r, w)

    async def _pump(self):
        while True:
            try:
                data = await self.reader.read(4096)
            except ConnectionError:  # the robot hung up while we were still writing: a reset
                data = b""
            if not data:
                self.eof = True
                self._new.set()
                return
            now = time.monotonic()
            for p in self.decoder.feed(data):
                self.log.append((now, p))
            self._new.set()

    def send(self, data: bytes) -> None:
        self.writer.write(data)

    async def expect(self, pred, timeout: float = 1.0, start: int = 0) -> Packet:
        """First logged packet (from index `start`) satisfying pred, waiting up to timeout."""
        deadline = time.monotonic() + timeout
        while True:
            for _, p in self.log[start:]:
                if pred(p):
                    return p
            remaining = deadline - time.monotonic()
            if remaining <= 0 or self.eof:
                raise AssertionError(f"no matching packet in {timeout} s (eof={self.eof})")
            self._new.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._new.wait(), remaining)

    async def wait_eof(self, timeout: float = 2.0) -> bool:
        deadline = time.monotonic() + timeout
        while not self.eof and time.monotonic() < deadline:
            self._new.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._new.wait(), deadline - time.monotonic())
        return self.eof

    def sips(self) -> list[tuple[float, Packet]]:
        return [(t, p) for t, p in self.log if p.id in codec.SIP_TYPES]

    async def close(self):
        self._task.cancel()
        self.writer.close()


async def wait_for(pred, timeout: float, interval: float = 0.01) -> float:
    """Seconds until pred() is true; AssertionError after timeout."""
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"condition not met within {timeout} s")
        await asyncio.sleep(interval)
    return time.monotonic() - t0


@pytest.fixture
async def sim():
    world = build_world(1)
    async with ArcosSimulator(world, first_port=0) as s:
        yield s


@pytest.fixture
async def sim_amigo():
    world = build_world(1, subclass="amigo")
    async with ArcosSimulator(world, first_port=0, subclass="amigo") as s:
        yield s
