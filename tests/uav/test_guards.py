"""Follower guards (issue 12 item 2), in lock-step simulated time."""

from __future__ import annotations

import numpy as np

from controllers.follower import FollowerParams
from drivers.commbox import packets as P
from drivers.commbox.packets import Mode
from gcs.logbook import read_log
from gcs.uav.follow import DEFAULT_ALT_FLOOR, start_formation
from gcs.uav.station import UavStation

PARAMS = FollowerParams(behind=30, right=-20, above=10)


def test_leader_auto_landing_suspends_the_follower_at_its_altitude(tmp_path):
    st = UavStation("sim://?aircraft=2&state=airborne", logs_dir=tmp_path)
    r, fm = start_formation(st, 1, 2, PARAMS)
    assert r.ok, r.message
    st.run_for(15.0)
    ap1, ap2 = st.world.autopilots[1], st.world.autopilots[2]
    assert ap2.mode == Mode.NAV and fm.active
    bit = 1 << P.Failsafe.CRITICAL_BATTERY
    seen: list[float] = []
    st.client.listeners.append(
        lambda k, a, v, t: (
            seen.append(t)
            if k == "std" and a == 1 and not seen and int(v["failsafe_status"]) & bit
            else None
        )
    )
    ap1.aircraft.soc = 0.05  # critical battery: the leader lands on its own
    st.run_for(3.0)
    assert ap1.mode == Mode.LAND and seen
    susp = [e for e in st.alerts() if e.kind == "follower"]
    assert susp and "suspended" in susp[0].text and "critical_battery" in susp[0].text
    assert susp[0].t - seen[0] <= 1.0
    assert fm.suspended and ap2.mode == Mode.LOITER
    h = ap2.aircraft.h
    assert abs(ap2.hold_alt - h) < 5 and h > 60  # loiters where it is, at its altitude
    # it stays there while the leader descends: no resume without the operator
    st.run_for(60.0)
    assert ap2.mode == Mode.LOITER and ap2.aircraft.h > 60 and not fm.active
    # Follow (again) is refused with the reason, and nothing reaches the follower
    n_exec = len(ap2.executed)
    r = st.resume_follower()
    assert not r.ok and "critical_battery" in r.message
    r = st.enable_follower(1, 2)
    assert not r.ok and "follow refused" in r.message
    assert len(ap2.executed) == n_exec
    st.close()


def test_follow_refused_when_the_leader_is_on_the_ground(tmp_path):
    st = UavStation("sim://?aircraft=2&state=ready", poll=[1, 2], logs_dir=tmp_path)
    st.run_for(1.0)
    r = st.enable_follower(1, 2)
    assert not r.ok and "leader 1 is not airborne" in r.message
    assert st.world.autopilots[2].executed == []
    assert any(e.kind == "refused" and "not airborne" in e.text for e in st.events)
    st.close()


def test_follow_refused_when_the_leader_link_is_lost(tmp_path):
    st = UavStation("sim://?aircraft=2&state=airborne", poll=[1, 2], logs_dir=tmp_path)
    st.run_for(2.0)
    st.world.silent.add(1)
    st.run_for(st.links.lost_after + 1.5)
    assert st.link_state(1) == "lost"
    r = st.enable_follower(1, 2)
    assert not r.ok and "leader 1 link lost" in r.message
    st.close()


def test_follower_resumes_only_on_the_operators_command(tmp_path):
    st = UavStation("sim://?aircraft=2&state=airborne", poll=[1, 2], logs_dir=tmp_path)
    st.run_for(1.0)
    assert st.enable_follower(1, 2).ok
    st.run_for(5.0)
    ap1, ap2 = st.world.autopilots[1], st.world.autopilots[2]
    ap1.mode = Mode.HOME  # the leader leaves nav/loiter on its own
    st.run_for(2.0)
    assert st.follower.suspended and ap2.mode == Mode.LOITER
    ap1.mode = Mode.LOITER
    st.run_for(10.0)
    assert ap2.mode == Mode.LOITER  # the leader is fine again; still no resume
    r = st.resume_follower()
    assert r.ok, r.message
    assert ap2.mode == Mode.NAV and st.follower.active
    assert any("resumed by the operator" in e.text for e in st.events)
    st.close()


def test_commanded_follower_altitude_never_below_the_floor(tmp_path):
    st = UavStation("sim://?aircraft=2&state=airborne", poll=[1, 2], logs_dir=tmp_path)
    st.run_for(1.0)
    # a slot 100 m below a leader at 70 m would be under ground
    assert st.enable_follower(1, 2, above=-100.0).ok
    st.run_for(20.0)
    ap2 = st.world.autopilots[2]
    assert ap2.goto_wp is not None and ap2.goto_wp.alt >= DEFAULT_ALT_FLOOR
    st.disable_follower()
    st.close()
    (log,) = st.run_folder.glob("aircraft2-follower-waypoints-*.txt")
    alt = read_log(log)["alt"]
    assert len(alt) > 10 and np.all(alt >= DEFAULT_ALT_FLOOR)


def test_follower_failsafe_stops_the_waypoints_and_keeps_its_action(tmp_path):
    st = UavStation("sim://?aircraft=2&state=airborne", poll=[1, 2], logs_dir=tmp_path)
    st.run_for(1.0)
    assert st.set_failsafes(2).ok
    assert st.enable_follower(1, 2).ok
    st.run_for(5.0)
    ap2 = st.world.autopilots[2]
    ap2.aircraft.soc = 0.3  # the follower's own low battery: its autopilot goes home
    st.run_for(3.0)
    assert ap2.mode == Mode.HOME  # the station did not command loiter over it
    alert = next(e for e in st.alerts() if e.kind == "follower")
    assert "follower 2 left nav on its own (now home)" in alert.text
    n = len(ap2.executed)
    st.run_for(5.0)
    assert len(ap2.executed) == n and ap2.mode == Mode.HOME  # nothing more sent
    st.close()
