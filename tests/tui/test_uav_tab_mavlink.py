"""Pilot test: the UAV tab operates a MAVLink aircraft (lock-step `mavlink+sim://`) exactly as a
CommBox one: zero pressure, home, take-off, live telemetry, land."""

from __future__ import annotations

from gcs.tui.app import build_app
from gcs.tui.screens.uav import UavPane
from gcs.tui.widgets.tables import TextTable
from gcs.uav.station import UavStation
from tests.tui.conftest import wait_sim
from tests.tui.test_uav_tab import op


def mavlink_app(workdir):
    uav = UavStation("mavlink+sim://?clock=sim", logs_dir=workdir / "logs", poll_period=0.2)
    uav.start_polling([1, 2])
    return build_app(logs_dir=workdir / "logs", uav=uav)


async def test_the_tab_flies_a_mavlink_aircraft(workdir):
    app = mavlink_app(workdir)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f3")
        app.query_one(UavPane)
        table = app.query_one("#uav-telemetry", TextTable)
        vehicle = app.gcs.uav.world.vehicles[1]
        assert await wait_sim(pilot, lambda: str(table.get_cell("battery", "leader")) != "-", 5.0)
        await op(pilot, app, "zero")
        assert vehicle.ap.aircraft.pressure_zeroed
        assert await wait_sim(pilot, lambda: app.gcs.uav.telemetry(1).pressure_zeroed, 3.0)
        await op(pilot, app, "home")
        assert vehicle.ap.home_set
        assert await wait_sim(
            pilot, lambda: str(table.get_cell("home", "leader")) != "home not set", 3.0
        )
        await op(pilot, app, "takeoff", confirm=True)
        assert vehicle.armed and vehicle.custom_mode == 13  # ArduPlane TAKEOFF
        uav, end = app.gcs.uav, app.gcs.uav.now() + 60.0
        while vehicle.ap.aircraft.h < 30.0 and uav.now() < end:
            uav.run_for(1.0)  # the climb, without drawing every step
        assert vehicle.ap.aircraft.h >= 30.0
        # the telemetry panel shows the climb as the aircraft reports it
        assert await wait_sim(pilot, lambda: float(str(table.get_cell("alt", "leader"))) > 25, 3.0)
        await op(pilot, app, "land", confirm=True)
        assert vehicle.custom_mode == 10  # AUTO, flying the landing sequence
