"""MAVLink ground-station client: acknowledged operations per aircraft, polling, link state.

- The client is a ground station (system 255, component 190) and sends HEARTBEAT at 1 Hz.
- Aircraft are found by system id; each one's HEARTBEAT (component 1) gives its link state:
  "unknown" before the first, "lost" after `LINK_TIMEOUT` without one (4-5 missed beats).
- Operations for one aircraft run one at a time, in order (FIFO), each ending acknowledged or
  failed with the reason within a bounded time: commands by COMMAND_ACK, parameter sets by the
  echoed PARAM_VALUE, reads by the message asked for, missions by the mission protocol
  (timeouts 1.5 s, items 0.25 s, 5 retries, as the MAVLink specification gives them).
- A command is resent on timeout (with `confirmation` incremented) only when repeating it
  cannot change the outcome (`IDEMPOTENT`); any other is sent once and fails "not resent".
  After a command was resent or failed, the next of the same id waits one timeout, so that a
  late ACK of the old one is not credited to it (ACKs name only the command id); a frame
  repeated byte for byte within `repeats.REPEAT_HORIZON` (a radio's duplicate) is dropped.
- Polled telemetry: MAV_CMD_REQUEST_MESSAGE for each of `POLLED` per aircraft per period
  (2 Hz by default), asked once more half a period later for what has not arrived.
- Every message received is counted and, with `tlog=`, written to a `.tlog`.

`service(now)` does all the work, so tests can drive the client from simulated time; `start()`
runs it in a thread on the wall clock.
"""

from __future__ import annotations

import collections
import enum
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from drivers.mavlink.mission import MissionItem
from drivers.mavlink.repeats import RepeatFilter
from drivers.mavlink.tlog import TlogWriter

GCS_SYSTEM = 255
GCS_COMPONENT = mav.MAV_COMP_ID_MISSIONPLANNER  # 190
AUTOPILOT_COMPONENT = 1
LINK_TIMEOUT = 5.0
HEARTBEAT_PERIOD = 1.0
MISSION_TIMEOUT = 1.5
ITEM_TIMEOUT = 0.25
MISSION_RETRIES = 5
POLLED = (
    mav.MAVLINK_MSG_ID_ATTITUDE,
    mav.MAVLINK_MSG_ID_VFR_HUD,
    mav.MAVLINK_MSG_ID_SYS_STATUS,
    mav.MAVLINK_MSG_ID_MISSION_CURRENT,
    mav.MAVLINK_MSG_ID_HOME_POSITION,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
)
"""Asked each poll period; the position fix last, so that the fix that ends a station's
telemetry cycle comes after the rest of it (HOME_POSITION: a station that joins late learns
the home, which an aircraft without one does not send)."""
IDEMPOTENT = {
    # a repeat sets the same state again
    mav.MAV_CMD_DO_SET_MODE,
    mav.MAV_CMD_COMPONENT_ARM_DISARM,
    mav.MAV_CMD_DO_REPOSITION,
    mav.MAV_CMD_DO_CHANGE_SPEED,
    mav.MAV_CMD_SET_MESSAGE_INTERVAL,
    # reads and checks
    mav.MAV_CMD_REQUEST_MESSAGE,
    mav.MAV_CMD_GET_HOME_POSITION,
    mav.MAV_CMD_RUN_PREARM_CHECKS,
    mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    # accepted only disarmed on the ground: a repeat seconds later measures the same pressure
    mav.MAV_CMD_PREFLIGHT_CALIBRATION,
}
"""Commands resent on timeout. DO_SET_HOME counts only with explicit coordinates (param1 0):
"here" (param1 1) moves with the aircraft. NAV_TAKEOFF, DO_LAND_START, MISSION_START and
anything unknown restart a sequence if repeated, so they are sent once."""


def command_name(cmd: int) -> str:
    entry = mav.enums["MAV_CMD"].get(cmd)
    return entry.name if entry is not None else f"command {cmd}"


def _enum_name(enum: str, value: int) -> str:
    entry = mav.enums[enum].get(value)
    return entry.name if entry is not None else f"{enum} {value}"


def idempotent(command: int, params: Sequence[float]) -> bool:
    if command == mav.MAV_CMD_DO_SET_HOME:
        return params[0] == 0
    return command in IDEMPOTENT


