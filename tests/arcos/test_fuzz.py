"""Fuzzing the simulator's ARCOS endpoint over real TCP (issue 16, must-hold): 100 000+ random
and mutated packets with a fixed seed; afterwards the server still listens, a valid client gets a
working session, and memory, threads and descriptors are flat.

A longer run by hand: ``python -m tests.arcos.test_fuzz --packets 2000000 --seed 7``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import gc
import os
import random
import threading
import time
from dataclasses import dataclass

from drivers.arcos import codec
from drivers.arcos.client import ArcosClient
from drivers.arcos.codec import Cmd
from sim.arcos_endpoint import ArcosSimulator, build_world

HANDSHAKE = b"".join(codec.command(n) for n in (0, 1, 2)) + codec.command_int(Cmd.OPEN, 1)
KNOWN = [int(c) for c in Cmd if c not in (Cmd.CLOSE, Cmd.OPEN)]  # CLOSE: rare, from randrange


def _argument(rng: random.Random) -> bytes:
    kind = rng.randrange(6)
    if kind == 0:
        return b""
    if kind == 1:  # an int as ARIA sends it, any magnitude and sign
        return codec.enc_int(rng.randint(-32767, 32767))
    if kind == 2:  # a type byte and two bytes, any type byte
        return bytes([rng.choice((0x3B, 0x1B, 0x2B, rng.randrange(256)))]) + rng.randbytes(2)
    if kind == 3:  # a counted string whose count may lie
        body = rng.randbytes(rng.randrange(0, 40))
        return bytes([0x2B, rng.randrange(256)]) + body
    if kind == 4:  # SIM_SET_POSE-shaped: three int32
        return b"\x00" + rng.randbytes(12)
    return rng.randbytes(rng.randrange(1, 195))  # up to the 200-byte packet limit


def _valid(rng: random.Random) -> bytes:
    pid = rng.choice(KNOWN) if rng.random() < 0.7 else rng.randrange(256)
    return codec.frame(pid, _argument(rng))


def _mutated(rng: random.Random) -> bytes:
    data = bytearray(_valid(rng))
    how = rng.randrange(5)
    if how == 0:  # one flipped bit anywhere (header, count, payload, checksum)
        k = rng.randrange(len(data))
        data[k] ^= 1 << rng.randrange(8)
    elif how == 1:  # cut short
        del data[rng.randrange(1, len(data)) :]
    elif how == 2:  # a count byte that lies
        data[2] = rng.randrange(256)
    elif how == 3:  # wrong checksum
        data[-1] ^= 0xFF
    else:  # stray header bytes inside
        k = rng.randrange(len(data))
        data[k:k] = b"\xfa\xfb"
    return bytes(data)


def packets(rng: random.Random):
    """Endless packets: a quarter raw noise, half valid frames of any command and argument
    (CLOSE and OPEN only by chance), a quarter valid frames with one mutation."""
    while True:
        r = rng.random()
        if r < 0.25:
            yield rng.randbytes(rng.randrange(1, 48))
        elif r < 0.75:
            yield _valid(rng)
        else:
            yield _mutated(rng)


@dataclass
class Footprint:
    rss_kib: int
    threads: int
    fds: int

    @classmethod
    def now(cls) -> Footprint:
        gc.collect()
        with open("/proc/self/statm") as f:
            rss_pages = int(f.read().split()[1])
        return cls(
            rss_pages * os.sysconf("SC_PAGE_SIZE") // 1024,
            threading.active_count(),
            len(os.listdir("/proc/self/fd")),
        )


async def _drain(reader: asyncio.StreamReader) -> None:
    with contextlib.suppress(ConnectionError, OSError):
        while await reader.read(65536):
            pass


async def fuzz(ep, count: int, seed: int, deadline: float) -> dict:
    """Send `count` fuzz packets to endpoint `ep` over as many sessions as the robot allows
    (it hangs up on CLOSE or a timeout: then connect again), never more than 64 KiB ahead of
    what it has read. Replies are read and discarded."""
    host, port = ep.url.removeprefix("tcp://").split(":")
    rng = random.Random(seed)
    gen = packets(rng)
    sent = sessions = refused = wire = 0
    rx0 = ep.rx_bytes
    while sent < count and time.monotonic() < deadline:
        try:
            reader, writer = await asyncio.open_connection(host, int(port))
        except OSError:  # the port reopens after the previous session's clean-up
            refused += 1
            await asyncio.sleep(0.01)
            continue
        sessions += 1
        wire = ep.rx_bytes - rx0  # what the last session did not deliver is lost with it
        drain = asyncio.create_task(_drain(reader))
        try:
            if rng.random() < 0.8:
                writer.write(HANDSHAKE)
            while sent < count and not drain.done() and time.monotonic() < deadline:
                batch = b"".join(next(gen) for _ in range(200))
                writer.write(batch)
                sent += 200
                wire += len(batch)
                await writer.drain()
                while wire - (ep.rx_bytes - rx0) > 65536 and not drain.done():
                    await asyncio.sleep(0.001)
        except (ConnectionError, OSError):
            pass
        finally:
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()
            drain.cancel()
            with contextlib.suppress(BaseException):
                await drain
    return {"packets": sent, "sessions": sessions, "refused": refused}


async def valid_session(url: str) -> float:
    """A well-behaved client: handshake, the robot back at its start (the fuzz may have put it
    in a wall), enable, drive; returns the speed it saw (m/s)."""
    client = ArcosClient(url)
    await client.connect()
    try:
        client.sim_reset()
        await client.enable(True)
        client.set_velocity(0.2, 0.0)
        sample = await client.wait_sip(3.0, lambda s: s.v > 0.1)
        return sample.v
    finally:
        await client.close()


async def reopened(ep) -> None:
    """Wait (up to 3 s) for the last session's clean-up: one client per port, like MobileSim."""
    for _ in range(300):
        if not ep.busy and ep._server is not None:
            return
        await asyncio.sleep(0.01)


