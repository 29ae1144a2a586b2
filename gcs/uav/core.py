"""The link-independent UAV station core: clock, operation calls and their results, command
records, the telemetry store, link state, alerts and the event log, over one
`AutopilotAdapter`. Feature modules (preflight, modes, waypoints, telemetry logging, the
follower) sit on it; it imports none of them."""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from gcs.uav.adapter import AutopilotAdapter, Pending
from gcs.uav.events import Event, EventLog
from gcs.uav.linkstate import LOST, OK, STALL, LinkMonitor
from gcs.uav.results import OpResult
from gcs.uav.scribe import Scribe
from gcs.uav.telemetry import Telemetry, TelemetryLogger, TelemetryStore
from gcs.uav.watch import ModeWatch


@dataclass
class CommandRecord:
    """What the UI shows of a command: pending / acked / failed with the reason."""

    t: float
    addr: int
    desc: str
    cmd: Pending = field(repr=False)

    @property
    def state(self) -> str:
        s = self.cmd.state  # type: ignore[attr-defined]
        return getattr(s, "value", str(s))

    @property
    def reason(self) -> str:
        return self.cmd.reason


KEEP_COMMANDS = 1000
"""Command records the station keeps (the console's table shows the newest 40)."""


class CommandHistory:
    """The commands sent this session: the newest `keep` records and the count of all, so
    that a long flight (a follower sends one a second) does not grow the station."""

    def __init__(self, keep: int = KEEP_COMMANDS) -> None:
        self._records: deque[CommandRecord] = deque(maxlen=keep)
        self.total = 0
        self._lock = threading.Lock()

    def add(self, record: CommandRecord) -> None:
        with self._lock:
            self._records.append(record)
            self.total += 1

    def newest(self, k: int) -> tuple[int, list[CommandRecord]]:
        """(number of the first, records) of the newest k (at most `keep`), numbered from the
        session's first command."""
        with self._lock:
            records = list(self._records)[-k:] if k > 0 else []
            return self.total - len(records), records

    def __len__(self) -> int:
        return self.total

    def __iter__(self) -> Iterator[CommandRecord]:
        """The kept records, oldest first (a copy: the station may append meanwhile)."""
        with self._lock:
            return iter(list(self._records))


