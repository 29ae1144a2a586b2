"""CommBox client: one ack-gated send queue per aircraft and a polling scheduler.

- Each destination address has a FIFO queue and at most one outstanding packet. The packet is
  matched by packet ID (and source address and type); it is resent with the same ID on timeout,
  up to `retries` times (guaranteed packets: until acknowledged or cancelled), then fails with a
  clear reason. A refusal in the acknowledgement fails it at once, without a retry.
- The autopilot executes a repeated packet ID only once within a session, so a resend after a
  lost ack is safe. Before its first command to an aircraft the client opens its session there
  (SESSION with this client's random epoch), so the autopilot forgets the commands of an
  earlier station process whose packet IDs this one may repeat.
- A packet that cannot be encoded (a value its field cannot carry) is refused at `submit`
  (state REFUSED, with the reason, and a "refused" event); it is never sent. Nothing a
  command, a frame or a listener does stops the client thread: errors become "error" events.
- Command IDs use 0..127 per destination, telemetry polls 128..255, so a late reply to a poll
  can never be credited to a command (and a late ack never to a newer command).
- The polling scheduler asks each polled aircraft for standard (249) then navigation (248)
  telemetry once per period, round-robin, with never more than one request in flight; a
  request whose reply is lost is asked again (new ID) up to `poll_retries` times, with an
  adaptive timeout (at most `poll_timeout`).

The client never sleeps on its own clock: `service(now)` does all the work, so a test can drive
it from simulated time; `start()` runs it in a thread on the wall clock.
"""

from __future__ import annotations

import collections
import enum
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from drivers.commbox import packets as P
from drivers.commbox.framing import CommBoxError, Decoder, Frame, encode_frame
from drivers.commbox.packets import GCS_ADDR, PT, Status

REPLY_TYPES = {
    PT.SENSOR_CHECK: PT.SENSOR_REPORT,
    PT.WPLIST_INFO_REQ: PT.WPLIST_INFO,
    PT.WP_REQ: PT.WAYPOINT,
}


class CmdState(enum.Enum):
    QUEUED = "queued"
    SENT = "pending"
    ACKED = "acked"
    FAILED = "failed"
    REFUSED = "refused"
    """Refused by the station before sending (the packet cannot be encoded)."""
    CANCELLED = "cancelled"


@dataclass(eq=False)
class Command:
    addr: int
    packet: P.Packet
    desc: str
    guaranteed: bool = False
    timeout: float = 0.5
    retries: int = 8
    state: CmdState = CmdState.QUEUED
    reason: str = ""
    reply: P.Packet | None = None
    attempts: int = 0
    pid: int = -1
    t_submit: float = 0.0
    t_sent: float = 0.0
    t_done: float = 0.0
    deadline: float = 0.0
    _event: threading.Event = field(default_factory=threading.Event, repr=False)

    @property
    def done(self) -> bool:
        return self.state in (CmdState.ACKED, CmdState.FAILED, CmdState.REFUSED, CmdState.CANCELLED)

    @property
    def ok(self) -> bool:
        return self.state == CmdState.ACKED

    def wait(self, timeout: float | None = None) -> bool:
        return self._event.wait(timeout)

    def _finish(self, state: CmdState, now: float, reason: str = "") -> None:
        self.state = state
        self.reason = reason
        self.t_done = now
        self._event.set()


@dataclass
class LinkHealth:
    addr: int
    last_telemetry: float = float("nan")
    polls_sent: int = 0
    polls_answered: int = 0
    poll_losses: int = 0
    retries: int = 0
    failures: int = 0
    acks: int = 0

    def age(self, now: float) -> float:
        return now - self.last_telemetry

    def summary(self, now: float) -> str:
        age = self.age(now)
        a = "never" if age != age else f"{age:.1f} s"
        return (
            f"aircraft {self.addr}: telemetry age {a}, polls {self.polls_answered}/"
            f"{self.polls_sent}, retries {self.retries}, losses {self.poll_losses}, "
            f"failed commands {self.failures}"
        )


