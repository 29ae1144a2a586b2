from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from drivers.mavlink.client import MavlinkClient
from sim.mavlink.link import open_mavlink_sim

GCS = Path(sys.executable).with_name("gcs")


@pytest.fixture
def gcs_sim():
    """`gcs sim --aircraft N --mavlink-port 0 ARGS` as a subprocess; yields a factory -> URL."""
    procs: list[subprocess.Popen] = []

    def start(*args: str, aircraft: int = 2) -> str:
        proc = subprocess.Popen(
            [str(GCS), "sim", "--aircraft", str(aircraft), "--mavlink-port", "0", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
        )
        procs.append(proc)
        line = proc.stdout.readline()  # printed once listening
        match = re.match(r"mavlink 1: (mavlink\+tcp://127\.0\.0\.1:(\d+))$", line.strip())
        assert match, f"gcs sim printed {line!r}; stderr: {proc.stderr.read() if not line else ''}"
        return match.group(1)

    yield start
    for proc in procs:
        proc.terminate()
        proc.wait(10)
        assert proc.returncode in (0, 143), proc.stderr.read()  # 143: SIGTERM, per gcs.cli


class LockStep:
    """A `mavlink+sim://` world and a client on its simulated clock, pumped in 10 ms steps."""

    def __init__(self, url: str, **client_kw) -> None:
        self.world, self.transport, _ = open_mavlink_sim(url)
        self.client = MavlinkClient(self.transport, clock=lambda: self.world.t, **client_kw)

    def step(self, seconds: float) -> None:
        end = self.world.t + seconds
        while self.world.t < end - 1e-9:
            self.world.advance(self.world.t + 0.01)
            self.client.service()

    def run(self, op, limit: float = 120.0):
        end = self.world.t + limit
        while not op.done and self.world.t < end:
            self.step(0.01)
        assert op.done, f"{op} still running after {limit} s"
        return op
