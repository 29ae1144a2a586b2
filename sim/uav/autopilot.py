"""Simulated Kestrel-class autopilot: executes CommBox packets, flies the modes.

Every command is acknowledged by packet ID; a repeated packet (same source, ID, type and payload)
within one station session is answered from a cache and executed only once. A SESSION packet
with a new epoch from a source starts a new session: the cache of that source is forgotten, so
a new station process whose packet IDs happen to repeat old ones is obeyed, not answered from
the old session's replies. Unsafe or unflyable requests are refused with a reason.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field

from drivers.commbox import packets as P
from drivers.commbox.framing import CommBoxError, Frame
from drivers.commbox.packets import PT, Mode, Status
from sim.uav.aircraft import Aircraft, latlon_to_ne, ne_to_latlon, wrap

CHI_INF = math.radians(60)
K_PATH = 0.025
K_ORBIT = 4.0
TAKEOFF_ZONE = 20.0
DEDUP_WINDOW = 64
MAX_WAYPOINTS = 1000
"""Length of the longest flight plan the simulated autopilot stores."""
LOG_KEEP = 10_000
"""Entries kept of the executed-command and event logs (older ones are dropped)."""


WAYPOINT_LIMITS = {
    "alt": (-100.0, 10000.0),  # m above home
    "airspeed": (0.0, 100.0),  # m/s
    "radius": (0.0, 10000.0),  # m
    "descent_rate": (0.0, 50.0),  # m/s
    "break_alt": (0.0, 10000.0),  # m
    "lat": (-90.0, 90.0),
    "lon": (-180.0, 180.0),
    "rally_lat": (-90.0, 90.0),
    "rally_lon": (-180.0, 180.0),
}
"""What the simulated autopilot flies (deg, m, m/s); anything else is refused."""


def _unflyable(wp: P.Waypoint) -> str:
    """'' if every field of `wp` is finite and in WAYPOINT_LIMITS, else what is wrong."""
    for name, (lo, hi) in WAYPOINT_LIMITS.items():
        value = getattr(wp, name)
        if not lo <= value <= hi:  # also false for NaN
            return f"{name} {value:g} outside {lo:g}..{hi:g}"
    return ""


def trim_log(log: list) -> None:
    """Keep the last LOG_KEEP entries (trimmed in chunks, so appending stays O(1))."""
    if len(log) > 2 * LOG_KEEP:
        del log[:-LOG_KEEP]


@dataclass
class Executed:
    t: float
    type: int
    pid: int
    src: int
    summary: str


@dataclass
class Autopilot:
    addr: int
    aircraft: Aircraft
    mode: int = Mode.MANUAL
    home_set: bool = False
    home_latlon: tuple[float, float] | None = None
    waypoints: list = field(default_factory=list)
    takeoff_wp: P.Waypoint | None = None
    landing_wp: P.Waypoint | None = None
    goto_wp: P.Waypoint | None = None
    failsafe: P.FailsafeConfig | None = None
    broadcast: bool = False
    rc: P.RcSticks = field(default_factory=P.RcSticks)
    rc_time: float = -1.0
    rc_packets: int = 0

    def __post_init__(self) -> None:
        self.executed: list[Executed] = []
        self.events: list[tuple[float, str]] = []
        self.foreign = 0
        self.duplicates = 0
        self._cache: OrderedDict = OrderedDict()
        self._epochs: OrderedDict[int, int] = OrderedDict()  # source -> its session epoch
        self.sessions = 0
        self._staging: list | None = None
        self.wp_index = 0
        self.phase = ""
        self.loiter_center: tuple[float, float] = (0.0, 0.0)
        self.loiter_radius = 50.0
        self.hold_alt = 80.0
        self.hold_va = 13.0
        self.land_h_c = 0.0
        self.capture_deadline = 0.0  # re-plan the landing pattern if not captured by then
        self.rally_override: tuple[float, float] | None = None
        self.last_rx = 0.0
        self.failsafe_status = 0
        self.failsafe_actions: list[tuple[float, int]] = []
        self._gps_lost_since: float | None = None
        self.desired = (0.0, 0.0, 0.0)  # h_c, va_c, chi_c
        self.target_ne: tuple[float, float] | None = None

    # --- packets -------------------------------------------------------------------------
    def receive(self, frame: Frame, now: float) -> list[Frame]:
        """Handle one frame heard on the radio; returns the frames to send back."""
        if frame.dst != self.addr:
            self.foreign += 1
            return []
        if frame.type == PT.RC_STICKS:
            try:
                self.rc = P.RcSticks.decode(frame.payload)
            except CommBoxError:
                return []
            self.rc_time = now
            self.rc_packets += 1
            return []
        self.last_rx = now  # RC transmitter packets do not count as contact with the station
        if frame.type in (PT.REQ_STD, PT.REQ_NAV):
            return [self._reply(frame, self.telemetry(frame.type, now))]
        if frame.type == PT.SESSION:
            return [self._session(frame)]
        key = (frame.src, frame.pid, frame.type, frame.payload)
        if key in self._cache:
            self.duplicates += 1
            return list(self._cache[key])
        try:
            pkt = P.decode_packet(frame)
        except CommBoxError as exc:
            out = [self._ack(frame, Status.BAD_PACKET, str(exc))]
        else:
            out = self._execute(frame, pkt, now)
        self._cache[key] = out
        while len(self._cache) > DEDUP_WINDOW:
            self._cache.popitem(last=False)
        return out

    def _session(self, frame: Frame) -> Frame:
        """A new epoch from `frame.src` forgets that source's remembered commands; the same
        epoch again (a resend) changes nothing. Never cached, never logged as executed."""
        try:
            epoch = P.Session.decode(frame.payload).epoch  # type: ignore[attr-defined]
        except CommBoxError as exc:
            return self._ack(frame, Status.BAD_PACKET, str(exc))
        if self._epochs.get(frame.src) != epoch:
            self._epochs[frame.src] = epoch
            self._epochs.move_to_end(frame.src)
            while len(self._epochs) > DEDUP_WINDOW:  # as many sources as cache entries
                self._epochs.popitem(last=False)
            self.sessions += 1
            for key in [k for k in self._cache if k[0] == frame.src]:
                del self._cache[key]
        return self._ack(frame)

    def _reply(self, frame: Frame, pkt: P.Packet) -> Frame:
        return P.make_frame(pkt, self.addr, frame.src, frame.pid)

    def _ack(self, frame: Frame, status: int = Status.OK, reason: str = "") -> Frame:
        return self._reply(frame, P.Ack(frame.type, int(status), reason))

    def _log(self, frame: Frame, now: float, summary: str) -> None:
        self.executed.append(Executed(now, frame.type, frame.pid, frame.src, summary))
        trim_log(self.executed)

    def _note(self, now: float, text: str) -> None:
        self.events.append((now, text))
        trim_log(self.events)

    def _execute(self, frame: Frame, pkt: P.Packet, now: float) -> list[Frame]:  # noqa: C901
        ac = self.aircraft
        refuse = None
        t = frame.type
        if t == PT.ZERO_PRESSURE:
            if not ac.on_ground:
                refuse = "refused: cannot zero pressure while airborne"
            else:
                ac.zero_pressure()
        elif t == PT.SENSOR_CHECK:
            if not ac.pressure_zeroed:
                refuse = "refused: pressures must be zeroed before the sensor check"
            else:
                self._log(frame, now, "sensor check")
                return [self._reply(frame, P.SensorReport(0x7F, ac.sensor_bits()))]
        elif t == PT.FAILSAFE:
            self.failsafe = pkt  # type: ignore[assignment]
        elif t == PT.SET_HOME:
            if not ac.gps_fix:
                refuse = "refused: no GPS fix, home not set"
            else:
                self.home_latlon = ac.gps_latlon()
                self.home_set = True
        elif t == PT.MODE:
            refuse = self._set_mode(int(pkt.mode), now)  # type: ignore[attr-defined]
        elif t == PT.WAYPOINT:
            refuse = self._waypoint(pkt)  # type: ignore[arg-type]
        elif t == PT.WPLIST_BEGIN:
            count = int(pkt.count)  # type: ignore[attr-defined]
            if count > MAX_WAYPOINTS:
                refuse = f"refused: {count} waypoints, the autopilot holds {MAX_WAYPOINTS}"
            else:
                self._staging = [None] * count
        elif t == PT.WPLIST_COMMIT:
            refuse = self._commit(pkt)  # type: ignore[arg-type]
        elif t == PT.WPLIST_INFO_REQ:
            self._log(frame, now, "list info")
            return [
                self._reply(
                    frame, P.WpListInfo(len(self.waypoints), P.waypoint_list_crc(self.waypoints))
                )
            ]
        elif t == PT.WP_REQ:
            wp = self._get_wp(pkt)  # type: ignore[arg-type]
            if wp is None:
                refuse = "refused: no such waypoint"
            else:
                self._log(frame, now, "waypoint read")
                return [self._reply(frame, wp)]
        elif t == PT.BROADCAST:
            self.broadcast = bool(pkt.on)  # type: ignore[attr-defined]
        else:
            refuse = f"refused: packet type {t} not handled by the autopilot"
        if refuse:
            name = PT(t).name if t in PT._value2member_map_ else str(t)
            self._note(now, f"{name}: {refuse}")
            status = Status.INCOMPLETE if t == PT.WPLIST_COMMIT else Status.REFUSED
            return [self._ack(frame, status, refuse)]
        self._log(frame, now, f"{PT(t).name} {pkt}")
        return [self._ack(frame)]

    def _waypoint(self, wp: P.Waypoint) -> str | None:
        unflyable = _unflyable(wp)
        if unflyable:
            return f"refused: waypoint {unflyable}"
        if wp.slot == P.WpSlot.LIST:
            if self._staging is None:
                return "refused: no waypoint upload in progress"
            if not 0 <= wp.index < len(self._staging):
                return f"refused: index {wp.index} outside the upload of {len(self._staging)}"
            self._staging[wp.index] = wp
        elif wp.slot == P.WpSlot.TAKEOFF:
            self.takeoff_wp = wp
        elif wp.slot == P.WpSlot.LANDING:
            self.landing_wp = wp
        elif wp.slot == P.WpSlot.GOTO:
            self.goto_wp = wp
            self.target_ne = None
        else:
            return f"refused: unknown waypoint slot {wp.slot}"
        return None

    def _commit(self, c: P.WpListCommit) -> str | None:
        st = self._staging
        if st is None:
            return "refused: no waypoint upload in progress"
        missing = [i for i, w in enumerate(st) if w is None]
        if len(st) != c.count or missing:
            return f"incomplete upload: count {len(st)} vs {c.count}, missing {missing[:10]}"
        if P.waypoint_list_crc(st) != c.crc:
            return "incomplete upload: list check mismatch"
        self.waypoints = list(st)
        self._staging = None
        self.wp_index = 0
        self.target_ne = None
        return None

    def _get_wp(self, r: P.WpReq) -> P.Waypoint | None:
        if r.slot == P.WpSlot.LIST:
            return self.waypoints[r.index] if 0 <= r.index < len(self.waypoints) else None
        return {
            P.WpSlot.TAKEOFF: self.takeoff_wp,
            P.WpSlot.LANDING: self.landing_wp,
            P.WpSlot.GOTO: self.goto_wp,
        }.get(r.slot)

    def _set_mode(self, mode: int, now: float, why: str = "station") -> str | None:
        ac = self.aircraft
        if mode not in Mode._value2member_map_:
            return f"refused: unknown mode {mode}"
        if mode == Mode.TAKEOFF:
            if not self.home_set:
                return "refused: take-off without GPS home"
            if self.takeoff_wp is None:
                return "refused: no take-off waypoint"
            if not ac.pressure_zeroed:
                return "refused: pressures not zeroed"
            self.phase = "launch" if ac.on_ground else "climb"
        elif mode == Mode.LAND:
            if self.landing_wp is None:
                return "refused: no landing waypoint"
            if ac.on_ground:
                return "refused: already on the ground"
            self.phase = "approach"
            self.land_h_c = ac.h
            self.capture_deadline = now + self._capture_allowance(self.landing_wp, ac.h)
            self.rally_override = None
        elif mode in (Mode.NAV, Mode.FOLLOW):
            if not self.waypoints and self.goto_wp is None:
                return "refused: navigation without waypoints"
            if ac.on_ground:
                return "refused: on the ground, take off first"
            self.target_ne = None
        elif mode in (Mode.LOITER, Mode.HOME, Mode.RALLY):
            if ac.on_ground:
                return "refused: on the ground, take off first"
            if mode in (Mode.HOME, Mode.RALLY) and not self.home_set:
                return "refused: GPS home not set"
            self.loiter_center = (ac.n, ac.e)
            if mode == Mode.HOME:
                self.loiter_center = latlon_to_ne(*self.home_latlon, ac.home)  # type: ignore[misc]
            self.hold_alt = max(ac.h, 30.0)
            self.loiter_radius = 50.0
        self.mode = mode
        self._note(now, f"mode {Mode(mode).name} ({why})")
        return None

    # --- guidance ------------------------------------------------------------------------
    def _wp_ne(self, wp: P.Waypoint) -> tuple[float, float]:
        return latlon_to_ne(wp.lat, wp.lon, self.aircraft.home)

    def _orbit(self, c: tuple[float, float], rho: float, lam: float = 1.0) -> float:
        ac = self.aircraft
        d = math.hypot(ac.n - c[0], ac.e - c[1])
        phi_pos = math.atan2(ac.e - c[1], ac.n - c[0])
        return phi_pos + lam * (math.pi / 2 + math.atan(K_ORBIT * (d - rho) / max(rho, 1.0)))

    def _line(self, r: tuple[float, float], q: tuple[float, float]) -> float:
        ac = self.aircraft
        chi_q = math.atan2(q[1], q[0])
        e_py = -math.sin(chi_q) * (ac.n - r[0]) + math.cos(chi_q) * (ac.e - r[1])
        return chi_q - CHI_INF * 2 / math.pi * math.atan(K_PATH * e_py)

    def _to_point(self, target: tuple[float, float], radius: float) -> tuple[float, bool]:
        """Course to fly straight at `target`; True once within `radius`."""
        ac = self.aircraft
        dn, de = target[0] - ac.n, target[1] - ac.e
        if self.target_ne != target:
            self.target_ne = target
            self._line_origin = (ac.n, ac.e)
        o = self._line_origin
        q = (target[0] - o[0], target[1] - o[1])
        if math.hypot(*q) < 1.0:
            q = (dn, de)
        passed = (ac.n - target[0]) * q[0] + (ac.e - target[1]) * q[1] >= 0
        return self._line(o, q), math.hypot(dn, de) <= radius or passed

    def _replan_pattern(self, touch: tuple[float, float], wp: P.Waypoint, now: float) -> None:
        """No clean capture in time (wind, or a rally circle around the touchdown point):
        orbit instead a circle 2.4 radii out from touchdown on the aircraft's side, the
        geometry of the default pattern, and try again."""
        ac = self.aircraft
        bearing = math.atan2(ac.e - touch[1], ac.n - touch[0])
        out = 2.4 * max(wp.radius, 1.0)
        self.rally_override = (
            touch[0] + out * math.cos(bearing),
            touch[1] + out * math.sin(bearing),
        )
        self.capture_deadline = now + self._capture_allowance(wp, ac.h)
        self._note(now, "landing: no capture, pattern moved out from touchdown")

    @staticmethod
    def _capture_allowance(wp: P.Waypoint, h: float) -> float:
        """Time to descend to break altitude plus three laps of the rally circle."""
        descent = max(h - (wp.break_alt or 15.0), 0.0) / (wp.descent_rate or 1.5)
        lap = 2 * math.pi * max(wp.radius, 1.0) / max(wp.airspeed, 5.0)
        return descent + 3 * lap + 30.0

    def control(self, now: float) -> tuple[float, float, float, float]:  # noqa: C901
        """(phi_c, gamma_c, va_c, throttle) for this instant."""
        ac = self.aircraft
        h_c, va_c, chi_c = ac.h, self.hold_va, ac.chi
        throttle = 0.6
        m = self.mode
        if ac.on_ground and m != Mode.TAKEOFF and m != Mode.MANUAL:
            return 0.0, 0.0, 0.0, 0.0
        if m == Mode.MANUAL:
            rc = self.rc
            if ac.on_ground:
                if rc.throttle >= 60:
                    ac.launch()
                return 0.0, 0.0, 0.0, rc.throttle / 100
            phi_c = rc.aileron / 100 * ac.params.phi_max
            gamma_c = rc.elevator / 100 * ac.params.gamma_max
            va_c = 8.0 + rc.throttle / 100 * 10.0
            self.desired = (ac.h, va_c, ac.chi)
            return phi_c, gamma_c, va_c, rc.throttle / 100
        if m == Mode.TAKEOFF:
            wp = self.takeoff_wp
            assert wp is not None
            va_c = wp.airspeed
            if self.phase == "launch":
                ac.launch()
                self.phase = "climb_out"
            if self.phase == "climb_out":
                self.desired = (wp.alt, va_c, ac.chi)
                if ac.h >= TAKEOFF_ZONE:
                    self.phase = "climb"
                return 0.0, math.radians(12), va_c, 1.0
            h_c = wp.alt
            chi_c = self._orbit(self._wp_ne(wp), wp.radius)
        elif m == Mode.LAND:
            wp = self.landing_wp
            assert wp is not None
            touch = self._wp_ne(wp)
            rally = self.rally_override or latlon_to_ne(wp.rally_lat, wp.rally_lon, ac.home)
            break_alt = wp.break_alt or 15.0
            va_c = wp.airspeed
            if self.phase == "approach":
                rate = wp.descent_rate or 1.5
                self.land_h_c = max(break_alt, self.land_h_c - rate * 0.05)
                h_c = self.land_h_c
                chi_c = self._orbit(rally, wp.radius)
                d = math.hypot(ac.n - rally[0], ac.e - rally[1])
                to_touch = math.atan2(touch[1] - ac.e, touch[0] - ac.n)
                on_circle = abs(d - wp.radius) < 15
                aligned = on_circle and abs(wrap(to_touch - ac.chi)) < math.radians(30)
                if ac.h < break_alt + 2 and not aligned and now > self.capture_deadline:
                    self._replan_pattern(touch, wp, now)
                elif ac.h < break_alt + 2 and aligned:
                    self.phase = "final"
                    self._final_origin = (ac.n, ac.e)
                    self._final_d0 = max(math.hypot(touch[0] - ac.n, touch[1] - ac.e), 1.0)
            if self.phase == "final":
                o = self._final_origin
                chi_c = self._line(o, (touch[0] - o[0], touch[1] - o[1]))
                d = math.hypot(touch[0] - ac.n, touch[1] - ac.e)
                h_c = break_alt * min(d / self._final_d0, 1.0)
                if ac.h < 3.0 or d < 10.0:
                    self.phase = "flare"
            if self.phase == "flare":
                self.desired = (0.0, 9.0, ac.chi)
                if ac.on_ground:
                    self.phase = "landed"
                return 0.0, math.radians(-3), 9.0, 0.0
            if self.phase == "landed":
                return 0.0, 0.0, 0.0, 0.0
        elif m in (Mode.NAV, Mode.FOLLOW):
            if self.goto_wp is not None:
                wp = self.goto_wp
                chi_c, reached = self._to_point(self._wp_ne(wp), wp.radius)
                if reached:
                    chi_c = self._orbit(self._wp_ne(wp), max(wp.radius, 30.0))
            else:
                wps = self.waypoints
                wp = wps[self.wp_index % len(wps)]
                chi_c, reached = self._to_point(self._wp_ne(wp), wp.radius)
                if reached:
                    self.wp_index = (self.wp_index + 1) % len(wps)
                    self.target_ne = None
                    self._line_origin = self._wp_ne(wp)
            h_c, va_c = wp.alt, wp.airspeed
        elif m in (Mode.LOITER, Mode.HOME, Mode.RALLY, Mode.LOSSCOMM_LAND_RALLY):
            chi_c = self._orbit(self.loiter_center, self.loiter_radius)
            h_c = self.hold_alt
        self.desired = (h_c, va_c, chi_c)
        phi_c = 1.2 * wrap(chi_c - ac.chi)
        # feed-forward for orbits
        va = max(ac.va, 1.0)
        gamma_c = math.atan(0.5 * (h_c - ac.h) / va)
        return phi_c, gamma_c, va_c, throttle

    # --- failsafes -----------------------------------------------------------------------
    def check_failsafes(self, now: float) -> None:
        """Evaluate the stored failsafes; each raises its status bit and acts once on entry."""
        fs = self.failsafe
        ac = self.aircraft
        if fs is None or ac.on_ground:
            return
        F = P.Failsafe
        if not ac.gps_fix:
            self._gps_lost_since = getattr(self, "_gps_lost_since", None) or now
        else:
            self._gps_lost_since = None
        volts = ac.battery_voltage()
        in_flight_mode = self.mode in (Mode.NAV, Mode.FOLLOW, Mode.LOITER, Mode.HOME, Mode.RALLY)
        conds = {
            F.COMM_LOSS: now - self.last_rx > fs.comm_timeout_ds / 10,
            F.GPS_LOSS: self._gps_lost_since is not None
            and now - self._gps_lost_since > fs.gps_timeout_ds / 10,
            F.LOW_BATTERY: volts < fs.low_battery_cv / 100,
            F.CRITICAL_BATTERY: volts < fs.critical_battery_cv / 100,
            F.ALTITUDE: in_flight_mode and not (fs.alt_min_m <= ac.h <= fs.alt_max_m),
        }
        for bit, active in conds.items():
            mask = 1 << int(bit)
            if not fs.enabled & mask:
                continue
            if active and not self.failsafe_status & mask:
                self.failsafe_status |= mask
                self._note(now, f"failsafe {bit.name.lower()} raised")
                self._failsafe_action(bit, now)
            elif not active and self.failsafe_status & mask and bit != F.CRITICAL_BATTERY:
                if bit == F.LOW_BATTERY and volts < fs.low_battery_cv / 100 + 0.2:
                    continue  # hysteresis: a sagging battery does not clear the bit
                self.failsafe_status &= ~mask
                self._note(now, f"failsafe {bit.name.lower()} cleared")

    def _failsafe_action(self, bit: int, now: float) -> None:
        F = P.Failsafe
        ac = self.aircraft
        fs = self.failsafe
        why = f"failsafe: {F(bit).name.lower()}"
        self.failsafe_actions.append((now, int(bit)))
        if bit == F.COMM_LOSS:
            if fs.comm_action == P.CommLossAction.LAND_RALLY and self.landing_wp:
                self._set_mode(Mode.LAND, now, why)
            elif self.home_set:
                self._set_mode(Mode.HOME, now, why)
            else:
                self._set_mode(Mode.LOITER, now, why)
        elif bit == F.LOW_BATTERY:
            self._set_mode(Mode.HOME if self.home_set else Mode.LOITER, now, why)
        elif bit == F.CRITICAL_BATTERY:
            if self.landing_wp is None:
                hl = self.home_latlon or ac.true_latlon()
                n0, e0 = latlon_to_ne(*hl, ac.home)
                rl = ne_to_latlon(n0 - 120.0, e0, ac.home)
                self.landing_wp = P.Waypoint(
                    P.WpSlot.LANDING,
                    0,
                    P.WpKind.LANDING,
                    0.0,
                    12.0,
                    hl[0],
                    hl[1],
                    50.0,
                    2.0,
                    15.0,
                    rl[0],
                    rl[1],
                )
            self._set_mode(Mode.LAND, now, why)
        elif bit == F.GPS_LOSS:
            self._set_mode(Mode.LOITER, now, why)
        elif bit == F.ALTITUDE:
            self._set_mode(Mode.LOITER, now, why)
            self.hold_alt = min(max(ac.h, fs.alt_min_m + 10.0), fs.alt_max_m - 10.0)

    # --- telemetry -----------------------------------------------------------------------
    def system_status(self) -> int:
        ac = self.aircraft
        s = 1
        if ac.pressure_zeroed:
            s |= P.SS_PRESSURE_INIT
        if self.home_set:
            s |= P.SS_GPS_HOME
        if ac.gps_fix:
            s |= P.SS_GPS_LOCK | P.SS_GPS_COMM
        if self.mode == Mode.MANUAL:
            s |= P.SS_RC_MODE
        if self.waypoints:
            s |= P.SS_WAYPOINTS
        if not ac.on_ground:
            s |= P.SS_AIRBORNE
        if self.failsafe_status & (1 << P.Failsafe.COMM_LOSS):
            s |= P.SS_COMM_BAD
        if self.failsafe_status & (1 << P.Failsafe.LOW_BATTERY):
            s |= P.SS_LOW_BATTERY
        return s

    def telemetry(self, kind: int, now: float) -> P.Packet:
        ac = self.aircraft
        h_c, va_c, chi_c = self.desired
        if kind == PT.REQ_STD or kind == PT.STD:
            return P.StdTelemetry(
                {
                    "altitude": ac.baro_alt(),
                    "airspeed": ac.measured_airspeed(),
                    "roll": ac.phi,
                    "pitch": ac.gamma,
                    "heading": ac.psi,
                    "rssi": 60,
                    "pps": min(self.rc_packets, 60),
                    "current": ac.current,
                    "battery": ac.battery_voltage(),
                    "system_status": self.system_status(),
                    "gps_sats": 9 if ac.gps_fix else 0,
                    "desired_altitude": h_c,
                    "desired_airspeed": va_c,
                    "desired_heading": chi_c,
                    "throttle": round(ac.throttle * 100),
                    "mode": int(self.mode),
                    "failsafe_status": self.failsafe_status,
                    "mag_heading": ac.psi,
                    "airborne_timer": ac.airborne_time,
                    "avionics_timer": now,
                    "system_flags": P.SF_BROADCAST if self.broadcast else 0,
                    "altitude_msl": ac.field_elev + ac.h,
                }
            )
        lat, lon = ac.gps_latlon()
        hl = self.home_latlon or (0.0, 0.0)
        tgt = self.target_ne or (ac.n, ac.e)
        dlat, dlon = ne_to_latlon(tgt[0], tgt[1], ac.home)
        wn, we = ac.wind
        return P.NavTelemetry(
            {
                "ground_speed": ac.vg,
                "gps_altitude": ac.gps_alt_msl(),
                "course": ac.chi,
                "gyro_temp": 25.0,
                "lat": lat,
                "lon": lon,
                "home_lat": hl[0],
                "home_lon": hl[1],
                "current_command": self.wp_index,
                "desired_lat": dlat,
                "desired_lon": dlon,
                "distance_to_target": math.hypot(tgt[0] - ac.n, tgt[1] - ac.e),
                "wind_heading": math.atan2(-we, -wn),
                "wind_speed": math.hypot(wn, we),
                "avionics_time": now,
                "home_alt_msl": ac.field_elev,
            }
        )
