"""The MAVLink autopilot adapter (gcs/uav/mavlink_adapter.py) against the lock-step simulator:
the station's operations, flown and acknowledged over MAVLink."""

from __future__ import annotations

import math

from drivers.commbox import packets as P
from drivers.commbox.packets import Mode
from gcs.uav.adapter import FailsafeSettings
from gcs.uav.mavlink_adapter import MavlinkAdapter
from sim.uav.aircraft import ne_to_latlon
from tests.mavlink.conftest import LockStep


def setup(url: str) -> tuple[LockStep, MavlinkAdapter, list]:
    lock = LockStep(url)
    adapter = MavlinkAdapter(lock.client)
    events: list = []
    adapter.listeners.append(lambda kind, addr, obj, t: events.append((kind, addr, obj, t)))
    lock.step(1.5)
    return lock, adapter, events


def wait(lock: LockStep):
    return lambda pending: lock.run(pending, limit=60)


def test_preflight_takeoff_waypoints_and_landing():
    lock, ad, _ = setup("mavlink+sim://?aircraft=2&loss=0.1&seed=2")
    v = lock.world.vehicles[1]
    assert lock.run(ad.zero_pressure(1)).ok
    assert v.ap.aircraft.pressure_zeroed
    sensors = lock.run(ad.check_sensors(1))
    assert sensors.ok and sensors.reply == {
        "gyros": True, "accelerometers": True, "abs_pressure": True, "diff_pressure": True,
        "gps": True, "attitude": True, "pre-arm checks": True,
    }  # fmt: skip
    fs = lock.run(ad.set_failsafes(1, FailsafeSettings(comm_timeout=12.0, low_battery=10.6)))
    assert fs.ok, fs.reason
    assert v.params["FS_LONG_TIMEOUT"] == 12.0
    assert math.isclose(v.params["BATT_LOW_VOLT"], 10.6, rel_tol=1e-6)  # float32 on the wire
    assert v.ap.failsafe.enabled & (1 << P.Failsafe.COMM_LOSS)
    assert lock.run(ad.set_home(1)).ok and v.ap.home_set
    home = v.ap.home_latlon
    lock.run(lock.client.request_message(1, 242))  # HOME_POSITION, for the mission's item 0
    takeoff_wp = P.Waypoint(P.WpSlot.TAKEOFF, 0, P.WpKind.TAKEOFF, 40.0, 13.0, *home, 60.0)
    assert lock.run(ad.send_waypoint(1, takeoff_wp)).ok
    takeoff = lock.run(ad.set_mode(1, Mode.TAKEOFF))
    assert takeoff.ok, takeoff.reason
    assert v.armed and lock.world.vehicles[2].executed == []
    lock.step(40.0)
    assert lock.world.position(1)[2] > 35.0
    wps = [P.Waypoint(P.WpSlot.LIST, k, P.WpKind.WAYPOINT, 50.0, 13.0,
                      *ne_to_latlon(300.0 * k, 100.0, v.ap.aircraft.home), 40.0)
           for k in range(3)]  # fmt: skip
    assert ad.upload_waypoints(1, wps, wait(lock)) == (True, "")
    got, reason = ad.download_waypoints(1, wait(lock))
    assert [(w.lat, w.lon, w.alt, w.radius) for w in got] == [
        (round(w.lat, 7), round(w.lon, 7), w.alt, w.radius) for w in wps
    ]
    assert lock.run(ad.set_mode(1, Mode.NAV)).ok
    lock.step(90.0)
    assert v.mission_seq in (1, 2, 3)  # flying the list round and round (DO_JUMP)
    assert lock.world.position(1)[2] > 45.0
    rally = ne_to_latlon(-150.0, 0.0, v.ap.aircraft.home)
    land_wp = P.Waypoint(P.WpSlot.LANDING, 0, P.WpKind.LANDING, 0.0, 12.0, *home, 50.0, 1.5,
                         15.0, *rally)  # fmt: skip
    assert lock.run(ad.send_waypoint(1, land_wp)).ok
    assert lock.run(ad.set_mode(1, Mode.LAND)).ok
    lock.step(300.0)
    ac = v.ap.aircraft
    assert ac.on_ground and not v.armed
    lat, lon = ac.true_latlon()
    assert math.hypot((lat - home[0]) * 111_320, (lon - home[1]) * 85_000) < 80.0


