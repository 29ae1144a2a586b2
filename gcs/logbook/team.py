"""The team file of large runs: `team.npy`, one record per robot per logged tick.

A `.npy` file (numpy's own format) of shape (ticks, robots) whose dtype has one float64 field
per column, named as in the per-robot ASCII logs, plus `robot` (the robot's number):
`np.load("team.npy")["x"]` is every robot's x, one row per tick. Writing it costs a copy of
the tick's numbers, where formatting them as text costs about 0.2 µs per value: at
10 000 robots that is the difference between keeping real time and not.

The rows are appended first and the header, which holds the shape, is rewritten in place
after them, so a file cut short at any moment (a killed run, a full disk) still loads: its
header counts only ticks whose records are all on disk. Header and records keep numpy's
layout (a header padded to a multiple of 64 bytes, C order), so `numpy.load` with or
without `mmap_mode` reads it.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gcs.logbook.writer import BUFFER_BYTES, LogWriteError, append_whole

TEAM_FILE = "team.npy"
_MAGIC = b"\x93NUMPY\x01\x00"


def _header(dtype: np.dtype, ticks: int, robots: int, length: int) -> bytes:
    """numpy format 1.0 header for (ticks, robots) records, padded to `length` bytes."""
    text = repr(
        {
            "descr": np.lib.format.dtype_to_descr(dtype),
            "fortran_order": False,
            "shape": (ticks, robots),
        }
    )
    body_len = length - len(_MAGIC) - 2
    body = text.ljust(body_len - 1) + "\n"
    if len(body) != body_len:
        raise ValueError("team file header does not fit its reserved length")
    return _MAGIC + body_len.to_bytes(2, "little") + body.encode("latin-1")


class TeamFileWriter:
    """Every robot's rows of a tick in `team.npy` (see the module docstring).

    Same calls as `TeamLogWriter`: `next_block()` to fill a tick's (robots, columns) block in
    place, `commit()`, `flush()`, `close()`."""

    def __init__(
        self,
        path: Path,
        columns: Sequence[str],
        numbers: Sequence[int],
        flush_interval: float = 1.0,
        buffer_ticks: int = 600,
    ):
        self.path = Path(path)
        self.columns = list(columns)
        names = [*self.columns, "robot"]
        self.dtype = np.dtype([(name, "<f8") for name in names])
        self.robots = len(numbers)
        self.flush_interval = flush_interval
        longest = len(_header(self.dtype, 10**15, max(self.robots, 1), 1 << 16).rstrip())
        self._header_len = -(-(longest + 1) // 64) * 64
        per_tick = 8 * len(names) * max(1, self.robots)
        ticks = max(1, min(buffer_ticks, BUFFER_BYTES // per_tick))
        self._buffer = np.empty((ticks, self.robots, len(names)))
        self._buffer[:, :, -1] = np.asarray(numbers, dtype=float)
        self._count = 0
        self.ticks = 0
        """Ticks on disk (and counted by the header)."""
        self._last_flush = time.monotonic()
        try:
            os.close(os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644))
        except OSError as exc:
            raise LogWriteError(f"{self.path}: cannot create the log ({exc.strerror})") from None
        self.size = append_whole(self.path, self._head(), 0)

    def _head(self) -> bytes:
        return _header(self.dtype, self.ticks, self.robots, self._header_len)

    def next_block(self) -> np.ndarray:
        """The next tick's (robots, columns) block, to fill in place, then `commit`."""
        return self._buffer[self._count, :, :-1]

    def write_block(self, block: np.ndarray) -> None:
        self.next_block()[:] = block
        self.commit()

    def commit(self) -> None:
        self._count += 1
        if self._count >= len(self._buffer) or (
            time.monotonic() - self._last_flush >= self.flush_interval
        ):
            self.flush()

    def flush(self) -> None:
        """The queued ticks to disk: records first, then the header that counts them."""
        count, self._count = self._count, 0
        self._last_flush = time.monotonic()
        if not count:
            return
        data = self._buffer[:count].tobytes()
        tick = self._buffer[0].nbytes
        try:
            self.size = append_whole(self.path, data, self.size, record=tick)
            self.ticks += count
        except LogWriteError as exc:  # count the ticks that reached the disk, then stop
            self.ticks += (exc.size - self.size) // tick
            self.size = exc.size
            with contextlib.suppress(LogWriteError):  # the header counts fewer: still loads
                self._write_head()
            raise
        self._write_head()

    def _write_head(self) -> None:
        """Rewrite the header in place (it never grows the file) with the ticks on disk."""
        try:
            fd = os.open(self.path, os.O_WRONLY)
            try:
                os.lseek(fd, 0, os.SEEK_SET)  # os.pwrite is not on Windows
                os.write(fd, self._head())
            finally:
                os.close(fd)
        except OSError as exc:
            raise LogWriteError(f"{self.path}: cannot write the log ({exc.strerror})") from None

    def close(self) -> None:
        self.flush()


def read_team(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a team file by name, each (ticks, robots)."""
    records = np.load(path)
    return {name: np.ascontiguousarray(records[name]) for name in records.dtype.names}
