"""`gcs agent`: one robot's controller in its own process, talking to the others over Zenoh.

The station's schedule drives the clock: tick k starts when the schedule of tick k arrives
(stage, leader array, matrix), so agents on hosts whose clocks differ still tick together.
At each tick the agent reads its robot's odometry, runs its row of the team's controllers
(`gcs.agents.core`) on what its neighbours published for tick k - 1, commands the robot and
publishes its own message. It listens only to the neighbours the stage's matrix gives it,
and, if it is a leader, to the planner's reference.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np

from controllers.base import LEADER_CODES, Gains
from drivers.agents.payload import Kind, Payload, PayloadError, decode, encode
from drivers.agents.session import open_session
from gcs.agents import keys
from gcs.agents.core import AgentCore, reference_of

log = logging.getLogger(__name__)

JOIN_TIMEOUT = 60.0
"""Seconds an agent waits for the station's first schedule before giving up."""
REFERENCE_WAIT = 0.05
"""Seconds a leader waits for tick k's reference after tick k's schedule arrived."""
NEIGHBOUR_WAIT = 0.5
"""Fraction of a period an agent waits, after the schedule of tick k, for its neighbours'
tick k - 1 messages; one that has not come by then is lost for this tick."""
SILENCE_TIMEOUT = 5.0
"""Seconds without a schedule after which an agent stops its robot and exits."""


@dataclass
class Schedule:
    """One tick of the station's schedule (Kind.SCHEDULE)."""

    k: int
    t: float
    stage: int
    stage_started: bool
    codes: np.ndarray
    matrix: np.ndarray
    placement: np.ndarray
    period: float
    last: bool

    @classmethod
    def of(cls, p: Payload) -> Schedule:
        f = p.fields
        return cls(
            p.k,
            p.t,
            int(f["stage"]),
            bool(f["stage_started"]),
            f["codes"].astype(int),
            f["matrix"],
            f["placement"],
            float(f["period"]),
            bool(f["last"]),
        )


def schedule_payload(s: Schedule) -> Payload:
    fields = {
        "stage": np.array(float(s.stage)),
        "stage_started": np.array(float(s.stage_started)),
        "codes": s.codes.astype(float),
        "matrix": np.asarray(s.matrix, dtype=float),
        "placement": s.placement,
        "period": np.array(s.period),
        "last": np.array(float(s.last)),
    }
    return Payload(Kind.SCHEDULE, 0, s.k, s.t, fields)