async def run(count: int, seed: int, budget: float) -> dict:
    world = build_world(1)
    async with ArcosSimulator(world, first_port=0) as sim:
        ep = sim.endpoints[0]
        url = sim.urls[0]
        await fuzz(ep, 2_000, seed + 1, time.monotonic() + budget)  # warm up, then measure
        await reopened(ep)
        await valid_session(url)
        await reopened(ep)
        before = Footprint.now()
        t0 = time.monotonic()
        stats = await fuzz(ep, count, seed, t0 + budget)
        stats["seconds"] = time.monotonic() - t0
        await reopened(ep)
        stats["speed"] = await valid_session(url)
        after = Footprint.now()
        stats.update(before=before, after=after, bad_packets=ep.bad_packets)
        stats.update(dropped_clients=ep.dropped_clients, rx_bytes=ep.rx_bytes)
        return stats


async def test_fuzzed_endpoint_stays_up_and_flat():
    stats = await run(count=120_000, seed=20261221, budget=90.0)
    print(stats)
    assert stats["packets"] >= 100_000, stats  # the whole count within the time bound
    assert stats["speed"] > 0.1  # a valid client is served and drives the robot
    before, after = stats["before"], stats["after"]
    assert after.threads == before.threads
    assert after.fds == before.fds
    assert after.rss_kib - before.rss_kib < 8 * 1024, (before, after)  # flat: < 8 MiB


async def test_fuzzed_pty_endpoint_stays_up():
    """The same packets into the endpoint's pty (what ``gcs sim --pty`` serves); replies are
    left unread, so the endpoint also meets a full pty buffer. Then a client over pyserial."""
    async with ArcosSimulator(build_world(1), pty=True) as sim:
        ep = sim.endpoints[0]
        fd = os.open(ep.device, os.O_RDWR | os.O_NONBLOCK | os.O_NOCTTY)
        gen = packets(random.Random(5))
        rx0, wire = ep.rx_bytes, 0
        try:
            for _ in range(150):  # 30 000 packets, never more than 4 KiB ahead of the endpoint
                batch = memoryview(b"".join(next(gen) for _ in range(200)))
                while batch:
                    try:
                        n = os.write(fd, batch)
                    except BlockingIOError:
                        n = 0
                    batch = batch[n:]
                    wire += n
                    while ep.rx_bytes - rx0 < wire - 4096:
                        await asyncio.sleep(0.001)
                    if not n:
                        await asyncio.sleep(0.001)
            while ep.rx_bytes - rx0 < wire:
                await asyncio.sleep(0.001)
        finally:
            os.close(fd)
        assert ep.rx_bytes - rx0 == wire > 30_000 * 10
        assert await valid_session(ep.url) > 0.1


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--packets", type=int, default=2_000_000)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--budget", type=float, default=3600.0, help="wall-clock bound (s)")
    args = p.parse_args()
    stats = asyncio.run(run(args.packets, args.seed, args.budget))
    for key, value in stats.items():
        print(f"{key}: {value}")


if __name__ == "__main__":
    main()
