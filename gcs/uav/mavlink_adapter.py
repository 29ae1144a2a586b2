"""The MAVLink (ArduPlane) autopilot adapter of the UAV station core (`gcs.uav.adapter`).

Maps the station's vocabulary (Kestrel modes, waypoint records, telemetry fields of packets
249/248) onto MAVLink through `drivers.mavlink.client`; docs/protocols/mavlink.md §3 gives the
mapping. Operations made of several sends (take-off: arm then mode; failsafes: one PARAM_SET
each) run as a `Chain`: each send starts only once the previous one is acknowledged, and the
chain fails with the first failure's reason (nothing after it is sent).

The aircraft's mission is kept as the station sees it: item 0 home, the waypoint list, a
DO_JUMP back to item 1 (the list is flown round and round, as the Kestrel's), then the landing
sequence (DO_LAND_START, approach waypoint at the rally point, NAV_LAND) once a landing
waypoint was sent; "land" is MAV_CMD_DO_LAND_START.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from drivers.commbox import packets as P
from drivers.commbox.packets import Mode, Waypoint
from drivers.mavlink.client import (
    HEARTBEAT_PERIOD,
    POLLED,
    MavlinkClient,
    Op,
    OpState,
)
from drivers.mavlink.mission import MissionItem, home_item
from drivers.mavlink.tlog import TlogWriter
from gcs.uav.adapter import FailsafeSettings, Listener, PollHealth, since_now

PLANE = {
    Mode.MANUAL: 0,
    Mode.NAV: 10,
    Mode.HOME: 11,
    Mode.RALLY: 11,
    Mode.LOITER: 12,
    Mode.TAKEOFF: 13,
    Mode.FOLLOW: 15,
}
"""Station mode -> ArduPlane custom_mode (LAND is DO_LAND_START, see the module docstring)."""
FROM_PLANE = {0: Mode.MANUAL, 1: Mode.LOITER, 2: Mode.MANUAL, 5: Mode.MANUAL, 10: Mode.NAV,
              11: Mode.HOME, 12: Mode.LOITER, 13: Mode.TAKEOFF, 15: Mode.FOLLOW}  # fmt: skip
SENSORS = {
    "gyros": mav.MAV_SYS_STATUS_SENSOR_3D_GYRO,
    "accelerometers": mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    "abs_pressure": mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
    "diff_pressure": mav.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE,
    "gps": mav.MAV_SYS_STATUS_SENSOR_GPS,
    "attitude": mav.MAV_SYS_STATUS_AHRS,
}
RC_RESEND = 0.5  # s between RC_CHANNELS_OVERRIDE repeats (ArduPilot drops an override after 3 s)
BROADCAST_INTERVAL_US = 1e6 / 6  # the CommBox simulator's broadcast rate
WHOLE_AFTER = 4
"""Position fixes after which telemetry is reported even without SYS_STATUS or home news."""


class Done:
    """A Pending that is already settled (for sends MAVLink does not acknowledge)."""

    def __init__(self, desc: str, ok: bool = True, reason: str = "") -> None:
        self.desc, self.reason, self.reply = desc, reason, None
        self.state = OpState.ACKED if ok else OpState.FAILED
        self._ok = ok

    @property
    def done(self) -> bool:
        return True

    @property
    def ok(self) -> bool:
        return self._ok

    def wait(self, timeout: float | None = None) -> bool:
        return True


class Composite:
    """A Pending made of client operations sent one after another: its own state, settled by
    `_finish`; cancelling it cancels the operation under way (`_running`)."""

    def __init__(self, desc: str) -> None:
        self.desc = desc
        self.reason = ""
        self.reply: Any = None
        self.state = OpState.PENDING
        self._event = threading.Event()

    def _running(self) -> Op | None:
        raise NotImplementedError

    def _finish(self, ok: bool, reason: str = "") -> None:
        self.state = OpState.ACKED if ok else OpState.FAILED
        self.reason = reason
        self._event.set()

    @property
    def done(self) -> bool:
        return self.state != OpState.PENDING

    @property
    def ok(self) -> bool:
        return self.state == OpState.ACKED

    def wait(self, timeout: float | None = None) -> bool:
        return self._event.wait(timeout)

    def cancel(self, client: MavlinkClient, reason: str) -> None:
        if self.done:
            return
        self.state = OpState.CANCELLED
        self.reason = reason
        self._event.set()
        op = self._running()
        if op is not None and not op.done:
            client.cancel(op, reason)


class Chain(Composite):
    """Sends one after the other, each once the previous is acknowledged; a Pending."""

    def __init__(self, desc: str, steps: Sequence[Callable[[], Op]],
                 result: Callable[[list[Op]], Any] | None = None,
                 undo: Callable[[], Op] | None = None) -> None:  # fmt: skip
        """`undo`: sent when a step after the first fails (take-off: disarm again)."""
        super().__init__(desc)
        self._undo = undo
        self.ops: list[Op] = []
        self._steps = list(steps)
        self._result = result
        self._next()

    def _next(self, previous: Op | None = None) -> None:
        if self.done:  # cancelled
            return
        if previous is not None and not previous.ok:
            reason = f"{previous.desc}: {previous.reason}"
            if self._undo is not None and len(self.ops) > 1:  # fails once the undo has ended
                undo, self._undo = self._undo, None
                op = undo()
                if not op.done:
                    op.callbacks.append(lambda _: self._finish(False, reason))
                    return
            self._finish(False, reason)
            return
        if len(self.ops) == len(self._steps):
            self.reply = self._result(self.ops) if self._result else None
            if isinstance(self.reply, str):  # the result check refused
                self._finish(False, self.reply)
                self.reply = None
            else:
                self._finish(True)
            return
        op = self._steps[len(self.ops)]()
        self.ops.append(op)
        if op.done:
            self._next(op)
        else:
            op.callbacks.append(self._next)

    def _running(self) -> Op | None:
        return self.ops[-1] if self.ops else None


class CheckedCommand(Composite):
    """A command that a repeat would restart (DO_LAND_START starts the landing sequence over):
    sent once; when its ACK does not come, the aircraft's own state, read back, tells whether
    it was carried out (then it succeeded) or not (then it is sent again, at most `tries`
    times). A Pending."""

    def __init__(self, client: MavlinkClient, addr: int, desc: str, send: Callable[[], Op],
                 reads: Sequence[int], carried_out: Callable[[dict], bool],
                 tries: int) -> None:  # fmt: skip
        super().__init__(desc)
        self.client, self.addr = client, addr
        self._send_op, self._reads, self._carried_out = send, list(reads), carried_out
        self.tries = tries
        self.sends = 0
        self.current: Op | None = None
        self._send()

    def _send(self) -> None:
        self.sends += 1
        op = self.current = self._send_op()
        if op.done:
            self._sent(op)
        else:
            op.callbacks.append(self._sent)

    def _sent(self, op: Op) -> None:
        if self.done:
            return
        if op.ok:
            self._finish(True)
        elif op.reason.startswith("no COMMAND_ACK"):
            self._check(0, {})
        else:
            self._finish(False, f"{self.desc}: {op.reason}")

    def _check(self, i: int, got: dict) -> None:
        if self.done:
            return
        if i < len(self._reads):
            read = self.current = self.client.request_message(self.addr, self._reads[i])

            def answered(done: Op) -> None:
                if not done.ok:
                    self._finish(False, f"{self.desc}: no COMMAND_ACK, and the aircraft's "
                                        f"state could not be read: {done.reason}")  # fmt: skip
                    return
                got[done.result.get_type()] = done.result
                self._check(i + 1, got)

            if read.done:
                answered(read)
            else:
                read.callbacks.append(answered)
            return
        if self._carried_out(got):
            self.reply = got  # acknowledged by the aircraft's state
            self._finish(True)
        elif self.sends < self.tries:
            self._send()  # not carried out: sending it again cannot repeat it
        else:
            self._finish(False, f"{self.desc}: no COMMAND_ACK from aircraft {self.addr} after "
                                f"{self.sends} send(s), and its state shows it not carried "
                                "out")  # fmt: skip

    def _running(self) -> Op | None:
        return self.current


class MavlinkAdapter:
    """`AutopilotAdapter` for ArduPlane over a `MavlinkClient`."""

    family = "mavlink"

    def __init__(self, client: MavlinkClient, world=None) -> None:
        self.client = client
        self.world = world
        """The in-process `mavlink+sim://` world, advanced by `service` in lock-step."""
        self.tlog_base = 0
        """Messages received before the `.tlog` was opened (`open_tlog`)."""
        self.listeners: list[Listener] = []
        self.poll_period = client.poll_period
        self.waypoints: dict[int, list[Waypoint]] = {}
        self.landing: dict[int, Waypoint] = {}
        self.goto: dict[int, Waypoint] = {}
        """The follower target last acknowledged per aircraft; while it stands, the station's
        NAV is ArduPlane's GUIDED (flying to it), as the Kestrel's NAV flies its go-to."""
        self.mission_known: set[int] = set()
        """Aircraft whose mission this station uploaded or downloaded: the list and landing
        sequence in `waypoints` and `landing` are the aircraft's own."""
        self.rc_dest = 1
        self.rc_pwm: list[int] | None = None
        self._rc_sent = -math.inf
        self._answered: dict[int, int] = {}
        self._home_answered: set[int] = set()
        self._whole: set[int] = set()
        """Aircraft whose telemetry cycles are reported (`_on_message`)."""
        client.listeners.append(self._on_message)
        client.service_hooks.append(self._tick)
        client.submit_hooks.append(self._follow_op)

    # --- running -------------------------------------------------------------------------
    def start(self) -> None:
        self.client.start()

    def service(self, now: float) -> None:
        if self.world is not None:
            self.world.advance(now)
        self.client.service(now)

    def open_tlog(self, path: str | Path) -> Path:
        """Write every message received from now on to the `.tlog` at `path`."""
        with self.client.lock:
            self.client.tlog = TlogWriter(path)
            self.tlog_base = self.client.received
        return Path(path)

    def close(self) -> None:
        self.client.close()

    def wait_bound(self, pending: Any) -> float | None:
        """None: every MAVLink operation ends by its own timeouts (docs/protocols/mavlink.md)."""
        return None

    def cancel(self, pending: Any, reason: str) -> None:
        if isinstance(pending, Composite):
            pending.cancel(self.client, reason)
        elif isinstance(pending, Op):
            self.client.cancel(pending, reason)

    @property
    def known(self) -> set[int]:
        return set(self.client.systems())

    def _emit(self, kind: str, addr: int, obj: object, t: float) -> None:
        for listener in self.listeners:
            listener(kind, addr, obj, t)

    def _follow_op(self, op: Op) -> None:
        """Each operation's end as the CommBox client reports it: "acked", "refused" (the
        autopilot answered no) or "failed" (no answer, cancelled)."""

        def ended(done: Op) -> None:
            kind = "acked" if done.ok else "failed"
            if not done.ok and done.reason.startswith("MAV_RESULT_"):
                kind = "refused"
            self._emit(kind, done.sysid, done, done.t_done)

        op.callbacks.append(ended)

    def _tick(self, now: float) -> None:
        if self.rc_pwm is not None and now - self._rc_sent >= RC_RESEND:
            self._rc_sent = now
            self.client.rc_override(self.rc_dest, self.rc_pwm)

    # --- telemetry -----------------------------------------------------------------------
    def set_polling(self, addrs: Sequence[int], period: float | None = None) -> None:
        if period is not None:
            self.poll_period = period
        self.client.stop_polling()
        self.client.start_polling(addrs, self.poll_period)

    @property
    def poll_addrs(self) -> list[int]:
        return sorted(self.client.polled)

    def poll_health(self, addr: int) -> PollHealth:
        v = self.client.vehicles.get(addr)
        last = v.last_heartbeat if v else math.nan
        age = self.client.clock() - last
        missed = int(age / HEARTBEAT_PERIOD) if not math.isnan(last) else 0
        sent = v.polls_sent // len(POLLED) if v else 0
        return PollHealth(last, sent, self._answered.get(addr, 0), missed)

    def health_summary(self, addr: int, now: float) -> str:
        h = self.poll_health(addr)
        age = "never" if math.isnan(h.last_telemetry) else f"{now - h.last_telemetry:.1f} s"
        return (f"aircraft {addr}: heartbeat age {age}, link {self.client.link_state(addr, now)}, "
                f"polls {h.polls_answered}/{h.polls_sent}")  # fmt: skip

    def _on_message(self, addr: int, msg, now: float) -> None:
        """A position fix ends a telemetry cycle: std and nav from the latest of each message.
        The first cycle waits (up to `WHOLE_AFTER` fixes) for a SYS_STATUS and an answer about
        home (HOME_POSITION, or GET_HOME_POSITION refused: none), whose flags it would
        otherwise report as "pressure not zeroed" and "no home" when those replies were lost."""
        t = msg.get_type()
        if t == "HOME_POSITION" or (
            t == "COMMAND_ACK"
            and msg.command == mav.MAV_CMD_GET_HOME_POSITION
            and msg.result not in (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_IN_PROGRESS)
        ):
            self._home_answered.add(addr)
        if t != "GLOBAL_POSITION_INT":
            return
        self._answered[addr] = self._answered.get(addr, 0) + 1
        if addr not in self._whole:
            whole = self.client.latest(addr, "SYS_STATUS") is not None
            if not (whole and addr in self._home_answered) and self._answered[addr] < WHOLE_AFTER:
                return
            self._whole.add(addr)
        std, nav = self.telemetry(addr)
        self._emit("std", addr, std, now)
        self._emit("nav", addr, nav, now)
        self._emit("cycle", addr, ("std", "nav"), now)

    def telemetry(self, addr: int) -> tuple[dict, dict]:
        """The latest messages of `addr` as packet 249 / 248 fields (units of the CommBox)."""
        c = self.client
        pos, att = c.latest(addr, "GLOBAL_POSITION_INT"), c.latest(addr, "ATTITUDE")
        hud, sys_ = c.latest(addr, "VFR_HUD"), c.latest(addr, "SYS_STATUS")
        cur, home = c.latest(addr, "MISSION_CURRENT"), c.latest(addr, "HOME_POSITION")
        v = c.vehicles[addr]
        nan = math.nan
        status = 1
        if home is not None:
            status |= P.SS_GPS_HOME
        if sys_ is not None and sys_.onboard_control_sensors_health & SENSORS["abs_pressure"]:
            status |= P.SS_PRESSURE_INIT  # a barometer is healthy once calibrated on the ground
        if sys_ is not None and sys_.onboard_control_sensors_health & SENSORS["gps"]:
            status |= P.SS_GPS_LOCK | P.SS_GPS_COMM
        if v.custom_mode == 0:
            status |= P.SS_RC_MODE
        if cur is not None and cur.total > 0:
            status |= P.SS_WAYPOINTS
        if v.armed and pos is not None and pos.relative_alt > 1000:
            status |= P.SS_AIRBORNE
        std = {name: nan for name, *_ in P.STD_LAYOUT}
        std.update(
            altitude=pos.relative_alt / 1000 if pos else nan,
            altitude_msl=pos.alt / 1000 if pos else nan,
            airspeed=hud.airspeed if hud else nan,
            throttle=hud.throttle if hud else nan,
            roll=att.roll if att else nan,
            pitch=att.pitch if att else nan,
            heading=att.yaw % (2 * math.pi) if att else nan,
            battery=sys_.voltage_battery / 1000 if sys_ else nan,
            current=sys_.current_battery / 100 if sys_ else nan,
            system_status=status,
            mode=int(self._station_mode(addr, v.custom_mode)),
            failsafe_status=0,
        )
        nav = {name: nan for name, *_ in P.NAV_LAYOUT}
        nav.update(
            lat=pos.lat / 1e7 if pos else nan,
            lon=pos.lon / 1e7 if pos else nan,
            gps_altitude=pos.alt / 1000 if pos else nan,
            ground_speed=hud.groundspeed if hud else nan,
            course=math.radians(pos.hdg / 100) if pos else nan,
            home_lat=home.latitude / 1e7 if home else nan,
            home_lon=home.longitude / 1e7 if home else nan,
            home_alt_msl=home.altitude / 1000 if home else nan,
            current_command=cur.seq if cur else nan,
        )
        wps = self.waypoints.get(addr, [])
        if cur is not None and 1 <= cur.seq <= len(wps) and v.custom_mode == PLANE[Mode.NAV]:
            target = wps[cur.seq - 1]  # the list starts at mission item 1
            nav.update(desired_lat=target.lat, desired_lon=target.lon)
        goto = self.goto.get(addr)
        if goto is not None and v.custom_mode == PLANE[Mode.FOLLOW]:
            nav.update(desired_lat=goto.lat, desired_lon=goto.lon)
        return std, nav

    def _station_mode(self, addr: int, custom_mode: int) -> Mode:
        if custom_mode == PLANE[Mode.FOLLOW] and addr in self.goto:
            return Mode.NAV
        return FROM_PLANE.get(custom_mode, Mode.MANUAL)

    def set_broadcast(self, addr: int, on: bool) -> Chain:
        interval = BROADCAST_INTERVAL_US if on else -1
        steps = [
            lambda i=i: self.client.command(addr, mav.MAV_CMD_SET_MESSAGE_INTERVAL, i, interval)
            for i in POLLED
        ]
        return Chain(f"broadcast {'on' if on else 'off'}", steps)

    # --- preflight -----------------------------------------------------------------------
    def zero_pressure(self, addr: int) -> Op:
        op = self.client.command(addr, mav.MAV_CMD_PREFLIGHT_CALIBRATION, 0, 0, 1)
        op.desc = "zero pressure"
        return op

    def check_sensors(self, addr: int) -> Chain:
        def report(ops: list[Op]) -> dict[str, bool]:
            s = ops[-1].result
            present = s.onboard_control_sensors_present
            checks = {**SENSORS, "pre-arm checks": mav.MAV_SYS_STATUS_PREARM_CHECK}
            return {name: bool(s.onboard_control_sensors_health & flag)
                    for name, flag in checks.items() if present & flag}  # fmt: skip

        return Chain("sensor check", [
            lambda: self.client.command(addr, mav.MAV_CMD_RUN_PREARM_CHECKS),
            lambda: self.client.request_message(addr, mav.MAVLINK_MSG_ID_SYS_STATUS),
        ], report)  # fmt: skip

    def sensor_results(self, pending: Any) -> dict[str, bool]:
        return dict(pending.reply or {})

    def set_failsafes(self, addr: int, settings: FailsafeSettings) -> Chain:
        s = settings
        params = [
            ("FS_GCS_ENABL", 1 if s.comm_timeout is not None else 0),
            ("FS_LONG_TIMEOUT", s.comm_timeout or 5.0),
            ("FS_LONG_ACTN", 1),  # RTL (a landing on comm loss is not an ArduPlane option)
            ("BATT_LOW_VOLT", s.low_battery or 0.0),
            ("BATT_FS_LOW_ACT", 1 if s.low_battery is not None else 0),  # RTL
            ("BATT_CRT_VOLT", s.critical_battery or 0.0),
            ("BATT_FS_CRT_ACT", 2 if s.critical_battery is not None else 0),  # land
            ("FENCE_ALT_MIN", s.alt_min or 0.0),
            ("FENCE_ALT_MAX", s.alt_max or 0.0),
            ("FENCE_ENABLE", 1 if s.alt_min is not None or s.alt_max is not None else 0),
        ]
        steps = [lambda n=n, v=v: self.client.set_param(addr, n, v) for n, v in params]
        return Chain("failsafes", steps)

    def set_home(self, addr: int) -> Chain:
        """Home where the aircraft is: its position read, then DO_SET_HOME with those
        coordinates (idempotent, so it may be resent; "here" could not be)."""

        def read() -> Op:
            return self.client.request_message(addr, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)

        def home() -> Op:
            msg = chain.ops[0].result
            if msg.lat == 0 and msg.lon == 0:
                op = Op(addr, "set home", 0, 0)
                op.finish(self.client.clock(), False, "refused: no GPS fix, home not set")
                return op
            return self.client.command(addr, mav.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0,
                                       msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000)  # fmt: skip

        chain = Chain("set home", [read, home])  # `home` runs once the read is answered
        return chain

    # --- modes and waypoints -------------------------------------------------------------
    def set_mode(self, addr: int, mode: Mode) -> Op | Chain:
        c = self.client
        if mode == Mode.LAND:
            if addr not in self.landing:
                return Done("land", False, "refused: no landing waypoint")
            items = self._mission(addr)
            start = next(i.seq for i in items if i.command == mav.MAV_CMD_DO_LAND_START)

            def send() -> Op:
                op = c.command(addr, mav.MAV_CMD_DO_LAND_START)
                op.desc = "land"
                return op

            def landing(got: dict) -> bool:  # AUTO, in the landing sequence
                hb, cur = got["HEARTBEAT"], got["MISSION_CURRENT"]
                return hb.custom_mode == PLANE[Mode.NAV] and cur.seq >= start

            reads = (mav.MAVLINK_MSG_ID_HEARTBEAT, mav.MAVLINK_MSG_ID_MISSION_CURRENT)
            return CheckedCommand(c, addr, "land", send, reads, landing,
                                  1 + c.command_retries)  # fmt: skip
        if mode not in PLANE:
            return Done(
                f"mode {mode}", False, f"refused: mode {Mode(mode).name} has no MAVLink form"
            )
        if mode == Mode.NAV and addr in self.goto:
            # GUIDED by the reposition: the target again (setting GUIDED anew would replace
            # it with a loiter where the aircraft is, as ArduPlane's GUIDED starts)
            op = self._reposition(addr, self.goto[addr])
            op.desc = "mode nav (to the go-to waypoint)"
            return op
        self.goto.pop(addr, None)
        v = c.vehicles.get(addr)
        if mode == Mode.TAKEOFF and not (v and v.armed):
            return Chain(
                "take-off",
                [lambda: c.arm(addr), lambda: self._mode_op(addr, 13)],
                undo=lambda: c.arm(addr, False),
            )  # a refused take-off stays disarmed
        return self._mode_op(addr, PLANE[mode])

    def _mode_op(self, addr: int, custom_mode: int) -> Op:
        """DO_SET_MODE; once accepted the mode is in effect (ArduPilot switches before it
        answers), so the station shows it without waiting up to 1 s for the next HEARTBEAT."""
        op = self.client.set_mode(addr, custom_mode)

        def switched(done: Op) -> None:
            v = self.client.vehicles.get(addr)
            if done.ok and v is not None:
                v.custom_mode = custom_mode

        op.callbacks.append(switched)
        return op

    def send_waypoint(self, addr: int, wp: Waypoint) -> Op | Chain:
        c = self.client
        if wp.slot == P.WpSlot.TAKEOFF:
            return Chain("take-off waypoint", [
                lambda: c.set_param(addr, "TKOFF_ALT", wp.alt),
                lambda: c.set_param(addr, "AIRSPEED_CRUISE", wp.airspeed),
            ])  # fmt: skip
        if wp.slot == P.WpSlot.LANDING:

            def upload() -> Op:
                self.landing[addr] = wp
                op = c.upload_mission(addr, self._mission(addr), c.command_retries)
                op.callbacks.append(lambda done: done.ok and self.mission_known.add(addr))
                return op

            return Chain("landing waypoint", [*self._learn_mission(addr), upload])
        if wp.slot == P.WpSlot.GOTO:  # the follower's target: GUIDED, one reposition at a time
            return self._reposition(addr, wp)
        return Done("waypoint", False, f"refused: waypoint slot {wp.slot} is sent as a list")

    def _reposition(self, addr: int, wp: Waypoint) -> Op:
        c = self.client
        flag = mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        op = c.command(addr, mav.MAV_CMD_DO_REPOSITION, wp.airspeed, flag, wp.radius, 0,
                       wp.lat, wp.lon, wp.alt,
                       frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)  # fmt: skip
        op.desc = "go-to waypoint"

        def remember(done: Op) -> None:
            v = c.vehicles.get(addr)
            if done.ok and v is not None:
                self.goto[addr] = wp
                v.custom_mode = PLANE[Mode.FOLLOW]  # CHANGE_MODE: GUIDED once accepted

        op.callbacks.append(remember)
        return op

    def _mission(self, addr: int) -> list[MissionItem]:
        home = self.client.latest(addr, "HOME_POSITION")
        items = [home_item(home.latitude / 1e7, home.longitude / 1e7, home.altitude / 1000)
                 if home else home_item(0.0, 0.0, 0.0)]  # fmt: skip
        rel = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT

        def add(command: int, lat: float = 0.0, lon: float = 0.0, alt: float = 0.0,
                **params: float) -> None:  # fmt: skip
            items.append(MissionItem(len(items), rel, command, x=round(lat * 1e7),
                                     y=round(lon * 1e7), z=alt, **params))  # fmt: skip

        wps = self.waypoints.get(addr, [])
        for wp in wps:
            add(mav.MAV_CMD_NAV_WAYPOINT, wp.lat, wp.lon, wp.alt, param2=wp.radius)
        if wps:
            add(mav.MAV_CMD_DO_JUMP, param1=1, param2=-1)
        land = self.landing.get(addr)
        if land is not None:
            add(mav.MAV_CMD_DO_LAND_START)
            add(mav.MAV_CMD_NAV_WAYPOINT, land.rally_lat, land.rally_lon,
                land.break_alt or 15.0, param2=land.radius)  # fmt: skip
            add(mav.MAV_CMD_NAV_LAND, land.lat, land.lon, 0.0)
        return items

    def upload_waypoints(self, addr: int, wps: Sequence[Waypoint],
                         wait: Callable[[Any], None], retries: int = 20
                         ) -> tuple[bool, str]:  # fmt: skip
        for learn in self._learn_mission(addr):  # keep the landing sequence it may have
            op = learn()
            wait(op)
            if not op.ok:
                return (
                    False,
                    f"aircraft {addr}'s mission not read before replacing its list: " + op.reason,
                )
        previous = self.waypoints.get(addr)
        self.waypoints[addr] = list(wps)
        op = self.client.upload_mission(addr, self._mission(addr), self.client.command_retries)
        wait(op)
        if not op.ok:
            if previous is None:
                self.waypoints.pop(addr, None)
            else:
                self.waypoints[addr] = previous
        else:
            self.mission_known.add(addr)
            self.goto.pop(addr, None)  # NAV flies the new list, not an earlier go-to
        return op.ok, op.reason

    def _learn_mission(self, addr: int) -> list[Callable[[], Op]]:
        """The steps that read the aircraft's mission when this station does not know it, so
        that a mission built here (a new list, a landing sequence) keeps the rest of it: a
        station started after another uploaded the list must not erase it by landing."""
        if addr in self.mission_known:
            return []

        def download() -> Op:
            op = self.client.download_mission(addr, self.client.command_retries)

            def learn(done: Op) -> None:
                if done.ok:
                    self._known_mission(addr, done.result)

            op.callbacks.append(learn)
            return op

        return [download]

    def _known_mission(self, addr: int, items: Sequence[MissionItem]) -> list[Waypoint]:
        """The list and the landing sequence of a mission read from the aircraft (as
        `_mission` builds them); remembered as this station's. Returns the list."""
        wps: list[Waypoint] = []
        rest = list(items[1:])
        for item in rest:
            if item.command != mav.MAV_CMD_NAV_WAYPOINT:
                break  # the DO_JUMP that closes the list, or the landing sequence
            wps.append(Waypoint(P.WpSlot.LIST, len(wps), P.WpKind.WAYPOINT, item.z, 13.0,
                                item.x / 1e7, item.y / 1e7, item.param2 or 50.0))  # fmt: skip
        cmds = [item.command for item in rest]
        land = None
        if mav.MAV_CMD_DO_LAND_START in cmds:
            k = cmds.index(mav.MAV_CMD_DO_LAND_START)
            seq = rest[k + 1 : k + 3]
            if [i.command for i in seq] == [mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LAND]:
                rally, touch = seq
                land = Waypoint(P.WpSlot.LANDING, 0, P.WpKind.LANDING, 0.0, 12.0,
                                touch.x / 1e7, touch.y / 1e7, rally.param2 or 50.0, 1.5,
                                rally.z, rally.x / 1e7, rally.y / 1e7)  # fmt: skip
        if wps:
            self.waypoints[addr] = wps
        else:
            self.waypoints.pop(addr, None)
        if land is not None:
            self.landing[addr] = land
        else:
            self.landing.pop(addr, None)
        self.mission_known.add(addr)
        return wps

    def download_waypoints(self, addr: int, wait: Callable[[Any], None], retries: int = 20
                           ) -> tuple[list[Waypoint] | None, str]:  # fmt: skip
        """`retries`: the requests per item beyond the first (at least the protocol's 5; a
        download only reads)."""
        op = self.client.download_mission(addr, retries)
        wait(op)
        if not op.ok:
            return None, op.reason
        return self._known_mission(addr, op.result), ""

    # --- RC ------------------------------------------------------------------------------
    def set_rc_destination(self, addr: int) -> Done:
        self.rc_dest = addr
        return Done("RC destination")

    def set_rc_sticks(self, aileron: int, elevator: int, throttle: int, rudder: int) -> Done:
        """Sticks in percent -> RC_CHANNELS_OVERRIDE µs, repeated every 0.5 s (unacknowledged
        in MAVLink: the aircraft's RC failsafe covers a lost stream)."""
        self.rc_pwm = [
            round(1500 + 5 * aileron),
            round(1500 + 5 * elevator),
            round(1000 + 10 * throttle),
            round(1500 + 5 * rudder),
        ]
        self._rc_sent = -math.inf
        return Done("RC sticks")