class Agent:
    """The agent of robot `robot` in run `run`, its robot on `link` (a `RobotLink`)."""

    def __init__(self, run: str, robot: int, link, connect: list[str], gains: Gains | None = None):
        self.run, self.robot, self.link = keys.check_run(run), robot, link
        self.gains = gains or Gains()
        self.session = open_session(connect=connect)
        self.schedules: queue.Queue[Schedule] = queue.Queue()
        self.core: AgentCore | None = None
        self._reference: Payload | None = None
        self._lock = threading.Lock()
        self._fresh_reference = threading.Condition(self._lock)
        self._arrived = threading.Condition(self._lock)
        self._inbox: list[Payload] = []
        self._listening: tuple[int, ...] | None = None
        self._subs: list = []
        self._ref_sub = None
        self._pub = self.session.declare_publisher(keys.message(run, robot))
        self._status = self.session.declare_publisher(keys.status(run, robot))
        self._sched_sub = self.session.declare_subscriber(keys.schedule(run), self._on_schedule)
        self.ticks = 0
        """Ticks this agent computed."""
        self.late = 0
        """Schedules skipped because a newer one was waiting (ticks missed)."""

    # --- what arrives (Zenoh's threads) --------------------------------------------------
    def _on_schedule(self, sample) -> None:
        try:
            self.schedules.put(Schedule.of(decode(sample.payload.to_bytes())))
        except (PayloadError, KeyError) as exc:
            log.warning("robot %d: bad schedule dropped: %s", self.robot, exc)

    def _on_message(self, sample) -> None:
        try:
            p = decode(sample.payload.to_bytes())
        except PayloadError as exc:
            log.warning("robot %d: bad message on %s dropped: %s", self.robot, sample.key_expr, exc)
            return
        with self._lock:
            self._inbox.append(p)
            self._arrived.notify_all()

    def _on_reference(self, sample) -> None:
        try:
            p = decode(sample.payload.to_bytes())
        except PayloadError:
            return
        with self._lock:
            if self._reference is None or p.k >= self._reference.k:
                self._reference = p
                self._fresh_reference.notify_all()

    # --- whom it listens to --------------------------------------------------------------
    def _listen(self, s: Schedule) -> None:
        """Subscribe to exactly the neighbours of this stage's row (and the reference when
        this robot leads): the matrix is enforced by whom the agent hears."""
        row = self.robot - 1
        neighbours = tuple(int(j) + 1 for j in np.flatnonzero(s.matrix[row]) if j != row)
        if neighbours != self._listening:
            for sub in self._subs:
                sub.undeclare()
            self._subs = [
                self.session.declare_subscriber(keys.message(self.run, j), self._on_message)
                for j in neighbours
            ]
            self._listening = neighbours
        leader = int(s.codes[row]) in LEADER_CODES
        if leader and self._ref_sub is None:
            self._ref_sub = self.session.declare_subscriber(
                keys.reference(self.run), self._on_reference
            )
        elif not leader and self._ref_sub is not None:
            self._ref_sub.undeclare()
            self._ref_sub = None

    def hello(self, state: float) -> None:
        """Status: 1 joined (waiting for the schedule), 2 robot placed, 0 leaving."""
        p = Payload(Kind.STATUS, self.robot, 0, time.time(), {"state": np.array(state)})
        self._status.put(encode(p))

    # --- the loop ------------------------------------------------------------------------
    def run_forever(self, stop: threading.Event | None = None) -> int:
        """Tick on the station's schedule until its last tick, silence or `stop`; 0 when the
        run ended, 1 when the station fell silent."""
        stop = stop or threading.Event()
        first = self._wait_first(stop)
        if first is None:
            if not stop.is_set():
                wait = JOIN_TIMEOUT
                log.error("robot %d: no schedule from a station in %.0f s", self.robot, wait)
            return 1
        n = len(first.codes)
        self.core = AgentCore(n, self.robot, self.gains)
        row = self.robot - 1
        if first.k < 0:  # the station is placing the robots before tick 0
            self.link.open(tuple(first.placement[row]))
            s = self._wait_start(stop)
            if s is None:
                if not stop.is_set():
                    log.error("robot %d: the station fell silent before tick 0", self.robot)
                return 1
        else:  # joined a run under way: the robot resumes from where the station last saw it
            last_seen = first.placement[row]
            self.link.open(tuple(last_seen) if np.isfinite(last_seen).all() else None)
            s = first
        try:
            while not stop.is_set():
                self._tick(s)
                if s.last:
                    return 0
                s = self._next(stop)
                if s is None:
                    if stop.is_set():
                        return 0
                    log.error("robot %d: the station fell silent: robot stopped", self.robot)
                    return 1
        finally:
            self.link.command(0.0, 0.0)
            self.hello(0.0)
        return 0

    def _wait_first(self, stop: threading.Event) -> Schedule | None:
        end = time.monotonic() + JOIN_TIMEOUT
        while not stop.is_set() and time.monotonic() < end:
            self.hello(1.0)  # until the station's schedule says it heard us
            try:
                return self.schedules.get(timeout=0.5)
            except queue.Empty:
                continue
        return None

    def _wait_start(self, stop: threading.Event) -> Schedule | None:
        """Report the robot placed until the station's tick 0 (or a later one) arrives; give up
        after JOIN_TIMEOUT, or SILENCE_TIMEOUT without the station's tick −1 (it repeats it
        while the others place their robots: silence means it is gone)."""
        end = time.monotonic() + JOIN_TIMEOUT
        heard = time.monotonic()
        while not stop.is_set() and time.monotonic() < min(end, heard + SILENCE_TIMEOUT):
            self.hello(2.0)
            try:
                s = self.schedules.get(timeout=0.2)
            except queue.Empty:
                continue
            heard = time.monotonic()
            if s.k >= 0:
                return s
        return None

    def _next(self, stop: threading.Event) -> Schedule | None:
        """The newest schedule (older ones waiting are ticks this agent missed)."""
        end = time.monotonic() + SILENCE_TIMEOUT
        while not stop.is_set():
            try:
                s = self.schedules.get(timeout=min(0.2, max(0.0, end - time.monotonic())))
            except queue.Empty:
                if time.monotonic() >= end:
                    return None
                continue
            while not self.schedules.empty():
                self.late += 1
                s = self.schedules.get_nowait()
            return s
        return None

    def _tick(self, s: Schedule) -> None:
        assert self.core is not None
        self._listen(s)
        row = self.robot - 1
        with self._lock:
            if int(s.codes[row]) in LEADER_CODES:  # the planner sends tick k's just before
                self._fresh_reference.wait_for(
                    lambda: self._reference is not None and self._reference.k >= s.k,
                    REFERENCE_WAIT,
                )
            self._arrived.wait_for(lambda: self._heard_all(s), NEIGHBOUR_WAIT * s.period)
            inbox, self._inbox = self._inbox, []
            ref = self._reference
        for p in inbox:
            self.core.hear(p)
        pose = np.asarray(self.link.pose(), dtype=float)
        velocity = np.asarray(self.link.velocity(), dtype=float)
        reference = reference_of(ref) if ref is not None else _no_reference()
        out = self.core.step(
            s.k, s.t, s.matrix, s.codes, pose, velocity, reference, s.stage_started
        )
        self.link.command(float(out.v[row]), float(out.omega[row]))
        msg = self.core.message(s.k, s.t, out)
        msg.fields["rx"] = self.core.received.astype(float)
        msg.fields["expected"] = self.core.expected.astype(float)
        msg.fields["wall"] = np.array(time.time())
        self._pub.put(encode(msg))
        self.ticks += 1

    def _heard_all(self, s: Schedule) -> bool:
        """Every neighbour of this tick has its tick k - 1 message here (lock held)."""
        row = self.robot - 1
        if s.k <= 0 or s.codes[row] == 0:
            return True
        newest = {p.robot - 1: p.k for p in self._inbox}
        for j in np.flatnonzero((s.matrix[row] != 0) & (s.codes != 0)):
            if j != row and max(newest.get(j, -2), self.core.newest(j)) < s.k - 1:
                return False
        return True

    def close(self) -> None:
        try:
            self.link.close()
        finally:
            self.session.close()


def _no_reference():
    """A reference of NaNs: what a leader knows before the planner's first one arrives."""
    from controllers.base import Reference

    nan3, nan4 = np.full(3, np.nan), np.full(4, np.nan)
    return Reference(nan3, nan3.copy(), nan4, nan4.copy(), np.full(2, np.nan), 1)
