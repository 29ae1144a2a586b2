"""Follower mode (thesis 5.4.4): the follower keeps station on the leader through waypoints
sent once a second, each only after the previous one was acknowledged.

Guards (issue 12): following is refused, and a running follower is suspended (told to
loiter where it is, at its altitude, with an alert saying why), while the leader is not
airborne in nav or loiter, its link is lost, or a failsafe has fired on it; a suspended
follower resumes only on the operator's command (`resume()`). No follower waypoint is ever
below `alt_floor` metres above home."""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np

from controllers.follower import FollowerParams, course_rate, follower_waypoint
from controllers.geodesy import latlon_offset, offset_latlon
from drivers.commbox import packets as P
from drivers.commbox.packets import Mode, WpKind, WpSlot
from gcs.logbook import LogWriter
from gcs.uav import limits, modes, preflight, telemetry_log, waypoints
from gcs.uav.adapter import FailsafeSettings
from gcs.uav.results import OpResult
from gcs.uav.watch import failsafe_names, mode_name

if TYPE_CHECKING:
    from gcs.uav.core import StationCore

DEFAULT_ALT_FLOOR = 40.0
"""m above home: the lowest altitude a follower is ever commanded to (`--min-alt`)."""
LEADER_MODES = (Mode.NAV, Mode.LOITER)
"""The modes a leader must be flying in for a follower to follow it."""

WAYPOINT_COLUMNS = [
    "t",
    "alt",
    "airspeed",
    "lat",
    "lon",
    "radius",
    "t_ack",
    "e_along",
    "e_cross",
    "distance",
]