Listener = Callable[[str, int, object, float], None]


class CommBoxClient:
    def __init__(
        self,
        transport,
        clock: Callable[[], float] = time.monotonic,
        ack_timeout: float = 0.5,
        retries: int = 8,
        poll_period: float = 0.5,
        poll_timeout: float = 0.25,
        src: int = GCS_ADDR,
        seed: int | None = None,
    ) -> None:
        self.transport = transport
        self.clock = clock
        self.ack_timeout = ack_timeout
        self.retries = retries
        self.poll_period = poll_period
        self.poll_timeout = poll_timeout
        self.src = src
        self.decoder = Decoder()
        self.lock = threading.RLock()
        self.queues: dict[int, collections.deque[Command]] = {}
        self.outstanding: dict[int, Command] = {}
        rng = random.Random(seed)
        self._rng = rng
        self._cmd_pid: dict[int, int] = {}
        self._poll_pid = 128 + rng.randrange(128)
        self.epoch = rng.getrandbits(32)
        """This client's session epoch, announced to each aircraft before its first command."""
        self._session_open: set[int] = set()
        self._session_for: dict[int, Command] = {}  # addr -> command a session was tried for
        self.listeners: list[Listener] = []
        self.health: dict[int, LinkHealth] = {}
        self.poll_addrs: list[int] = []
        self._poll_due: dict[int, float] = {}
        self._poll_inflight: tuple[int, int, int, float] | None = None  # addr, pid, type, deadline
        self._cycle_got: dict[int, set] = {}
        self.known: set[int] = set()
        self.warnings: list[str] = []
        self.error: str = ""
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.sent_frames = 0
        self.adaptive = True
        self.min_timeout = 0.02
        """Floor of the adaptive command timeout (s): a spurious resend is harmless (same
        packet ID, executed once), a late one costs a whole timeout per loss."""
        self.poll_min_timeout = 0.05
        """Floor of the adaptive poll timeout (s), kept higher: a resent poll whose first
        reply was merely late would put two requests in flight on the shared radio."""
        self._rtt: dict[int, tuple[float, float]] = {}
        self._poll_rtt: dict[int, tuple[float, float]] = {}
        self._poll_tries = 0
        self._poll_sent_at = 0.0
        self.poll_retries = 2

    # --- public API ----------------------------------------------------------------------
    def submit(
        self,
        addr: int,
        packet: P.Packet,
        *,
        desc: str | None = None,
        guaranteed: bool = False,
        timeout: float | None = None,
        retries: int | None = None,
    ) -> Command:
        """Queue `packet` for `addr`; returns the Command to wait on."""
        cmd = Command(
            addr,
            packet,
            desc or PT(packet.TYPE).name.lower(),
            guaranteed=guaranteed,
            timeout=self.ack_timeout if timeout is None else timeout,
            retries=self.retries if retries is None else retries,
        )
        with self.lock:
            cmd.t_submit = self.clock()
            self._health(addr)
            unfit = self._unencodable(cmd)
            if unfit:
                cmd._finish(CmdState.REFUSED, cmd.t_submit, f"not sent: {unfit}")
                self._emit("refused", addr, cmd, cmd.t_submit)
                return cmd
            self.queues.setdefault(addr, collections.deque()).append(cmd)
        return cmd

    def _unencodable(self, cmd: Command) -> str:
        """'' if `cmd` can go on the wire, else why not (the field that cannot carry its value)."""
        try:
            encode_frame(P.make_frame(cmd.packet, self.src, cmd.addr, 0))
        except CommBoxError as exc:
            return str(exc)
        return ""

    def cancel(self, cmd: Command, reason: str = "cancelled") -> None:
        with self.lock:
            if cmd.done:
                return
            q = self.queues.get(cmd.addr)
            if q and cmd in q:
                q.remove(cmd)
            if self.outstanding.get(cmd.addr) is cmd:
                del self.outstanding[cmd.addr]
            cmd._finish(CmdState.CANCELLED, self.clock(), reason)

    def cancel_all(self, addr: int, reason: str) -> None:
        with self.lock:
            for cmd in list(self.queues.get(addr, ())) + [self.outstanding.get(addr)]:
                if cmd is not None:
                    self.cancel(cmd, reason)

    def set_polling(self, addrs: list[int], period: float | None = None) -> None:
        """Poll these aircraft (in turn) every `period` seconds each; [] stops polling."""
        with self.lock:
            if period is not None:
                self.poll_period = period
            now = self.clock()
            for i, a in enumerate(addrs):
                if a not in self._poll_due:
                    self._poll_due[a] = now + i * self.poll_period / max(len(addrs), 1)
                self._health(a)
            for a in list(self._poll_due):
                if a not in addrs:
                    del self._poll_due[a]
            self.poll_addrs = list(addrs)

    def link_health(self, addr: int) -> LinkHealth:
        return self._health(addr)

    # --- the engine ----------------------------------------------------------------------
    def service(self, now: float | None = None, read_timeout: float = 0.0) -> None:
        """Read what arrived, handle replies and timeouts, send what is due."""
        data = self.transport.read(read_timeout)
        with self.lock:
            now = self.clock() if now is None else now
            if data:
                for fr in self.decoder.feed(data):
                    self._frame(fr, now)
            self._timeouts(now)
            self._send_commands(now)
            self._poll(now)

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="commbox-client", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(2.0)
            self._thread = None

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.service(read_timeout=0.005)
            except OSError as exc:
                self.error = str(exc)
                self._emit("error", 0, str(exc), self.clock())
                with self.lock:
                    for addr in list(self.queues) + list(self.outstanding):
                        self.cancel_all(addr, f"link failed: {exc}")
                self._stop.wait(0.5)
            except Exception as exc:  # noqa: BLE001 - a bug must not stop polling for good
                self.error = f"CommBox client: {type(exc).__name__}: {exc}"
                self._emit("error", 0, self.error, self.clock())
                self._stop.wait(0.05)

    # --- internals -----------------------------------------------------------------------
    def _health(self, addr: int) -> LinkHealth:
        h = self.health.get(addr)
        if h is None:
            h = self.health[addr] = LinkHealth(addr)
        return h

    def _emit(self, kind: str, addr: int, obj: object, now: float) -> None:
        """Tell every listener; one that raises is reported (an "error" event), not fatal."""
        for fn in list(self.listeners):
            try:
                fn(kind, addr, obj, now)
            except Exception as exc:  # noqa: BLE001 - the link outlives a listener's bug
                self.error = f"listener {getattr(fn, '__name__', fn)} failed on {kind}: {exc!r}"
                if kind != "error":
                    self._emit("error", addr, self.error, now)

    def _write(self, fr: Frame) -> None:
        self.transport.write(encode_frame(fr))
        self.sent_frames += 1

    def _next_cmd_pid(self, addr: int) -> int:
        pid = self._cmd_pid.get(addr)
        pid = self._rng.randrange(128) if pid is None else (pid + 1) % 128
        self._cmd_pid[addr] = pid
        return pid

    def _send_commands(self, now: float) -> None:
        for addr, q in self.queues.items():
            if addr in self.outstanding or not q:
                continue
            head = q[0]
            if (
                addr != P.COMMBOX_ADDR
                and addr not in self._session_open
                and self._session_for.get(addr) is not head
                and head.packet.TYPE != PT.SESSION
            ):
                self._session_for[addr] = head  # once per command: a failed session is not
                q.appendleft(self._session_command(head))  # retried before the same one
            cmd = q.popleft()
            cmd.pid = self._next_cmd_pid(addr)
            cmd.state = CmdState.SENT
            cmd.t_sent = now
            self.outstanding[addr] = cmd
            self._transmit(cmd, now)

    def _session_command(self, head: Command) -> Command:
        """SESSION(epoch) for `head.addr`, as persistent as the command it precedes."""
        cmd = Command(
            head.addr,
            P.Session(self.epoch),
            "session",
            guaranteed=head.guaranteed,
            timeout=head.timeout,
            retries=head.retries,
        )
        cmd.t_submit = head.t_submit
        return cmd

    def _session_reply(self, cmd: Command, ack: P.Ack, now: float) -> None:
        """An acknowledged session is open; an autopilot that does not know SESSION (an
        older one) refuses it, and is then used as before, with a warning ("error" event)."""
        self._session_open.add(cmd.addr)
        cmd.reply = ack
        if ack.status == Status.OK:
            cmd._finish(CmdState.ACKED, now)
            return
        cmd._finish(CmdState.FAILED, now, ack.reason)
        text = (
            f"aircraft {cmd.addr} refused the session ({ack.reason}): a repeated packet ID "
            "from an earlier station may be answered from its cache"
        )
        self.warnings.append(text)
        self._emit("error", cmd.addr, text, now)

    def _rto(self, addr: int, cmd: Command) -> float:
        """Retransmission timeout: adaptive (srtt + max(4 rttvar, srtt / 2), Karn's rule),
        never above the command's own timeout, never below `min_timeout`."""
        est = self._rtt.get(addr)
        if est is None or not self.adaptive:
            return cmd.timeout
        srtt, var = est
        rto = srtt + max(4 * var, 0.5 * srtt)
        return min(max(rto, self.min_timeout), cmd.timeout)

    def _rtt_sample(self, addr: int, cmd: Command, now: float) -> None:
        if cmd.attempts != 1:
            return  # Karn: no sample from a resent packet
        r = now - cmd.t_sent
        est = self._rtt.get(addr)
        if est is None:
            self._rtt[addr] = (r, r / 2)
        else:
            srtt, var = est
            var = 0.75 * var + 0.25 * abs(srtt - r)
            srtt = 0.875 * srtt + 0.125 * r
            self._rtt[addr] = (srtt, var)

    def _transmit(self, cmd: Command, now: float) -> None:
        cmd.attempts += 1
        cmd.deadline = now + self._rto(cmd.addr, cmd)
        try:
            frame = encode_frame(P.make_frame(cmd.packet, self.src, cmd.addr, cmd.pid))
        except CommBoxError as exc:  # changed after submit: refused, the link goes on
            del self.outstanding[cmd.addr]
            cmd._finish(CmdState.REFUSED, now, f"not sent: {exc}")
            self._emit("refused", cmd.addr, cmd, now)
            return
        self.transport.write(frame)
        self.sent_frames += 1

    def _timeouts(self, now: float) -> None:
        for addr, cmd in list(self.outstanding.items()):
            if now < cmd.deadline:
                continue
            if cmd.guaranteed or cmd.attempts <= cmd.retries:
                self._health(addr).retries += 1
                self._transmit(cmd, now)
            else:
                del self.outstanding[addr]
                self._health(addr).failures += 1
                cmd._finish(
                    CmdState.FAILED,
                    now,
                    f"no acknowledgement from aircraft {addr} for {cmd.desc} after "
                    f"{cmd.attempts} attempts ({now - cmd.t_sent:.1f} s)",
                )
                self._emit("failed", addr, cmd, now)
        inf = self._poll_inflight
        if inf and now >= inf[3]:
            addr = inf[0]
            self._health(addr).poll_losses += 1
            self._poll_inflight = None
            if self._poll_tries < self.poll_retries and addr in self._poll_due:
                self._poll_tries += 1
                self._send_poll(addr, inf[2], now, retry=True)
            else:
                self._poll_step_done(addr, inf[2], now)

    def _poll(self, now: float) -> None:
        if self._poll_inflight or not self._poll_due:
            return
        addr = min(self._poll_due, key=lambda a: self._poll_due[a])
        if self._poll_due[addr] > now:
            return
        self._cycle_got[addr] = set()
        self._send_poll(addr, PT.REQ_STD, now)

    def _poll_rto(self, addr: int) -> float:
        est = self._poll_rtt.get(addr)
        if est is None or not self.adaptive:
            return self.poll_timeout
        srtt, var = est
        return min(max(srtt + max(4 * var, 0.5 * srtt), self.poll_min_timeout), self.poll_timeout)

    def _send_poll(self, addr: int, kind: int, now: float, retry: bool = False) -> None:
        if not retry:
            self._poll_tries = 0
        self._poll_pid = 128 + (self._poll_pid + 1 - 128) % 128
        pid = self._poll_pid
        pkt = P.ReqStd() if kind == PT.REQ_STD else P.ReqNav()
        self._poll_sent_at = now
        self._poll_inflight = (addr, pid, kind, now + self._poll_rto(addr))
        self._health(addr).polls_sent += 1
        self._write(P.make_frame(pkt, self.src, addr, pid))

    def _poll_step_done(self, addr: int, kind: int, now: float) -> None:
        if kind == PT.REQ_STD and addr in self._poll_due:
            self._send_poll(addr, PT.REQ_NAV, now)
            return
        if addr in self._poll_due:
            due = self._poll_due[addr] + self.poll_period
            self._poll_due[addr] = due if due > now - self.poll_period else now
        got = self._cycle_got.pop(addr, set())
        if got:
            self._emit("cycle", addr, got, now)

    def _frame(self, fr: Frame, now: float) -> None:
        if fr.dst != self.src:
            return
        try:
            pkt = P.decode_packet(fr)
        except CommBoxError as exc:
            self.decoder.stats.note(f"undecodable packet from {fr.src}: {exc}")
            return
        addr = fr.src
        if addr not in self.known and addr != P.COMMBOX_ADDR:
            self.known.add(addr)
        if fr.type in (PT.STD, PT.NAV):
            h = self._health(addr)
            h.last_telemetry = now
            self._emit("std" if fr.type == PT.STD else "nav", addr, pkt.values, now)  # type: ignore[attr-defined]
            inf = self._poll_inflight
            want = PT.REQ_STD if fr.type == PT.STD else PT.REQ_NAV
            if inf and inf[0] == addr and inf[1] == fr.pid and inf[2] == want:
                h.polls_answered += 1
                self._poll_inflight = None
                r = now - self._poll_sent_at
                est = self._poll_rtt.get(addr)
                if est is None:
                    self._poll_rtt[addr] = (r, r / 2)
                else:
                    srtt, var = est
                    self._poll_rtt[addr] = (
                        0.875 * srtt + 0.125 * r,
                        0.75 * var + 0.25 * abs(srtt - r),
                    )
                self._cycle_got.setdefault(addr, set()).add(fr.type)
                self._poll_step_done(addr, want, now)
            elif fr.type == PT.NAV and addr not in self._poll_due:
                self._emit("cycle", addr, {fr.type}, now)  # broadcast telemetry
            return
        cmd = self.outstanding.get(addr)
        if cmd is None or cmd.pid != fr.pid:
            return  # late or duplicate reply: never credited to another command
        if fr.type == PT.ACK:
            ack: P.Ack = pkt  # type: ignore[assignment]
            if ack.acked_type != cmd.packet.TYPE:
                return
            del self.outstanding[addr]
            h = self._health(addr)
            self._rtt_sample(addr, cmd, now)
            if cmd.packet.TYPE == PT.SESSION:
                self._session_reply(cmd, ack, now)
                return
            if ack.status == Status.OK:
                h.acks += 1
                cmd.reply = ack
                cmd._finish(CmdState.ACKED, now)
                self._emit("acked", addr, cmd, now)
            else:
                h.failures += 1
                cmd.reply = ack
                cmd._finish(CmdState.FAILED, now, ack.reason or f"refused (status {ack.status})")
                self._emit("refused", addr, cmd, now)
        elif REPLY_TYPES.get(cmd.packet.TYPE) == fr.type:
            self._rtt_sample(addr, cmd, now)
            del self.outstanding[addr]
            self._health(addr).acks += 1
            cmd.reply = pkt
            cmd._finish(CmdState.ACKED, now)
            self._emit("acked", addr, cmd, now)