class OpState(enum.Enum):
    QUEUED = "queued"
    PENDING = "pending"
    ACKED = "acked"
    FAILED = "failed"
    CANCELLED = "cancelled"


class Op:
    """One acknowledged operation for one aircraft; subclasses speak its protocol."""

    def __init__(self, sysid: int, desc: str, timeout: float, retries: int) -> None:
        self.sysid = sysid
        self.desc = desc
        self.timeout = timeout
        self.retries = retries
        self.state = OpState.QUEUED
        self.reason = ""
        self.result: Any = None
        self.sends = 0
        self.t_submit = math.nan
        self.t_start = math.nan
        self.t_done = math.nan
        self.deadline = math.inf
        self.callbacks: list[Callable[[Op], None]] = []
        """Called with the op once done (inside the client's lock)."""
        self._event = threading.Event()

    @property
    def done(self) -> bool:
        return self.state in (OpState.ACKED, OpState.FAILED, OpState.CANCELLED)

    @property
    def ok(self) -> bool:
        return self.state == OpState.ACKED

    def wait(self, timeout: float | None = None) -> bool:
        """Block until done (when the client runs in its thread); True when done."""
        return self._event.wait(timeout)

    def finish(self, now: float, ok: bool, reason: str = "", result: Any = None) -> None:
        self.state = OpState.ACKED if ok else OpState.FAILED
        self.reason = reason
        if result is not None:
            self.result = result
        self.t_done = now
        self._event.set()
        for callback in self.callbacks:
            callback(self)

    @property
    def reply(self) -> Any:
        return self.result

    def __repr__(self) -> str:
        return (
            f"<{type(self).__name__} {self.desc} to {self.sysid}: {self.state.value} {self.reason}>"
        )

    # protocol hooks
    def start(self, client: MavlinkClient, now: float) -> None:
        raise NotImplementedError

    def on_message(self, client: MavlinkClient, msg, now: float) -> None:
        raise NotImplementedError

    def on_timeout(self, client: MavlinkClient, now: float) -> None:
        raise NotImplementedError


class CommandOp(Op):
    def __init__(self, sysid, command, params, frame, retry, timeout, retries) -> None:
        super().__init__(sysid, command_name(command), timeout, retries if retry else 0)
        self.command = command
        self.params = tuple(float(p) for p in params) + (0.0,) * (7 - len(params))
        self.frame = frame
        self.retry = retry
        self.in_progress = False
        self.text_from = 0

    def _send(self, client: MavlinkClient, now: float) -> None:
        p = self.params
        target = (self.sysid, AUTOPILOT_COMPONENT)
        if self.frame is None:
            client.send(client.mav.command_long_encode(*target, self.command, self.sends, *p))
        else:
            x, y = (round(v * 1e7) if not math.isnan(v) else 0x7FFFFFFF for v in p[4:6])
            client.send(client.mav.command_int_encode(
                *target, self.frame, self.command, 0, 0, *p[:4], x, y, p[6]
            ))  # fmt: skip
        self.sends += 1
        self.deadline = now + self.timeout

    def start(self, client, now) -> None:
        self.text_from = len(client.texts[self.sysid])
        self._send(client, now)

    def on_message(self, client, msg, now) -> None:
        if msg.get_type() != "COMMAND_ACK" or msg.command != self.command:
            return
        if msg.result == mav.MAV_RESULT_IN_PROGRESS:
            self.in_progress = True
            self.deadline = now + client.long_timeout
        elif msg.result == mav.MAV_RESULT_ACCEPTED:
            self.finish(now, True, result=msg)
            if self.sends > 1:  # the ACK of another send may still be on its way
                client.quiet[(self.sysid, self.command)] = now + self.timeout
        else:
            texts = [t for _, _, t in client.texts[self.sysid][self.text_from :]]
            why = _enum_name("MAV_RESULT", msg.result)
            self.finish(now, False, f"{why}: {'; '.join(texts)}" if texts else why, msg)

    def on_timeout(self, client, now) -> None:
        if self.sends <= self.retries and not self.in_progress:
            self._send(client, now)
            return
        client.quiet[(self.sysid, self.command)] = now + self.timeout
        note = "" if self.retry else "; not resent (not idempotent)"
        self.finish(
            now,
            False,
            f"no COMMAND_ACK for {self.desc} from aircraft {self.sysid} after "
            f"{self.sends} send(s) in {now - self.t_start:.1f} s{note}",
        )