class StationCore:
    step_dt = 0.01
    """Lock-step granularity (s) of waiting; the benchmark uses 1 ms."""

    def __init__(
        self,
        adapter: AutopilotAdapter,
        clock,
        *,
        lockstep: bool,
        link: str,
        logs_dir: str | Path = "logs",
        run_name: str = "uav",
    ) -> None:
        self.adapter = adapter
        self.clock = clock
        self.plans: dict[int, list] = {}
        """The last waypoint list each aircraft acknowledged (uploaded or downloaded here)."""
        self.follower = None
        """The running `gcs.uav.follow.FollowerMode`, if any (`.active`, `.suspended`)."""
        self.lockstep = lockstep
        self.link = link
        self.store = TelemetryStore()
        self.scribe = Scribe(threaded=not lockstep, on_error=self._write_failed)
        self._write_errors: set[str] = set()
        """Every disk write goes through it: polling never waits behind a file."""
        self.write_error: str | None = None
        """The first log or event write that failed (a full disk, a file-size limit): the
        headless commands stop on it."""
        self.stop_reason = ""
        """Why a headless command stopped before its duration (recorded in metadata.json)."""
        self.eventlog = EventLog(self.now, self.scribe)
        self._lock = self.eventlog.lock
        self.events: list[Event] = self.eventlog.events
        self.links = LinkMonitor(adapter.poll_period)
        self.watch = ModeWatch()
        self.commands = CommandHistory()
        self.loggers: dict[int, TelemetryLogger] = {}
        self.logs_dir = Path(logs_dir)
        self.run_name = run_name
        self.run_folder: Path | None = None
        self.tickers: list = []
        self._tick_stop = threading.Event()
        adapter.listeners.append(self._on_adapter)
        self.tickers.append(self._watch_links)
        if not lockstep:
            adapter.start()
            self._tick_thread = threading.Thread(target=self._tick_loop, daemon=True)
            self._tick_thread.start()

    # --- time ------------------------------------------------------------------------------
    def now(self) -> float:
        return self.clock()

    def pump(self, dt: float | None = None) -> None:
        """Lock-step only: advance the link (and its simulator) by dt seconds."""
        self._t += self.step_dt if dt is None else dt
        self.adapter.service(self._t)
        self._tick(self._t)

    _t = 0.0
    """Lock-step station time (s)."""

    _last_tick = math.nan

    def _tick(self, now: float) -> None:
        if now - self._last_tick > STALL:
            self.links.station_paused(now)
        self._last_tick = now
        for fn in list(self.tickers):
            fn(now)

    def _tick_loop(self) -> None:
        while not self._tick_stop.wait(0.02):
            try:
                self._tick(self.now())
            except Exception as exc:  # noqa: BLE001 - keep the station alive, report it
                self.event(0, "error", f"station tick failed: {exc!r}")

    def run_for(self, seconds: float) -> None:
        """Keep the link running (polling, logging) for `seconds` of station time."""
        if self.lockstep:
            end = self._t + seconds
            while self._t < end - 1e-9:
                self.pump(min(self.step_dt, end - self._t))
        else:
            time.sleep(seconds)

    def wait_until(self, pred, timeout: float) -> bool:
        end = self.now() + timeout
        while not pred():
            if self.now() >= end:
                return False
            if self.lockstep:
                self.pump()
            else:
                time.sleep(0.005)
        return True

    def wait(self, cmd: Pending) -> None:
        """Until `cmd` is done or the adapter's bound for it has passed (then cancelled)."""
        bound = self.adapter.wait_bound(cmd)
        if self.lockstep:
            self.wait_until(lambda: cmd.done, 1e9 if bound is None else bound)
        else:
            cmd.wait(bound)
        if not cmd.done:
            self.adapter.cancel(cmd, "station gave up waiting")

    # --- commands --------------------------------------------------------------------------
    def command(self, addr: int, cmd: Pending, wait: bool = True) -> Pending:
        """Record a send (the console's command table) and, unless told not to, wait."""
        self.commands.add(CommandRecord(self.now(), addr, cmd.desc, cmd))
        if wait:
            self.wait(cmd)
        return cmd

    def result(self, cmd: Pending, ok_msg: str, data=None) -> OpResult:
        if cmd.ok:
            return OpResult(True, ok_msg, data)
        return OpResult(False, f"{cmd.desc} failed: {cmd.reason}")

    def refuse(self, addr: int, what: str, exc: Exception) -> OpResult:
        """A value that cannot be flown: refused before anything is sent, and said so."""
        text = f"{what} refused before sending: {exc}"
        self.event(addr, "refused", text)
        return OpResult(False, f"aircraft {addr}: {text}")

    # --- events and link state -------------------------------------------------------------
    def event(self, addr: int, kind: str, text: str, alert: bool = False) -> Event:
        """Log an event; the first alert opens the run folder (on the writer thread), so
        every alert reaches events.log even when no telemetry log was started."""
        ev = self.eventlog.add(addr, kind, text, alert)
        if alert and self.run_folder is None:
            self.scribe.submit(self.ensure_run_folder)
        return ev

    def _write_failed(self, msg: str) -> None:
        """A log or event write failed: one alert per distinct reason (no loop when the event
        file itself cannot be written)."""
        if self.write_error is None:
            self.write_error = msg
        if msg not in self._write_errors:
            self._write_errors.add(msg)
            self.eventlog.add(0, "error", msg, alert=True)

    def alerts(self) -> list[Event]:
        """Unacknowledged alerts (failsafes, uncommanded modes, lost links, suspensions)."""
        return self.eventlog.alerts()

    def acknowledge_alerts(self, upto_seq: int | None = None) -> None:
        """Acknowledge alerts up to `upto_seq` (None: all so far)."""
        self.eventlog.acknowledge(upto_seq)

    def _misses(self, addr: int) -> int:
        return self.adapter.poll_health(addr).misses

    def _watch_links(self, now: float) -> None:
        """Report each change of `link_state` (the one definition, gcs.uav.linkstate)."""
        polled = set(self.adapter.poll_addrs)
        for addr in sorted(polled | self.adapter.known):
            new = self.links.transition(addr, now, self._misses(addr), addr in polled)
            if new == LOST:
                age = self.links.age(addr, now)
                self.event(addr, "link", f"link lost: no telemetry for {age:.1f} s", alert=True)
            elif new == OK:
                self.event(addr, "link", "link recovered: telemetry resumed")

    def link_state(self, addr: int) -> str:
        """ "ok", "lost" or "unknown" (no telemetry yet): see gcs.uav.linkstate."""
        polled = addr in self.adapter.poll_addrs
        return self.links.evaluate(addr, self.now(), self._misses(addr), polled)

    def airborne(self, addr: int) -> bool:
        """The aircraft is flying, by its last telemetry (False when none)."""
        tel = self.store.latest(addr)
        return tel is not None and bool(tel.std) and tel.airborne

    def link_health(self, addr: int) -> str:
        return self.adapter.health_summary(addr, self.now())

    def _on_adapter(self, kind: str, addr: int, obj, t: float) -> None:
        """Runs on the polling thread: memory only; files go through the scribe."""
        if kind in ("std", "nav"):
            self.store.update(addr, kind, obj, t)  # type: ignore[arg-type]
            self.links.telemetry(addr, t, self._misses(addr))
            if kind == "std":
                for f in self.watch.telemetry(addr, obj):  # type: ignore[arg-type]
                    self.event(addr, f.kind, f.text, alert=f.alert)
        elif kind == "cycle":
            lg = self.loggers.get(addr)
            tel = self.store.latest(addr)
            if lg is not None and tel is not None:
                lg.lines += 1
                self.scribe.submit(lg.write_row, tel.row(t))
        elif kind in ("refused", "failed"):
            text = f"{obj.desc}: {obj.reason}" if kind == "refused" else obj.reason
            self.event(addr, kind, text)
        elif kind == "error":
            self.links.link_failed(t)
            self.event(addr, "link", str(obj))

    # --- telemetry -------------------------------------------------------------------------
    def start_polling(self, addrs: Sequence[int], period: float | None = None) -> None:
        self.adapter.set_polling(list(addrs), period)
        self.event(0, "polling", f"polling aircraft {list(addrs)}")

    def stop_polling(self) -> None:
        self.adapter.set_polling([])

    def telemetry(self, addr: int) -> Telemetry | None:
        return self.store.latest(addr)

    def fresh_telemetry(
        self, addr: int, timeout: float = 3.0, max_age: float = 2.0
    ) -> Telemetry | None:
        """Latest telemetry no older than `max_age` s, polling briefly for it if needed."""
        tel = self.store.latest(addr)
        if (
            tel is not None
            and tel.nav
            and tel.std
            and self.now() - min(tel.t_nav, tel.t_std) < max_age
        ):
            return tel
        t_req = self.now()
        self.poll_until(
            addr,
            lambda: (
                (x := self.store.latest(addr)) is not None
                and x.nav
                and x.std
                and min(x.t_nav, x.t_std) >= t_req
            ),
            timeout,
        )
        return self.store.latest(addr)

    def poll_until(self, addr: int, pred, timeout: float) -> bool:
        """Wait for `pred`, polling `addr` meanwhile if it is not polled already."""
        was = list(self.adapter.poll_addrs)
        if addr not in was:
            self.adapter.set_polling(was + [addr])
        try:
            return self.wait_until(pred, timeout)
        finally:
            if addr not in was:
                self.adapter.set_polling(was)

    def home(self, addr: int, timeout: float = 3.0) -> tuple[float, float] | None:
        """The aircraft's GPS home (lat, lon) from its telemetry, or None if it has none.

        The home flag comes in the standard packet (249) and the coordinates in the
        navigation packet (248), which are polled separately: just after set home, the flag
        can be fresher than the coordinates, which still read (0, 0). Wait, polling, for a
        navigation packet that carries the home rather than take (0, 0) for it."""

        def known() -> tuple[float, float] | None:
            tel = self.store.latest(addr)
            if tel is None or not tel.nav or not tel.home_set:
                return None
            lat, lon = float(tel.nav["home_lat"]), float(tel.nav["home_lon"])
            return None if (lat == 0.0 and lon == 0.0) or math.isnan(lat) else (lat, lon)

        if (found := known()) is not None:
            return found
        self.poll_until(addr, lambda: known() is not None, timeout)
        return known()

    # --- run folder ------------------------------------------------------------------------
    def ensure_run_folder(self) -> Path:
        if self.run_folder is None:
            from gcs.logbook import create_run_folder, write_metadata

            self.run_folder = create_run_folder(self.logs_dir, self.run_name)
            self._meta = self._metadata()
            write_metadata(self.run_folder, self._meta)
            self.eventlog.open_file(self.run_folder)
        return self.run_folder

    def _metadata(self) -> dict:
        from gcs import __version__

        return {
            "kind": "uav",
            "experiment": self.run_name,
            "link": self.link,
            "version": __version__,
            "start": time.strftime("%Y-%m-%d %H:%M:%S"),
            "t_start": self.now(),
        }

    def _final_metadata(self) -> None:
        """At close: how long the run lasted and when links were lost and regained."""
        if self.run_folder is None:
            return
        from gcs.logbook import write_metadata

        links = [
            [round(e.t, 3), e.addr, "lost" if e.alert else "regained"]
            for e in self.events
            if e.kind == "link" and ("lost" in e.text or "recovered" in e.text)
        ]
        meta = {
            **self._meta,
            "duration": round(self.now() - self._meta["t_start"], 3),
            "link_events": links,
            "alerts": sum(e.alert for e in self.events),
            "stopped_early": bool(self.stop_reason),
            "stop_reason": self.stop_reason,
        }
        with contextlib.suppress(OSError):
            write_metadata(self.run_folder, meta)

    # --- shutdown --------------------------------------------------------------------------
    def close(self) -> None:
        self._tick_stop.set()
        for fn in list(self.tickers):
            stop = getattr(fn, "__self__", None)
            if stop is not None and stop is not self and hasattr(stop, "close"):
                stop.close()
        for addr in list(self.loggers):
            lg = self.loggers.pop(addr)
            self.scribe.submit(lg.close)
        self.adapter.close()
        self._final_metadata()
        self.eventlog.close()
        self.scribe.close()
