"""What the console shows, gathered from the station services (no Textual here).

`Console` bundles the services one console drives: the experiment service (runs, snapshots,
events), the UAV station (operations, telemetry, command records) and the logs folder. The UI
reads them at its own rate; the only things kept here are display caches (a short history of
poses for trails and plots) and the operator's choices for the next run (which experiment,
which path, which robots on which links), which are not station state.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs.experiment.edf import (
    STAGE_SECONDS,
    EdfError,
    Experiment,
    example_names,
    example_path,
    read_edf,
)
from gcs.experiment.paths import PATH_NAMES
from gcs.runner import RunConfig, TickSnapshot
from gcs.station.events import EventLog
from gcs.station.experiments import ExperimentService
from sim.world import WorldConfig

SIM_LINK = "sim://"
DEFAULT_ARENA = (5.0, 5.0)
"""Width and height (m) of the walled arena when the experiment says nothing."""


@dataclass
class WorldChoice:
    """The simulated world of the next run: walls, obstacles, ghost mode (operator's choice,
    defaulting to the experiment's own simulator settings)."""

    arena: tuple[float, float] | None = DEFAULT_ARENA
    """Width, height (m) of the walls centred on the origin; None: no walls."""
    obstacles: list[tuple[float, float, float, float]] = field(default_factory=list)
    """Boxes (xmin, ymin, xmax, ymax) in metres."""
    ghost: bool = False
    """Robots pass through each other."""

    @classmethod
    def of(cls, exp: Experiment) -> WorldChoice:
        sim = getattr(exp, "sim", None)
        if sim is None:
            return cls()
        arena = getattr(sim, "arena", DEFAULT_ARENA)
        return cls(
            None if arena is None else (float(arena[0]), float(arena[1])),
            [tuple(float(v) for v in box) for box in getattr(sim, "obstacles", [])],
            bool(getattr(sim, "ghost", False)),
        )

    def world_config(self) -> WorldConfig:
        return WorldConfig(
            arena=self.arena, obstacles=tuple(self.obstacles), robot_collisions=not self.ghost
        )

    def texts(self) -> tuple[str, str]:
        """(arena, obstacles) as the world dialog shows them."""
        arena = "none" if self.arena is None else f"{self.arena[0]:g}x{self.arena[1]:g}"
        boxes = "; ".join(",".join(f"{v:g}" for v in box) for box in self.obstacles)
        return arena, boxes

    def summary(self) -> str:
        arena = "no walls" if self.arena is None else f"{self.arena[0]:g}x{self.arena[1]:g} m"
        parts = [arena]
        if self.obstacles:
            parts.append(f"{len(self.obstacles)} obstacle{'s' * (len(self.obstacles) > 1)}")
        if self.ghost:
            parts.append("ghost")
        return ", ".join(parts)


ARENA_SIDES = (1.0, 1e4)
"""Smallest and largest arena side (m): room for a robot to move, at most 10 km."""


def _number(token: str, what: str) -> float:
    try:
        value = float(token)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise ValueError(f"{what}: expected a number, found {token!r}")
    return value


def parse_world(arena: str, obstacles: str, ghost: bool) -> WorldChoice:
    """The world dialog's text: arena `WxH` (m) or `none`; obstacles `x0,y0,x1,y1` boxes (m)
    separated by `;`. Raises ValueError with one message naming the field."""
    text = arena.strip().lower()
    size: tuple[float, float] | None = None
    if text not in ("none", ""):
        w, sep, h = text.partition("x")
        if not sep:
            raise ValueError(f"arena: expected WxH in metres (e.g. 14x14) or none, found {arena!r}")
        size = (_number(w, "arena width"), _number(h, "arena height"))
        lo, hi = ARENA_SIDES
        if not all(lo <= v <= hi for v in size):
            raise ValueError(f"arena: each side from {lo:g} to {hi:g} m, found {arena!r}")
    boxes = []
    for k, item in enumerate(p for p in obstacles.split(";") if p.strip()):
        parts = item.replace(",", " ").split()
        if len(parts) != 4:
            raise ValueError(f"obstacle {k + 1}: expected x0,y0,x1,y1 in metres, found {item!r}")
        x0, y0, x1, y1 = (_number(v, f"obstacle {k + 1}") for v in parts)
        if not (x0 < x1 and y0 < y1):
            raise ValueError(f"obstacle {k + 1}: expected x0 < x1 and y0 < y1, found {item!r}")
        boxes.append((x0, y0, x1, y1))
    return WorldChoice(size, boxes, bool(ghost))


@dataclass
class RobotSetting:
    """The robot table's row: is robot `number` in the next run, and over which link."""

    number: int
    enabled: bool = True
    link: str = "sim://"


def experiment_choices(logs_dir: Path) -> list[tuple[str, Path]]:
    """(label, path) of the experiments the operator can pick: the `experiments` folder next
    to the logs folder first, then the shipped examples."""
    out: list[tuple[str, Path]] = []
    folder = Path(logs_dir).resolve().parent / "experiments"
    if folder.is_dir():
        out += [(p.stem, p) for p in sorted(folder.glob("*.edf"))]
    taken = {label for label, _ in out}
    for name in example_names():
        label = name if name not in taken else f"{name} (example)"
        out.append((label, example_path(name)))
    return out


def resolve_experiment(ref: str | Path) -> Path:
    """A file path for an experiment given as a path or an example name."""
    p = Path(ref)
    if p.suffix == ".edf" or p.exists():
        return p
    return example_path(str(ref))


@dataclass
class History:
    """Recent poses sampled by the UI tick, for trails and the x/y plot (a display cache)."""

    seconds: float = 30.0
    t: deque = field(default_factory=lambda: deque(maxlen=600))
    xy: deque = field(default_factory=lambda: deque(maxlen=600))

    def add(self, snap: TickSnapshot) -> None:
        if self.t and snap.t <= self.t[-1]:
            if snap.t < self.t[-1]:  # a new run started
                self.clear()
            else:
                return
        self.t.append(snap.t)
        self.xy.append(snap.pose[:, :2].copy())
        while self.t and self.t[0] < snap.t - self.seconds:
            self.t.popleft()
            self.xy.popleft()

    def clear(self) -> None:
        self.t.clear()
        self.xy.clear()

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(t (K,), xy (K, N, 2))."""
        if not self.t:
            return np.zeros(0), np.zeros((0, 0, 2))
        return np.array(self.t), np.stack(list(self.xy))


class Console:
    """The services behind one console session."""

    def __init__(
        self,
        logs_dir: str | Path = "logs",
        experiment: str | Path = "chapter2",
        path: str = "circle",
        robot_links: dict[int, str] | None = None,
        uav=None,
        experiments: ExperimentService | None = None,
        time_scale: float = 1.0,
        duration: float | None = None,
        leader: int = 1,
        follower: int = 2,
        distributed: bool = False,
    ):
        self.logs_dir = Path(logs_dir)
        self.distributed = distributed
        """Runs start as agent processes over Zenoh (`gcs tui --distributed`)."""
        self.distributed_options: dict = {}
        """Further `DistributedConfig` settings (endpoint, sim_port, ...) of those runs."""
        self.events = experiments.events if experiments is not None else EventLog()
        self.experiments = experiments or ExperimentService(self.events)
        self.uav = uav
        self.time_scale = time_scale
        self.duration = duration
        self.path = path if path in PATH_NAMES else "circle"
        self.history = History()
        self.robot_links = dict(robot_links or {})
        self.experiment: Experiment | None = None
        self.experiment_file: Path | None = None
        self.robots: list[RobotSetting] = []
        self.leader, self.follower = leader, follower
        self.world = WorldChoice()
        self.hidden_version = -1
        """Snapshots up to this version belong to an experiment no longer shown."""
        self.waypoints: dict[int, list] = {}
        """Waypoint lists being prepared per aircraft (the operator's draft, not yet sent)."""
        self.load_experiment(experiment)

    # --- experiment choice ---------------------------------------------------------------
    def choices(self) -> list[tuple[str, Path]]:
        items = experiment_choices(self.logs_dir)
        if self.experiment_file is not None and all(
            p.resolve() != self.experiment_file.resolve() for _, p in items
        ):
            items.insert(0, (self.experiment_file.stem, self.experiment_file))
        return items

    def load_experiment(self, ref: str | Path) -> Experiment:
        """Load an experiment (file or example name); raises EdfError/FileNotFoundError."""
        path = resolve_experiment(ref)
        exp = read_edf(path)
        if self.experiment is not None:
            self.hidden_version = self.experiments.latest()[0]
        self.experiment, self.experiment_file = exp, path
        self.world = WorldChoice.of(exp)
        sim_path = getattr(getattr(exp, "sim", None), "path", None)
        if sim_path in PATH_NAMES:
            self.path = sim_path
        self.history.clear()
        used = np.zeros(exp.n, dtype=bool)
        for stage in exp.stages:
            used |= stage.leaders != 0
        self.robots = [
            RobotSetting(i + 1, bool(used[i]), self.robot_links.get(i + 1, "sim://"))
            for i in range(exp.n)
        ]
        return exp

    # --- runs ----------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self.experiments.running

    def run_config(self) -> RunConfig:
        if self.experiment is None:
            raise EdfError("<console>", None, "no experiment loaded")
        enabled = [r.number for r in self.robots if r.enabled]
        if not enabled:
            raise ValueError("no robot is enabled; enable one in the robot table")
        links = {r.number: r.link for r in self.robots if r.enabled and r.link != "sim://"}
        return RunConfig(
            self.experiment,
            self.path,
            duration=self.duration,
            logs_dir=self.logs_dir,
            realtime=True,
            time_scale=self.time_scale,
            robots=enabled,
            links=links,
            world=self.world.world_config(),
        )

    def real_links(self) -> list[str]:
        """'robot N on URL' for each enabled robot the next run drives over a real link."""
        return [
            f"robot {r.number} on {r.link}" for r in self.robots if r.enabled and r.link != SIM_LINK
        ]

    def start(self) -> None:
        self.history.clear()
        if self.distributed:
            self.experiments.start_distributed(self.distributed_config())
        else:
            self.experiments.start(self.run_config())

    def distributed_config(self):
        """The next run as agents over Zenoh: the same experiment, path, duration and links."""
        from gcs.agents.station import DistributedConfig

        config = self.run_config()
        return DistributedConfig(
            config.experiment,
            path=config.path,
            duration=config.duration,
            logs_dir=Path(config.logs_dir),
            links=dict(config.links),
            **self.distributed_options,
        )

    def stop(self) -> None:
        self.experiments.stop()

    def stage_status(self, snap: TickSnapshot | None) -> str:
        if snap is None:
            return "running, waiting for data" if self.running else "stopped · F5 runs"
        left = STAGE_SECONDS - (snap.t % STAGE_SECONDS)
        state = "running" if self.running else self.end_state()
        return f"stage {snap.stage}/9 {left:4.1f} s left · t {snap.t:5.1f} s · {state}"

    def end_state(self) -> str:
        """How the last run ended: 'stopped' (by the operator), 'failed' or 'ended'."""
        service = self.experiments
        result = getattr(service, "result", None)
        if getattr(service, "error", None):
            return "failed"
        if result is not None and getattr(result, "stopped_early", False):
            return "stopped"
        return "ended"

    # --- links ---------------------------------------------------------------------------
    def lost_links(self, snap: TickSnapshot | None) -> list[str]:
        """One line per link that is down: robots (from the run) and aircraft (the station's
        `link_state`, the one definition of a lost aircraft link)."""
        out = []
        if snap is not None and self.running:
            out += [f"robot {r}" for r in snap.lost_links]
        uav = self.uav
        if uav is not None:
            out += [f"aircraft {a}" for a in self.polled() if uav.link_state(a) == "lost"]
        return out

    def polled(self) -> list[int]:
        return list(self.uav.adapter.poll_addrs) if self.uav is not None else []

    def airborne(self) -> list[int]:
        """Aircraft flying now (quitting leaves them without this station)."""
        if self.uav is None:
            return []
        return [
            a
            for a in sorted(set(self.polled()) | set(self.uav.store.addrs()))
            if self.uav.airborne(a)
        ]

    def follower_active(self) -> list[int]:
        """Aircraft flying in follower mode (they need this station as their leader source)."""
        if self.uav is None:
            return []
        from drivers.commbox.packets import Mode

        fm = getattr(self.uav, "follower", None)
        if fm is not None and fm.active:
            return [fm.follower]
        out = []
        for addr in self.uav.store.addrs():
            tel = self.uav.store.latest(addr)
            if tel is not None and tel.mode == int(Mode.FOLLOW):
                out.append(addr)
        return out

    close_reason = ""
    """Why the console closes when it is not the operator (a signal): the run's stop reason."""

    def close(self) -> None:
        if self.running:
            self.experiments.stop(reason=self.close_reason)
        if self.uav is not None:
            self.uav.close()


def console_uav_link(url: str) -> str:
    """The console runs the simulated aircraft on the wall clock (the UI does not pump)."""
    if url.startswith("sim://") and "clock=" not in url:
        return url + ("&" if "?" in url else "?") + "clock=wall"
    return url


def fmt_time(wall: float) -> str:
    return time.strftime("%H:%M:%S", time.localtime(wall))


def display_path(path: Path) -> str:
    """A path relative to the working directory when it lies below it."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)