def test_refusals_match_the_commbox_link():
    lock, ad, _ = setup("mavlink+sim://?aircraft=2")
    takeoff_wp = P.Waypoint(P.WpSlot.TAKEOFF, 0, P.WpKind.TAKEOFF, 40.0, 13.0, 0.0, 0.0, 60.0)
    assert lock.run(ad.send_waypoint(1, takeoff_wp)).ok
    takeoff = lock.run(ad.set_mode(1, Mode.TAKEOFF))
    assert not takeoff.ok
    assert takeoff.reason.endswith("refused: take-off without GPS home")
    land = ad.set_mode(1, Mode.LAND)
    assert land.done and land.reason == "refused: no landing waypoint"
    lock.world.vehicles[2].ap.aircraft.gps_available = False
    home = lock.run(ad.set_home(2))
    assert home.reason.endswith("refused: no GPS fix, home not set")
    assert not lock.world.vehicles[2].ap.home_set


def test_polled_telemetry_arrives_as_station_fields():
    lock, ad, events = setup("mavlink+sim://?aircraft=2&state=airborne")
    ad.set_polling([1, 2])
    lock.step(5.0)
    for addr in (1, 2):
        std = [obj for k, a, obj, _ in events if k == "std" and a == addr]
        nav = [obj for k, a, obj, _ in events if k == "nav" and a == addr]
        cycles = [obj for k, a, obj, _ in events if k == "cycle" and a == addr]
        assert 8 <= len(cycles) <= 11  # 2 Hz
        lat, lon, h = lock.world.position(addr)
        assert abs(std[-1]["altitude"] - h) < 3.0
        assert std[-1]["mode"] == Mode.LOITER
        assert std[-1]["system_status"] & P.SS_AIRBORNE
        assert abs(nav[-1]["lat"] - lat) * 111_320 < 30.0
        health = ad.poll_health(addr)
        assert health.polls_answered == len(cycles) and health.misses <= 1


def test_follower_target_is_one_acknowledged_reposition():
    lock, ad, _ = setup("mavlink+sim://?aircraft=2&state=airborne&loss=0.3&seed=5")
    v = lock.world.vehicles[2]
    target = P.Waypoint(P.WpSlot.GOTO, 0, P.WpKind.LOITER, 90.0, 14.0,
                        *ne_to_latlon(400.0, 0.0, v.ap.aircraft.home), 40.0)  # fmt: skip
    op = lock.run(ad.send_waypoint(2, target))
    assert op.ok, op.reason
    assert v.custom_mode == 15 and math.isclose(v.ap.goto_wp.alt, 90.0)
    repositions = [e for e in v.executed if e.command == 192]
    assert len(repositions) == 1
    lock.step(40.0)
    assert lock.world.position(2)[2] > 80.0


def test_a_cancelled_chain_sends_none_of_its_later_steps():
    lock, ad, _ = setup("mavlink+sim://?aircraft=1")
    lock.world.down_faults.cut = True  # no acknowledgement comes back
    chain = ad.set_failsafes(1, FailsafeSettings())
    lock.step(0.6)
    ad.cancel(chain, "operator gave up")
    lock.world.down_faults.cut = False
    lock.step(5.0)
    assert chain.state.value == "cancelled" and chain.reason == "operator gave up"
    assert len(chain.ops) == 1  # FS_GCS_ENABL only: nothing after the cancelled step
    assert lock.world.vehicles[1].params["FS_LONG_TIMEOUT"] == 5.0  # untouched
