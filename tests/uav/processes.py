"""`gcs` commands in processes of their own, as an operator starts them, for the UAV tests."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator

GCS = [sys.executable, "-m", "gcs"]
ENV = {**os.environ, "PYTHONPATH": os.getcwd(), "PYTHONUNBUFFERED": "1"}


def follow_args(link: str, logs, duration: float, *extra: str) -> list[str]:
    """`gcs uav … follow` arguments: aircraft 2 follows aircraft 1."""
    return ["uav", "--link", link, "--logs", str(logs), "follow", "--leader", "1",
            "--follower", "2", "--duration", f"{duration:g}", *extra]  # fmt: skip


@contextlib.contextmanager
def commbox_sim(aircraft: int, port: int = 0) -> Iterator[tuple[subprocess.Popen, str]]:
    """`gcs sim --aircraft N --commbox-port P` (P = 0: any free port); yields the process and
    its URL once it says it serves, and kills it at the end."""
    proc = subprocess.Popen(
        [*GCS, "sim", "--aircraft", str(aircraft), "--commbox-port", str(port)],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=ENV,
    )  # fmt: skip
    try:
        ready = proc.stdout.readline()  # "commbox 1: tcp://127.0.0.1:P", printed once serving
        assert ready.startswith("commbox 1: "), ready
        yield proc, ready.split(": ", 1)[1].strip()
    finally:
        proc.kill()
        proc.wait(5)
        proc.stdout.close()
