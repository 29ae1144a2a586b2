"""Operator trust (issue 12): nothing moves unasked, everything the aircraft do is shown."""

from __future__ import annotations

import argparse
from types import SimpleNamespace

from textual.widgets import RichLog, Static

from gcs.tui.app import app_from_args
from gcs.tui.model import WorldChoice, parse_world
from gcs.tui.screens.dialogs import ConfirmScreen, WorldScreen
from gcs.tui.screens.uav import telemetry_cells
from gcs.tui.widgets.map import MapView
from gcs.tui.widgets.plots import LinePlot
from gcs.tui.widgets.tables import TextTable
from tests.tui.conftest import wait_for, wait_sim
from tests.tui.fakes import FixedUav, fixed_app


def args(workdir, **kw) -> argparse.Namespace:
    base = dict(experiment="chapter2", path="circle", robot=None, uav_link=None)
    return argparse.Namespace(**(base | kw | {"logs": str(workdir / "logs")}))


def event_text(app) -> str:
    """The event log's text with its wrapped lines joined."""
    return " ".join(strip.text.strip() for strip in app.query_one("#event-log", RichLog).lines)


async def test_console_opens_stopped_and_real_links_ask_naming_them(workdir):
    app = app_from_args(args(workdir, robot=["1=tcp://127.0.0.1:21001"]))
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause(1.0)
        assert not app.gcs.running and app.gcs.experiments.config is None
        assert "stopped" in app.query_one("#exp-status").text
        await pilot.press("f5")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen)
        question = str(app.screen.query_one("#question", Static).content)
        assert "robot 1 on tcp://127.0.0.1:21001" in question
        await pilot.press("n")
        await pilot.pause(0.3)
        assert not app.gcs.running and app.gcs.experiments.config is None


async def test_operator_stop_shows_stopped(workdir):
    app = app_from_args(args(workdir))
    app.gcs.time_scale = 4.0
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f5")  # simulator only: no question
        assert await wait_for(pilot, lambda: "stage 1/9" in app.query_one("#exp-status").text)
        await pilot.press("f6")
        status = app.query_one("#exp-status")
        assert await wait_for(pilot, lambda: not app.gcs.running)
        assert await wait_for(pilot, lambda: "· stopped ·" in status.text), status.text
        assert status.text.startswith("stage 1/9")


async def test_failsafe_alert_banner_until_acknowledged_and_in_event_log(workdir):
    app = fixed_app(workdir)
    uav: FixedUav = app.gcs.uav
    async with app.run_test(size=(80, 24)) as pilot:
        banner = app.query_one("#banner", Static)
        assert not banner.display
        uav.alert(1, "failsafe", "failsafe triggered: low battery (11.9 V)")
        uav.alert(2, "mode", "mode changed to land (not commanded)")
        app.tick()
        await pilot.pause()
        assert banner.display
        text = str(banner.content)
        assert "aircraft 2 mode: mode changed to land" in text and "+1 more" in text
        assert await wait_for(pilot, lambda: "low battery (11.9 V)" in event_text(app), 3.0)
        await pilot.pause(1.0)  # the banner stays until acknowledged
        app.tick()
        assert banner.display
        await pilot.press("f7")
        await pilot.pause()
        assert not banner.display and uav.acked_upto == 2
        assert await wait_for(pilot, lambda: "acknowledged 2 alert" in event_text(app), 3.0)


async def test_quit_with_aircraft_airborne_asks(airborne_app):
    app = airborne_app
    async with app.run_test(size=(80, 24)) as pilot:
        assert await wait_sim(pilot, lambda: app.gcs.airborne() == [1, 2])
        await pilot.press("ctrl+q")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen)
        assert "aircraft 1, 2 airborne" in str(app.screen.query_one("#question", Static).content)
        await pilot.press("n")
        await pilot.pause()
        assert app.is_running


async def test_manual_question_says_where_throttle_is(workdir):
    app = fixed_app(workdir)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f3")
        await pilot.pause()
        await pilot.click("#op-manual")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen)
        question = str(app.screen.query_one("#question", Static).content)
        assert "throttle is at 56 %" in question and "RC throttle stick is at 0 %" in question


