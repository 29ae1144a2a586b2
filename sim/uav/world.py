"""The simulated UAV world: N aircraft with autopilots behind one CommBox.

Byte-level interface for the station side: `station_write(bytes)` / `station_read() -> bytes`;
`advance(t)` moves simulated time forward (physics at 20 Hz, radio events in between).
The radio is a shared broadcast medium: every aircraft hears every uplink packet (each filters
by destination address), with seeded faults in each direction and an optional baud rate that
serialises packets on the air.
"""

from __future__ import annotations

import collections
import heapq
import itertools
import math
import threading
from dataclasses import dataclass, field

from drivers.commbox import packets as P
from drivers.commbox.framing import CommBoxError, Decoder, Frame, encode_frame
from drivers.commbox.packets import COMMBOX_ADDR, PT, Status
from sim.uav.aircraft import DEFAULT_HOME, Aircraft, ne_to_latlon
from sim.uav.autopilot import Autopilot
from sim.uav.faults import FaultConfig, FaultInjector

PHYS_DT = 0.05
RC_PERIOD = 1.0 / 13.0
BROADCAST_PERIOD = 1.0 / 6.0
RADIO_LOG_MAX = 50_000
"""Radio records kept (the newest): about an hour of two aircraft polled at 2 Hz."""


@dataclass(slots=True)
class RadioRecord:
    t: float
    direction: str  # "up" (to aircraft) or "down"
    addr: int
    type: int
    pid: int


def _sticks_out_of_range(s: P.RcSticks) -> str:
    """'' if the transmitter could send these sticks (percent), else the refusal."""
    for name, lo in (("aileron", -100), ("elevator", -100), ("throttle", 0), ("rudder", -100)):
        value = getattr(s, name)
        if not lo <= value <= 100:
            return f"refused: {name} {value} % outside {lo}..100"
    return ""


