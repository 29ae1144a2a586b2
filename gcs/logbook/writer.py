"""ASCII log files that Matlab's `load` and `numpy.loadtxt(path, comments="%")` read unchanged.

Comment lines start with `%`; the last comment line before the data is `%` followed by the
column names; data lines hold whitespace-separated numbers only (`NaN` where unknown).

Rows are kept in memory as whole lines and reach the file through single `os.write` calls of
complete lines, so a killed process never leaves half a line behind; `flush_interval` bounds
how long a line may wait (one second by default). Given a `FormatWorker`, the writers hand
their rows to it instead of formatting them (`format_worker.py`).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import select
import subprocess
import sys
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gcs.logbook.format_worker import HEADER, format_values, write_all


def format_block(rows: np.ndarray) -> str:
    """Text of a 2-D block of numbers, one line per row, NaN spelt as Matlab spells it."""
    if rows.size == 0:
        return ""
    return format_values(rows.ravel().tolist(), rows.shape[1])


class LogFile:
    """An open log file: its header written, then whole lines appended by single writes."""

    def __init__(self, path: str | Path, columns: Sequence[str], comments: Sequence[str] = ()):
        self.path = Path(path)
        self.columns = list(columns)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.append("".join(f"% {c}\n" for c in comments) + "% " + " ".join(self.columns) + "\n")

    @property
    def fd(self) -> int:
        return self._fd

    def append(self, text: str) -> None:
        write_all(self._fd, text.encode("ascii"))

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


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
        self.worker: FormatWorker | None = None

    def use_worker(self, worker: FormatWorker) -> None:
        """Hand rows to `worker` at each flush; close the worker before this writer."""
        self.worker = worker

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
        if self._pending:
            emit(self.worker, self.file, np.vstack(self._pending))
            self._pending.clear()
            self._pending_rows = 0
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._closed:
            self.flush()
            self.file.close()
            self._closed = True

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class TeamLogWriter:
    """One log file per robot, fed one (robots, columns) block per tick.

    Blocks are copied (or, through `next_block`, written) into a preallocated (ticks, robots,
    columns) buffer and formatted per file at flush time, so a tick costs at most one array
    copy whatever the team size; files still only ever receive whole lines.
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
        self.flush_interval = flush_interval
        self._buffer = np.empty((buffer_ticks, len(self.files), len(columns)))
        self._limit = buffer_ticks
        self._count = 0
        self._last_flush = time.monotonic()
        self.worker: FormatWorker | None = None

    def use_worker(self, worker: FormatWorker, batch_ticks: int = 50) -> None:
        """Hand rows to `worker` every `batch_ticks` ticks (small batches keep it busy in
        parallel with the run instead of formatting everything at the end); close the
        worker before this writer."""
        self.worker = worker
        self._limit = min(batch_ticks, len(self._buffer))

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
        if _due(self._count, self._limit, self._last_flush, self.flush_interval):
            self.flush()
        elif self.worker is not None and self.worker.backlog:
            self.worker.pump()  # feed the child as it drains its pipe, not only at a flush

    def flush(self) -> None:
        if self._count:
            filled = self._buffer[: self._count]
            for robot, file in enumerate(self.files):
                emit(self.worker, file, filled[:, robot])
            self._count = 0
        self._last_flush = time.monotonic()

    def close(self) -> None:
        self.flush()
        for file in self.files:
            file.close()


def emit(worker: FormatWorker | None, file: LogFile, rows: np.ndarray) -> None:
    """Rows to their file: through the worker when there is one, else formatted here."""
    if worker is None or not worker.send(file, rows):
        file.append(format_block(rows))


