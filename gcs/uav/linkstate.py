"""THE definition of a lost telemetry link, used by the event log, the console's banner and
the telemetry logs.

An aircraft's link is **lost** when both hold:

- no telemetry from it for `lost_after` seconds (station clock), and
- the station did ask: at least `min_misses` telemetry requests to it went unanswered since
  its last telemetry, or the link itself failed (transport error) since then, or the
  aircraft is not polled (broadcast telemetry: it was to speak on its own).

The second condition is what keeps a stalled station (a loaded CPU, a slow disk, the UI)
from calling a healthy radio lost: while the station is not running it sends no requests,
so none can go unanswered. A whole-process pause (a garbage collection of a large heap
stops every thread, the in-process simulator too) is seen by the station's tick as a gap
longer than `STALL` s: silence is then counted only from the end of the pause, so the
requests that time out while everything catches up do not make a lost link. It is
**unknown** before the first telemetry, **ok** otherwise.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

OK, LOST, UNKNOWN = "ok", "lost", "unknown"
STALL = 0.5
"""s: a gap between two station ticks longer than this is a pause of the station itself."""


@dataclass
class _Link:
    last_telemetry: float = math.nan
    misses_at_last: int = 0
    state: str = UNKNOWN


class LinkMonitor:
    def __init__(self, poll_period: float, min_misses: int = 2) -> None:
        self.lost_after = max(1.5, 3.0 * poll_period)
        """s without telemetry (with unanswered requests) before a link counts as lost."""
        self.min_misses = min_misses
        self.lock = threading.Lock()
        self._links: dict[int, _Link] = {}
        self._failed_at = -math.inf
        self._resumed_at = -math.inf

    def telemetry(self, addr: int, t: float, misses: int) -> None:
        """Telemetry from `addr` at `t`; `misses` = its unanswered requests so far (a counter)."""
        with self.lock:
            lk = self._links.setdefault(addr, _Link())
            lk.last_telemetry = t
            lk.misses_at_last = misses

    def station_paused(self, t_resumed: float) -> None:
        """The station itself did not run until `t_resumed` (s): count silence from there."""
        with self.lock:
            self._resumed_at = t_resumed

    def link_failed(self, t: float) -> None:
        with self.lock:
            self._failed_at = t

    def evaluate(self, addr: int, now: float, misses: int, polled: bool = True) -> str:
        """The link state of `addr` now; `misses` = its unanswered-request counter now."""
        with self.lock:
            lk = self._links.get(addr)
            if lk is None or math.isnan(lk.last_telemetry):
                return UNKNOWN
            silent = now - max(lk.last_telemetry, self._resumed_at) > self.lost_after
            asked = (
                not polled
                or misses - lk.misses_at_last >= self.min_misses
                or self._failed_at >= lk.last_telemetry
            )
            return LOST if silent and asked else OK

    def transition(self, addr: int, now: float, misses: int, polled: bool = True) -> str | None:
        """The new state of `addr` when it changed since the last call, else None."""
        state = self.evaluate(addr, now, misses, polled)
        with self.lock:
            lk = self._links.get(addr)
            if lk is None or state == lk.state:
                return None
            before, lk.state = lk.state, state
        return None if (before, state) == (UNKNOWN, OK) else state

    def age(self, addr: int, now: float) -> float:
        with self.lock:
            lk = self._links.get(addr)
            return math.nan if lk is None else now - lk.last_telemetry
