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
from gcs.uav.telemetry import Telemetry, TelemetryLogger, TelemetryStore

SENSOR_NAMES = {s: s.name.lower() for s in P.Sensor}
EARTH_R = 6378137.0


@dataclass
class OpResult:
    ok: bool
    message: str
    data: object = None

    @property
    def status(self) -> int:
        return 0 if self.ok else 1

    def __bool__(self) -> bool:
        return self.ok


@dataclass
class Event:
    t: float
    addr: int
    kind: str
    text: str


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


def latlon_offset(lat: float, lon: float, lat0: float, lon0: float) -> tuple[float, float]:
    """North/east metres of (lat, lon) from (lat0, lon0), flat earth."""
    return (
        math.radians(lat - lat0) * EARTH_R,
        math.radians(lon - lon0) * EARTH_R * math.cos(math.radians(lat0)),
    )


def offset_latlon(lat: float, lon: float, north: float, east: float) -> tuple[float, float]:
    return (
        lat + math.degrees(north / EARTH_R),
        lon + math.degrees(east / (EARTH_R * math.cos(math.radians(lat)))),
    )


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
        self.events: list[Event] = []
        self.commands: list[CommandRecord] = []
        self.loggers: dict[int, TelemetryLogger] = {}
        self.logs_dir = Path(logs_dir)
        self.run_name = run_name
        self.run_folder: Path | None = None
        self._lock = threading.RLock()
        self.tickers: list = []
        self.link_lost: dict[int, bool] = {}
        self._events_file = None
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

    def _watch_links(self, now: float) -> None:
        """Lost link = no telemetry for two polling periods (plus one poll timeout)."""
        limit = 2 * self.client.poll_period + self.client.poll_timeout
        for addr in list(self.client.poll_addrs):
            h = self.client.link_health(addr)
            since = h.last_telemetry if h.last_telemetry == h.last_telemetry else None
            if since is None:
                continue
            lost = now - since > limit
            if lost and not self.link_lost.get(addr):
                self.link_lost[addr] = True
                self._event(addr, "link", f"link lost: no telemetry for {now - since:.1f} s")
            elif not lost and self.link_lost.get(addr):
                self.link_lost[addr] = False
                self._event(addr, "link", "link recovered: telemetry resumed")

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

    # --- events --------------------------------------------------------------------------
    def _event(self, addr: int, kind: str, text: str) -> None:
        with self._lock:
            ev = Event(self.now(), addr, kind, text)
            self.events.append(ev)
            if self._events_file is not None:
                self._events_file.write(f"{ev.t:.3f} {addr} {kind} {text}\n")
                self._events_file.flush()

    def _on_client(self, kind: str, addr: int, obj, t: float) -> None:
        if kind in ("std", "nav"):
            self.store.update(addr, kind, obj, t)  # type: ignore[arg-type]
        elif kind == "cycle":
            lg = self.loggers.get(addr)
            tel = self.store.latest(addr)
            if lg is not None and tel is not None:
                lg.write(tel, t)
        elif kind == "refused":
            self._event(addr, "refused", f"{obj.desc}: {obj.reason}")
        elif kind == "failed":
            self._event(addr, "failed", obj.reason)
        elif kind == "error":
            self._event(addr, "link", str(obj))

    # --- sending -------------------------------------------------------------------------
    def send(self, addr: int, packet: P.Packet, desc: str, **kw) -> Command:
        """Queue one packet and wait for its acknowledgement (or failure)."""
        cmd = self.client.submit(addr, packet, desc=desc, **kw)
        with self._lock:
            self.commands.append(CommandRecord(self.now(), addr, desc, cmd))
        self._wait(cmd)
        return cmd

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

    def fresh_telemetry(self, addr: int, timeout: float = 3.0) -> Telemetry | None:
        """Latest telemetry, polling briefly if none has arrived yet."""
        tel = self.store.latest(addr)
        if tel is not None and tel.nav and tel.std and self.now() - min(tel.t_nav, tel.t_std) < 2:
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
            self._events_file = open(self.run_folder / "events.txt", "a", encoding="ascii")  # noqa: SIM115
            self._events_file.write("% t aircraft kind text (station events)\n")
            for ev in self.events:
                self._events_file.write(f"{ev.t:.3f} {ev.addr} {ev.kind} {ev.text}\n")
            self._events_file.flush()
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
        lg.close()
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
        cmd = self.send(addr, P.ModeCmd(int(mode)), f"mode {Mode(mode).name.lower()}")
        return self._result(cmd, f"aircraft {addr}: mode {Mode(mode).name.lower()}")

    def _here(self, addr: int) -> tuple[float, float] | None:
        tel = self.fresh_telemetry(addr)
        if tel is None or not tel.nav or math.isnan(tel.lat):
            return None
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
        if lat is None or lon is None:
            here = self._here(addr)
            if here is None:
                return OpResult(
                    False,
                    f"aircraft {addr}: no GPS position for the take-off "
                    "waypoint (give --lat/--lon)",
                )
            lat, lon = offset_latlon(*here, 0.0, 0.0)
        wp = P.Waypoint(WpSlot.TAKEOFF, 0, WpKind.TAKEOFF, alt, airspeed, lat, lon, radius)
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
        cmd = self.send(COMMBOX_ADDR, P.RcDest(addr), f"RC destination {addr}")
        return self._result(cmd, f"RC transmitter now controls aircraft {addr}")

    def set_rc_sticks(self, aileron=0, elevator=0, throttle=0, rudder=0) -> OpResult:
        cmd = self.send(COMMBOX_ADDR, P.RcSticks(aileron, elevator, throttle, rudder), "RC sticks")
        return self._result(cmd, "RC sticks set")

    def goto(self, addr: int, wp: P.Waypoint, wait: bool = True) -> Command:
        """Send a single navigation (GOTO) waypoint; used by follower mode."""
        wp.slot = WpSlot.GOTO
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
    ) -> OpResult:
        """Start follower mode: polling, loggers, navigation, one ack-gated waypoint a second."""
        from controllers.follower import FollowerParams
        from gcs.uav.follow import FollowerMode

        if self.follower is not None and self.follower.active:
            self.follower.stop("replaced by a new follower mode")
        # The leader's plan, when this station knows it, lets the follower see corners coming.
        fm = FollowerMode(
            self,
            leader,
            follower,
            FollowerParams(behind=behind, right=right, above=above),
            leader_plan=self.plans.get(leader),
        )
        self.follower = fm
        r = fm.enable()
        return r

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
        if self._events_file is not None:
            self._events_file.close()
            self._events_file = None
        with contextlib.suppress(OSError, TransportError):
            self.transport.close()

    def __enter__(self) -> UavStation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # interim (uavst): minimal alerts, link state and airborne until the station's own versions
    # are merged (the lead keeps uavst's gcs/uav/station.py).
    def link_state(self, addr: int) -> str:
        if self.store.latest(addr) is None:
            return "unknown"
        return "lost" if self.link_lost.get(addr) else "ok"

    def airborne(self, addr: int) -> bool:
        tel = self.store.latest(addr)
        return tel is not None and bool(tel.std) and tel.airborne

    def alerts(self) -> list:
        from types import SimpleNamespace

        acked = getattr(self, "_acked_upto", 0)
        with self._lock:
            numbered = list(enumerate(self.events, 1))
        return [
            SimpleNamespace(t=e.t, addr=e.addr, kind=e.kind, text=e.text, seq=i, alert=True)
            for i, e in numbered
            if i > acked and (e.kind in ("failsafe", "mode") or e.text.startswith("link lost"))
        ]

    def acknowledge_alerts(self, upto_seq: int | None = None) -> None:
        last = len(self.events) if upto_seq is None else upto_seq
        self._acked_upto = max(getattr(self, "_acked_upto", 0), last)
