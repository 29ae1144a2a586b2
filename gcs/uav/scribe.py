"""Disk writes off the telemetry path: log lines and event lines are handed to one writer
thread, so polling never waits behind a file write (a slow disk, a flush, a full buffer).

In lock-step (no threads) the work runs at once, in order."""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable


class Scribe:
    def __init__(self, threaded: bool, on_error: Callable[[str], None] | None = None) -> None:
        self.errors: list[str] = []
        self.on_error = on_error
        """Told (from the writer thread) each write that failed: a full disk, a closed file."""
        self._q: queue.SimpleQueue | None = None
        self._thread: threading.Thread | None = None
        if threaded:
            self._q = queue.SimpleQueue()
            self._thread = threading.Thread(target=self._run, name="uav-scribe", daemon=True)
            self._thread.start()

    def submit(self, fn: Callable[..., object], *args: object) -> None:
        """Run fn(*args) on the writer thread (at once without one)."""
        if self._q is None:
            self._call(fn, args)
        else:
            self._q.put((fn, args))

    def sync(self, timeout: float = 5.0) -> None:
        """Wait until everything submitted so far is written."""
        if self._q is None:
            return
        done = threading.Event()
        self._q.put((done.set, ()))
        done.wait(timeout)

    def close(self) -> None:
        if self._q is not None and self._thread is not None:
            self._q.put(None)
            self._thread.join(10.0)
            self._q = None

    def _call(self, fn, args) -> None:
        try:
            fn(*args)
        except (OSError, ValueError) as exc:  # a full disk must not stop the station
            msg = f"log write failed: {exc}"
            self.errors.append(msg)
            if self.on_error is not None:
                self.on_error(msg)

    def _run(self) -> None:
        q = self._q
        while True:
            item = q.get()  # type: ignore[union-attr]
            if item is None:
                return
            self._call(*item)
