"""Pilot tests: the UAV tab's operations reach the simulated aircraft and show their acks."""

from __future__ import annotations

from textual.widgets import DataTable, Static

from drivers.commbox.packets import Mode
from gcs.tui.screens.dialogs import ConfirmScreen, FormScreen, MessageScreen
from gcs.tui.screens.uav import COMMAND_ROWS, UavPane, WaypointsScreen
from gcs.tui.widgets.tables import TextTable
from tests.tui.conftest import wait_for, wait_sim, wait_workers


async def op(pilot, app, name: str, confirm: bool | None = None, ok: bool = True):
    pane = app.query_one(UavPane)
    before = len(pane.results)
    await pilot.click(f"#op-{name}")
    await pilot.pause()
    if confirm is not None:
        assert isinstance(app.screen, ConfirmScreen), f"{name} did not ask for confirmation"
        await pilot.press("y" if confirm else "n")
        await pilot.pause()
    if confirm is False:
        return None
    assert await wait_sim(pilot, lambda: len(pane.results) > before), name
    desc, result = pane.results[-1]
    assert result.ok == ok, f"{name}: {result.message}"
    return result


def autopilot(app, addr: int):
    return app.gcs.uav.world.autopilots[addr]


async def test_every_operation_reaches_the_aircraft(uav_app):
    app = uav_app
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f3")
        pane = app.query_one(UavPane)
        table = app.query_one("#uav-telemetry", TextTable)
        assert await wait_sim(pilot, lambda: str(table.get_cell("battery", "leader")) != "-", 5.0)
        await op(pilot, app, "zero")
        assert await wait_sim(pilot, lambda: app.gcs.uav.telemetry(1).pressure_zeroed, 3.0)
        await op(pilot, app, "sensors")
        assert isinstance(app.screen, MessageScreen)
        lines = str(app.screen.query_one("#message-lines", Static).content)
        assert "good  gps" in lines and "good  gyros" in lines
        await pilot.press("escape")
        await pilot.pause()
        await pilot.click("#op-failsafe")
        await pilot.pause()
        assert isinstance(app.screen, FormScreen)
        await pilot.click("#ok")
        assert await wait_sim(
            pilot, lambda: pane.results and pane.results[-1][0] == "failsafes", 15.0
        )
        assert pane.results[-1][1].ok
        await op(pilot, app, "home")
        assert autopilot(app, 1).home_set
        assert await wait_sim(
            pilot, lambda: str(table.get_cell("home", "leader")) != "home not set", 3.0
        )
        await op(pilot, app, "log")
        assert 1 in app.gcs.uav.loggers
        await op(pilot, app, "rc")
        assert app.gcs.uav.world.rc_dest == 1
        # take-off is confirmed first; "n" sends nothing
        sent = len(app.gcs.uav.commands)
        await op(pilot, app, "takeoff", confirm=False)
        assert len(app.gcs.uav.commands) == sent
        await op(pilot, app, "takeoff", confirm=True)
        assert autopilot(app, 1).mode == Mode.TAKEOFF
        await op(pilot, app, "loiter", confirm=True)
        assert autopilot(app, 1).mode == Mode.LOITER
        # the aircraft refuses navigation without a waypoint list: the UI shows why
        await op(pilot, app, "nav", confirm=True, ok=False)
        assert autopilot(app, 1).mode == Mode.LOITER
        await pilot.pause(0.2)
        assert "without waypoints" in str(app.query_one("#uav-status", Static).content)
        await op(pilot, app, "manual", confirm=True)
        assert autopilot(app, 1).mode == Mode.MANUAL
        # RC sticks from the keyboard reach the CommBox
        app.query_one("#uav-rc").focus()
        await pilot.press("pageup", "pageup", "right")
        await wait_workers(app)
        assert app.gcs.uav.world.rc_sticks.throttle == 20
        assert app.gcs.uav.world.rc_sticks.aileron == 10
        await op(pilot, app, "land", confirm=True)
        assert autopilot(app, 1).mode == Mode.LAND
        # the command table shows the acknowledgements
        await pilot.pause(0.3)
        cmds = app.query_one("#uav-commands", DataTable)
        rows = [(str(cmds.get_cell(k, "desc")), str(cmds.get_cell(k, "state"))) for k in cmds.rows]
        refused = [d for d, s in rows if s != "acked"]
        assert len(rows) >= 12 and refused == ["mode nav"], rows


