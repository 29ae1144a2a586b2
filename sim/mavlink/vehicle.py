"""An ArduPlane-like MAVLink 2 vehicle over one simulated aircraft and its autopilot.

The guidance, refusals and failsafes are those of `sim.uav.autopilot.Autopilot` (the CommBox
simulator's): this module only translates MAVLink (pymavlink, ardupilotmega dialect) into its
state. ArduPlane's mode numbers, mission item 0 = home, COMMAND_ACK for every command,
PARAM_VALUE echoing every PARAM_SET, the mission protocol driven by the vehicle on upload.

One thing a real ArduPilot does not do: a COMMAND_LONG resent with `confirmation` > 0 (or a
COMMAND_INT repeated) with the same parameters as the last of that command from that source,
within 10 s of the previous send of it (`repeat_window`, scaled with `gcs sim --time-scale`)
and while nothing its outcome depends on has changed (mode, arming, home, pressure, mission)
is answered from the cached ACK and not executed again (the vehicle-side half of "no
duplicated commands"; every `gcs uav` process is the same source, so a resend after a lost
first send must not be taken for a repeat of another process's command).

Ground truth: with `truth` set (a callable taking one dict), the vehicle reports what it did —
every command executed (not the reads: REQUEST_MESSAGE, GET_HOME_POSITION), every command
answered from the cached ACK instead, every parameter set, every mission stored, and every
change of mode or arming — as `gcs sim --truth-log FILE` writes them (one JSON object a line).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from drivers.commbox import packets as P
from drivers.commbox.packets import Mode
from drivers.mavlink.mission import MissionItem as Item
from drivers.mavlink.repeats import RepeatFilter
from sim.uav.aircraft import latlon_to_ne, ne_to_latlon, wrap
from sim.uav.autopilot import Autopilot, trim_log

PLANE_MODES = mavutil.mode_mapping_apm
"""ArduPlane custom_mode numbers -> names (pymavlink's table)."""
RC_MODES = {0, 2, 3, 4, 5, 6, 7}  # MANUAL, STABILIZE, TRAINING, ACRO, FBWA, FBWB, CRUISE
ITEM_REREQUEST = 0.25  # s, the mission protocol's item timeout
UPLOAD_CANCEL = 8.0  # s without an item: ArduPilot cancels the upload
RC_OVERRIDE_TIME = 3.0  # s, ArduPilot's default override timeout
REPEAT_WINDOW = 10.0
"""s (of the station's clock) a resent command may follow the previous send of it."""
MAX_ITEMS = 700
MAX_ALT = 10_000.0  # m: altitudes (take-off, items, repositions) beyond are refused
MAX_AIRSPEED = 100.0  # m/s
MAX_RADIUS = 10_000.0  # m
MAX_REMEMBERED = 1024  # (source, command) pairs whose last ACK is kept for resends

PARAMS: dict[str, float] = {
    "SYSID_THISMAV": 1,
    "ARMING_CHECK": 1,
    "TKOFF_ALT": 50.0,
    "AIRSPEED_CRUISE": 13.0,
    "WP_RADIUS": 50.0,
    "WP_LOITER_RAD": 60.0,
    "RTL_RADIUS": 0.0,
    "ALT_HOLD_RTL": 8000.0,
    "THR_FAILSAFE": 1,
    "THR_FS_VALUE": 950,
    "FS_SHORT_ACTN": 0,
    "FS_SHORT_TIMEOUT": 1.5,
    "FS_LONG_ACTN": 0,
    "FS_LONG_TIMEOUT": 5.0,
    "FS_GCS_ENABL": 0,
    "BATT_LOW_VOLT": 0.0,
    "BATT_CRT_VOLT": 0.0,
    "BATT_FS_LOW_ACT": 0,
    "BATT_FS_CRT_ACT": 0,
    "FENCE_ENABLE": 0,
    "FENCE_ALT_MIN": 0.0,
    "FENCE_ALT_MAX": 300.0,
    "RC_OVERRIDE_TIME": RC_OVERRIDE_TIME,
}
FAILSAFE_PARAMS = {
    "FS_GCS_ENABL",
    "FS_LONG_TIMEOUT",
    "BATT_LOW_VOLT",
    "BATT_CRT_VOLT",
    "BATT_FS_LOW_ACT",
    "BATT_FS_CRT_ACT",
    "FENCE_ENABLE",
    "FENCE_ALT_MIN",
    "FENCE_ALT_MAX",
}
DATA_STREAMS = {
    mav.MAV_DATA_STREAM_EXTENDED_STATUS: (
        mav.MAVLINK_MSG_ID_SYS_STATUS,
        mav.MAVLINK_MSG_ID_GPS_RAW_INT,
        mav.MAVLINK_MSG_ID_MISSION_CURRENT,
    ),
    mav.MAV_DATA_STREAM_POSITION: (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,),
    mav.MAV_DATA_STREAM_EXTRA1: (mav.MAVLINK_MSG_ID_ATTITUDE,),
    mav.MAV_DATA_STREAM_EXTRA2: (mav.MAVLINK_MSG_ID_VFR_HUD,),
}
READS = {
    mav.MAV_CMD_REQUEST_MESSAGE,
    mav.MAV_CMD_GET_HOME_POSITION,
    mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
}
"""Commands that only read (not in the ground-truth log)."""
NAV_COMMANDS = {
    mav.MAV_CMD_NAV_WAYPOINT,
    mav.MAV_CMD_NAV_LOITER_UNLIM,
    mav.MAV_CMD_NAV_LOITER_TURNS,
    mav.MAV_CMD_NAV_LOITER_TIME,
    mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    mav.MAV_CMD_NAV_LAND,
    mav.MAV_CMD_NAV_TAKEOFF,
}


def _int_param(x: float, lo: int = -(2**31), hi: int = 2**31 - 1) -> int | None:
    """A float command parameter that stands for an integer, or None if it cannot be one."""
    if not math.isfinite(x) or not lo <= x <= hi:
        return None
    return int(x)


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


def _latlon_ok(lat: float, lon: float) -> bool:
    return _finite(lat, lon) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0


NOT_A_NUMBER = "refused: parameter not a number the command can use"


@dataclass
class Executed:
    """A command the vehicle carried out (what tests count)."""

    t: float
    command: int
    params: tuple
    src: int
    confirmation: int
    result: int


class _Outbox:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))


