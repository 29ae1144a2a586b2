"""Fixed data for snapshot tests: a finished run's last tick, two aircraft, one log folder."""

from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers.commbox.client import LinkHealth
from gcs.experiment.edf import example_path, read_edf
from gcs.logbook import LogWriter
from gcs.runner import TickSnapshot
from gcs.station.events import Event, EventLog
from gcs.tui.app import build_app
from gcs.uav.core import CommandHistory
from gcs.uav.telemetry import Telemetry

T_END = 23.4
WALL = 1_767_268_800.0  # 2026-01-01 12:00:00 UTC


def pose_at(t: float) -> np.ndarray:
    """Four robots on a 1 m circle about a virtual centre moving on a 0.75 m circle."""
    w = 0.1 / 0.75
    vc = np.array([0.75 * math.cos(w * t), 0.75 * math.sin(w * t)])
    out = np.full((5, 3), np.nan)
    for i in range(4):
        a = w * t + i * math.pi / 2
        out[i] = (vc[0] + math.cos(a), vc[1] + math.sin(a), a + math.pi / 2)
    return out


def snapshot() -> TickSnapshot:
    exp = read_edf(example_path("chapter2"))
    stage = exp.stage(3)
    pose = pose_at(T_END)
    w = 0.1 / 0.75
    vc = np.array([0.75 * math.cos(w * T_END), 0.75 * math.sin(w * T_END), w * T_END + math.pi / 2])
    target = pose[:, :2] + 0.05
    vel = np.where(np.isfinite(pose[:, :2]), np.array([[0.23, 0.13]]), np.nan)
    return TickSnapshot(
        t=T_END,
        stage=3,
        codes=np.where(np.arange(5) < 4, stage.leaders, 0),
        matrix=stage.matrix.copy(),
        pose=pose,
        true_pose=pose.copy(),
        velocity=vel,
        hand=pose[:, :2].copy(),
        target=target,
        vc_estimate=np.tile(vc, (5, 1)),
        team=np.array([4.0, 4.0, 4.0, 3.9, np.nan]),
        vc=vc,
        lost_links=[],
    )


class FixedExperiments:
    """Stands in for ExperimentService: a run that ended at T_END, with its events."""

    def __init__(self) -> None:
        self.events = EventLog()
        for k, (source, text, level) in enumerate(
            [
                ("experiment", "started chapter2 on path circle (real time)", "info"),
                ("uav", "polling aircraft [1, 2]", "info"),
                ("robot", "robot 3: link lost", "error"),
                ("robot", "robot 3: link back", "info"),
                (
                    "experiment",
                    "stopped after 23.4 s; logs in logs/20260101-120000-chapter2",
                    "info",
                ),
            ]
        ):
            self.events._events.append(Event(k + 1, WALL + 5 * k, source, level, text))
        self.events._seq = 5
        self._snap = snapshot()
        self.result = None
        self.error = None

    running = False

    def latest(self):
        return 234, self._snap

    def start(self, config) -> None:
        raise RuntimeError("fixed data: no runs")

    def stop(self, timeout: float = 5.0, reason: str = "") -> None:
        pass


@dataclass
class UavEvent:
    """The station's event as common-interfaces.md gives it (t, addr, kind, text, seq, alert)."""

    t: float
    addr: int
    kind: str
    text: str
    seq: int
    alert: bool = False


@dataclass
class Record:
    t: float
    addr: int
    desc: str
    state: str
    reason: str = ""


class FixedClient:
    poll_addrs = [1, 2]
    known = {1, 2}

    def link_health(self, addr: int) -> LinkHealth:
        return LinkHealth(addr, last_telemetry=99.7 if addr == 1 else 99.5)

    def poll_health(self, addr: int):
        """The adapter's view (`gcs.uav.adapter.PollHealth`) of the same link."""
        from gcs.uav.adapter import PollHealth

        return PollHealth(self.link_health(addr).last_telemetry, 10, 10, 0)


class FixedStore:
    def __init__(self, tel: dict[int, Telemetry]):
        self.tel = tel

    def addrs(self):
        return sorted(self.tel)

    def latest(self, addr):
        return self.tel.get(addr)


