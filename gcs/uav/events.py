"""The station's event log: everything the station or the aircraft did that the operator must
know, numbered, with alerts (failsafes, uncommanded mode changes, lost links, a suspended
follower) kept until acknowledged, and copied to the run's `events.log`."""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from gcs.uav.scribe import Scribe

EVENTS_FILE = "events.log"
"""Name of the event file in a run folder (text, not a numeric log: hence not .txt)."""


@dataclass
class Event:
    t: float
    """s, station clock."""
    addr: int
    """aircraft address, 0 for the station itself"""
    kind: str
    text: str
    seq: int = 0
    """station-wide, increasing from 1"""
    alert: bool = False
    """shown as a banner until acknowledged"""

    def line(self) -> str:
        flag = "ALERT " if self.alert else ""
        return f"{self.t:10.3f} {self.seq:6d} aircraft {self.addr} {self.kind}: {flag}{self.text}\n"


class EventLog:
    def __init__(self, clock: Callable[[], float], scribe: Scribe) -> None:
        self.clock = clock
        self.scribe = scribe
        self.lock = threading.RLock()
        self.events: list[Event] = []
        self._seq = itertools.count(1)
        self._acked_upto = 0
        self._file = None

    def add(self, addr: int, kind: str, text: str, alert: bool = False) -> Event:
        with self.lock:
            ev = Event(self.clock(), addr, kind, text, next(self._seq), alert)
            self.events.append(ev)
            if self._file is not None:
                self.scribe.submit(self._write, ev.line())
            return ev

    def alerts(self) -> list[Event]:
        with self.lock:
            return [e for e in self.events if e.alert and e.seq > self._acked_upto]

    def acknowledge(self, upto_seq: int | None = None) -> None:
        with self.lock:
            last = self.events[-1].seq if self.events else 0
            self._acked_upto = max(self._acked_upto, last if upto_seq is None else upto_seq)

    def open_file(self, folder: Path) -> Path:
        """Start copying events to folder/events.log (the ones so far first)."""
        path = Path(folder) / EVENTS_FILE
        with self.lock:
            if self._file is None:
                self._file = open(path, "a", encoding="ascii", errors="replace")  # noqa: SIM115
                head = "# gcs UAV station events: t (s, station clock) seq aircraft kind: text\n"
                self.scribe.submit(self._write, head + "".join(e.line() for e in self.events))
        return path

    def _write(self, text: str) -> None:
        f = self._file
        if f is not None:
            f.write(text)
            f.flush()

    def close(self) -> None:
        with self.lock:
            self.scribe.sync()
            f, self._file = self._file, None
        if f is not None:
            f.close()