@dataclass
class UavWorld:
    n: int = 2
    faults: FaultConfig = field(default_factory=FaultConfig)
    seed: int = 0
    home: tuple[float, float] = DEFAULT_HOME
    wind: tuple[float, float] = (0.0, 0.0)
    baud: float | None = None

    def __post_init__(self) -> None:
        self.t = 0.0
        self.lock = threading.RLock()
        self.autopilots: dict[int, Autopilot] = {}
        for i in range(1, self.n + 1):
            n0, e0 = 20.0 * (i - 1), 0.0
            ac = Aircraft(home=self.home, wind=self.wind, seed=self.seed * 100 + i, n=n0, e=e0)
            self.autopilots[i] = Autopilot(i, ac)
        self.up_faults = FaultInjector(self.faults, self.seed, "up")
        self.down_faults = FaultInjector(self.faults, self.seed, "down")
        self._station_dec = Decoder()
        self._air_dec = {a: Decoder() for a in self.autopilots}
        self._events: list = []  # heap of (time, seq, kind, payload)
        self._seq = itertools.count()
        self._out = bytearray()
        self._up_busy = 0.0
        self._down_busy = 0.0
        self._next_phys = 0.0
        self._next_rc = 0.0
        self._next_bcast = 0.0
        self.rc_dest = 1
        self.rc_sticks = P.RcSticks(0, 0, 0, 0)
        self.radio_log: collections.deque[RadioRecord] = collections.deque(maxlen=RADIO_LOG_MAX)
        self.silent: set[int] = set()
        """Aircraft whose radio is dead (they neither hear nor are heard): a per-aircraft outage."""
        self.commbox_dropped = 0
        self.malformed = 0
        """Frames with a good check that the CommBox or an autopilot could not use (dropped)."""
        self.malformed_notes: collections.deque[str] = collections.deque(maxlen=20)
        self.internal_errors = 0

    # --- station side --------------------------------------------------------------------
    def station_write(self, data: bytes) -> None:
        with self.lock:
            for fr in self._station_dec.feed(data):
                self._guarded(self._from_station, fr)
            self.commbox_dropped = (
                self._station_dec.stats.bad_check + self._station_dec.stats.bad_escape
            )

    def station_read(self) -> bytes:
        with self.lock:
            out = bytes(self._out)
            self._out.clear()
            return out

    def _from_station(self, fr: Frame) -> None:
        if fr.dst == COMMBOX_ADDR:
            self._commbox_packet(fr)
            return
        self._uplink(encode_frame(fr), fr)

    def _drop(self, fr: Frame, why: str) -> None:
        self.malformed += 1
        self.malformed_notes.append(f"type {fr.type} from {fr.src} to {fr.dst}: {why}")

    def _commbox_packet(self, fr: Frame) -> None:
        status, reason = Status.OK, ""
        try:
            if fr.type == PT.RC_DEST:
                addr = P.RcDest.decode(fr.payload).addr  # type: ignore[attr-defined]
                if addr not in self.autopilots:
                    status, reason = Status.REFUSED, f"refused: no aircraft at address {addr}"
                else:
                    self.rc_dest = addr
            elif fr.type == PT.RC_STICKS:
                sticks: P.RcSticks = P.RcSticks.decode(fr.payload)  # type: ignore[assignment]
                reason = _sticks_out_of_range(sticks)
                if reason:
                    status = Status.REFUSED
                else:
                    self.rc_sticks = sticks
            else:
                status, reason = Status.REFUSED, f"refused: CommBox does not handle type {fr.type}"
        except CommBoxError as exc:  # wrong payload length: answered, counted, never fatal
            self._drop(fr, str(exc))
            status, reason = Status.BAD_PACKET, str(exc)
        ack = P.make_frame(P.Ack(fr.type, status, reason), COMMBOX_ADDR, fr.src, fr.pid)
        self._out += encode_frame(ack)

    # --- radio ---------------------------------------------------------------------------
    def _airtime(self, nbytes: int) -> float:
        return nbytes * 10.0 / self.baud if self.baud else 0.0

    def _uplink(self, data: bytes, fr: Frame | None, now: float | None = None) -> None:
        now = self.t if now is None else now
        start = max(now, self._up_busy)
        done = start + self._airtime(len(data))
        self._up_busy = done
        if fr is not None and fr.type != PT.RC_STICKS:
            self.radio_log.append(RadioRecord(now, "up", fr.dst, fr.type, fr.pid))
        for delay, b in self.up_faults.apply(data, now):
            self._push(done + delay, "air", b)

    def _downlink(self, fr: Frame, now: float) -> None:
        if fr.src in self.silent:
            return
        data = encode_frame(fr)
        start = max(now, self._down_busy)
        done = start + self._airtime(len(data))
        self._down_busy = done
        self.radio_log.append(RadioRecord(now, "down", fr.src, fr.type, fr.pid))
        for delay, b in self.down_faults.apply(data, now):
            self._push(done + delay, "ground", b)

    def _push(self, t: float, kind: str, data: bytes) -> None:
        heapq.heappush(self._events, (t, next(self._seq), kind, data))

    def _deliver(self, t: float, kind: str, data: bytes) -> None:
        if kind == "ground":
            self._out += data  # the CommBox forwards only frames with a good check
            return
        for addr, ap in self.autopilots.items():
            if addr in self.silent:
                continue
            for fr in self._air_dec[addr].feed(data):
                self._guarded(self._to_aircraft, fr, ap, t)

    def _to_aircraft(self, fr: Frame, ap: Autopilot, t: float) -> None:
        for reply in ap.receive(fr, t):
            self._downlink(reply, t)

    def _guarded(self, handle, fr: Frame, *args) -> None:
        """One frame never stops the CommBox: a frame whose handling fails is dropped and
        counted in `internal_errors` (a simulator bug; the fuzz test keeps it at 0)."""
        try:
            handle(fr, *args)
        except Exception as exc:  # noqa: BLE001 - counted and noted, the radio goes on
            self.internal_errors += 1
            self._drop(fr, f"{type(exc).__name__}: {exc}")

    # --- time ----------------------------------------------------------------------------
    def advance(self, t_end: float) -> None:
        """Run the world up to simulated time `t_end`."""
        with self.lock:
            while True:
                t_next = min(self._next_phys, self._next_rc, self._next_bcast)
                if self._events and self._events[0][0] <= t_next:
                    t_next = self._events[0][0]
                if t_next > t_end:
                    break
                self.t = max(self.t, t_next)
                if self._events and self._events[0][0] <= self.t:
                    _, _, kind, data = heapq.heappop(self._events)
                    self._deliver(self.t, kind, data)
                elif self._next_phys <= self.t:
                    self._physics(PHYS_DT)
                    self._next_phys += PHYS_DT
                elif self._next_rc <= self.t:
                    self._next_rc += RC_PERIOD
                    fr = P.make_frame(self.rc_sticks, COMMBOX_ADDR, self.rc_dest, 0)
                    self._uplink(encode_frame(fr), fr)
                else:
                    self._next_bcast += BROADCAST_PERIOD
                    for addr, ap in self.autopilots.items():
                        if ap.broadcast:
                            for kind_ in (PT.REQ_STD, PT.REQ_NAV):
                                fr = P.make_frame(ap.telemetry(kind_, self.t), addr, P.GCS_ADDR)
                                self._downlink(fr, self.t)
            self.t = max(self.t, t_end)

    def _physics(self, dt: float) -> None:
        for ap in self.autopilots.values():
            ap.check_failsafes(self.t)
            ap.aircraft.step(dt, *ap.control(self.t))

    # --- inspection helpers for tests and the UI -------------------------------------------
    def aircraft(self, addr: int) -> Aircraft:
        return self.autopilots[addr].aircraft

    def position(self, addr: int) -> tuple[float, float, float]:
        ac = self.aircraft(addr)
        lat, lon = ne_to_latlon(ac.n, ac.e, ac.home)
        return lat, lon, ac.h

    def distance(self, a: int, b: int) -> float:
        pa, pb = self.aircraft(a), self.aircraft(b)
        return math.hypot(pa.n - pb.n, pa.e - pb.e)
