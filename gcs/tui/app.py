"""The operator console: a Textual app over the headless station services.

`build_app(...)` makes the app from injected services (tests pass fixed data); `main(args)` is
what `gcs tui` (and `gcs` alone) runs. One 10 Hz timer copies the newest snapshot of every
service into the visible widgets inside `batch_update()`; no widget holds station state.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import signal
import sys
from collections.abc import Iterable
from pathlib import Path

from textual import work
from textual.app import App, ComposeResult, SystemCommand
from textual.binding import Binding
from textual.css.query import NoMatches
from textual.screen import Screen
from textual.widgets import Button, Footer, Select, Static, TabbedContent, TabPane, Tabs

from gcs.experiment.edf import EdfError
from gcs.tui.model import Console, console_uav_link
from gcs.tui.screens.dialogs import ConfirmScreen, RobotsScreen, WorldScreen
from gcs.tui.screens.editor import EditorPane
from gcs.tui.screens.experiments import ExperimentsPane
from gcs.tui.screens.logs import LogsPane
from gcs.tui.screens.uav import UavPane

TABS = ("experiments", "editor", "uav", "logs")
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)
"""Signals that close the console as cleanly as quitting (exit status 128 + signal)."""


class GcsApp(App[int]):
    """Experiments / Editor / UAV / Logs, with a banner above the tabs for lost links and
    for alerts (failsafes, uncommanded mode changes) until the operator acknowledges them."""

    CSS_PATH = "app.tcss"
    TITLE = "gcs"
    BINDINGS = [
        Binding("f1", "tab('experiments')", "Exp", priority=True),
        Binding("f2", "tab('editor')", "Edit", priority=True),
        Binding("f3", "tab('uav')", "UAV", priority=True),
        Binding("f4", "tab('logs')", "Logs", priority=True),
        Binding("f5", "run", "Run"),
        Binding("f6", "stop", "Stop"),
        Binding("f7", "acknowledge", "Ack alerts", priority=True),
        Binding("ctrl+q", "quit", "Quit", priority=True),
        Binding("q", "quit", "Quit", show=False),
        Binding("escape", "hide_keys", show=False),
        Binding("1", "tab('experiments')", show=False),
        Binding("2", "tab('editor')", show=False),
        Binding("3", "tab('uav')", show=False),
        Binding("4", "tab('logs')", show=False),
    ]

    def __init__(self, console: Console, tick_hz: float = 5.0, live: bool = True):
        super().__init__()
        self.gcs = console
        self.tick_hz = tick_hz
        self.live = live
        self.ticks = 0
        self._version = -1
        self._banner_text = ""
        self._run_was_on = False
        self.alerts: list = []
        """Unacknowledged alerts shown in the banner (the station's `alerts()`)."""
        self._force = True
        """Draw everything on the next tick (set when a tab is shown)."""

    # --- layout --------------------------------------------------------------------------
    def compose(self) -> ComposeResult:
        yield Static("", id="banner")
        with TabbedContent(initial="experiments", id="tabs"):
            with TabPane("F1 Experiments", id="experiments"):
                yield ExperimentsPane(self.gcs, id="experiments-pane")
            with TabPane("F2 Editor", id="editor"):
                yield EditorPane(self.gcs, id="editor-pane")
            with TabPane("F3 UAV", id="uav"):
                yield UavPane(self.gcs, id="uav-pane")
            with TabPane("F4 Logs", id="logs"):
                yield LogsPane(self.gcs, id="logs-pane")
        yield Footer()

    def on_mount(self) -> None:
        self.query_one("#banner", Static).display = False
        loop = asyncio.get_running_loop()
        for signum in STOP_SIGNALS:
            loop.add_signal_handler(signum, self._stop_signal, signum)
        if self.live:
            self.set_interval(1.0 / self.tick_hz, self.tick)
        self.tick()

    # --- the one refresh loop ------------------------------------------------------------
    def tick(self) -> None:
        """Copy the newest snapshots into the visible widgets (5 Hz by default, up to 10)."""
        self.ticks += 1
        c = self.gcs
        version, snap = c.experiments.latest()
        if version <= c.hidden_version:  # a run of the experiment shown before this one
            snap = None
        running = c.running
        changed = version != self._version or running != self._run_was_on
        self._version, self._run_was_on = version, running
        if snap is not None and changed:
            c.history.add(snap)
        with contextlib.suppress(NoMatches):  # the app is closing, its widgets going away
            self._tick(snap, changed)

    def _tick(self, snap, changed: bool) -> None:
        c = self.gcs
        active = self.query_one("#tabs", TabbedContent).active
        with self.batch_update():
            self.update_banner(c.lost_links(snap), self.pending_alerts())
            if active == "experiments":
                self.query_one(ExperimentsPane).update_live(
                    snap, self.ticks, changed, force=self._force, hz=self.tick_hz
                )
            elif active == "uav":
                self.query_one(UavPane).update_live(self.ticks, force=self._force, hz=self.tick_hz)
            if active != "uav" and self.ticks % 5 == 0:
                self.query_one(UavPane).pull_events()
        self._force = False

    def pending_alerts(self) -> list:
        uav = self.gcs.uav
        self.alerts = list(uav.alerts()) if uav is not None else []
        return self.alerts

    def update_banner(self, lost: list[str], alerts: list) -> None:
        parts = ["LINK LOST: " + "; ".join(lost)] if lost else []
        if alerts:
            newest = alerts[-1]
            more = f" (+{len(alerts) - 1} more)" if len(alerts) > 1 else ""
            parts.append(
                f"ALERT aircraft {newest.addr} {newest.kind}: {newest.text}{more} · F7 ack"
            )
        text = " | ".join(parts)
        if text != self._banner_text:
            self._banner_text = text
            banner = self.query_one("#banner", Static)
            banner.update(text)
            banner.display = bool(text)

    # --- actions -------------------------------------------------------------------------
    def action_tab(self, tab: str) -> None:
        """Show a tab whatever has focus: focus moves to the tab bar first, so a widget left
        focused in the hidden pane cannot pull its own tab back."""
        tabs = self.query_one("#tabs", TabbedContent)
        if tabs.active == tab:
            return
        bar = tabs.query_one(Tabs)
        bar.focus()
        tabs.active = tab

    def action_acknowledge(self) -> None:
        """The operator has read the alerts shown: the banner keeps only the lost links."""
        uav = self.gcs.uav
        if uav is None or not self.alerts:
            return
        upto = self.alerts[-1].seq
        uav.acknowledge_alerts(upto)
        self.gcs.events.add("console", f"operator acknowledged {len(self.alerts)} alert(s)")
        self.tick()

    def action_run(self) -> None:
        """Start the loaded experiment; a run that drives real links asks first."""
        c = self.gcs
        if c.running:
            self.notify("an experiment is already running", severity="warning")
            return
        real = c.real_links()
        if not real:
            self.start_run()
            return

        def answer(yes: bool | None) -> None:
            if yes:
                self.start_run()

        question = "Start the run? It drives real robots: " + "; ".join(real) + "."
        self.push_screen(ConfirmScreen(question, "Start", "Cancel"), answer)

    @work(thread=True, group="experiment", exclusive=True)
    def start_run(self) -> None:
        """Links may take seconds to open: never on the UI thread."""
        c = self.gcs
        try:
            c.start()
        except (EdfError, ValueError, RuntimeError, OSError) as exc:
            self.call_from_thread(self.notify, str(exc), title="cannot start", severity="error")
            c.events.add("console", f"cannot start: {exc}", "error")
            return
        self.call_from_thread(self.action_tab, "experiments")

    def action_stop(self) -> None:
        if not self.gcs.running:
            self.notify("no experiment is running")
            return
        self.stop_run()

    @work(thread=True, group="experiment", exclusive=True)
    def stop_run(self) -> None:
        self.gcs.stop()

    def action_robots(self) -> None:
        c = self.gcs
        rows = [(r.number, r.enabled, r.link) for r in c.robots]

        def done(result) -> None:
            if result is None:
                return
            for robot, (enabled, link) in zip(c.robots, result, strict=True):
                robot.enabled, robot.link = enabled, link
            pane = self.query_one(ExperimentsPane)
            pane.reset_rows()
            pane.refresh_status(None)

        self.push_screen(RobotsScreen(rows), done)

    def action_world(self) -> None:
        """Arena, obstacles and ghost mode of the next run's simulated world."""
        c = self.gcs

        def done(result) -> None:
            if result is None:
                return
            c.world = result
            pane = self.query_one(ExperimentsPane)
            pane.set_walls(c.world.arena)
            pane.refresh_status(None)

        self.push_screen(WorldScreen(c.world), done)

    def load_experiment(self, ref: str) -> None:
        c = self.gcs
        if c.running:
            self.notify("stop the run first (F6)", title="cannot switch", severity="warning")
            self.query_one(ExperimentsPane).show_choice()
            return
        try:
            c.load_experiment(ref)
        except (EdfError, FileNotFoundError) as exc:
            self.notify(str(exc), title="cannot load", severity="error")
            return
        pane = self.query_one(ExperimentsPane)
        pane.clear_live()
        self.query_one(EditorPane).load(c.experiment)

    async def action_quit(self) -> None:
        c = self.gcs
        reasons = []
        if c.running:
            reasons.append("an experiment is running and will be stopped")
        airborne = c.airborne()
        if airborne:
            reasons.append(
                f"aircraft {', '.join(map(str, airborne))} airborne: this station stops "
                "polling and commanding them"
            )
        followers = c.follower_active()
        if followers:
            reasons.append(
                f"aircraft {', '.join(map(str, followers))} in follower mode will lose "
                "their leader source"
            )
        if not reasons:
            self.exit(0)
            return

        def answer(yes: bool | None) -> None:
            if yes:
                self.exit(0)

        self.push_screen(ConfirmScreen("Quit? " + "; ".join(reasons) + ".", "Quit", "Stay"), answer)

    def action_hide_keys(self) -> None:
        """Esc closes the keys panel (opened from the command palette)."""
        if self.screen.query("HelpPanel"):
            self.action_hide_help_panel()

    # --- events from the panes -----------------------------------------------------------
    def on_editor_pane_saved(self, event: EditorPane.Saved) -> None:
        self.query_one(ExperimentsPane).refresh_choices()

    def on_tabbed_content_tab_activated(self, event: TabbedContent.TabActivated) -> None:
        if event.pane.id == "logs":
            self.query_one(LogsPane).refresh_runs()
        elif event.pane.id in ("experiments", "uav"):
            self._force = True
            self.tick()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        handlers = {
            "exp-run": self.action_run,
            "exp-stop": self.action_stop,
            "exp-robots": self.action_robots,
            "exp-world": self.action_world,
        }
        if event.button.id in handlers:
            handlers[event.button.id]()

    def on_select_changed(self, event: Select.Changed) -> None:
        if event.select.id == "exp-file" and event.value is not Select.NULL:
            if self.gcs.experiment_file is None or str(event.value) != str(
                self.gcs.experiment_file
            ):
                self.load_experiment(str(event.value))
        elif event.select.id == "exp-path" and event.value is not Select.NULL:
            self.gcs.path = str(event.value)
            self.query_one(ExperimentsPane).refresh_status(None)

    # --- command palette -----------------------------------------------------------------
    def get_system_commands(self, screen: Screen) -> Iterable[SystemCommand]:
        yield from super().get_system_commands(screen)
        for tab in TABS:
            yield SystemCommand(
                f"Show {tab} tab", f"Switch to the {tab} tab", lambda t=tab: self.action_tab(t)
            )
        yield SystemCommand("Run experiment", "Start the selected experiment", self.action_run)
        yield SystemCommand("Stop experiment", "Stop the running experiment", self.action_stop)
        yield SystemCommand("Robots and links", "Enable robots, set links", self.action_robots)
        yield SystemCommand(
            "World: arena, obstacles, ghost",
            "The simulated world of the next run",
            self.action_world,
        )
        yield SystemCommand("Acknowledge alerts", "Clear the alert banner", self.action_acknowledge)
        yield from self.query_one(EditorPane).commands()
        yield from self.query_one(LogsPane).commands()
        yield from self.query_one(UavPane).commands()

    def _stop_signal(self, signum: int) -> None:
        """SIGTERM or SIGHUP: close as quitting does, the run's metadata naming the signal."""
        self.gcs.close_reason = f"interrupted by {signal.Signals(signum).name}"
        self.exit(128 + signum)

    def on_unmount(self) -> None:
        self.gcs.close()


def build_app(
    experiment: str | Path = "chapter2",
    path: str = "circle",
    robot_links: dict[int, str] | None = None,
    uav_link: str | None = "sim://",
    logs_dir: str | Path = "logs",
    *,
    uav=None,
    experiments=None,
    time_scale: float = 1.0,
    duration: float | None = None,
    tick_hz: float = 5.0,
    live: bool = True,
    autostart: bool = False,
    distributed: bool = False,
) -> GcsApp:
    """The console app; pass `uav`/`experiments` to inject services (tests, fixed data)."""
    if uav is None and uav_link:
        from gcs.uav.station import UavStation

        uav = UavStation(console_uav_link(uav_link), logs_dir=logs_dir, run_name="uav")
        uav.start_polling([1, 2])
    console = Console(
        logs_dir,
        experiment,
        path,
        robot_links,
        uav=uav,
        experiments=experiments,
        time_scale=time_scale,
        duration=duration,
        distributed=distributed,
    )
    if autostart:
        console.start()
    return GcsApp(console, tick_hz=tick_hz, live=live)


def parse_robot_links(items: list[str] | None) -> dict[int, str]:
    out: dict[int, str] = {}
    for item in items or []:
        number, sep, url = item.partition("=")
        if not sep or not number.strip().isdigit() or not url.strip():
            raise ValueError(f"--robot expects N=URL (e.g. 1=tcp://127.0.0.1:8101), not {item!r}")
        out[int(number)] = url.strip()
    return out


def app_from_args(args: argparse.Namespace) -> GcsApp:
    """The console `gcs tui` opens: the experiment loaded and stopped (nothing moves until the
    operator starts a run)."""
    return build_app(
        getattr(args, "experiment", "chapter2"),
        getattr(args, "path", "circle"),
        parse_robot_links(getattr(args, "robot", None)),
        getattr(args, "uav_link", "sim://"),
        getattr(args, "logs", "logs"),
        distributed=getattr(args, "distributed", False),
    )


def main(args: argparse.Namespace) -> int:
    try:
        app = app_from_args(args)
    except (EdfError, FileNotFoundError, ValueError) as exc:
        print(f"gcs tui: {exc}", file=sys.stderr)
        return 2
    status = app.run()
    return int(status or 0)