def test_uav_panel_values():
    uav = FixedUav()
    one, two = telemetry_cells(uav, 1), telemetry_cells(uav, 2)
    assert one["lat"] == "40.233800" and one["lon"] == "-111.658500"
    assert one["home"] == "111" and two["home"] == "223"  # 0.001° of latitude: 111.3 m
    assert one["to_wp"] == "223" and one["wp"] == "2 of 3" and two["wp"] == "2 of ?"
    assert one["alt"].strip() == "70.0" and two["alt"] == "80 not zeroed"
    assert two["failsafe"] == "comm" and one["link"] == "ok 0.3 s"


async def test_uav_panel_dims_values_while_the_link_is_lost(workdir):
    app = fixed_app(workdir)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f3")
        await pilot.pause()
        table = app.query_one("#uav-telemetry", TextTable)
        assert table.get_cell("alt", "follower").style == ""
        app.gcs.uav.lost.add(2)
        app.tick()
        await pilot.pause()
        assert table.get_cell("alt", "follower").style == "dim"
        assert table.get_cell("alt", "leader").style == ""
        assert str(table.get_cell("link", "follower")).startswith("LOST")
        assert "LINK LOST: aircraft 2" in str(app.query_one("#banner", Static).content)


async def test_event_log_shows_more_than_three_lines_at_120x40(workdir):
    app = fixed_app(workdir)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        log = app.query_one("#event-log", RichLog)
        assert log.scrollable_content_region.height > 3
        assert len(log.lines) >= 5 and log.max_scroll_y == 0  # all five events in view


async def test_switching_experiments_clears_map_and_plots(workdir):
    app = fixed_app(workdir)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause()
        assert app.query_one("#map", MapView).scene.robots
        assert app.query_one("#xy-plot", LinePlot).labels
        app.load_experiment("dynamic_formation")
        app.tick()
        await pilot.pause()
        assert app.gcs.experiment.name != "chapter2"
        assert not app.query_one("#map", MapView).scene.robots
        assert not app.query_one("#map", MapView).scene.trails
        assert app.query_one("#xy-plot", LinePlot).labels == []
        table = app.query_one("#robot-table", TextTable)
        assert all(str(table.get_cell(k, "x")) == "-" for k in table.rows)


async def test_world_dialog_sets_the_next_runs_world(workdir):
    app = app_from_args(args(workdir))
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.click("#exp-world")
        await pilot.pause()
        screen = app.screen
        assert isinstance(screen, WorldScreen) and screen.focused.id == "w-arena"
        screen.query_one("#w-arena").value = "nanxnan"
        await pilot.click("#ok")
        await pilot.pause()
        assert "arena" in str(screen.query_one("#w-error", Static).content)
        screen.query_one("#w-arena").value = "14x14"
        screen.query_one("#w-obstacles").value = "1,1,2,2; -3,-3,-2,-2.5"
        screen.query_one("#w-ghost").value = True
        screen.query_one("#w-arena").focus()
        await pilot.press("enter")  # Enter in a field submits the form
        await pilot.pause()
        assert not isinstance(app.screen, WorldScreen), screen.query_one("#w-error").content
        world = app.gcs.run_config().world
        assert world.arena == (14.0, 14.0) and not world.robot_collisions
        assert world.obstacles == ((1, 1, 2, 2), (-3, -3, -2, -2.5))
        assert "14x14 m, 2 obstacles, ghost" in app.query_one("#exp-status").text
        assert app.query_one("#map", MapView).scene.walls == (-7, 7, -7, 7)


def test_world_defaults_to_the_experiments_sim_settings():
    sim = SimpleNamespace(arena=None, obstacles=[(0, 0, 1, 1)], ghost=True)
    world = WorldChoice.of(SimpleNamespace(sim=sim))
    assert world == WorldChoice(None, [(0.0, 0.0, 1.0, 1.0)], True)
    assert WorldChoice.of(SimpleNamespace()) == WorldChoice()
    assert parse_world("none", "", False).arena is None