async def test_waypoints_upload_and_download(uav_app):
    app = uav_app
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f3")
        await pilot.pause(0.5)
        await pilot.click("#op-waypoints")
        await pilot.pause()
        screen = app.screen
        assert isinstance(screen, WaypointsScreen)
        for _ in range(2):
            await pilot.click("#wp-add")
            await pilot.pause()
            await pilot.click("#ok")
            await pilot.pause()
        assert len(app.gcs.waypoints[1]) == 2
        pane = app.query_one(UavPane)
        await pilot.click("#wp-upload")
        assert await wait_sim(pilot, lambda: len(pane.results) == 1, 15.0)
        assert pane.results[-1][1].ok, pane.results[-1][1].message
        assert len(autopilot(app, 1).waypoints) == 2
        app.gcs.waypoints[1].clear()
        await pilot.click("#wp-download")
        assert await wait_sim(pilot, lambda: len(pane.results) == 2, 15.0)
        assert pane.results[-1][1].ok
        assert len(app.gcs.waypoints[1]) == 2
        assert screen.query_one("#wp-table", DataTable).row_count == 2


async def test_cut_link_shows_banner(uav_app):
    app = uav_app
    async with app.run_test(size=(80, 24)) as pilot:
        banner = app.query_one("#banner", Static)
        assert await wait_sim(pilot, lambda: app.gcs.uav.telemetry(2) is not None, 3.0)
        assert not banner.display
        world = app.gcs.uav.world
        world.up_faults.cut = world.down_faults.cut = True
        assert await wait_sim(pilot, lambda: banner.display, 4.0)
        assert "LINK LOST" in str(banner.content) and "aircraft" in str(banner.content)
        world.up_faults.cut = world.down_faults.cut = False
        # the link is back; the loss stays announced as an alert until acknowledged
        assert await wait_sim(pilot, lambda: "LINK LOST" not in str(banner.content), 4.0)
        assert banner.display and "link lost" in str(banner.content)
        await pilot.press("f7")
        await pilot.pause()
        assert not banner.display


async def test_follower_on_off_and_quit_asks_while_following(airborne_app):
    app = airborne_app
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f3")
        await op(pilot, app, "follow", confirm=True)
        assert app.gcs.uav.follower.active
        assert autopilot(app, 2).mode == Mode.NAV  # steered by follower waypoints
        sent = app.gcs.uav.follower.sent
        assert await wait_sim(pilot, lambda: app.gcs.uav.follower.sent > sent, 3.0)
        await op(pilot, app, "unfollow", confirm=True)
        assert app.gcs.uav.follower is None
        assert autopilot(app, 2).mode == Mode.LOITER
        await op(pilot, app, "follow", confirm=True)
        assert await wait_sim(pilot, lambda: app.gcs.follower_active() == [2], 3.0)
        await pilot.press("ctrl+q")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen)
        assert "follower" in str(app.screen.query_one("#question", Static).content)
        await pilot.press("y")
        await pilot.pause()
    assert app.return_value == 0


async def test_a_cut_robot_link_shows_the_banner(workdir):
    """Robot 1 on an ARCOS link to a simulator in another process: killing that process
    shows the banner naming robot 1 while the run goes on."""
    import subprocess
    import sys

    from textual.widgets import Static

    from gcs.tui.app import build_app

    server = subprocess.Popen(
        [sys.executable, "-m", "sim.arcos_endpoint", "--robots", "1", "--port", "0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        url = server.stdout.readline().split()[1]
        app = build_app(
            logs_dir=workdir / "logs", uav_link=None, robot_links={1: url}, autostart=True
        )
        async with app.run_test(size=(80, 24)) as pilot:
            banner = app.query_one("#banner", Static)
            assert await wait_for(pilot, lambda: app.gcs.experiments.latest()[0] > 5, 15.0)
            assert not banner.display
            server.kill()
            assert await wait_for(pilot, lambda: banner.display, 5.0)
            assert "LINK LOST" in str(banner.content) and "robot 1" in str(banner.content)
            app.gcs.experiments.stop()
    finally:
        server.kill()
        server.wait(5)


async def test_the_command_table_keeps_the_newest_rows_while_a_follower_runs(airborne_app):
    """A follower sends a command a second for as long as it runs: the table shows only the
    newest COMMAND_ROWS of them, so a long flight does not grow the console."""
    app = airborne_app
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f3")
        await op(pilot, app, "follow", confirm=True)
        commands, pane = app.gcs.uav.commands, app.query_one(UavPane)
        for _ in range(30):  # bounded: 150 s of simulated flight at most
            if len(commands) > COMMAND_ROWS + 10:
                break
            await wait_workers(app)
            app.gcs.uav.run_for(5.0)  # lock-step: five seconds of flight between redraws
            pane.update_commands()
            await pilot.pause()
        table = app.query_one("#uav-commands", DataTable)
        assert table.row_count == COMMAND_ROWS
        (newest,) = commands.newest(1)[1]
        assert table.get_row_at(COMMAND_ROWS - 1)[2] == newest.desc