def open_mavlink(link: str, *, ack_timeout, retries, poll_period, seed, clock_t):
    """Open a MAVLink link: (adapter, sim world or None, lock-step?, station clock).

    ``mavlink+sim://`` is the in-process simulator (lock-step unless clock=wall: `clock_t` is
    then the station's simulated time); ``mavlink+tcp/udp/serial://`` and ``mavlink:`` are
    real links. `ack_timeout` is the command timeout (default 0.5 s) and `retries` the resends
    of an idempotent command; missions keep the protocol's own timeouts. `seed` is unused (the
    client's retries are not randomised). The client runs once the station starts it."""
    from drivers.mavlink.transport import MavutilTransport

    world = None
    lockstep = False
    if link.startswith("mavlink+sim:"):
        from sim.mavlink.link import open_mavlink_sim

        world, transport, spec = open_mavlink_sim(link)
        lockstep = spec.clock == "sim"
        clock = clock_t if lockstep else transport.now
    else:
        transport = MavutilTransport(link)
        clock = since_now()
    client = MavlinkClient(
        transport,
        clock,
        command_timeout=0.5 if ack_timeout is None else ack_timeout,
        command_retries=retries,
        poll_period=poll_period,
    )
    adapter = MavlinkAdapter(client, world=world if lockstep else None)
    return adapter, world, lockstep, clock
