"""ASCII log files that Matlab's `load` and `numpy.loadtxt(path, comments="%")` read unchanged.

Comment lines start with `%`; the last comment line before the data is `%` followed by the
column names; data lines hold whitespace-separated numbers only (`NaN` where unknown).

Rows wait in memory (at most `flush_interval`, one second of wall time by default) and reach
the file as whole lines, written by the run's own thread: there is no second process or
thread that could hang or die holding rows. Each flush opens the file, appends and closes it,
so a run keeps no descriptor per file and any number of files fits any descriptor limit. A
write that fails part-way (full disk, file-size limit) keeps every whole line that reached
the disk, cuts the rest and is raised as `LogWriteError`: every file on disk always ends in a
whole line, and no row that fitted is lost.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

BUFFER_BYTES = 16 << 20
"""Most bytes of rows a team writer holds between flushes (bounds memory at any N)."""


class LogWriteError(OSError):
    """A log file that could not be written; the message names it (one line). `size`: the
    file's good length after the failure (whole records only), when it is known."""

    def __init__(self, message: str, size: int | None = None):
        super().__init__(message)
        self.size = size


def format_values(values: Sequence[float], columns: int) -> str:
    """Text of the values, `columns` per line: '%.9g', NaN and Inf spelt as Matlab does."""
    rows = len(values) // columns
    if rows == 0:
        return ""
    line = " ".join(["%.9g"] * columns) + "\n"
    text = (line * rows) % tuple(values)
    if "n" in text:
        text = text.replace("nan", "NaN").replace("inf", "Inf")
    return text


def format_block(rows: np.ndarray) -> str:
    """Text of a 2-D block of numbers, one line per row, NaN spelt as Matlab spells it."""
    if rows.size == 0:
        return ""
    return format_values(rows.ravel().tolist(), rows.shape[1])


def append_whole(path: Path, data: bytes, size: int, record: int | None = None) -> int:
    """Append `data` to the file at `path` whose good length is `size` bytes; the new length.
    `data` is whole lines, or whole records of `record` bytes. When the disk takes only part
    of it, the file keeps the whole lines (records) that reached it, is cut after the last
    one, and `LogWriteError` is raised with that length."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND)
    except OSError as exc:
        raise LogWriteError(f"{path}: cannot open the log ({exc.strerror})", size) from None
    written = 0
    try:
        view = memoryview(data)
        while written < len(data):
            written += os.write(fd, view[written:])
    except OSError as exc:
        whole = written - written % record if record else data.rfind(b"\n", 0, written) + 1
        with contextlib.suppress(OSError):
            os.ftruncate(fd, size + whole)
        message = f"{path}: cannot write the log ({exc.strerror})"
        raise LogWriteError(message, size + whole) from None
    finally:
        os.close(fd)
    return size + len(data)


class LogFile:
    """A log file: its header written, then whole lines appended."""

    def __init__(self, path: str | Path, columns: Sequence[str], comments: Sequence[str] = ()):
        self.path = Path(path)
        self.columns = list(columns)
        try:
            os.close(os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644))
        except OSError as exc:
            raise LogWriteError(f"{self.path}: cannot create the log ({exc.strerror})") from None
        self.size = 0
        """Bytes on disk, every one part of a whole line."""
        self.append("".join(f"% {c}\n" for c in comments) + "% " + " ".join(self.columns) + "\n")

    def append(self, text: str) -> None:
        try:
            self.size = append_whole(self.path, text.encode("ascii"), self.size)
        except LogWriteError as exc:
            self.size = exc.size
            raise

    def close(self) -> None:
        """Nothing is held open: kept for the writers' symmetry."""


def _due(queued: int, limit: int, last_flush: float, interval: float) -> bool:
    """Whether queued lines must reach the file now (buffer full or interval passed)."""
    return queued >= limit or time.monotonic() - last_flush >= interval


class LogWriter:
    """One log file: a header, then rows of numbers written in whole lines."""

    def __init__(
        self,
        path: str | Path,
        columns: Sequence[str],
        comments: Sequence[str] = (),
        flush_interval: float = 1.0,
        buffer_rows: int = 4096,
    ):
        self.file = LogFile(path, columns, comments)
        self.path, self.columns = self.file.path, self.file.columns
        self.flush_interval = flush_interval
        self.buffer_rows = buffer_rows
        self._pending: list[np.ndarray] = []
        self._pending_rows = 0
        self._last_flush = time.monotonic()
        self._closed = False

    def write_row(self, values: Sequence[float] | np.ndarray) -> None:
        self.write_rows(np.asarray(values, dtype=float).reshape(1, -1))

    def write_rows(self, rows: np.ndarray) -> None:
        """Queue rows (k, columns), copied; flushes when the interval or buffer size is
        reached."""
        rows = np.array(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != len(self.columns):
            raise ValueError(f"{self.path.name}: expected rows of {len(self.columns)} values")
        self._pending.append(rows)
        self._pending_rows += len(rows)
        if _due(self._pending_rows, self.buffer_rows, self._last_flush, self.flush_interval):
            self.flush()

    def flush(self) -> None:
        pending, self._pending, self._pending_rows = self._pending, [], 0
        self._last_flush = time.monotonic()
        if pending:
            self.file.append(format_block(np.vstack(pending)))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.flush()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class TeamLogWriter:
    """One log file per robot, fed one (robots, columns) block per tick.

    Blocks are written (through `next_block`, in place) into a preallocated (ticks, robots,
    columns) buffer of at most `BUFFER_BYTES` and formatted per file at flush time, so a
    tick costs at most one array copy whatever the team size.
    """

    def __init__(
        self,
        paths: Sequence[Path],
        columns: Sequence[str],
        comments: Sequence[str] = (),
        flush_interval: float = 1.0,
        buffer_ticks: int = 600,
    ):
        self.files = [LogFile(p, columns, comments) for p in paths]
        self.columns = list(columns)
        self.flush_interval = flush_interval
        per_tick = 8 * max(1, len(self.files)) * len(columns)
        ticks = max(1, min(buffer_ticks, BUFFER_BYTES // per_tick))
        self._buffer = np.empty((ticks, len(self.files), len(columns)))
        self._count = 0
        self._last_flush = time.monotonic()

    def write_block(self, block: np.ndarray) -> None:
        self._buffer[self._count] = block
        self.commit()

    def next_block(self) -> np.ndarray:
        """The next tick's (robots, columns) block of the buffer, to be filled in place and
        then `commit`ted: a caller that assembles its rows anyway saves the copy."""
        return self._buffer[self._count]

    def commit(self) -> None:
        """Take the block of `next_block` as written."""
        self._count += 1
        if _due(self._count, len(self._buffer), self._last_flush, self.flush_interval):
            self.flush()

    def flush(self) -> None:
        """Every queued row to its file. Rows a failing file could not take are dropped
        with the error (the run stops on it), those it took are kept; the other files still
        get theirs."""
        count, self._count = self._count, 0
        self._last_flush = time.monotonic()
        failure: LogWriteError | None = None
        for robot, file in enumerate(self.files):
            if count:
                try:
                    file.append(format_block(self._buffer[:count, robot]))
                except LogWriteError as exc:
                    failure = failure or exc
        if failure is not None:
            raise failure

    def close(self) -> None:
        self.flush()
