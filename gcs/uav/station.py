"""Headless UAV station: every operation of thesis chapter 5 as one call.

`UavStation(link_url)` opens the link (``sim://...`` in-process, ``tcp://``, serial or pty) and
owns the CommBox client, the telemetry store, the loggers, the command records and the event
list. Every operation returns an `OpResult` (ok, message, data); nothing is kept in a UI.
With a ``sim://`` link in lock-step (the default) waiting advances simulated time, so scripted
operations run faster than real time.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from drivers.commbox import packets as P
from drivers.commbox.client import CmdState, Command, CommBoxClient
from drivers.commbox.packets import COMMBOX_ADDR, Mode, WpKind, WpSlot
from drivers.commbox.transport import TransportError, open_transport
from gcs.uav import limits
from gcs.uav.events import Event, EventLog
from gcs.uav.geodesy import EARTH_R, latlon_offset, offset_latlon
from gcs.uav.linkstate import LOST, OK, LinkMonitor
from gcs.uav.results import OpResult
from gcs.uav.scribe import Scribe
from gcs.uav.telemetry import Telemetry, TelemetryLogger, TelemetryStore
from gcs.uav.watch import ModeWatch, failsafe_names, mode_name

__all__ = ["EARTH_R", "Event", "OpResult", "UavStation", "latlon_offset", "offset_latlon"]

SENSOR_NAMES = {s: s.name.lower() for s in P.Sensor}
FLYING_MODES = (Mode.NAV, Mode.LOITER)
"""Modes a leader may be in for a follower to fly on it."""


@dataclass
class CommandRecord:
    """What the UI shows of a command: pending / acked / failed with the reason."""

    t: float
    addr: int
    desc: str
    cmd: Command = field(repr=False)

    @property
    def state(self) -> str:
        return self.cmd.state.value

    @property
    def reason(self) -> str:
        return self.cmd.reason


class UavStation:
    def __init__(
        self,
        link: str = "sim://",
        *,
        poll: Sequence[int] | None = None,
        poll_period: float = 0.5,
        ack_timeout: float | None = None,
        retries: int = 8,
        logs_dir: str | Path = "logs",
        run_name: str = "uav",
        seed: int | None = None,
    ) -> None:
        self.link = link
        self.plans = {}
        self.world = None
        self.lockstep = False
        self._t = 0.0
        if link.startswith("sim://"):
            from sim.uav.link import open_sim

            self.world, transport, spec = open_sim(link)
            self.lockstep = spec.clock == "sim"
            clock = (lambda: self._t) if self.lockstep else transport.now
            timeout = 0.5 if ack_timeout is None else ack_timeout
        else:
            transport = open_transport(link)
            t0 = time.monotonic()
            clock = lambda: time.monotonic() - t0  # noqa: E731
            timeout = 0.5 if ack_timeout is None else ack_timeout
        self.transport = transport
        self.clock = clock
        self.client = CommBoxClient(
            transport,
            clock=clock,
            ack_timeout=timeout,
            retries=retries,
            poll_period=poll_period,
            seed=seed,
        )
        self.store = TelemetryStore()
        self.scribe = Scribe(threaded=not self.lockstep)
        """Every disk write goes through it: polling never waits behind a file."""
        self.eventlog = EventLog(self.now, self.scribe)
        self._lock = self.eventlog.lock
        self.events: list[Event] = self.eventlog.events
        self.links = LinkMonitor(poll_period)
        self.watch = ModeWatch()
        self.commands: list[CommandRecord] = []
        self.loggers: dict[int, TelemetryLogger] = {}
        self.logs_dir = Path(logs_dir)
        self.run_name = run_name
        self.run_folder: Path | None = None
        self.tickers: list = []
        self._tick_stop = threading.Event()
        self.client.listeners.append(self._on_client)
        self.tickers.append(self._watch_links)
        if not self.lockstep:
            self.client.start()
            self._tick_thread = threading.Thread(target=self._tick_loop, daemon=True)
            self._tick_thread.start()
        if poll:
            self.start_polling(list(poll))

    # --- time ----------------------------------------------------------------------------
    def now(self) -> float:
        return self.clock()

    step_dt = 0.01
    """Lock-step granularity (s) of waiting; the benchmark uses 1 ms."""

    def pump(self, dt: float | None = None) -> None:
        """Lock-step only: advance the simulator and the client by dt seconds."""
        self._t += self.step_dt if dt is None else dt
        self.world.advance(self._t)  # type: ignore[union-attr]
        self.client.service(now=self._t)
        self._tick(self._t)

    def _tick(self, now: float) -> None:
        for fn in list(self.tickers):
            fn(now)

    def _tick_loop(self) -> None:
        while not self._tick_stop.wait(0.02):
            try:
                self._tick(self.now())
            except Exception as exc:  # noqa: BLE001 - keep the station alive, report it
                self._event(0, "error", f"station tick failed: {exc!r}")

    def _misses(self, addr: int) -> int:
        return self.client.link_health(addr).poll_losses

    def _watch_links(self, now: float) -> None:
        """Report each change of `link_state` (the one definition, gcs.uav.linkstate)."""
        for addr in sorted(set(self.client.poll_addrs) | self.client.known):
            new = self.links.transition(addr, now, self._misses(addr))
            if new == LOST:
                age = self.links.age(addr, now)
                self._event(addr, "link", f"link lost: no telemetry for {age:.1f} s", alert=True)
            elif new == OK:
                self._event(addr, "link", "link recovered: telemetry resumed")

    def link_state(self, addr: int) -> str:
        """"ok", "lost" or "unknown" (no telemetry yet): see gcs.uav.linkstate."""
        return self.links.evaluate(addr, self.now(), self._misses(addr))

    def airborne(self, addr: int) -> bool:
        """The aircraft is flying, by its last telemetry (False when none)."""
        tel = self.store.latest(addr)
        return tel is not None and bool(tel.std) and tel.airborne

    def alerts(self) -> list[Event]:
        """Unacknowledged alerts (failsafes, uncommanded modes, lost links, suspensions)."""
        return self.eventlog.alerts()

    def acknowledge_alerts(self, upto_seq: int | None = None) -> None:
        """Acknowledge alerts up to `upto_seq` (None: all so far)."""
        self.eventlog.acknowledge(upto_seq)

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

    def _wait(self, cmd: Command) -> None:
        bound = cmd.timeout * (cmd.retries + 2) + 2.0
        if self.lockstep:
            self.wait_until(lambda: cmd.done, 1e9 if cmd.guaranteed else bound)
        else:
            cmd.wait(None if cmd.guaranteed else bound)
        if not cmd.done:
            self.client.cancel(cmd, "station gave up waiting")
            if isinstance(cmd.packet, P.ModeCmd):
                self.watch.not_commanded(cmd.addr, cmd.packet.mode)

    # --- events --------------------------------------------------------------------------
    def _event(self, addr: int, kind: str, text: str, alert: bool = False) -> Event:
        return self.eventlog.add(addr, kind, text, alert)

    def _on_client(self, kind: str, addr: int, obj, t: float) -> None:
        """Runs on the polling thread: memory only; files go through the scribe."""
        if kind in ("std", "nav"):
            self.store.update(addr, kind, obj, t)  # type: ignore[arg-type]
            self.links.telemetry(addr, t, self._misses(addr))
            if kind == "std":
                for f in self.watch.telemetry(addr, obj):  # type: ignore[arg-type]
                    self._event(addr, f.kind, f.text, alert=f.alert)
        elif kind == "cycle":
            lg = self.loggers.get(addr)
            tel = self.store.latest(addr)
            if lg is not None and tel is not None:
                lg.lines += 1
                self.scribe.submit(lg.write_row, tel.row(t))
        elif kind in ("refused", "failed"):
            if isinstance(obj.packet, P.ModeCmd):
                self.watch.not_commanded(addr, obj.packet.mode)
            text = f"{obj.desc}: {obj.reason}" if kind == "refused" else obj.reason
            self._event(addr, kind, text)
        elif kind == "error":
            self.links.link_failed(t)
            self._event(addr, "link", str(obj))

    # --- sending -------------------------------------------------------------------------
    def send(self, addr: int, packet: P.Packet, desc: str, wait: bool = True, **kw) -> Command:
        """Queue one packet and (unless `wait` is False) wait for its acknowledgement."""
        if isinstance(packet, P.ModeCmd):
            self.watch.commanded(addr, packet.mode)
        cmd = self.client.submit(addr, packet, desc=desc, **kw)
        with self._lock:
            self.commands.append(CommandRecord(self.now(), addr, desc, cmd))
        if wait:
            self._wait(cmd)
        return cmd

    def refuse(self, addr: int, what: str, exc: Exception) -> OpResult:
        """A value that cannot be flown: refused before anything is sent, and said so."""
        text = f"{what} refused before sending: {exc}"
        self._event(addr, "refused", text)
        return OpResult(False, f"aircraft {addr}: {text}")

    def _result(self, cmd: Command, ok_msg: str, data=None) -> OpResult:
        if cmd.state == CmdState.ACKED:
            return OpResult(True, ok_msg, data)
        return OpResult(False, f"{cmd.desc} failed: {cmd.reason}")

    # --- telemetry -----------------------------------------------------------------------
    def start_polling(self, addrs: Sequence[int], period: float | None = None) -> None:
        self.client.set_polling(list(addrs), period)
        self._event(0, "polling", f"polling aircraft {list(addrs)}")

    def stop_polling(self) -> None:
        self.client.set_polling([])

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
        self._poll_until(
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

    def _poll_until(self, addr: int, pred, timeout: float) -> bool:
        """Wait for `pred`, polling `addr` meanwhile if it is not polled already."""
        was = list(self.client.poll_addrs)
        if addr not in was:
            self.client.set_polling(was + [addr])
        try:
            return self.wait_until(pred, timeout)
        finally:
            if addr not in was:
                self.client.set_polling(was)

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
            return None if lat == 0.0 and lon == 0.0 else (lat, lon)

        if (found := known()) is not None:
            return found
        self._poll_until(addr, lambda: known() is not None, timeout)
        return known()

    def link_health(self, addr: int) -> str:
        return self.client.link_health(addr).summary(self.now())

    def set_broadcast(self, addr: int, on: bool) -> OpResult:
        if on and len(self.client.known | set(self.client.poll_addrs)) > 1:
            self._event(
                addr,
                "warning",
                "broadcast mode with more than one aircraft: packets will collide; use polling",
            )
        cmd = self.send(addr, P.Broadcast(int(on)), "broadcast " + ("on" if on else "off"))
        return self._result(cmd, f"aircraft {addr}: telemetry broadcast {'on' if on else 'off'}")

    def _ensure_run_folder(self) -> Path:
        if self.run_folder is None:
            try:
                from gcs.logbook import create_run_folder, write_metadata

                self.run_folder = create_run_folder(self.logs_dir, self.run_name)
                write_metadata(
                    self.run_folder,
                    {"kind": "uav", "link": self.link, "start": time.strftime("%Y-%m-%d %H:%M:%S")},
                )
            except ImportError:  # pragma: no cover
                stamp = time.strftime("%Y%m%d-%H%M%S")
                self.run_folder = self.logs_dir / f"{stamp}-{self.run_name}"
                self.run_folder.mkdir(parents=True, exist_ok=True)
                (self.run_folder / "metadata.txt").write_text(f"link {self.link}\n")
            self.eventlog.open_file(self.run_folder)
        return self.run_folder

    def start_telemetry_log(self, addr: int, role: str = "") -> OpResult:
        if addr in self.loggers:
            return OpResult(True, str(self.loggers[addr].path), self.loggers[addr].path)
        folder = self._ensure_run_folder()
        lg = TelemetryLogger(folder, addr, role, meta=[f"link {self.link}"])
        self.loggers[addr] = lg
        if addr not in self.client.poll_addrs:
            self.client.set_polling(list(self.client.poll_addrs) + [addr])
        self._event(addr, "log", f"telemetry log started: {lg.path}")
        return OpResult(True, str(lg.path), lg.path)

    def stop_telemetry_log(self, addr: int) -> OpResult:
        lg = self.loggers.pop(addr, None)
        if lg is None:
            return OpResult(False, f"aircraft {addr}: no telemetry log running")
        self.scribe.submit(lg.close)
        self.scribe.sync()
        self._event(addr, "log", f"telemetry log stopped: {lg.lines} lines in {lg.path}")
        return OpResult(True, f"{lg.lines} lines in {lg.path}", lg.path)

    # --- preflight -----------------------------------------------------------------------
    def zero_pressure(self, addr: int) -> OpResult:
        cmd = self.send(addr, P.ZeroPressure(), "zero pressure")
        return self._result(cmd, f"aircraft {addr}: pressures zeroed")

    def check_sensors(self, addr: int) -> OpResult:
        cmd = self.send(addr, P.SensorCheck(), "check sensors")
        if not cmd.ok:
            return self._result(cmd, "")
        rep: P.SensorReport = cmd.reply  # type: ignore[assignment]
        res = {
            name: bool(rep.good >> int(s) & 1)
            for s, name in SENSOR_NAMES.items()
            if rep.tested >> int(s) & 1
        }
        bad = [n for n, ok in res.items() if not ok]
        msg = "all sensors good" if not bad else "bad sensors: " + ", ".join(bad)
        return OpResult(not bad, f"aircraft {addr}: {msg}", res)

    def set_failsafes(
        self,
        addr: int,
        *,
        gps_timeout: float | None = 10.0,
        low_battery: float | None = 10.5,
        critical_battery: float | None = 9.9,
        comm_timeout: float | None = 10.0,
        alt_min: float | None = 20.0,
        alt_max: float | None = 300.0,
        comm_action: str = "home",
    ) -> OpResult:
        """Enable the failsafes whose threshold is given (None disables that one)."""
        try:
            for name, v in (
                ("gps_timeout", gps_timeout),
                ("low_battery", low_battery),
                ("critical_battery", critical_battery),
                ("comm_timeout", comm_timeout),
                ("alt_min", alt_min),
                ("alt_max", alt_max),
            ):
                if v is not None:
                    limits.check(name, v)
            if alt_min is not None and alt_max is not None and alt_min >= alt_max:
                raise limits.LimitError(f"alt_min {alt_min:g} m must be below alt_max {alt_max:g} m")
            if low_battery is not None and critical_battery is not None:
                if critical_battery > low_battery:
                    raise limits.LimitError(
                        f"critical_battery {critical_battery:g} V must not exceed "
                        f"low_battery {low_battery:g} V"
                    )
        except limits.LimitError as exc:
            return self.refuse(addr, "failsafe set-up", exc)
        F = P.Failsafe
        enabled = 0
        for bit, v in (
            (F.GPS_LOSS, gps_timeout),
            (F.LOW_BATTERY, low_battery),
            (F.CRITICAL_BATTERY, critical_battery),
            (F.COMM_LOSS, comm_timeout),
            (F.ALTITUDE, alt_min if alt_min is not None else alt_max),
        ):
            if v is not None:
                enabled |= 1 << int(bit)
        action = {"home": P.CommLossAction.HOME_LOITER, "land": P.CommLossAction.LAND_RALLY}
        if comm_action not in action:
            return OpResult(False, f"comm action must be home or land, not {comm_action!r}")
        pkt = P.FailsafeConfig(
            enabled=enabled,
            comm_action=int(action[comm_action]),
            gps_timeout_ds=round((gps_timeout or 0) * 10),
            low_battery_cv=round((low_battery or 0) * 100),
            critical_battery_cv=round((critical_battery or 0) * 100),
            comm_timeout_ds=round((comm_timeout or 0) * 10),
            alt_min_m=round(alt_min or 0),
            alt_max_m=round(alt_max or 0),
        )
        cmd = self.send(addr, pkt, "failsafe set-up")
        names = [f.name.lower() for f in F if enabled >> int(f) & 1]
        return self._result(
            cmd, f"aircraft {addr}: failsafes set ({', '.join(names) or 'none'})", pkt
        )

    def set_home(self, addr: int) -> OpResult:
        cmd = self.send(addr, P.SetHome(), "set GPS home")
        return self._result(cmd, f"aircraft {addr}: GPS home set")

    # --- modes ---------------------------------------------------------------------------
    def set_mode(self, addr: int, mode: Mode) -> OpResult:
        if int(mode) not in Mode._value2member_map_:
            return self.refuse(addr, "mode", limits.LimitError(f"unknown mode {mode}"))
        cmd = self.send(addr, P.ModeCmd(int(mode)), f"mode {Mode(mode).name.lower()}")
        return self._result(cmd, f"aircraft {addr}: mode {Mode(mode).name.lower()}")

    def _here(self, addr: int) -> tuple[float, float] | None:
        """The aircraft's GPS position; raises LimitError for a position that is no position."""
        tel = self.fresh_telemetry(addr)
        if tel is None or not tel.nav or math.isnan(tel.lat):
            return None
        limits.check_position(tel.lat, tel.lon, f"aircraft {addr}'s reported position")
        return tel.lat, tel.lon

    def takeoff(
        self,
        addr: int,
        alt: float = 60.0,
        airspeed: float = 13.0,
        radius: float = 50.0,
        lat: float | None = None,
        lon: float | None = None,
    ) -> OpResult:
        """Send the take-off waypoint, and only once it is acknowledged, the take-off mode."""
        try:
            limits.check("takeoff_alt", alt)
            here = self._here(addr) if lat is None or lon is None else (lat, lon)
        except limits.LimitError as exc:
            return self.refuse(addr, "take-off", exc)
        if lat is None or lon is None:
            if here is None:
                return OpResult(
                    False,
                    f"aircraft {addr}: no GPS position for the take-off "
                    "waypoint (give --lat/--lon)",
                )
            lat, lon = offset_latlon(*here, 0.0, 0.0)
        wp = P.Waypoint(WpSlot.TAKEOFF, 0, WpKind.TAKEOFF, alt, airspeed, lat, lon, radius)
        try:
            limits.check_waypoint(wp, "take-off waypoint")
        except limits.LimitError as exc:
            return self.refuse(addr, "take-off", exc)
        return self._waypoint_then_mode(
            addr, wp, "take-off waypoint", Mode.TAKEOFF, f"taking off to {alt:.0f} m"
        )

    def land(
        self,
        addr: int,
        lat: float | None = None,
        lon: float | None = None,
        rally_lat: float | None = None,
        rally_lon: float | None = None,
        descent_rate: float = 1.5,
        radius: float = 50.0,
        break_alt: float = 15.0,
        airspeed: float = 12.0,
    ) -> OpResult:
        """Send the landing waypoint (touchdown, descent rate, rally point), then land mode."""
        if lat is None or lon is None:
            home = self.home(addr)
            if home is not None:
                try:
                    limits.check_position(*home, f"aircraft {addr}'s reported home")
                except limits.LimitError as exc:
                    return self.refuse(addr, "landing", exc)
            if home is None:
                msg = f"aircraft {addr}: no GPS home to land at (give --lat/--lon)"
                return OpResult(False, msg)
            lat, lon = home
        if rally_lat is None or rally_lon is None:
            rally_lat, rally_lon = offset_latlon(lat, lon, -120.0, 0.0)
        wp = P.Waypoint(
            WpSlot.LANDING,
            0,
            WpKind.LANDING,
            0.0,
            airspeed,
            lat,
            lon,
            radius,
            descent_rate,
            break_alt,
            rally_lat,
            rally_lon,
        )
        try:
            limits.check_waypoint(wp, "landing waypoint")
        except limits.LimitError as exc:
            return self.refuse(addr, "landing", exc)
        return self._waypoint_then_mode(addr, wp, "landing waypoint", Mode.LAND, "landing")

    def _waypoint_then_mode(
        self, addr: int, wp: P.Waypoint, what: str, mode: Mode, doing: str
    ) -> OpResult:
        """Send a waypoint and, only once it is acknowledged, the mode that flies it."""
        cmd = self.send(addr, wp, what)
        if not cmd.ok:
            return self._result(cmd, "")
        r = self.set_mode(addr, mode)
        if r:
            r.message = f"aircraft {addr}: {doing}"
        return r

    def loiter(self, addr: int) -> OpResult:
        return self.set_mode(addr, Mode.LOITER)

    def nav(self, addr: int) -> OpResult:
        return self.set_mode(addr, Mode.NAV)

    def manual(self, addr: int) -> OpResult:
        return self.set_mode(addr, Mode.MANUAL)

    def set_rc_destination(self, addr: int) -> OpResult:
        try:
            limits.check_int("addr", addr)
        except limits.LimitError as exc:
            return self.refuse(0, "RC destination", exc)
        cmd = self.send(COMMBOX_ADDR, P.RcDest(addr), f"RC destination {addr}")
        return self._result(cmd, f"RC transmitter now controls aircraft {addr}")

    def set_rc_sticks(self, aileron=0, elevator=0, throttle=0, rudder=0) -> OpResult:
        try:
            sticks = [
                limits.check_int(n, v)
                for n, v in (
                    ("aileron", aileron),
                    ("elevator", elevator),
                    ("throttle", throttle),
                    ("rudder", rudder),
                )
            ]
        except limits.LimitError as exc:
            return self.refuse(0, "RC sticks", exc)
        cmd = self.send(COMMBOX_ADDR, P.RcSticks(*sticks), "RC sticks")
        return self._result(cmd, "RC sticks set")

    def goto(self, addr: int, wp: P.Waypoint, wait: bool = True) -> Command:
        """Send a single navigation (GOTO) waypoint; used by follower mode. Raises LimitError
        (nothing sent) for a waypoint that cannot be flown."""
        wp.slot = WpSlot.GOTO
        limits.check_waypoint(wp, "follower waypoint")
        if wait:
            return self.send(addr, wp, "follower waypoint")
        cmd = self.client.submit(addr, wp, desc="follower waypoint")
        self.commands.append(CommandRecord(self.now(), addr, "follower waypoint", cmd))
        return cmd

    # --- waypoint lists ------------------------------------------------------------------
    def upload_waypoints(self, addr: int, wps: Sequence[P.Waypoint], retries: int = 20) -> OpResult:
        """Transactional upload: begin, every item, commit with a list check. The aircraft keeps
        its old list unless the commit is acknowledged."""
        items = [
            P.Waypoint(
                WpSlot.LIST,
                i,
                w.kind,
                w.alt,
                w.airspeed,
                w.lat,
                w.lon,
                w.radius,
                w.descent_rate,
                w.break_alt,
                w.rally_lat,
                w.rally_lon,
            )
            for i, w in enumerate(wps)
        ]
        if not 0 < len(items) <= 1000:
            return OpResult(False, f"waypoint list of {len(items)} items (1..1000 allowed)")
        try:
            for w in items:
                limits.check_waypoint(w, f"waypoint {w.index + 1}")
        except limits.LimitError as exc:
            return self.refuse(addr, "waypoint upload", exc)
        t0 = self.now()
        cmd = self.send(addr, P.WpListBegin(len(items)), "waypoint upload start", retries=retries)
        if not cmd.ok:
            return self._result(cmd, "")
        for w in items:
            cmd = self.send(addr, w, f"waypoint {w.index + 1}/{len(items)}", retries=retries)
            if not cmd.ok:
                return OpResult(
                    False,
                    f"upload failed at waypoint {w.index + 1}: {cmd.reason}; "
                    "the aircraft keeps its previous list",
                )
        crc = P.waypoint_list_crc(items)
        cmd = self.send(
            addr, P.WpListCommit(len(items), crc), "waypoint upload commit", retries=retries
        )
        if not cmd.ok:
            return OpResult(
                False, f"upload not committed: {cmd.reason}; the aircraft keeps its previous list"
            )
        dt = self.now() - t0
        self.plans[addr] = list(items)
        return OpResult(
            True,
            f"aircraft {addr}: {len(items)} waypoints uploaded in {dt:.2f} s",
            [w.canonical() for w in items],
        )

    def download_waypoints(self, addr: int, retries: int = 20) -> OpResult:
        t0 = self.now()
        cmd = self.send(addr, P.WpListInfoReq(), "waypoint list size", retries=retries)
        if not cmd.ok:
            return self._result(cmd, "")
        info: P.WpListInfo = cmd.reply  # type: ignore[assignment]
        out: list[P.Waypoint] = []
        for i in range(info.count):
            cmd = self.send(
                addr, P.WpReq(WpSlot.LIST, i), f"waypoint {i + 1}/{info.count}", retries=retries
            )
            if not cmd.ok:
                return OpResult(False, f"download failed at waypoint {i + 1}: {cmd.reason}")
            out.append(cmd.reply)  # type: ignore[arg-type]
        if P.waypoint_list_crc(out) != info.crc:
            return OpResult(False, "download check mismatch: the list changed during download")
        dt = self.now() - t0
        self.plans[addr] = list(out)
        return OpResult(
            True, f"aircraft {addr}: {len(out)} waypoints downloaded in {dt:.2f} s", out
        )

    # --- follower mode (issue 6) ---------------------------------------------------------
    plans: dict[int, list[P.Waypoint]]
    """The last waypoint list each aircraft acknowledged (uploaded or downloaded here)."""

    follower = None
    """The running `gcs.uav.follow.FollowerMode`, if any (`.active`, `.sent`, `.stop_reason`)."""

    def enable_follower(
        self,
        leader: int,
        follower: int,
        behind: float = 30.0,
        right: float = -20.0,
        above: float = 10.0,
        alt_floor: float | None = None,
    ) -> OpResult:
        """Start follower mode: polling, loggers, navigation, one ack-gated waypoint a second.
        Refused with the reason while the leader cannot be followed (gcs.uav.follow)."""
        from controllers.follower import FollowerParams
        from gcs.uav.follow import DEFAULT_ALT_FLOOR, FollowerMode

        try:
            for name, v in (("behind", behind), ("right", right), ("above", above)):
                limits.check(name, v)
            floor = limits.check(
                "follower_floor", DEFAULT_ALT_FLOOR if alt_floor is None else alt_floor
            )
        except limits.LimitError as exc:
            return self.refuse(follower, "follower mode", exc)

        if self.follower is not None and self.follower.active:
            self.follower.stop("replaced by a new follower mode")
        # The leader's plan, when this station knows it, lets the follower see corners coming.
        fm = FollowerMode(
            self,
            leader,
            follower,
            FollowerParams(behind=behind, right=right, above=above),
            leader_plan=self.plans.get(leader),
            alt_floor=floor,
        )
        self.follower = fm
        r = fm.enable()
        return r

    def resume_follower(self) -> OpResult:
        """The operator's command to resume a suspended follower (guards checked again)."""
        fm = self.follower
        if fm is None:
            return OpResult(False, "follower mode is not running")
        return fm.resume()

    def disable_follower(self) -> OpResult:
        """Stop sending follower waypoints and command the follower to loiter."""
        fm = self.follower
        if fm is None:
            return OpResult(False, "follower mode is not running")
        r = fm.disable()
        fm.close()
        self.follower = None
        return r

    # --- shutdown ------------------------------------------------------------------------
    def close(self) -> None:
        self._tick_stop.set()
        if self.follower is not None:
            self.follower.close()
        for fn in list(self.tickers):
            stop = getattr(fn, "__self__", None)
            if stop is not None and stop is not self and hasattr(stop, "close"):
                stop.close()
        for addr in list(self.loggers):
            self.stop_telemetry_log(addr)
        self.client.stop()
        self.eventlog.close()
        self.scribe.close()
        with contextlib.suppress(OSError, TransportError):
            self.transport.close()

    def __enter__(self) -> UavStation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