class FormatWorker:
    """Formats and writes log rows in a child process (`format_worker.py`).

    Rows go to the child through a pipe enlarged to `PIPE_BYTES` and written without waiting:
    a run hands over a batch in a few microseconds and never blocks on the child. What the
    pipe cannot take yet is kept, in order, and sent first next time. (A sender thread would
    wait for nothing, but on every hand-over it takes the GIL from the run: that cost a
    four-robot run a fifth of its speed.)

    The files are opened here and inherited by the child, so both write through the same
    open file: if the child cannot start or dies, the rows not yet handed over are formatted
    here and nothing is lost out of order. `close()` returns once every row is on disk.
    """

    def __init__(self, files: Sequence[LogFile]):
        self.files = list(files)
        self._index = {id(f): i for i, f in enumerate(self.files)}
        self.backlog: deque[tuple[LogFile, bytes]] = deque()
        """Blocks the pipe could not take yet, oldest first (see `pump`)."""
        self._sent = 0  # bytes of the backlog's first block already in the pipe
        self.failed = False
        fds = [f.fd for f in self.files]
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-I", "-S", _WORKER_SCRIPT, *map(str, fds)],
                stdin=subprocess.PIPE,
                pass_fds=fds,
            )
        except OSError:
            self._proc = None
            self.failed = True
            return
        assert self._proc.stdin is not None
        self._pipe = self._proc.stdin.fileno()
        _grow_pipe(self._pipe)
        os.set_blocking(self._pipe, False)

    def send(self, file: LogFile, rows: np.ndarray) -> bool:
        """Hand rows to the child; False when it never started (format them yourself).
        If it has died, they are formatted here, after everything sent before them."""
        if self._proc is None:
            return False
        rows = np.ascontiguousarray(rows, dtype="<f8")
        head = HEADER.pack(self._index[id(file)], rows.shape[1], rows.shape[0])
        self.backlog.append((file, head + rows.tobytes()))
        self.pump()
        return True

    def pump(self, deadline: float | None = None) -> None:
        """Write the backlog to the pipe: what it takes now, or (given a monotonic
        `deadline`) all of it, waiting for room until then. A child that died, or that
        takes nothing until the deadline, is given up: the rest is formatted here."""
        while self.backlog and not self.failed:
            data = self.backlog[0][1]
            try:
                self._sent += os.write(self._pipe, memoryview(data)[self._sent :])
            except BlockingIOError:
                if deadline is None:
                    return
                left = deadline - time.monotonic()
                if left <= 0 or not select.select([], [self._pipe], [], left)[1]:
                    self.failed = True
                continue
            except OSError:  # the child died
                self.failed = True
                continue
            if self._sent == len(data):
                self.backlog.popleft()
                self._sent = 0
        if self.failed:  # the child drops a block it got only part of: all of it here
            for file, data in self.backlog:
                values = np.frombuffer(data, dtype="<f8", offset=HEADER.size)
                file.append(format_values(values.tolist(), HEADER.unpack_from(data)[1]))
            self.backlog.clear()
            self._sent = 0

    def close(self, timeout: float = 60.0) -> None:
        """Wait until the child has written everything (for up to `timeout` seconds), then
        let it exit."""
        if self._proc is None:
            return
        proc, self._proc = self._proc, None
        deadline = time.monotonic() + timeout
        self.pump(deadline)
        assert proc.stdin is not None
        with contextlib.suppress(OSError):
            proc.stdin.close()
        _wait_or_kill(proc, max(deadline - time.monotonic(), 0.0))


def _wait_or_kill(proc: subprocess.Popen, timeout: float) -> None:
    """Wait for `proc` to exit, killing it after `timeout` seconds. A pidfd wakes the wait
    the moment it exits (`Popen.wait(timeout)` polls with sleeps of up to 50 ms)."""
    try:
        fd = os.pidfd_open(proc.pid)
    except (AttributeError, OSError):  # not Linux >= 5.3: the polling wait
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        return
    try:
        if not select.select([fd], [], [], timeout)[0]:
            proc.kill()
    finally:
        os.close(fd)
    proc.wait()


PIPE_BYTES = 1 << 20
"""Pipe size asked for (Linux's default limit for a user): about 20 batches of a 256-robot
run, 400 of a four-robot one; elsewhere the system's default (64 KiB on most)."""


def _grow_pipe(fd: int) -> None:
    with contextlib.suppress(AttributeError, OSError):  # F_SETPIPE_SZ is Linux's
        fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, PIPE_BYTES)


_WORKER_SCRIPT = str(Path(__file__).with_name("format_worker.py"))
