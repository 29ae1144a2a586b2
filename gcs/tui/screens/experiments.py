"""Experiments tab (thesis fig. 2.1): pick, run and watch an experiment."""

from __future__ import annotations

import math

import numpy as np
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, RichLog, Select

from controllers.angles import wrap_angle
from controllers.base import CODE_NAMES
from gcs.experiment.paths import PATH_NAMES
from gcs.runner import TickSnapshot
from gcs.tui.model import Console, fmt_time
from gcs.tui.widgets.line import TextLine
from gcs.tui.widgets.map import MapView, Robot, Scene, robot_colour
from gcs.tui.widgets.plots import PLOT_COLOURS, LinePlot
from gcs.tui.widgets.tables import TextTable

COLUMNS = [
    ("#", "robot", 2),
    ("x m", "x", 5),
    ("y m", "y", 5),
    ("θ °", "th", 4),
    ("v m/s", "v", 5),
    ("code", "code", 4),
    ("team", "team", 4),
    ("nbrs", "nbrs", 5),
]
TRAIL_SECONDS = 8.0
MAP_HZ = 2.5
"""Map redraws per second: a robot at 0.3 m/s crosses a 0.17 m cell of an 80-column map in
about half a second."""
PLOT_HZ = 1.0
"""x/y plot redraws per second (plotext is the costliest widget to draw)."""


OPEN_EXTENT = 3.0
"""Half-width (m) of the map when the arena has no walls."""


def walls_of(arena: tuple[float, float] | None) -> tuple[float, float, float, float] | None:
    """(xmin, xmax, ymin, ymax) of walls of width x height metres centred on the origin."""
    if arena is None:
        return None
    half_w, half_h = float(arena[0]) / 2, float(arena[1]) / 2
    return (-half_w, half_w, -half_h, half_h)


def neighbours(matrix: np.ndarray, row: int) -> str:
    nb = [str(j + 1) for j in np.flatnonzero(matrix[row])]
    return ",".join(nb) if nb else "-"


def fmt(value: float, spec: str) -> str:
    return "-" if not math.isfinite(value) else format(value, spec)


def build_scene(snap: TickSnapshot | None, t: np.ndarray, xy: np.ndarray, walls) -> Scene:
    margin = 0.1
    box = walls or (-OPEN_EXTENT, OPEN_EXTENT, -OPEN_EXTENT, OPEN_EXTENT)
    extent = (box[0] - margin, box[1] + margin, box[2] - margin, box[3] + margin)
    scene = Scene(extent=extent, walls=walls)
    if snap is None:
        return scene
    for i in range(len(snap.pose)):
        x, y, th = (float(v) for v in snap.pose[i])
        if not math.isfinite(x):
            continue
        colour = robot_colour(i)
        scene.robots.append(Robot(str(i + 1), x, y, th, colour))
        tx, ty = (float(v) for v in snap.target[i])
        scene.targets.append((tx, ty, colour))
        if len(t):
            recent = t >= snap.t - TRAIL_SECONDS
            scene.trails.append((xy[recent, i, :], colour))
    vc = snap.vc
    scene.vc = (float(vc[0]), float(vc[1]))
    return scene