class FollowerMode:
    def __init__(
        self,
        station: StationCore,
        leader: int,
        follower: int,
        params: FollowerParams | None = None,
        period: float = 1.0,
        leader_plan: list[P.Waypoint] | None = None,
        alt_floor: float = DEFAULT_ALT_FLOOR,
    ) -> None:
        self.st = station
        self.alt_floor = limits.check("follower_floor", alt_floor)
        self.suspended = False
        self.acked = 0
        self.errors: list[float] = []
        """Station-keeping error (m, from telemetry: follower to its slot) once a second."""
        self.min_separation = math.inf
        """Smallest leader-follower distance seen in telemetry (m)."""
        self.leader = leader
        self.follower = follower
        self.p = params or FollowerParams()
        self.period = period
        self.active = False
        self.pending = None
        self._pending_row: list | None = None
        self.sent = 0
        self.skipped = 0
        self.stop_reason = ""
        self.wp_log = None
        self._next = 0.0
        self._nav_since = math.inf
        """Station time navigation was acknowledged: later telemetry must show nav."""
        self.course_window = 1.0
        """Seconds of leader course history for its course rate."""
        self.use_desired_course = True
        """Predict the leader's turn from its commanded course (249) as well."""
        self.leader_plan = list(leader_plan) if leader_plan else None
        """The waypoint list the leader flies (as uploaded): with its target waypoint (248
        desired lat/lon) it tells the next leg, so the follower anticipates the corner."""
        self.anticipate_corners = True
        self.match_distance = 5.0
        """Largest distance (m) between 248's target and a plan waypoint taken as the same."""
        self._courses: list[tuple[float, float]] = []
        self.st.adapter.listeners.append(self._on_telemetry)

    def _on_telemetry(self, kind, addr, obj, now) -> None:
        if kind != "nav" or addr != self.leader:
            return
        c = obj.get("course") if isinstance(obj, dict) else None
        if c is None or not math.isfinite(float(c)):
            return
        self._courses.append((now, float(c)))
        while self._courses and self._courses[0][0] < now - self.course_window - 1e-6:
            self._courses.pop(0)

    def leader_course_rate(self, now: float) -> float:
        """Course rate (rad/s) over the last `course_window` s of leader telemetry."""
        h = [(t, c) for t, c in self._courses if t >= now - self.course_window - 0.6]
        if len(h) < 2:
            return 0.0
        return course_rate([t for t, _ in h], [c for _, c in h])

    def leader_problem(self) -> str | None:
        """Why the follower must not follow now (None: it may)."""
        st, a = self.st, self.leader
        if st.link_state(a) == "lost":
            return f"leader {a} link lost"
        tel = st.telemetry(a)
        if tel is None or not tel.std or not tel.nav:
            return f"no telemetry from leader {a}"
        fs = (
            int(tel.get("failsafe_status") or 0) if math.isfinite(tel.get("failsafe_status")) else 0
        )
        if fs:
            return f"failsafe {', '.join(failsafe_names(fs))} fired on leader {a}"
        if not tel.airborne:
            return f"leader {a} is not airborne"
        if tel.mode not in LEADER_MODES:
            return f"leader {a} is in {mode_name(tel.mode)}, not nav or loiter"
        for who, t in (("leader", tel), ("follower", st.telemetry(self.follower))):
            if t is not None and t.nav:
                try:
                    limits.check_position(t.lat, t.lon, f"the {who}'s reported position")
                except limits.LimitError as exc:
                    return str(exc)
        return None

    def enable(self) -> OpResult:
        """Poll both, check the guards on fresh telemetry, start the logs, then `_start`."""
        st = self.st
        st.start_polling(sorted({*st.adapter.poll_addrs, self.leader, self.follower}))
        st.fresh_telemetry(self.follower, max_age=0.0)
        st.fresh_telemetry(self.leader, max_age=0.0)
        problem = self.leader_problem()
        if problem is not None:
            st.event(self.follower, "refused", f"follow refused: {problem}")
            return OpResult(False, f"follow refused: {problem}")
        telemetry_log.start(st, self.leader, "leader")
        telemetry_log.start(st, self.follower, "follower")
        folder = st.ensure_run_folder()
        if self.wp_log is None:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            self.wp_log = LogWriter(
                folder / f"aircraft{self.follower}-follower-waypoints-{stamp}.txt",
                WAYPOINT_COLUMNS,
                [
                    f"follower waypoints: leader {self.leader}, follower {self.follower}",
                    f"offset behind {self.p.behind} m, right {self.p.right} m, "
                    f"above {self.p.above} m",
                    "t = sent (s, station clock), t_ack = acknowledged (NaN: never), alt m, "
                    "airspeed m/s, lat/lon deg, radius m, e_along/e_cross/distance m",
                ],
            )
        r = self._start()
        if r:
            st.event(self.follower, "follower", f"follower enabled on leader {self.leader}")
        return r

    def _start(self) -> OpResult:
        """Checks the guards, sends the first waypoint and, once acked, navigation."""
        st = self.st
        problem = self.leader_problem()
        if problem is not None:
            st.event(self.follower, "refused", f"follow refused: {problem}")
            return OpResult(False, f"follow refused: {problem}")
        wp = self._compute(st.now())
        if wp is None:
            return OpResult(False, f"follower not enabled: {self.stop_reason}")
        try:
            cmd = waypoints.goto(st, self.follower, wp[0], wait=True)
        except limits.LimitError as exc:
            return st.refuse(self.follower, "follower waypoint", exc)
        self._log_sent(st.now(), wp, cmd)
        if not cmd.ok:
            return OpResult(False, f"first follower waypoint failed: {cmd.reason}")
        r = modes.set_mode(st, self.follower, Mode.NAV)
        if not r:
            return r
        self._nav_since = st.now()
        self.active = True
        self.suspended = False
        self._next = st.now() + self.period
        if self.tick not in st.tickers:
            st.tickers.append(self.tick)
        return OpResult(True, f"aircraft {self.follower} following aircraft {self.leader}")

    def resume(self) -> OpResult:
        """The operator's command to follow again after a suspension (guards checked anew)."""
        if self.active:
            return OpResult(True, f"aircraft {self.follower} is following already")
        r = self._start()
        if r:
            self.st.event(self.follower, "follower", "follower resumed by the operator")
        return r

    def _compute(self, now: float):
        st = self.st
        lt, ft = st.telemetry(self.leader), st.telemetry(self.follower)
        if lt is None or ft is None or not lt.nav or not ft.nav:
            self.stop_reason = "no telemetry"
            return None
        lat0, lon0 = lt.lat, lt.lon
        fn, fe = latlon_offset(ft.lat, ft.lon, lat0, lon0)
        age = now - lt.t_nav
        out = follower_waypoint(
            [0.0, 0.0],
            lt.alt,
            lt.course,
            lt.ground_speed,
            lt.airspeed,
            age,
            [fn, fe],
            self.p,
            leader_course_rate=self.leader_course_rate(lt.t_nav),
            leader_desired_course=lt.get("desired_heading") if self.use_desired_course else None,
            **self._corner(lt),
            follower_age=now - ft.t_nav,
            follower_course=ft.course,
            follower_speed=ft.ground_speed,
            follower_airspeed=ft.airspeed,
        )
        if not out["valid"][0]:
            d = out["distance"][0]
            self.stop_reason = (
                f"leader telemetry stale ({age:.1f} s old)"
                if age > self.p.stale
                else f"leader too far ({d:.0f} m > {self.p.max_distance:.0f} m)"
            )
            return None
        la, lo = offset_latlon(lat0, lon0, float(out["n"][0]), float(out["e"][0]))
        wp = P.Waypoint(
            WpSlot.GOTO,
            0,
            WpKind.WAYPOINT,
            max(float(out["alt"][0]), self.alt_floor),
            float(out["airspeed"][0]),
            la,
            lo,
            float(out["radius"][0]),
        )
        return wp, out

    def _corner(self, lt) -> dict:
        """The leader's target waypoint (248 desired lat/lon) and the next one of its plan, in
        metres from the leader, and the target's radius (where the autopilot switches)."""
        plan = self.leader_plan
        if not self.anticipate_corners or not plan or len(plan) < 2:
            return {}
        dlat, dlon = lt.get("desired_lat"), lt.get("desired_lon")
        if not (math.isfinite(dlat) and math.isfinite(dlon)):
            return {}
        tgt = latlon_offset(dlat, dlon, lt.lat, lt.lon)
        # the plan's waypoint at the target (248 carries it only as float32 lat/lon)
        d = [math.hypot(*latlon_offset(w.lat, w.lon, dlat, dlon)) for w in plan]
        i = int(np.argmin(d))
        if d[i] > self.match_distance:
            return {}
        nxt = plan[(i + 1) % len(plan)]
        return {
            "leader_target_ne": tgt,
            "leader_next_ne": latlon_offset(nxt.lat, nxt.lon, lt.lat, lt.lon),
            "leader_switch_radius": plan[i].radius,
        }

    def check(self, now: float) -> None:
        """Every station tick: suspend at once when a guard fails."""
        if not self.active:
            return
        problem = self.leader_problem()
        if problem is not None:
            self.suspend(problem)
            return
        problem = self.follower_problem()
        if problem is not None:
            self.suspend(problem, loiter=False)

    def follower_problem(self) -> str | None:
        """The follower itself left navigation (a failsafe of its own: its autopilot's action
        stands, the station only stops sending) or its link is lost."""
        st, f = self.st, self.follower
        if st.link_state(f) == "lost":
            return f"follower {f} link lost"
        ft = st.telemetry(f)
        if ft is None or not ft.std or ft.t_std <= self._nav_since:
            return None  # no telemetry since navigation was acknowledged yet
        if ft.mode != Mode.NAV:
            return f"follower {f} left nav on its own (now {mode_name(ft.mode)})"
        return None

    def tick(self, now: float) -> None:
        self.check(now)
        if not self.active or now < self._next:
            return
        self._next += self.period
        if self._next < now:
            self._next = now + self.period
        res = self._compute(now)
        if res is None:
            self.suspend(self.stop_reason)
            return
        out = res[1]
        e = math.hypot(float(out["e_along"][0]), float(out["e_cross"][0]))
        if math.isfinite(e):
            self.errors.append(e)
        d = float(out["distance"][0])
        if math.isfinite(d):
            self.min_separation = min(self.min_separation, d)
        if self.pending is not None and not self.pending.done:
            self.skipped += 1  # previous not acknowledged yet: never send over it
            return
        try:
            cmd = waypoints.goto(self.st, self.follower, res[0], wait=False)
        except limits.LimitError as exc:
            self.suspend(f"follower waypoint cannot be flown: {exc}")
            return
        self._log_sent(now, res, cmd)

    def _log_sent(self, t: float, res, cmd) -> None:
        wp, out = res
        self.sent += 1
        self.pending = cmd
        row = [
            t,
            wp.alt,
            wp.airspeed,
            wp.lat,
            wp.lon,
            wp.radius,
            math.nan,
            float(out["e_along"][0]),
            float(out["e_cross"][0]),
            float(out["distance"][0]),
        ]

        def done(kind, addr, obj, now, cmd=cmd, row=row):
            if obj is not cmd:
                return
            if kind == "acked":
                row[6] = now
                self.acked += 1
            if kind in ("acked", "failed", "refused") and self.wp_log is not None:
                # through the scribe: a full disk is reported there, never raised here
                self.st.scribe.submit(self.wp_log.write_row, row)
                self.st.adapter.listeners.remove(done)

        self.st.adapter.listeners.append(done)

    def _halt(self) -> None:
        self.active = False
        if self.tick in self.st.tickers:
            self.st.tickers.remove(self.tick)

    def suspend(self, reason: str, loiter: bool = True) -> None:
        """A guard failed: loiter where it is at its altitude (not blocking), alert, and wait
        for the operator to resume. loiter=False: the follower's own autopilot acted (its
        failsafe), so the station only stops sending."""
        if not self.active:
            return
        self._halt()
        self.suspended = True
        self.stop_reason = reason
        if loiter:
            modes.set_mode(self.st, self.follower, Mode.LOITER, wait=False)
            ft = self.st.telemetry(self.follower)
            at = f" at {ft.alt:.0f} m" if ft is not None and math.isfinite(ft.alt) else ""
            then = f"aircraft {self.follower} loitering{at}"
        else:
            then = "no more follower waypoints"
        self.st.event(
            self.follower,
            "follower",
            f"follower suspended: {reason}; {then} until the operator resumes",
            alert=True,
        )

    def stop(self, reason: str) -> None:
        """Stop sending and command the follower to loiter (without blocking)."""
        if not self.active:
            return
        self._halt()
        self.stop_reason = reason
        modes.set_mode(self.st, self.follower, Mode.LOITER, wait=False)
        self.st.event(self.follower, "follower", f"follower stopped: {reason}; loitering")

    def disable(self, reason: str = "the operator asked") -> OpResult:
        """Stop sending and command the follower to loiter; the event says why."""
        self._halt()
        self.suspended = False
        r = modes.set_mode(self.st, self.follower, Mode.LOITER)
        self.st.event(self.follower, "follower", f"follower disabled: {reason}")
        return r

    def close(self) -> None:
        if self._on_telemetry in self.st.adapter.listeners:
            self.st.adapter.listeners.remove(self._on_telemetry)
        if self.wp_log is not None:
            self.st.scribe.submit(self.wp_log.close)  # after its queued rows
            self.st.scribe.sync()
            self.wp_log = None

    def summary(self) -> list[str]:
        """The end-of-run lines of `gcs uav follow`: never "nan" (n/a and why instead)."""
        n = len(self.errors)
        why = (
            "follower mode never started"
            if self.sent == 0
            else "the follower never flew a full second in formation"
        )
        if n:
            keep = f"RMS {rms(self.errors):.1f} m, worst {max(self.errors):.1f} m ({n} samples)"
        else:
            keep = f"n/a ({why})"
        sep = (
            f"{self.min_separation:.1f} m" if math.isfinite(self.min_separation) else f"n/a ({why})"
        )
        return [
            f"station-keeping error: {keep}",
            f"minimum separation: {sep}",
            f"waypoints acknowledged: {self.acked} of {self.sent} sent",
        ]


def rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


def rectangle_plan(
    home: tuple[float, float],
    alt: float = 80.0,
    airspeed: float = 13.0,
    north: float = 300.0,
    east: float = 200.0,
) -> list[P.Waypoint]:
    """The default leader plan: a rectangle around home, flown clockwise."""
    corners = [(north, -east), (north, east), (-north, east), (-north, -east)]
    return [
        P.Waypoint(alt=alt, airspeed=airspeed, lat=la, lon=lo, radius=30.0)
        for la, lo in (offset_latlon(*home, n, e) for n, e in corners)
    ]


def prepare_aircraft(
    st: StationCore,
    addr: int,
    alt: float,
    comm_timeout: float = 10.0,
    comm_action: str = "home",
    offset: tuple[float, float] = (0.0, 0.0),
) -> OpResult:
    """Preflight what is not done yet (zero pressure, home, failsafes) and take off if on the
    ground; waits until the aircraft is near its take-off altitude."""
    tel = st.fresh_telemetry(addr)
    if tel is None or not tel.std:
        return OpResult(False, f"aircraft {addr}: no telemetry")
    steps = []
    if not tel.pressure_zeroed:
        steps.append(lambda: preflight.zero_pressure(st, addr))
    if not tel.home_set:
        steps.append(lambda: preflight.set_home(st, addr))
    fs = FailsafeSettings(comm_timeout=comm_timeout, comm_action=comm_action)
    steps.append(lambda: preflight.set_failsafes(st, addr, fs))
    for step in steps:
        r = step()
        if not r:
            return r
    if not tel.airborne:
        la, lo = offset_latlon(tel.lat, tel.lon, *offset)
        r = modes.takeoff(st, addr, alt=alt, lat=la, lon=lo)
        if not r:
            return r

        def climbed() -> bool:
            t = st.telemetry(addr)
            return t is not None and t.airborne and t.alt >= alt - 8

        def ready() -> bool:
            t = st.telemetry(addr)
            if not climbed():
                return False
            return math.hypot(*latlon_offset(t.lat, t.lon, la, lo)) < 65.0  # on its orbit

        ok = st.wait_until(lambda: climbed() or st.link_state(addr) == "lost", 180.0)
        if ok and not ready() and st.link_state(addr) != "lost":
            # An autopilot that orbits where its climb ended (ArduPlane's TAKEOFF mode has no
            # orbit point) is sent to the take-off orbit once it is up there.
            wp = P.Waypoint(WpSlot.GOTO, 0, WpKind.LOITER, alt, 13.0, la, lo, 50.0)
            cmd = waypoints.goto(st, addr, wp)
            if not cmd.ok:
                return OpResult(False, f"aircraft {addr}: take-off orbit: {cmd.reason}")
            ok = st.wait_until(lambda: ready() or st.link_state(addr) == "lost", 180.0)
        if st.link_state(addr) == "lost":
            return OpResult(False, f"aircraft {addr}: link lost during take-off")
        if not ok:
            return OpResult(False, f"aircraft {addr}: did not reach {alt:.0f} m after take-off")
    return OpResult(True, f"aircraft {addr}: ready at {st.telemetry(addr).alt:.0f} m")