def telemetry(addr: int) -> Telemetry:
    std = {
        "altitude": 60.0 + 10 * addr,
        "airspeed": 13.2 - 0.4 * addr,
        "roll": math.radians(12.0 * addr),
        "pitch": math.radians(3.0),
        "battery": 12.1 - 0.1 * addr,
        "mode": 5 if addr == 1 else 16,
        "system_status": (1 << 1 if addr == 1 else 0) | (1 << 2) | (1 << 3) | (1 << 14),
        "failsafe_status": 0 if addr == 1 else 0b1000,
        "gps_sats": 9,
        "throttle": 55 + addr,
    }
    nav = {
        "lat": 40.2338,
        "lon": -111.6585,
        "course": math.radians(87.0 + addr),
        "ground_speed": 12.5,
        "current_command": 1,
        "home_lat": 40.2338 - 0.001 * addr,
        "home_lon": -111.6585,
        "desired_lat": 40.2338 + 0.002,
        "desired_lon": -111.6585,
    }
    return Telemetry(addr, 99.7, 99.7, 99.7, std, nav)


class FixedUav:
    """Stands in for UavStation: two aircraft in the air, a few commands acknowledged."""

    link = "sim://?clock=wall"
    world = None
    follower = None

    def __init__(self) -> None:
        self.client = self.adapter = FixedClient()
        self.store = FixedStore({1: telemetry(1), 2: telemetry(2)})
        self._lock = threading.RLock()
        self.events: list = []
        self.loggers: dict = {}
        self.commands = CommandHistory()
        for record in [
            Record(12.0, 1, "zero pressure", "acked"),
            Record(14.5, 1, "check sensors", "acked"),
            Record(20.1, 1, "take-off waypoint", "acked"),
            Record(20.2, 1, "mode takeoff", "acked"),
            Record(61.0, 2, "mode nav", "failed", "refused: navigation without waypoints"),
            Record(70.3, 2, "follower waypoint", "pending"),
        ]:
            self.commands.add(record)

        self.acked_upto = 0
        self.lost: set[int] = set()
        self.plans = {1: [object()] * 3}

    def now(self) -> float:
        return 100.0

    def telemetry(self, addr: int):
        return self.store.latest(addr)

    def link_state(self, addr: int) -> str:
        return "lost" if addr in self.lost else "ok"

    def airborne(self, addr: int) -> bool:
        return True

    def alert(self, addr: int, kind: str, text: str) -> UavEvent:
        """The station saw something the operator must acknowledge."""
        event = UavEvent(99.0, addr, kind, text, len(self.events) + 1, True)
        self.events.append(event)
        return event

    def __getattr__(self, name: str):
        """Every other operation: refused (fixed data sends nothing)."""
        from gcs.uav.station import OpResult

        return lambda *args, **kwargs: OpResult(False, f"{name}: fixed data, nothing sent")

    def alerts(self) -> list:
        return [e for e in self.events if e.alert and e.seq > self.acked_upto]

    def acknowledge_alerts(self, upto_seq: int | None = None) -> None:
        self.acked_upto = max(self.acked_upto, len(self.events) if upto_seq is None else upto_seq)

    def close(self) -> None:
        pass


def write_run(logs: Path) -> Path:
    """One run folder with a planner log and two robot logs of fixed data."""
    folder = logs / "20260101-120000-chapter2"
    folder.mkdir(parents=True)
    (folder / "metadata.json").write_text(
        json.dumps({"experiment": "chapter2", "path": "circle", "seed": 0})
    )
    cols = ["t", "x", "y", "theta", "v", "omega", "code", "stage"]
    ts = np.arange(0.0, T_END, 0.1)
    for r in (1, 2):
        w = LogWriter(folder / f"robot{r}.txt", cols, ["fixed data"])
        for t in ts:
            p = pose_at(t)[r - 1]
            w.write_row([t, p[0], p[1], p[2], 0.25, 0.13, 3 if r == 1 else 1, 1 + int(t // 10)])
        w.close()
    w = LogWriter(folder / "planner.txt", ["t", "stage", "vc_x", "vc_y"], ["fixed data"])
    for t in ts:
        w.write_row([t, 1 + int(t // 10), 0.75 * math.cos(t / 7.5), 0.75 * math.sin(t / 7.5)])
    w.close()
    return folder


def fixed_app(workdir: Path):
    logs = workdir / "logs"
    write_run(logs)
    app = build_app(
        "chapter2", "circle", None, None, logs, uav=FixedUav(), experiments=FixedExperiments()
    )
    history = app.gcs.history
    for t in np.arange(0.0, T_END + 1e-9, 0.2):
        history.t.append(float(t))
        history.xy.append(pose_at(float(t))[:, :2])
    history.t[-1] = T_END
    return app