class ExperimentsPane(Vertical):
    """Controls, status, the map, the per-robot table, the x/y plot and the event log."""

    def __init__(self, console: Console, **kwargs):
        super().__init__(**kwargs)
        self.gcs = console
        self._rows: list[int] = []
        self._event_seq = 0
        self.walls = walls_of(console.world.arena)
        self.map_updates = 0

    def compose(self) -> ComposeResult:
        c = self.gcs
        choices = c.choices()
        current = c.experiment_file
        value = next((str(p) for _, p in choices if current and p == current), str(choices[0][1]))
        with Horizontal(id="exp-controls"):
            yield Select(
                [(label, str(p)) for label, p in choices],
                value=value,
                allow_blank=False,
                id="exp-file",
                compact=True,
            )
            yield Select(
                [(p, p) for p in PATH_NAMES],
                value=c.path,
                allow_blank=False,
                id="exp-path",
                compact=True,
            )
            yield Button("Run", id="exp-run", variant="success", compact=True)
            yield Button("Stop", id="exp-stop", variant="error", compact=True)
            yield Button("Robots", id="exp-robots", compact=True)
            yield Button("World", id="exp-world", compact=True)
        yield TextLine("", id="exp-status")
        with Horizontal(id="exp-body"):
            yield MapView(id="map")
            with Vertical(id="exp-side"):
                yield TextTable(COLUMNS, id="robot-table")
                yield LinePlot(title="x, y (m) vs t (s)", id="xy-plot")
                yield RichLog(id="event-log", max_lines=500, wrap=True, markup=False, min_width=20)

    def on_mount(self) -> None:
        self.reset_rows()
        self.refresh_status(None)

    # --- the robot table follows the loaded experiment -------------------------------------
    def reset_rows(self) -> None:
        table = self.query_one("#robot-table", TextTable)
        table.clear()
        self._rows = [r.number for r in self.gcs.robots if r.enabled]
        self._shown: dict[int, dict[str, str]] = {}
        for number in self._rows:
            table.add_row(str(number), str(number), *["-"] * (len(COLUMNS) - 1))

    def refresh_status(self, snap: TickSnapshot | None) -> None:
        """The run's state first (it must never be cut), then what the next run will be."""
        c = self.gcs
        exp = c.experiment
        links = {r.number: r.link for r in c.robots if r.enabled}
        real = sum(v != "sim://" for v in links.values())
        where = f"{real} on links" if real else "sim"
        head = f"{exp.name if exp else '-'} {c.path}, {len(links)} on {where}, "
        self.query_one("#exp-status", TextLine).set(
            f"{c.stage_status(snap)} · {head}{c.world.summary()}"
        )

    def set_walls(self, arena: tuple[float, float] | None) -> None:
        self.walls = walls_of(arena)
        self.query_one("#map", MapView).set_scene(build_scene(None, np.zeros(0), None, self.walls))

    def clear_live(self) -> None:
        """Another experiment is loaded: no poses, trails or plots of the previous one."""
        self.reset_rows()
        self.set_walls(self.gcs.world.arena)
        self.query_one("#xy-plot", LinePlot).show([])
        self.query_one("#exp-path", Select).value = self.gcs.path
        self.refresh_status(None)

    def refresh_choices(self) -> None:
        """Offer every experiment file now on disk (a file just saved included)."""
        select = self.query_one("#exp-file", Select)
        current = select.value
        choices = self.gcs.choices()
        with select.prevent(Select.Changed):
            select.set_options([(label, str(p)) for label, p in choices])
            if any(str(p) == current for _, p in choices):
                select.value = current

    def show_choice(self) -> None:
        """Put the experiment picker back on the loaded experiment."""
        current = self.gcs.experiment_file
        if current is not None:
            self.query_one("#exp-file", Select).value = str(current)

    # --- the tick ------------------------------------------------------------------------
    def update_live(
        self,
        snap: TickSnapshot | None,
        tick: int,
        changed: bool,
        force: bool = False,
        hz: float = 5.0,
    ) -> None:
        """The table at up to 5 Hz (alternate ticks above that), the map at MAP_HZ, the plot
        at PLOT_HZ; `force` draws everything now (the tab has just been shown)."""
        every = max(1, round(hz / 5))
        map_every = max(1, round(hz / MAP_HZ))
        plot_every = max(1, round(hz / PLOT_HZ))
        if force:
            changed = True
        if changed:
            self.refresh_status(snap)
        if snap is not None and changed and (force or every == 1 or tick % every == 1):
            table = self.query_one("#robot-table", TextTable)
            for number in self._rows:
                i = number - 1
                if i >= len(snap.pose):
                    continue
                x, y, th = snap.pose[i]
                v = snap.velocity[i, 0]
                heading = math.degrees(wrap_angle(th)) if math.isfinite(th) else th
                values = {
                    "x": fmt(x, "5.2f"),
                    "y": fmt(y, "5.2f"),
                    "th": fmt(heading, "4.0f"),
                    "v": fmt(v, "5.2f"),
                    "code": f"{int(snap.codes[i]):>4}",
                    "team": fmt(float(snap.team[i]), "4.1f"),
                    "nbrs": neighbours(snap.matrix, i),
                }
                shown = self._shown.setdefault(number, {})
                for key, value in values.items():
                    if shown.get(key) != value:
                        shown[key] = value
                        table.update_cell(str(number), key, value)
        if changed and (force or tick % map_every == 0):
            t, xy = self.gcs.history.arrays()
            self.query_one("#map", MapView).set_scene(build_scene(snap, t, xy, self.walls))
            self.map_updates += 1
        if changed and (force or tick % plot_every == 0):
            self.replot()
        self.pull_events()

    def replot(self) -> None:
        t, xy = self.gcs.history.arrays()
        series = []
        if len(t):
            for k, number in enumerate(self._rows):
                i = number - 1
                if i >= xy.shape[1]:
                    continue
                colour = PLOT_COLOURS[i % len(PLOT_COLOURS)]
                series.append((f"x{number}", t, xy[:, i, 0], colour))
                series.append((f"y{number}", t, xy[:, i, 1], colour))
                if k >= 3:
                    break
        self.query_one("#xy-plot", LinePlot).show(series)

    def pull_events(self) -> None:
        new = self.gcs.events.since(self._event_seq)
        if new:
            self._event_seq = new[-1].seq
            lines = [
                f"{fmt_time(e.wall_time)} {'!' if e.level == 'error' else ' '}{e.source}: {e.text}"
                for e in new
            ]
            log = self.query_one("#event-log", RichLog)
            for line in lines:
                log.write(line)

    @staticmethod
    def code_legend(codes) -> str:
        return ", ".join(f"{c} {CODE_NAMES.get(int(c), '?')}" for c in sorted(set(codes)) if c)
