"""`.tlog` writer: every message received, as QGroundControl and MAVProxy write it.

Each message is its raw MAVLink frame preceded by its receive time, a 64-bit big-endian count
of microseconds since the Unix epoch (the two low bits cleared, as pymavlink's own logger
does). pymavlink's `mavlogdump.py` and MAVExplorer read it.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from pathlib import Path


class TlogWriter:
    def __init__(self, path: str | Path, wall: Callable[[], float] = time.time) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.file = open(self.path, "wb")  # noqa: SIM115 - closed by close()
        self.wall = wall
        self.count = 0

    def write(self, msg) -> None:
        usec = int(self.wall() * 1e6) & ~3
        self.file.write(struct.pack(">Q", usec) + bytes(msg.get_msgbuf()))
        self.count += 1

    def close(self) -> None:
        if not self.file.closed:
            self.file.close()
