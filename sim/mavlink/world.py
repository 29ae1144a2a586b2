"""N simulated aircraft as MAVLink vehicles behind one shared telemetry radio.

The same byte-level interface as `sim.uav.world.UavWorld` (so `CommBoxServer` and
`WorldTransport` serve either): `station_write(bytes)`, `station_read() -> bytes`,
`advance(t)`. The station's byte stream is cut into MAVLink frames; each frame crosses the
radio with seeded faults (`sim.uav.faults`) and every vehicle hears it (each filters by
`target_system`); the vehicles' frames cross back with the same faults. A corrupted frame
fails its CRC at the receiver and is dropped there.
"""

from __future__ import annotations

import collections
import heapq
import itertools
import json
import math
import threading
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mav

from sim.mavlink.vehicle import MavVehicle
from sim.uav.aircraft import DEFAULT_HOME, Aircraft, ne_to_latlon
from sim.uav.autopilot import Autopilot
from sim.uav.faults import FaultConfig, FaultInjector

PHYS_DT = 0.05


@dataclass
class MavWorld:
    n: int = 2
    faults: FaultConfig = field(default_factory=FaultConfig)
    seed: int = 0
    home: tuple[float, float] = DEFAULT_HOME
    wind: tuple[float, float] = (0.0, 0.0)
    time_scale: float = 1.0
    """Simulated seconds per station second (the vehicles' resend window scales with it)."""

    def __post_init__(self) -> None:
        self.t = 0.0
        self.lock = threading.RLock()
        self.vehicles: dict[int, MavVehicle] = {}
        for i in range(1, self.n + 1):
            ac = Aircraft(
                home=self.home, wind=self.wind, seed=self.seed * 100 + i, n=20.0 * (i - 1)
            )
            self.vehicles[i] = MavVehicle(Autopilot(i, ac))
            self.vehicles[i].repeat_window *= self.time_scale
        self.up_faults = FaultInjector(self.faults, self.seed, "up")
        self.down_faults = FaultInjector(self.faults, self.seed, "down")
        self._station = mav.MAVLink(None)
        self._station.robust_parsing = True
        self._events: list = []
        self._seq = itertools.count()
        self._out = bytearray()
        self._next_phys = 0.0
        self.uplink_frames = 0
        self.downlink_frames = 0
        self.internal_errors = 0
        """Frames or ticks whose handling raised (a simulator bug; the fuzz test keeps it 0)."""
        self.error_notes: collections.deque[str] = collections.deque(maxlen=20)

    # --- station side --------------------------------------------------------------------
    def station_write(self, data: bytes) -> None:
        with self.lock:
            for m in self._station.parse_buffer(data) or []:
                if m.get_type() == "BAD_DATA":
                    continue
                self.uplink_frames += 1
                for delay, b in self.up_faults.apply(bytes(m.get_msgbuf()), self.t):
                    self._push(self.t + delay, "air", b)

    def station_read(self) -> bytes:
        with self.lock:
            out = bytes(self._out)
            self._out.clear()
            return out

    # --- radio ---------------------------------------------------------------------------
    def _push(self, t: float, kind: str, data: bytes) -> None:
        heapq.heappush(self._events, (t, next(self._seq), kind, data))

    def _downlink(self, frames: list[bytes]) -> None:
        for frame in frames:
            self.downlink_frames += 1
            for delay, b in self.down_faults.apply(frame, self.t):
                self._push(self.t + delay, "ground", b)

    def _deliver(self, kind: str, data: bytes) -> None:
        if kind == "ground":
            self._out += data
            return
        for vehicle in self.vehicles.values():
            self._guarded(lambda v=vehicle: self._downlink(v.receive(data, self.t)), "frame")

    def _guarded(self, work, what: str) -> None:
        """One frame (or one vehicle's tick) never stops the simulator: a failure is counted in
        `internal_errors`, noted, and the radio goes on."""
        try:
            work()
        except Exception as exc:  # noqa: BLE001 - counted and noted, the radio goes on
            self.internal_errors += 1
            self.error_notes.append(f"t {self.t:.2f}: {what}: {type(exc).__name__}: {exc}")

    def _tick(self, vehicle: MavVehicle) -> None:
        vehicle.physics(PHYS_DT, self.t)
        self._downlink(vehicle.tick(self.t))

    # --- time ----------------------------------------------------------------------------
    def advance(self, t_end: float) -> None:
        """Run the world up to simulated time `t_end` (physics at 20 Hz, radio in between)."""
        with self.lock:
            while True:
                t_next = self._next_phys
                if self._events and self._events[0][0] <= t_next:
                    t_next = self._events[0][0]
                if t_next > t_end:
                    break
                self.t = max(self.t, t_next)
                if self._events and self._events[0][0] <= self.t:
                    _, _, kind, data = heapq.heappop(self._events)
                    self._deliver(kind, data)
                else:
                    for vehicle in self.vehicles.values():
                        self._guarded(lambda v=vehicle: self._tick(v), "tick")
                    self._next_phys += PHYS_DT
            self.t = max(self.t, t_end)

    # --- ground truth --------------------------------------------------------------------
    def write_truth(self, stream) -> None:
        """Every vehicle's ground-truth records (`MavVehicle.note`) to `stream`, one JSON
        object a line, flushed at once (another process reads the file as it grows)."""

        def write(record: dict) -> None:
            stream.write(json.dumps(record, separators=(",", ":")) + "\n")
            stream.flush()

        with self.lock:
            for vehicle in self.vehicles.values():
                vehicle.truth = write

    # --- inspection for tests ------------------------------------------------------------
    def position(self, sysid: int) -> tuple[float, float, float]:
        ac = self.vehicles[sysid].ap.aircraft
        lat, lon = ne_to_latlon(ac.n, ac.e, ac.home)
        return lat, lon, ac.h

    def distance(self, a: int, b: int) -> float:
        pa, pb = self.vehicles[a].ap.aircraft, self.vehicles[b].ap.aircraft
        return math.hypot(pa.n - pb.n, pa.e - pb.e)