class MavVehicle:
    """Translates MAVLink to an Autopilot; `receive(bytes, now)` and `tick(now)` return frames."""

    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap
        self.sysid = ap.addr
        self.out = _Outbox()
        self.mav = mav.MAVLink(self.out, srcSystem=self.sysid, srcComponent=1)
        self.mav.robust_parsing = True
        self.params = dict(PARAMS, SYSID_THISMAV=float(self.sysid))
        self.custom_mode = 0
        self.armed = False
        self.mission: list[Item] = []
        self.mission_seq = 0
        self.cruise = self.params["AIRSPEED_CRUISE"]
        self.executed: list[Executed] = []
        self.foreign = 0
        self.retransmissions = 0
        self.statustexts: list[tuple[float, str]] = []
        self.streams: dict[int, list[float]] = {mav.MAVLINK_MSG_ID_HEARTBEAT: [1.0, 0.0]}
        self._repeats = RepeatFilter()
        self._last: dict[tuple, tuple] = {}
        """(source, command) -> ((params, frame), time of its last send, ACK, reply, outcome
        state) of the last executed."""
        self.repeat_window = REPEAT_WINDOW
        """Simulated seconds after a command's last send that a resend counts as one of it."""
        self._rx: dict | None = None
        self._done_upload: tuple | None = None
        self._rc_time = -1.0
        self._ap_events = 0
        self._item_origin = (0.0, 0.0)
        self._boot = 0.0
        self._rx_time = 0.0
        self.truth: Callable[[dict], None] | None = None
        """Called with each ground-truth record (see the module docstring), or None."""
        self._noted_state: tuple[int, bool] = (self.custom_mode, self.armed)

    # --- output --------------------------------------------------------------------------
    def _send(self, msg) -> None:
        self.mav.send(msg)

    @property
    def duplicates(self) -> int:
        """Frames dropped as the radio's repeats."""
        return self._repeats.repeats

    def take(self) -> list[bytes]:
        frames, self.out.frames = self.out.frames, []
        return frames

    def text(self, now: float, text: str, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        self.statustexts.append((now, text))
        trim_log(self.statustexts)
        self._send(self.mav.statustext_encode(severity, text[:50].encode()))

    # --- ground truth --------------------------------------------------------------------
    def note(self, now: float, kind: str, **fields) -> None:
        """One ground-truth record; kind "state" only when the mode or arming changed."""
        if self.truth is None:
            return
        state = (self.custom_mode, self.armed)
        if kind == "state":
            if state == self._noted_state:
                return
            self._noted_state = state
            fields = {"mode": self.custom_mode, "armed": self.armed}
        self.truth({"t": round(now, 3), "sys": self.sysid, "kind": kind, **fields})

    # --- input ---------------------------------------------------------------------------
    def receive(self, data: bytes, now: float) -> list[bytes]:
        for m in self.mav.parse_buffer(data) or []:
            if m.get_type() == "BAD_DATA":
                continue
            if self._repeats.is_repeat(bytes(m.get_msgbuf()), now):
                continue  # the radio repeated a frame: same sequence and bytes
            self._handle(m, now)
        return self.take()

    def _for_me(self, m) -> bool:
        target = getattr(m, "target_system", 0)
        if target not in (0, self.sysid):
            self.foreign += 1
            return False
        return True

    def _handle(self, m, now: float) -> None:  # noqa: C901
        t = m.get_type()
        if t == "HEARTBEAT":
            if m.type == mav.MAV_TYPE_GCS:
                self.ap.last_rx = now  # the GCS failsafe watches the station's heartbeat
            return
        if not self._for_me(m):
            return
        src = (m.get_srcSystem(), m.get_srcComponent())
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            self._command_msg(m, src, now)
        elif t == "SET_MODE":
            result = self._set_plane_mode(int(m.custom_mode), now)
            self.note(now, "set_mode", mode=int(m.custom_mode), result=result)
            self.note(now, "state")
            self._ack(mav.MAVLINK_MSG_ID_SET_MODE, result, src)
        elif t == "PARAM_REQUEST_LIST":
            for i, name in enumerate(self.params):
                self._param_value(name, i)
        elif t == "PARAM_REQUEST_READ":
            names = list(self.params)
            name = m.param_id if m.param_index < 0 else None
            if name is None and 0 <= m.param_index < len(names):
                name = names[m.param_index]
            if name in self.params:
                self._param_value(name)
        elif t == "PARAM_SET":
            if not math.isfinite(m.param_value):  # ArduPilot ignores NaN and inf values too
                return
            if m.param_id in self.params:  # ArduPilot ignores unknown names: no PARAM_VALUE
                self.params[m.param_id] = float(m.param_value)
                self.note(now, "param", name=m.param_id, value=float(m.param_value))
                self._param_changed(m.param_id, now)
                self._param_value(m.param_id)
        elif t == "RC_CHANNELS_OVERRIDE":
            self._rc_override(m, now)
        elif t == "REQUEST_DATA_STREAM":
            ids = (
                [i for group in DATA_STREAMS.values() for i in group]
                if m.req_stream_id == mav.MAV_DATA_STREAM_ALL
                else DATA_STREAMS.get(m.req_stream_id, ())
            )
            for msg_id in ids:
                on = m.start_stop and m.req_message_rate > 0  # rate 0: stop, as ArduPilot
                self._set_interval(msg_id, 1.0 / m.req_message_rate if on else -1)
        elif t.startswith("MISSION_"):
            self._mission_msg(t, m, src, now)

    # --- commands ------------------------------------------------------------------------
    def _command_msg(self, m, src: tuple[int, int], now: float) -> None:
        self._rx_time = now
        if m.get_type() == "COMMAND_INT":
            params = (m.param1, m.param2, m.param3, m.param4, m.x / 1e7, m.y / 1e7, m.z)
            frame, confirmation = m.frame, 0
        else:
            params = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
            frame, confirmation = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.confirmation
        key = (src, m.command)
        last = self._last.get(key)
        again = confirmation > 0 or m.get_type() == "COMMAND_INT"
        if (
            again
            and last is not None
            and last[0] == (params, frame)
            and now - last[1] < self.repeat_window
            and last[4] == self._outcome_state()
        ):
            self.retransmissions += 1
            self._last[key] = (last[0], now, *last[2:])  # the window runs from the last send
            self._send(last[2])
            if last[3] is not None:
                last[3]()  # a requested message: sending it again is a read
            if m.command not in READS:
                self.note(now, "cached", command=m.command, confirmation=confirmation)
            return
        result, after = self._command(m.command, params, frame, now)
        self.executed.append(Executed(now, m.command, params, src[0], confirmation, result))
        trim_log(self.executed)  # bounded: polls are commands too
        if m.command not in READS:
            self.note(now, "command", command=m.command, params=[round(p, 7) for p in params],
                      confirmation=confirmation, result=result)  # fmt: skip
        self.note(now, "state")
        ack = self._ack(m.command, result, src)
        self._last[key] = ((params, frame), now, ack, after, self._outcome_state())
        if len(self._last) > MAX_REMEMBERED:  # bounded against any number of sources
            del self._last[next(iter(self._last))]
        if after is not None:
            after()

    def _outcome_state(self) -> tuple:
        """What a command's outcome depends on: a resend is answered from the cached ACK only
        while this is as the command left it (else another session's old ACK for the same
        parameters, a refusal say, would answer a new command)."""
        ap = self.ap
        return (self.custom_mode, self.armed, ap.home_set, ap.home_latlon,
                ap.aircraft.pressure_zeroed, len(self.mission))  # fmt: skip

    def _ack(self, command: int, result: int, src: tuple[int, int]):
        ack = self.mav.command_ack_encode(command, result, 0, 0, src[0], src[1])
        self._send(ack)
        return ack

    def _refused(self, now: float, reason: str | None, result: int = mav.MAV_RESULT_DENIED):
        if reason is None:
            return mav.MAV_RESULT_ACCEPTED
        self.text(now, reason, mav.MAV_SEVERITY_WARNING)
        return result

    def _command(self, cmd: int, p: tuple, frame: int, now: float):  # noqa: C901
        """(MAV_RESULT, callable sending the reply message after the ACK or None)."""
        ac, ap = self.ap.aircraft, self.ap
        r_ok = mav.MAV_RESULT_ACCEPTED
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(p[0] >= 0.5, now, force=p[1] == 21196), None
        if cmd == mav.MAV_CMD_PREFLIGHT_CALIBRATION:
            if self.armed or not ac.on_ground:
                return self._refused(now, "refused: cannot zero pressure while airborne"), None
            if p[2] == 1 or p[5] == 2:
                ac.zero_pressure()
                self.text(now, "Barometer calibration complete")
            return r_ok, None
        if cmd == mav.MAV_CMD_RUN_PREARM_CHECKS:
            for reason in self.prearm_failures():
                self.text(now, f"PreArm: {reason}", mav.MAV_SEVERITY_CRITICAL)
            return r_ok, None
        if cmd == mav.MAV_CMD_DO_SET_HOME:
            if p[0] == 1:
                if not ac.gps_fix:
                    reason = "refused: no GPS fix, home not set"
                    return self._refused(now, reason, mav.MAV_RESULT_FAILED), None
                ap.home_latlon = ac.gps_latlon()
            elif not _latlon_ok(p[4], p[5]):
                return self._refused(now, "refused: home not a valid position"), None
            else:
                ap.home_latlon = (p[4], p[5])
            ap.home_set = True
            return r_ok, self._home_position
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            base, custom = _int_param(p[0]), _int_param(p[1])
            if base is None or custom is None:
                return self._refused(now, NOT_A_NUMBER), None
            if not base & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return self._refused(now, "refused: only custom modes"), None
            return self._set_plane_mode(custom, now), None
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            if math.isinf(p[6]) or p[6] > MAX_ALT:
                return self._refused(now, "refused: take-off altitude out of range"), None
            if p[6] > 0:
                self.params["TKOFF_ALT"] = float(p[6])
            return self._set_plane_mode(13, now), None
        if cmd == mav.MAV_CMD_DO_LAND_START:
            for item in self.mission:
                if item.command in (mav.MAV_CMD_DO_LAND_START, mav.MAV_CMD_NAV_LAND):
                    return self._start_auto(item.seq, now), None
            return self._refused(now, "refused: no landing sequence", mav.MAV_RESULT_FAILED), None
        if cmd == mav.MAV_CMD_MISSION_START:
            first = _int_param(p[0])
            if first is None:
                return self._refused(now, NOT_A_NUMBER), None
            return self._start_auto(max(first, 1), now), None
        if cmd == mav.MAV_CMD_DO_REPOSITION:
            return self._reposition(p, frame, now), None
        if cmd == mav.MAV_CMD_DO_CHANGE_SPEED:
            if math.isinf(p[1]) or p[1] > MAX_AIRSPEED:
                return self._refused(now, "refused: speed out of range"), None
            if p[1] > 0:
                self.cruise = float(p[1])
            return r_ok, None
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            msg_id = _int_param(p[0])
            if msg_id is None:
                return self._refused(now, NOT_A_NUMBER), None
            return self._request(msg_id, now)
        if cmd == mav.MAV_CMD_GET_HOME_POSITION:
            return self._request(mav.MAVLINK_MSG_ID_HOME_POSITION, now)
        if cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return self._request(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, now)
        if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id = _int_param(p[0])
            if msg_id is None or math.isnan(p[1]):
                return self._refused(now, NOT_A_NUMBER), None
            if self._message(msg_id, now) is None and msg_id != mav.MAVLINK_MSG_ID_HOME_POSITION:
                return mav.MAV_RESULT_UNSUPPORTED, None
            self._set_interval(msg_id, p[1] / 1e6 if p[1] > 0 else p[1])
            return r_ok, None
        return mav.MAV_RESULT_UNSUPPORTED, None

    def _request(self, msg_id: int, now: float):
        """A read: the message is made when sent, so a resend answered from the cached ACK
        reads the state of now, not that of the first send."""
        if self._message(msg_id, now) is None:
            known = msg_id == mav.MAVLINK_MSG_ID_HOME_POSITION
            return (mav.MAV_RESULT_FAILED if known else mav.MAV_RESULT_UNSUPPORTED), None

        def send() -> None:
            msg = self._message(msg_id, self._rx_time)
            if msg is not None:
                self._send(msg)

        return mav.MAV_RESULT_ACCEPTED, send

    def _set_interval(self, msg_id: int, interval: float) -> None:
        """interval s; -1 stops the stream, 0 restores the default (off but HEARTBEAT)."""
        if interval > 0:
            self.streams[msg_id] = [interval, 0.0]
        elif msg_id != mav.MAVLINK_MSG_ID_HEARTBEAT or interval < 0:
            self.streams.pop(msg_id, None)
        else:
            self.streams[msg_id] = [1.0, 0.0]

    def prearm_failures(self) -> list[str]:
        ac = self.ap.aircraft
        fails = []
        if not ac.gps_fix:
            fails.append("GPS: no fix")
        bad = [s.name.lower() for s in P.Sensor if not ac.sensor_bits() >> int(s) & 1]
        if bad:
            fails.append("sensors unhealthy: " + ", ".join(bad))
        low, crit = self.params["BATT_LOW_VOLT"], self.params["BATT_CRT_VOLT"]
        if low > 0 and crit > 0 and crit >= low:
            fails.append("Battery: critical voltage not below low voltage")
        return fails

    def _arm(self, arm: bool, now: float, force: bool = False) -> int:
        ac = self.ap.aircraft
        if not arm:
            if not ac.on_ground and not force:
                return self._refused(now, "refused: disarm while airborne")
            self.armed = False
            self.text(now, "Throttle disarmed")
            return mav.MAV_RESULT_ACCEPTED
        fails = [] if force or not self.params["ARMING_CHECK"] else self.prearm_failures()
        if fails:
            for reason in fails:
                self.text(now, f"PreArm: {reason}", mav.MAV_SEVERITY_CRITICAL)
            return mav.MAV_RESULT_FAILED
        self.armed = True
        self.text(now, "Throttle armed")
        return mav.MAV_RESULT_ACCEPTED

    # --- modes ---------------------------------------------------------------------------
    def _here_wp(self, slot: int, kind: int, alt: float, radius: float) -> P.Waypoint:
        lat, lon = self.ap.aircraft.true_latlon()
        return P.Waypoint(slot, 0, kind, alt, self.cruise, lat, lon, radius)

    def _set_plane_mode(self, mode: int, now: float) -> int:
        ap, ac = self.ap, self.ap.aircraft
        if mode not in PLANE_MODES:
            return self._refused(now, f"refused: unknown mode {mode}")
        refuse: str | None = None
        if mode in RC_MODES:
            refuse = ap._set_mode(Mode.MANUAL, now)
        elif mode == 10:
            return self._start_auto(max(self.mission_seq, 1), now)
        elif mode == 11:
            refuse = ap._set_mode(Mode.HOME, now)
        elif mode in (1, 12):
            refuse = ap._set_mode(Mode.LOITER, now)
        elif mode == 13:
            refuse = self._takeoff(self.params["TKOFF_ALT"], now)
        elif mode == 15:
            if ac.on_ground:
                refuse = "refused: on the ground, take off first"
            else:
                radius = self.params["WP_LOITER_RAD"]
                ap.goto_wp = self._here_wp(P.WpSlot.GOTO, P.WpKind.LOITER, ac.h, radius)
                ap.target_ne = None
                refuse = ap._set_mode(Mode.NAV, now)
        else:
            refuse = f"refused: mode {PLANE_MODES[mode]} not simulated"
        if refuse is None:
            self.custom_mode = mode
        return self._refused(now, refuse)

    def _takeoff(self, alt: float, now: float) -> str | None:
        if not self.armed:
            return "refused: disarmed, arm first"
        ap = self.ap
        ap.takeoff_wp = self._here_wp(P.WpSlot.TAKEOFF, P.WpKind.TAKEOFF, alt, 60.0)
        return ap._set_mode(Mode.TAKEOFF, now)

    def _start_auto(self, seq: int, now: float) -> int:
        if len(self.mission) <= 1:
            return self._refused(now, "refused: navigation without waypoints")
        if seq >= len(self.mission):
            return self._refused(now, f"refused: no mission item {seq}")
        refuse = self._start_item(seq, now)
        if refuse is None:
            self.custom_mode = 10
        return self._refused(now, refuse)

    def _start_item(self, seq: int, now: float) -> str | None:  # noqa: C901
        """Point the autopilot at mission item `seq` (skipping DO items)."""
        ap, ac = self.ap, self.ap.aircraft
        jumps = 0
        while seq < len(self.mission) and self.mission[seq].command not in NAV_COMMANDS:
            item = self.mission[seq]
            if item.command == mav.MAV_CMD_DO_CHANGE_SPEED and item.param2 > 0:
                self.cruise = item.param2
            if item.command == mav.MAV_CMD_DO_LAND_START and ap.failsafe is not None:
                # the altitude fence is off for the landing (ArduPlane's FENCE_AUTOENABLE)
                off = ap.failsafe.enabled & ~(1 << P.Failsafe.ALTITUDE)
                ap.failsafe = dataclasses.replace(ap.failsafe, enabled=off)
            if item.command == mav.MAV_CMD_DO_JUMP and jumps < len(self.mission):
                jumps += 1  # repeats forever (the repeat count is not simulated)
                seq = int(item.param1)
                continue
            seq += 1
        if seq >= len(self.mission):
            self.text(now, "Mission complete, changing mode to RTL")
            self.mission_seq = 0
            refuse = ap._set_mode(Mode.HOME, now) if ap.home_set else ap._set_mode(Mode.LOITER, now)
            self.custom_mode = 11 if ap.mode == Mode.HOME else 12
            return refuse
        item = self.mission[seq]
        lat, lon = item.x / 1e7, item.y / 1e7
        alt = self._rel_alt(item.frame, item.z)
        cmd = item.command
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            refuse = self._takeoff(alt, now) if ac.on_ground or ap.mode != Mode.TAKEOFF else None
        elif cmd == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            refuse = ap._set_mode(Mode.HOME, now)
        elif cmd == mav.MAV_CMD_NAV_LAND:
            touch = latlon_to_ne(lat, lon, ac.home)
            bearing = math.atan2(ac.e - touch[1], ac.n - touch[0])
            radius = self.params["WP_LOITER_RAD"]
            rally = ne_to_latlon(
                touch[0] + 2.4 * radius * math.cos(bearing),
                touch[1] + 2.4 * radius * math.sin(bearing),
                ac.home,
            )
            ap.landing_wp = P.Waypoint(
                P.WpSlot.LANDING, 0, P.WpKind.LANDING, 0.0, self.cruise, lat, lon, radius,
                1.5, 15.0, rally[0], rally[1],
            )  # fmt: skip
            refuse = ap._set_mode(Mode.LAND, now)
        else:
            loiter = cmd != mav.MAV_CMD_NAV_WAYPOINT
            radius = item.param3 if loiter and item.param3 else self.params["WP_RADIUS"]
            kind = P.WpKind.LOITER if loiter else P.WpKind.WAYPOINT
            ap.goto_wp = P.Waypoint(P.WpSlot.GOTO, seq, kind, alt, self.cruise, lat, lon, radius)
            ap.target_ne = None
            refuse = None if ap.mode == Mode.NAV else ap._set_mode(Mode.NAV, now)
        if refuse is None:
            self.mission_seq = seq
            self._item_origin = (ac.n, ac.e)
        return refuse

    def _rel_alt(self, frame: int, z: float) -> float:
        relative = (
            mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
            mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            mav.MAV_FRAME_MISSION,
        )
        return z if frame in relative else z - self.ap.aircraft.field_elev

    def _reposition(self, p: tuple, frame: int, now: float) -> int:
        ap, ac = self.ap, self.ap.aircraft
        flags = _int_param(p[1])
        lat, lon = p[4], p[5]
        keep = math.isnan(lat) or math.isnan(lon)  # NaN: the current target's position
        if flags is None or not keep and not _latlon_ok(lat, lon):
            return self._refused(now, "refused: not a valid position")
        # NaN altitude, speed or radius: keep the current one (NaN compares false)
        if abs(p[6]) > MAX_ALT or abs(p[0]) > MAX_AIRSPEED or abs(p[2]) > MAX_RADIUS:
            return self._refused(now, "refused: altitude, radius or speed out of range")
        if self.custom_mode != 15:
            if not flags & mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
                return self._refused(now, "refused: not in GUIDED")
            result = self._set_plane_mode(15, now)
            if result != mav.MAV_RESULT_ACCEPTED:
                return result
        if keep:
            wp = ap.goto_wp
            lat, lon = (wp.lat, wp.lon) if wp is not None else ac.true_latlon()
        alt = ac.h if math.isnan(p[6]) else self._rel_alt(frame, p[6])
        radius = p[2] if p[2] > 0 else self.params["WP_LOITER_RAD"]
        va = p[0] if p[0] > 0 else self.cruise
        ap.goto_wp = P.Waypoint(P.WpSlot.GOTO, 0, P.WpKind.LOITER, alt, va, lat, lon, radius)
        ap.target_ne = None
        return mav.MAV_RESULT_ACCEPTED

    # --- parameters and RC ---------------------------------------------------------------
    def _param_value(self, name: str, index: int | None = None) -> None:
        names = list(self.params)
        idx = names.index(name) if index is None else index
        self._send(
            self.mav.param_value_encode(
                name.encode(), self.params[name], mav.MAV_PARAM_TYPE_REAL32, len(names), idx
            )
        )

    def _param_changed(self, name: str, now: float) -> None:
        p = self.params
        if name == "AIRSPEED_CRUISE":
            self.cruise = p[name]
        if name not in FAILSAFE_PARAMS:
            return
        F = P.Failsafe
        enabled = 0
        if p["FS_GCS_ENABL"] >= 1:
            enabled |= 1 << F.COMM_LOSS
        if p["BATT_LOW_VOLT"] > 0 and p["BATT_FS_LOW_ACT"]:
            enabled |= 1 << F.LOW_BATTERY
        if p["BATT_CRT_VOLT"] > 0 and p["BATT_FS_CRT_ACT"]:
            enabled |= 1 << F.CRITICAL_BATTERY
        if p["FENCE_ENABLE"] >= 1:
            enabled |= 1 << F.ALTITUDE
        self.ap.failsafe = P.FailsafeConfig(
            enabled=enabled,
            comm_timeout_ds=round(p["FS_LONG_TIMEOUT"] * 10),
            low_battery_cv=round(p["BATT_LOW_VOLT"] * 100),
            critical_battery_cv=round(p["BATT_CRT_VOLT"] * 100),
            alt_min_m=round(p["FENCE_ALT_MIN"]),
            alt_max_m=round(p["FENCE_ALT_MAX"]),
        )
        self.ap.last_rx = max(self.ap.last_rx, now)

    def _rc_override(self, m, now: float) -> None:
        def pct(pwm: int, centre: float, span: float, lo: int) -> int | None:
            if pwm in (0, 65535):
                return None
            return max(lo, min(100, round((pwm - centre) / span)))

        rc = self.ap.rc
        values = (
            pct(m.chan1_raw, 1500, 5, -100),
            pct(m.chan2_raw, 1500, 5, -100),
            pct(m.chan3_raw, 1000, 10, 0),
            pct(m.chan4_raw, 1500, 5, -100),
        )
        old = (rc.aileron, rc.elevator, rc.throttle, rc.rudder)
        self.ap.rc = P.RcSticks(*(o if v is None else v for v, o in zip(values, old, strict=True)))
        self._rc_time = now

    # --- mission protocol ----------------------------------------------------------------
    def _mission_ack(self, src, result: int, mission_type: int = 0) -> None:
        self._send(self.mav.mission_ack_encode(src[0], src[1], result, mission_type))

    def _request_item(self, now: float) -> None:
        rx = self._rx
        assert rx is not None
        rx["asked"] = now
        src = rx["src"]
        self._send(self.mav.mission_request_int_encode(src[0], src[1], rx["expected"], 0))

    def _home_item(self) -> Item:
        ac = self.ap.aircraft
        lat, lon = self.ap.home_latlon or ac.true_latlon()
        return Item(0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, x=round(lat * 1e7),
                    y=round(lon * 1e7), z=ac.field_elev)  # fmt: skip

    @staticmethod
    def _item_ok(m) -> bool:
        """An item the vehicle can fly: numbers where it uses them (param4, yaw, may be NaN),
        a position on the globe, an altitude and radius in range, a jump within the list."""
        lat, lon = (m.x, m.y) if m.get_type() == "MISSION_ITEM" else (m.x / 1e7, m.y / 1e7)
        return (
            _finite(m.param1, m.param2, m.param3, m.z)
            and _latlon_ok(lat, lon)
            and abs(m.z) <= MAX_ALT
            and abs(m.param3) <= MAX_RADIUS
            and (m.command != mav.MAV_CMD_DO_JUMP or 0 <= m.param1 < MAX_ITEMS)
            and (m.command != mav.MAV_CMD_DO_CHANGE_SPEED or m.param2 <= MAX_AIRSPEED)
        )

    def _mission_msg(self, t: str, m, src, now: float) -> None:  # noqa: C901
        mtype = getattr(m, "mission_type", 0)
        if t == "MISSION_COUNT":
            if mtype != mav.MAV_MISSION_TYPE_MISSION:
                self._mission_ack(src, mav.MAV_MISSION_UNSUPPORTED, mtype)
            elif m.count == 0:
                self.mission, self.mission_seq = [], 0
                self.note(now, "mission", items=[])
                self._mission_ack(src, mav.MAV_MISSION_ACCEPTED)
            elif m.count > MAX_ITEMS:
                self._mission_ack(src, mav.MAV_MISSION_NO_SPACE)
            else:
                self._rx = {"src": src, "count": m.count, "items": [], "expected": 0, "last": now}
                self._request_item(now)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if not self._item_ok(m):
                self._mission_ack(src, mav.MAV_MISSION_INVALID, mtype)
                return
            if m.current == 2:  # a guided target
                ok = self._reposition(
                    (m.param1, 0, 0, 0, Item.from_msg(m).x / 1e7, Item.from_msg(m).y / 1e7, m.z),
                    m.frame,
                    now,
                )
                result = mav.MAV_MISSION_ACCEPTED if ok == mav.MAV_RESULT_ACCEPTED else 1
                self._mission_ack(src, result)
                return
            rx = self._rx
            if rx is None or rx["src"] != src:
                done = self._done_upload
                if done and done[0] == src and m.seq == done[1] - 1:
                    self._mission_ack(src, mav.MAV_MISSION_ACCEPTED)  # our ACK was lost
                return
            if m.seq != rx["expected"]:
                if m.seq > rx["expected"]:
                    self._request_item(now)
                return
            rx["items"].append(Item.from_msg(m))
            rx["expected"] += 1
            rx["last"] = now
            if rx["expected"] < rx["count"]:
                self._request_item(now)
                return
            self.mission = rx["items"]
            self.note(now, "mission", items=[[i.command, i.x, i.y, round(i.z, 3)]
                                             for i in self.mission])  # fmt: skip
            self._done_upload = (src, rx["count"])
            self._rx = None
            if not 0 < self.mission_seq < len(self.mission):
                self.mission_seq = min(1, len(self.mission) - 1)
            self._mission_ack(src, mav.MAV_MISSION_ACCEPTED)
        elif t == "MISSION_REQUEST_LIST":
            n = max(len(self.mission), 1) if mtype == mav.MAV_MISSION_TYPE_MISSION else 0
            self._send(self.mav.mission_count_encode(src[0], src[1], n, mtype))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            items = self.mission or [self._home_item()]
            if mtype != mav.MAV_MISSION_TYPE_MISSION or not 0 <= m.seq < len(items):
                self._mission_ack(src, mav.MAV_MISSION_INVALID_SEQUENCE, mtype)
                return
            it = self._home_item() if m.seq == 0 else items[m.seq]
            if t == "MISSION_REQUEST_INT":
                self._send(self.mav.mission_item_int_encode(
                    src[0], src[1], it.seq, it.frame, it.command, int(it.seq == self.mission_seq),
                    it.autocontinue, it.param1, it.param2, it.param3, it.param4, it.x, it.y,
                    it.z, 0,
                ))  # fmt: skip
            else:
                self._send(self.mav.mission_item_encode(
                    src[0], src[1], it.seq, it.frame, it.command, int(it.seq == self.mission_seq),
                    it.autocontinue, it.param1, it.param2, it.param3, it.param4, it.x / 1e7,
                    it.y / 1e7, it.z, 0,
                ))  # fmt: skip
        elif t == "MISSION_CLEAR_ALL":
            self.mission, self.mission_seq = [], 0
            self.note(now, "mission", items=[])
            self._mission_ack(src, mav.MAV_MISSION_ACCEPTED, mtype)
        elif t == "MISSION_SET_CURRENT":
            if 0 < m.seq < len(self.mission):
                self.mission_seq = m.seq
                if self.custom_mode == 10:
                    self._start_item(m.seq, now)
            self._send(self._message(mav.MAVLINK_MSG_ID_MISSION_CURRENT, now))

    # --- time ----------------------------------------------------------------------------
    def physics(self, dt: float, now: float) -> None:
        """One physics step: failsafes, guidance (only when armed or flying), the aircraft."""
        ap, ac = self.ap, self.ap.aircraft
        if self._rc_time >= 0 and now - self._rc_time > self.params["RC_OVERRIDE_TIME"]:
            ap.rc = P.RcSticks(0, 0, 0, 0)
            self._rc_time = -1.0
        ap.check_failsafes(now)
        controls = ap.control(now) if self.armed or not ac.on_ground else (0.0, 0.0, 0.0, 0.0)
        ac.step(dt, *controls)
        self._follow_autopilot(now)
        if self.custom_mode == 10:
            self._auto_progress(now)

    def _follow_autopilot(self, now: float) -> None:
        """Mode changes the autopilot made itself (failsafes) become ArduPlane modes."""
        ap = self.ap
        for _, text in ap.events[self._ap_events :]:
            if "failsafe" in text or "landing" in text:
                self.text(now, text, mav.MAV_SEVERITY_WARNING)
        self._ap_events = len(ap.events)
        own = {Mode.HOME: 11, Mode.LOITER: 12, Mode.MANUAL: 0}
        if (
            ap.mode in own
            and self.custom_mode not in (own[ap.mode], 1)
            and not (ap.mode == Mode.MANUAL and self.custom_mode in RC_MODES)
        ):
            self.custom_mode = own[ap.mode]
        if ap.mode == Mode.LAND and self.custom_mode != 10:
            self.custom_mode = 10
        if ap.mode == Mode.LAND and ap.aircraft.on_ground and self.armed:
            self.armed = False
            self.text(now, "Landed, throttle disarmed")

    def _auto_progress(self, now: float) -> None:
        ac = self.ap.aircraft
        if not 0 < self.mission_seq < len(self.mission):
            return
        item = self.mission[self.mission_seq]
        cmd = item.command
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            reached = not ac.on_ground and ac.h >= self._rel_alt(item.frame, item.z) - 2.0
        elif cmd == mav.MAV_CMD_NAV_WAYPOINT:
            tn, te = latlon_to_ne(item.x / 1e7, item.y / 1e7, ac.home)
            on, oe = self._item_origin
            passed = (ac.n - tn) * (tn - on) + (ac.e - te) * (te - oe) >= 0
            reached = math.hypot(ac.n - tn, ac.e - te) <= self.params["WP_RADIUS"] or passed
        else:
            reached = False
        if reached:
            self._send(self.mav.mission_item_reached_encode(self.mission_seq))
            self._start_item(self.mission_seq + 1, now)

    def tick(self, now: float) -> list[bytes]:
        """Streams due at `now` and the upload's re-requests; returns the frames to send."""
        self.note(now, "state")  # what the autopilot changed itself (take-off done, landed)
        rx = self._rx
        if rx is not None:
            if now - rx["last"] > UPLOAD_CANCEL:
                self._mission_ack(rx["src"], mav.MAV_MISSION_OPERATION_CANCELLED)
                self._rx = None
            elif now - rx["asked"] >= ITEM_REREQUEST:
                self._request_item(now)
        for msg_id, slot in list(self.streams.items()):
            if now >= slot[1]:
                slot[1] = max(slot[1] + slot[0], now)
                msg = self._message(msg_id, now)
                if msg is not None:
                    self._send(msg)
        return self.take()

    # --- messages ------------------------------------------------------------------------
    def _home_position(self) -> None:
        msg = self._message(mav.MAVLINK_MSG_ID_HOME_POSITION, 0.0)
        if msg is not None:
            self._send(msg)

    def sensors(self) -> tuple[int, int, int]:
        """SYS_STATUS (present, enabled, health) from the autopilot's sensor tests."""
        S = mav
        bits = {
            P.Sensor.GYROS: S.MAV_SYS_STATUS_SENSOR_3D_GYRO,
            P.Sensor.ACCELEROMETERS: S.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
            P.Sensor.ABS_PRESSURE: S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
            P.Sensor.DIFF_PRESSURE: S.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE,
            P.Sensor.GPS: S.MAV_SYS_STATUS_SENSOR_GPS,
            P.Sensor.ATTITUDE: S.MAV_SYS_STATUS_AHRS,
        }
        present = S.MAV_SYS_STATUS_PREARM_CHECK | S.MAV_SYS_STATUS_GEOFENCE
        for flag in bits.values():
            present |= flag
        good = self.ap.aircraft.sensor_bits()
        health = S.MAV_SYS_STATUS_GEOFENCE
        for bit, flag in bits.items():
            if good >> int(bit) & 1:
                health |= flag
        if not self.ap.aircraft.pressure_zeroed:  # ArduPilot: "Baro: not healthy" until calibrated
            health &= ~S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        if not self.prearm_failures():
            health |= S.MAV_SYS_STATUS_PREARM_CHECK
        return present, present, health

    def _message(self, msg_id: int, now: float):  # noqa: C901
        """The message `msg_id` as of now, or None if this vehicle cannot produce it."""
        ap, ac, m = self.ap, self.ap.aircraft, self.mav
        boot_ms = int(now * 1000) & 0xFFFFFFFF
        if msg_id == mav.MAVLINK_MSG_ID_HEARTBEAT:
            base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
            if self.armed:
                base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
            state = mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY
            return m.heartbeat_encode(mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                      base, self.custom_mode, state, 3)  # fmt: skip
        if msg_id == mav.MAVLINK_MSG_ID_SYS_STATUS:
            present, enabled, health = self.sensors()
            volts = ac.battery_voltage()
            return m.sys_status_encode(present, enabled, health, 100, round(volts * 1000),
                                       round(ac.current * 100), round(ac.soc * 100), 0, 0, 0, 0,
                                       0, 0)  # fmt: skip
        if msg_id == mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon = ac.gps_latlon() if ac.gps_fix else (0.0, 0.0)
            vn, ve = ac.vg * math.cos(ac.chi), ac.vg * math.sin(ac.chi)
            climb = ac.va * math.sin(ac.gamma)
            return m.global_position_int_encode(
                boot_ms, round(lat * 1e7), round(lon * 1e7), round((ac.field_elev + ac.h) * 1000),
                round(ac.h * 1000), round(vn * 100), round(ve * 100), round(-climb * 100),
                round(math.degrees(ac.chi) * 100) % 36000,
            )  # fmt: skip
        if msg_id == mav.MAVLINK_MSG_ID_GPS_RAW_INT:
            lat, lon = ac.gps_latlon() if ac.gps_fix else (0.0, 0.0)
            fix = 3 if ac.gps_fix else 0
            return m.gps_raw_int_encode(
                int(now * 1e6), fix, round(lat * 1e7), round(lon * 1e7),
                round(ac.gps_alt_msl() * 1000), 120, 150, round(ac.vg * 100),
                round(math.degrees(ac.chi) * 100) % 36000, 9 if ac.gps_fix else 0,
            )  # fmt: skip
        if msg_id == mav.MAVLINK_MSG_ID_ATTITUDE:
            return m.attitude_encode(boot_ms, ac.phi, ac.gamma, wrap(ac.psi), 0.0, 0.0, 0.0)
        if msg_id == mav.MAVLINK_MSG_ID_VFR_HUD:
            return m.vfr_hud_encode(ac.measured_airspeed(), ac.vg,
                                    round(math.degrees(ac.psi)) % 360, round(ac.throttle * 100),
                                    ac.field_elev + ac.h, ac.va * math.sin(ac.gamma))  # fmt: skip
        if msg_id == mav.MAVLINK_MSG_ID_HOME_POSITION:
            if not ap.home_set or ap.home_latlon is None:
                return None
            lat, lon = ap.home_latlon
            return m.home_position_encode(round(lat * 1e7), round(lon * 1e7),
                                          round(ac.field_elev * 1000), 0, 0, 0, [1, 0, 0, 0],
                                          0, 0, 0)  # fmt: skip
        if msg_id == mav.MAVLINK_MSG_ID_MISSION_CURRENT:
            total = max(len(self.mission) - 1, 0)
            return m.mission_current_encode(self.mission_seq, total)
        if msg_id == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (
                mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            )
            return m.autopilot_version_encode(caps, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                              0, 0, self.sysid)  # fmt: skip
        return None
