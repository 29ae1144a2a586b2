"""Fixtures for the console tests: apps on the embedded simulators, in temporary folders."""

from __future__ import annotations

import asyncio
import time

import pytest
from textual.widgets import Input

from gcs.tui.app import build_app


@pytest.fixture(autouse=True)
def no_cursor_blink(monkeypatch):
    """Snapshots must not depend on the blink phase of a text cursor."""
    monkeypatch.setattr(Input, "_toggle_cursor", lambda self: None)


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture
def robots_app(workdir):
    """The console on the embedded robot simulator, no aircraft, 4× real time."""
    return build_app(logs_dir=workdir / "logs", uav_link=None, time_scale=4.0)


def make_uav_app(workdir, state: str = "fresh", clock: str = "sim"):
    """clock=sim: lock-step, simulated time advances only while an operation waits for its
    acknowledgement or a test calls `wait_sim` (nothing waits on the wall clock)."""
    from gcs.uav.station import UavStation

    uav = UavStation(
        f"sim://?clock={clock}&state={state}", logs_dir=workdir / "logs", poll_period=0.2
    )
    uav.start_polling([1, 2])
    return build_app(logs_dir=workdir / "logs", uav=uav)


@pytest.fixture
def uav_app(workdir):
    """The console on the simulated aircraft (wall clock, on the ground), no experiment."""
    return make_uav_app(workdir)


@pytest.fixture
def wall_uav_app(workdir):
    """The console on the simulated aircraft on the wall clock (link faults in real time)."""
    return make_uav_app(workdir, clock="wall")


@pytest.fixture
def airborne_app(workdir):
    """The console with both simulated aircraft already flying a loiter."""
    return make_uav_app(workdir, "airborne")


async def wait_for(pilot, predicate, timeout: float = 5.0, step: float = 0.05) -> bool:
    """Let the app run until predicate() is true (the live tick keeps going meanwhile)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        await pilot.pause(step)
    return bool(predicate())


async def wait_workers(app, timeout: float = 15.0) -> None:
    await asyncio.wait_for(app.workers.wait_for_complete(), timeout)


async def wait_sim(pilot, predicate, sim_timeout: float = 30.0, wall_timeout: float = 30.0) -> bool:
    """Lock-step UAV apps: advance simulated time in 0.1 s steps (only while no operation is
    running: a running operation advances it itself) and let the app draw, until predicate()."""
    app = pilot.app
    uav = app.gcs.uav
    end_sim, end_wall = uav.now() + sim_timeout, time.monotonic() + wall_timeout
    while uav.now() < end_sim and time.monotonic() < end_wall:
        if predicate():
            return True
        if not any(w.is_running for w in app.workers):
            uav.run_for(0.1)
            app.tick()
        await pilot.pause()
    return bool(predicate())


async def click(pilot, selector: str) -> None:
    """Click a button as an operator would: a Textual button ignores a click during the
    0.2 s "active" flash of the previous one, so wait for the flash to end first."""
    button = pilot.app.query_one(selector)
    assert await wait_for(pilot, lambda: not button.has_class("-active"), timeout=2.0)
    await pilot.click(selector)