def start_formation(
    st: StationCore,
    leader: int,
    follower: int,
    params: FollowerParams,
    plan: list[P.Waypoint] | None = None,
    alt: float = 80.0,
    comm_timeout: float = 10.0,
    alt_floor: float = DEFAULT_ALT_FLOOR,
) -> tuple[OpResult, FollowerMode]:
    """Preflight and take off both aircraft as needed, start the leader's plan, enable the
    follower. Returns the result of enabling and the FollowerMode."""
    fm = FollowerMode(st, leader, follower, params, alt_floor=alt_floor)
    st.follower = fm  # the station's follower: the operator resumes or disables it there
    st.start_polling(sorted({*st.adapter.poll_addrs, leader, follower}))
    # the follower climbs out over a point 150 m south of the leader's, for separation
    f_alt = max(alt + params.above, alt_floor)
    for addr, a, off in ((leader, alt, (0.0, 0.0)), (follower, f_alt, (-150.0, 0.0))):
        r = prepare_aircraft(st, addr, a, comm_timeout=comm_timeout, offset=off)
        if not r:
            return r, fm
    if plan is None:
        home = st.home(leader)
        if home is None:
            return OpResult(False, f"aircraft {leader}: no GPS home to fly the rectangle round"), fm
        plan = rectangle_plan(home, alt)
    r = waypoints.upload(st, st.plans, leader, plan)
    if not r:
        return r, fm
    fm.leader_plan = list(plan)
    r = modes.set_mode(st, leader, Mode.NAV)
    if not r:
        return r, fm
    return fm.enable(), fm