class ParamOp(Op):
    """PARAM_SET (value given) or PARAM_REQUEST_READ; done by the PARAM_VALUE of that name."""

    def __init__(self, sysid, name, value, timeout, retries) -> None:
        verb = "read" if value is None else f"set to {value:g}"
        super().__init__(sysid, f"parameter {name} {verb}", timeout, retries)
        if len(name) > 16:
            raise ValueError(f"parameter name {name!r} longer than 16 characters")
        self.name = name
        self.value = value

    def _send(self, client, now) -> None:
        name = self.name.encode()
        if self.value is None:
            msg = client.mav.param_request_read_encode(self.sysid, AUTOPILOT_COMPONENT, name, -1)
        else:
            msg = client.mav.param_set_encode(
                self.sysid, AUTOPILOT_COMPONENT, name, float(self.value), mav.MAV_PARAM_TYPE_REAL32
            )
        client.send(msg)
        self.sends += 1
        self.deadline = now + self.timeout

    start = _send

    def on_message(self, client, msg, now) -> None:
        if msg.get_type() != "PARAM_VALUE" or msg.param_id != self.name:
            return
        got = float(msg.param_value)
        if self.value is None or math.isclose(got, float(self.value), rel_tol=1e-6, abs_tol=1e-6):
            self.finish(now, True, result=got)
        else:
            self.finish(now, False, f"autopilot kept {self.name} = {got:g}", got)

    def on_timeout(self, client, now) -> None:
        if self.sends <= self.retries:
            self._send(client, now)
            return
        self.finish(now, False, f"no PARAM_VALUE for {self.name} from aircraft {self.sysid} "
                                f"after {self.sends} send(s) (unknown parameter?)")  # fmt: skip


class ReadOp(Op):
    """MAV_CMD_REQUEST_MESSAGE; done when the message arrives, failed by a refusing ACK."""

    def __init__(self, sysid, msg_id, timeout, retries) -> None:
        self.msg_type = mav.mavlink_map[msg_id].msgname
        super().__init__(sysid, f"read {self.msg_type}", timeout, retries)
        self.msg_id = msg_id

    def _send(self, client, now) -> None:
        client.send(client.mav.command_long_encode(
            self.sysid, AUTOPILOT_COMPONENT, mav.MAV_CMD_REQUEST_MESSAGE, self.sends,
            self.msg_id, 0, 0, 0, 0, 0, 0,
        ))  # fmt: skip
        self.sends += 1
        self.deadline = now + self.timeout

    start = _send

    def on_message(self, client, msg, now) -> None:
        if msg.get_type() == self.msg_type:
            self.finish(now, True, result=msg)
        elif (
            msg.get_type() == "COMMAND_ACK"
            and msg.command == mav.MAV_CMD_REQUEST_MESSAGE
            and msg.result not in (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_IN_PROGRESS)
        ):
            self.finish(now, False, f"{self.msg_type}: {_enum_name('MAV_RESULT', msg.result)}")

    def on_timeout(self, client, now) -> None:
        if self.sends <= self.retries:
            self._send(client, now)
            return
        self.finish(now, False, f"no {self.msg_type} from aircraft {self.sysid} after "
                                f"{self.sends} request(s)")  # fmt: skip


