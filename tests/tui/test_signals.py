"""SIGTERM and SIGHUP close the real console cleanly (issue 16 item 9): the run is stopped,
its logs are whole, and the exit status is 128 + the signal."""

from __future__ import annotations

import fcntl
import json
import os
import signal
import struct
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import numpy as np
import pytest

F5 = b"\x1b[15~"


def wait(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.1)
    return predicate()


def rows(path: Path) -> int:
    return sum(1 for line in path.read_text().splitlines() if line and not line.startswith("%"))


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_signal_stops_the_run_and_exits_128_plus_signal(tmp_path, signum):
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    screen = bytearray()

    def drain() -> None:  # the console blocks if nobody reads its terminal
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:
                return
            if not data:
                return
            screen.extend(data)

    env = dict(os.environ, TERM="xterm-256color")
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", "tui", "--logs", str(tmp_path / "logs")],
        stdin=slave,
        stdout=slave,
        stderr=slave,
        cwd=tmp_path,
        env=env,
        start_new_session=True,
    )
    os.close(slave)
    threading.Thread(target=drain, daemon=True).start()
    try:
        assert wait(lambda: b"Experiments" in screen, 60), bytes(screen[-500:])
        time.sleep(1.0)
        assert not list((tmp_path / "logs").glob("*/robot1.txt"))  # nothing ran unasked
        os.write(master, F5)
        assert wait(lambda: list((tmp_path / "logs").glob("*/robot1.txt")), 30)
        log = next((tmp_path / "logs").glob("*/robot1.txt"))
        assert wait(lambda: rows(log) >= 10, 30)
        proc.send_signal(signum)
        assert proc.wait(30) == 128 + signum
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
    for path in log.parent.glob("*.txt"):
        text = path.read_text()
        assert text.endswith("\n"), f"{path.name} ends in a half line"
        data = np.loadtxt(path, comments="%", ndmin=2)
        assert len(data) >= 10
    meta = json.loads((log.parent / "metadata.json").read_text())
    assert meta["stopped_early"] is True
    assert meta["stop_reason"] == f"interrupted by {signal.Signals(signum).name}"