class UploadOp(Op):
    """Mission upload: COUNT, then answer each request; the vehicle's ACK ends it.

    Waiting for that ACK, the last item is resent up to `ack_retries` times: the vehicle that
    stored the list only answers it with its ACK again, so a station may ask more often over a
    poor radio than the protocol's retries (the list stored, the upload reported failed)."""

    def __init__(self, sysid, items: Sequence[MissionItem], timeout, retries, ack_retries) -> None:
        super().__init__(sysid, f"mission upload ({len(items)} items)", timeout, retries)
        self.ack_retries = ack_retries
        self.items = list(items)
        self.requested = -1
        self.last_sent: tuple[int, bool] | None = None
        self.tries = 0

    def _count(self, client, now) -> None:
        client.send(client.mav.mission_count_encode(
            self.sysid, AUTOPILOT_COMPONENT, len(self.items), mav.MAV_MISSION_TYPE_MISSION
        ))  # fmt: skip
        self.sends += 1
        self.deadline = now + self.timeout

    def _item(self, client, seq: int, legacy: bool, now: float) -> None:
        target = (self.sysid, AUTOPILOT_COMPONENT)
        it = self.items[seq]
        client.send(
            it.encode_float(client.mav, target) if legacy else it.encode(client.mav, target)
        )
        self.sends += 1
        self.last_sent = (seq, legacy)
        self.deadline = now + self.timeout

    def start(self, client, now) -> None:
        self._count(client, now)

    def on_message(self, client, msg, now) -> None:
        t = msg.get_type()
        if getattr(msg, "mission_type", 0) != mav.MAV_MISSION_TYPE_MISSION:
            return
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if not 0 <= msg.seq < len(self.items):
                self.finish(now, False, f"aircraft asked for item {msg.seq} of {len(self.items)}")
                return
            self.requested = max(self.requested, msg.seq)
            self.tries = 0
            self._item(client, msg.seq, t == "MISSION_REQUEST", now)
        elif t == "MISSION_ACK":
            if msg.type == mav.MAV_MISSION_ACCEPTED and (
                self.requested == len(self.items) - 1 or not self.items
            ):
                self.finish(now, True)
            elif msg.type != mav.MAV_MISSION_ACCEPTED:
                why = _enum_name("MAV_MISSION_RESULT", msg.type)
                self.finish(now, False, f"mission upload refused: {why}")

    def on_timeout(self, client, now) -> None:
        self.tries += 1
        last = self.last_sent is not None and self.last_sent[0] == len(self.items) - 1
        if self.tries > (self.ack_retries if last else self.retries):
            what = (
                "no MISSION_REQUEST after MISSION_COUNT"
                if self.last_sent is None
                else f"no request after item {self.last_sent[0]}"
                if self.requested < len(self.items) - 1
                else "no MISSION_ACK"
            )
            self.finish(now, False, f"mission upload to aircraft {self.sysid}: {what} "
                                    f"({self.tries} timeouts)")  # fmt: skip
        elif self.last_sent is None:
            self._count(client, now)
        else:
            self._item(client, *self.last_sent, now)


class DownloadOp(Op):
    """Mission download: REQUEST_LIST, COUNT, one REQUEST_INT per item, then our ACK."""

    def __init__(self, sysid, timeout, item_timeout, retries) -> None:
        super().__init__(sysid, "mission download", timeout, retries)
        self.item_timeout = item_timeout
        self.count: int | None = None
        self.items: list[MissionItem] = []
        self.tries = 0

    def _ask(self, client, now) -> None:
        target = (self.sysid, AUTOPILOT_COMPONENT)
        if self.count is None:
            client.send(client.mav.mission_request_list_encode(*target, 0))
            self.deadline = now + self.timeout
        else:
            client.send(client.mav.mission_request_int_encode(*target, len(self.items), 0))
            self.deadline = now + self.item_timeout
        self.sends += 1

    start = _ask

    def on_message(self, client, msg, now) -> None:
        t = msg.get_type()
        if getattr(msg, "mission_type", 0) != mav.MAV_MISSION_TYPE_MISSION:
            return
        if t == "MISSION_COUNT" and self.count is None:
            self.count, self.tries = msg.count, 0
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM") and self.count is not None:
            if msg.seq != len(self.items):
                return
            self.items.append(MissionItem.from_msg(msg))
            self.tries = 0
        elif t == "MISSION_ACK" and msg.type != mav.MAV_MISSION_ACCEPTED:
            why = _enum_name("MAV_MISSION_RESULT", msg.type)
            self.finish(now, False, f"mission download refused: {why}")
            return
        else:
            return
        if len(self.items) == self.count:
            client.send(client.mav.mission_ack_encode(
                self.sysid, AUTOPILOT_COMPONENT, mav.MAV_MISSION_ACCEPTED, 0
            ))  # fmt: skip
            self.finish(now, True, result=list(self.items))
        else:
            self._ask(client, now)

    def on_timeout(self, client, now) -> None:
        self.tries += 1
        if self.tries > self.retries:
            what = "MISSION_COUNT" if self.count is None else f"item {len(self.items)}"
            self.finish(now, False, f"mission download from aircraft {self.sysid}: no {what} "
                                    f"after {self.tries} requests")  # fmt: skip
        else:
            self._ask(client, now)


@dataclass
class Vehicle:
    """What the client knows of one aircraft."""

    sysid: int
    last_heartbeat: float = math.nan
    custom_mode: int = -1
    armed: bool = False
    latest: dict[str, Any] = field(default_factory=dict)
    received_at: dict[str, float] = field(default_factory=dict)
    polls_sent: int = 0
    polled_at: float = -math.inf
    poll_retry_at: float = math.inf


Listener = Callable[[int, Any, float], None]


class MavlinkClient:
    def __init__(
        self,
        transport,
        clock: Callable[[], float] = time.monotonic,
        *,
        tlog: str | Path | None = None,
        wall: Callable[[], float] = time.time,
        command_timeout: float = 0.5,
        command_retries: int = 15,
        long_timeout: float = 30.0,
        mission_timeout: float = MISSION_TIMEOUT,
        item_timeout: float = ITEM_TIMEOUT,
        mission_retries: int = MISSION_RETRIES,
        poll_period: float = 0.5,
    ) -> None:
        self.transport = transport
        self.clock = clock
        self.mav = mav.MAVLink(transport, srcSystem=GCS_SYSTEM, srcComponent=GCS_COMPONENT)
        self.mav.robust_parsing = True
        self.lock = threading.RLock()
        self.command_timeout = command_timeout
        self.command_retries = command_retries
        self.long_timeout = long_timeout
        self.mission_timeout = mission_timeout
        self.item_timeout = item_timeout
        self.mission_retries = mission_retries
        self.poll_period = poll_period
        self.vehicles: dict[int, Vehicle] = {}
        self.texts: dict[int, list[tuple[float, int, str]]] = collections.defaultdict(list)
        self.queues: dict[int, collections.deque[Op]] = collections.defaultdict(collections.deque)
        self.quiet: dict[tuple[int, int], float] = {}
        self.polled: dict[int, float] = {}
        self.poll_messages: tuple[int, ...] = POLLED
        self.listeners: list[Listener] = []
        self.service_hooks: list[Callable[[float], None]] = []
        self.submit_hooks: list[Callable[[Op], None]] = []
        """Called with each operation as it is queued (to follow how it ends)."""
        self.received = 0
        self.bad_frames = 0
        self._repeats = RepeatFilter()
        self.sent = 0
        self.tlog = TlogWriter(tlog, wall) if tlog is not None else None
        self._next_heartbeat = -math.inf
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    # --- wire ----------------------------------------------------------------------------
    def send(self, msg) -> None:
        with self.lock:
            self.mav.send(msg)
            self.sent += 1

    def service(self, now: float | None = None, wait: float = 0.0) -> None:
        """Read what arrived, run the timers, send what is due."""
        data = self.transport.read(wait)
        with self.lock:
            now = self.clock() if now is None else now
            if data:
                for msg in self.mav.parse_buffer(data) or []:
                    self._receive(msg, now)
            if now >= self._next_heartbeat:
                self._next_heartbeat = now + HEARTBEAT_PERIOD
                self.send(self.mav.heartbeat_encode(
                    mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE
                ))  # fmt: skip
            for sysid in list(self.queues):
                self._run_queue(sysid, now)
            self._poll(now)
            for hook in self.service_hooks:
                hook(now)

    def _receive(self, msg, now: float) -> None:
        if msg.get_type() == "BAD_DATA":
            self.bad_frames += 1
            return
        self.received += 1
        if self.tlog is not None:
            self.tlog.write(msg)
        sysid = msg.get_srcSystem()
        raw = bytes(msg.get_msgbuf())
        if self._repeats.is_repeat(raw, now):  # a radio repeated the frame: same bytes
            return
        if sysid == GCS_SYSTEM:
            return
        target = getattr(msg, "target_system", 0)
        v = self.vehicles.setdefault(sysid, Vehicle(sysid))
        v.latest[msg.get_type()] = msg
        v.received_at[msg.get_type()] = now
        t = msg.get_type()
        if t == "HEARTBEAT" and msg.get_srcComponent() == AUTOPILOT_COMPONENT:
            if msg.type != mav.MAV_TYPE_GCS:
                v.last_heartbeat = now
                v.custom_mode = msg.custom_mode
                v.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        elif t == "STATUSTEXT":
            self.texts[sysid].append((now, msg.severity, msg.text))
        for listener in self.listeners:
            listener(sysid, msg, now)
        if target not in (0, GCS_SYSTEM):
            return  # an answer to another ground station
        queue = self.queues.get(sysid)
        if queue and queue[0].state == OpState.PENDING:
            op = queue[0]
            op.on_message(self, msg, now)
            if op.done:
                queue.popleft()
                self._run_queue(sysid, now)

    def _run_queue(self, sysid: int, now: float) -> None:
        queue = self.queues[sysid]
        while queue:
            op = queue[0]
            if op.state == OpState.QUEUED:
                if isinstance(op, CommandOp) and self.quiet.get((sysid, op.command), 0) > now:
                    return
                op.state, op.t_start = OpState.PENDING, now
                op.start(self, now)
            elif now >= op.deadline:
                op.on_timeout(self, now)
            if not op.done:
                return
            queue.popleft()

    def _poll(self, now: float) -> None:
        """Each period, one REQUEST_MESSAGE per polled message; half a period later, once more
        for those that have not arrived (a lost request or reply costs half a period)."""
        for sysid, due in self.polled.items():
            v = self.vehicles.setdefault(sysid, Vehicle(sysid))
            if now >= v.poll_retry_at:
                v.poll_retry_at = math.inf
                missing = [
                    i for i in self.poll_messages
                    if v.received_at.get(mav.mavlink_map[i].msgname, -math.inf) < v.polled_at
                ]  # fmt: skip
                self._request(v, missing)
            if now < due:
                continue
            self.polled[sysid] = max(due + self.poll_period, now)
            v.polled_at, v.poll_retry_at = now, now + self.poll_period / 2
            self._request(v, self.poll_messages)

    def _request(self, v: Vehicle, msg_ids) -> None:
        for msg_id in msg_ids:
            if msg_id == mav.MAVLINK_MSG_ID_HOME_POSITION:  # its own command: an aircraft
                # without home refuses it, and that ACK must not end a pending REQUEST_MESSAGE
                cmd = (mav.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
            else:
                cmd = (mav.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, 0, 0, 0, 0, 0, 0)
            self.send(self.mav.command_long_encode(v.sysid, AUTOPILOT_COMPONENT, *cmd))
            v.polls_sent += 1

    # --- operations ----------------------------------------------------------------------
    def submit(self, op: Op) -> Op:
        with self.lock:
            op.t_submit = self.clock()
            self.queues[op.sysid].append(op)
            for hook in self.submit_hooks:
                hook(op)
        return op

    def command(
        self,
        sysid: int,
        command: int,
        *params: float,
        frame: int | None = None,
        retry: bool | None = None,
    ) -> CommandOp:
        """COMMAND_LONG (or COMMAND_INT when `frame` is given: params 5, 6 are lat, lon)."""
        if retry is None:
            retry = idempotent(command, params + (0.0,))
        op = CommandOp(sysid, command, params, frame, retry, self.command_timeout,
                       self.command_retries)  # fmt: skip
        self.submit(op)
        return op

    def set_mode(self, sysid: int, mode: int | str) -> CommandOp:
        """An ArduPlane mode by number or name (MAV_CMD_DO_SET_MODE)."""
        number = mode if isinstance(mode, int) else mode_number(mode)
        flag = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        op = self.command(sysid, mav.MAV_CMD_DO_SET_MODE, flag, number)
        op.desc = f"mode {mavutil.mode_mapping_apm.get(number, number)}"
        return op

    def arm(self, sysid: int, arm: bool = True) -> CommandOp:
        op = self.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0)
        op.desc = "arm" if arm else "disarm"
        return op

    def set_param(self, sysid: int, name: str, value: float) -> ParamOp:
        return self.submit(ParamOp(sysid, name, value, self.command_timeout,
                                   self.command_retries))  # type: ignore[return-value]  # fmt: skip

    def get_param(self, sysid: int, name: str) -> ParamOp:
        return self.submit(ParamOp(sysid, name, None, self.command_timeout,
                                   self.command_retries))  # type: ignore[return-value]  # fmt: skip

    def request_message(self, sysid: int, msg_id: int) -> ReadOp:
        return self.submit(ReadOp(sysid, msg_id, self.command_timeout,
                                  self.command_retries))  # type: ignore[return-value]  # fmt: skip

    def _at_least_protocol(self, retries: int | None) -> int:
        """The mission protocol's retries, or more where a station asks for more."""
        return self.mission_retries if retries is None else max(retries, self.mission_retries)

    def upload_mission(
        self, sysid: int, items: Sequence[MissionItem], ack_retries: int | None = None
    ) -> UploadOp:
        """`ack_retries`: resends of the last item while its ACK does not come (default the
        protocol's 5; see `UploadOp`)."""
        ack_tries = self._at_least_protocol(ack_retries)
        return self.submit(UploadOp(sysid, items, self.mission_timeout, self.mission_retries,
                                    ack_tries))  # type: ignore[return-value]  # fmt: skip

    def download_mission(self, sysid: int, retries: int | None = None) -> DownloadOp:
        """`retries` per request (default the protocol's 5): a download only reads, so a
        station may ask more often over a poor radio."""
        tries = self._at_least_protocol(retries)
        return self.submit(DownloadOp(sysid, self.mission_timeout, self.item_timeout,
                                      tries))  # type: ignore[return-value]  # fmt: skip

    def rc_override(self, sysid: int, channels: Sequence[int]) -> None:
        """RC_CHANNELS_OVERRIDE, µs per channel (0 releases); unacknowledged: send it often."""
        ch = list(channels)[:8] + [0] * (8 - min(len(channels), 8))
        self.send(self.mav.rc_channels_override_encode(sysid, AUTOPILOT_COMPONENT, *ch))

    def start_polling(self, sysids: Sequence[int], period: float | None = None) -> None:
        with self.lock:
            if period is not None:
                self.poll_period = period
            now = self.clock()
            for sysid in sysids:
                self.polled.setdefault(sysid, now)

    def cancel(self, op: Op, reason: str = "cancelled") -> None:
        """Give up on `op`: it ends cancelled (taken off its queue, nothing more is sent)."""
        with self.lock:
            if op.done:
                return
            queue = self.queues.get(op.sysid)
            if queue and op in queue:
                queue.remove(op)
            op.finish(self.clock(), False, reason)
            op.state = OpState.CANCELLED

    def stop_polling(self) -> None:
        with self.lock:
            self.polled.clear()

    # --- state ---------------------------------------------------------------------------
    def link_state(self, sysid: int, now: float | None = None) -> str:
        v = self.vehicles.get(sysid)
        if v is None or math.isnan(v.last_heartbeat):
            return "unknown"
        now = self.clock() if now is None else now
        return "ok" if now - v.last_heartbeat < LINK_TIMEOUT else "lost"

    def systems(self) -> list[int]:
        """System ids heard with an autopilot HEARTBEAT."""
        return sorted(s for s, v in self.vehicles.items() if not math.isnan(v.last_heartbeat))

    @property
    def duplicates(self) -> int:
        """Frames dropped as a radio's repeats."""
        return self._repeats.repeats

    def latest(self, sysid: int, msg_type: str):
        v = self.vehicles.get(sysid)
        return v.latest.get(msg_type) if v else None

    def mode_name(self, sysid: int) -> str:
        v = self.vehicles.get(sysid)
        if v is None or v.custom_mode < 0:
            return ""
        return mavutil.mode_mapping_apm.get(v.custom_mode, str(v.custom_mode))

    # --- running -------------------------------------------------------------------------
    def start(self) -> None:
        """Run `service` in a thread on the wall clock."""
        self._thread = threading.Thread(target=self._run, name="mavlink-client", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.service(wait=0.005)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        with self.lock:
            for queue in self.queues.values():
                for op in queue:
                    if not op.done:
                        op.finish(self.clock(), False, "link closed")
                queue.clear()
            if self.tlog is not None:
                self.tlog.close()
        self.transport.close()


def mode_number(name: str) -> int:
    """ArduPlane custom_mode of a mode name (pymavlink's table); ValueError names the known."""
    by_name = {v: k for k, v in mavutil.mode_mapping_apm.items()}
    try:
        return by_name[name.upper()]
    except KeyError:
        raise ValueError(f"unknown ArduPlane mode {name!r}; known: {sorted(by_name)}") from None


def open_client(url: str, **kwargs) -> MavlinkClient:
    """A client on a real link (mavlink+tcp/udp/serial URL or mavlink:CONNECTION), started."""
    from drivers.mavlink.transport import MavutilTransport

    client = MavlinkClient(MavutilTransport(url), **kwargs)
    client.start()
    return client
