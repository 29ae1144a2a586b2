"""Follower mode and safety (issue 6), in lock-step simulated time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.follower import FollowerParams, follower_waypoint, slot_position
from drivers.commbox import packets as P
from drivers.commbox.packets import PT, Mode
from gcs.logbook import read_log
from gcs.uav.follow import rms, start_formation
from gcs.uav.station import UavStation
from tests.uav.processes import ENV, GCS, follow_args

PARAMS = FollowerParams(behind=30, right=-20, above=10)
SIDES = pytest.mark.parametrize("right", [-20.0, 20.0], ids=["left", "right"])


def test_follower_law_geometry():
    # leader at origin flying east at 13 m/s, fresh telemetry, no latency
    p = FollowerParams(behind=30, right=20, above=10, latency=0.0, lookahead=80)
    out = follower_waypoint([0, 0], 80, math.pi / 2, 13, 13, 0.0, [0, -30], p)
    # slot: 30 m behind (west), 20 m right of an eastward track (south)
    assert out["slot_n"][0] == pytest.approx(-20) and out["slot_e"][0] == pytest.approx(-30)
    assert out["n"][0] == pytest.approx(-20) and out["e"][0] == pytest.approx(50)
    assert out["alt"][0] == 90 and out["valid"][0]
    # follower lagging 50 m behind its slot flies faster, within limits; ahead flies slower
    fast = follower_waypoint([0, 0], 80, math.pi / 2, 13, 13, 0.0, [-20, -80], p)["airspeed"]
    slow = follower_waypoint([0, 0], 80, math.pi / 2, 13, 13, 0.0, [-20, 20], p)["airspeed"]
    assert 13 < fast[0] <= p.v_max and p.v_min <= slow[0] < 13
    assert not follower_waypoint([0, 0], 80, 0, 13, 13, 3.5, [0, -30], p)["valid"][0]
    # vectorised over pairs
    many = follower_waypoint(
        np.zeros((3, 2)),
        [80] * 3,
        [0, 1, 2],
        [13] * 3,
        [13] * 3,
        [0, 0, 0],
        np.ones((3, 2)) * -40,
        p,
    )
    assert many["n"].shape == (3,)


def test_follower_anticipates_the_leaders_corner():
    # leader flying east, 50 m before its target waypoint (switch radius 30 m), the next leg
    # goes south: the slot and the guard's leader path turn before the course shows it
    p = FollowerParams(behind=30, right=20, above=10, latency=0.5)
    args = ([0, 0], 80, math.pi / 2, 13, 13, 0.5, [-20, -30], p)
    plain = follower_waypoint(*args)
    corner = dict(leader_target_ne=[0, 50], leader_next_ne=[-400, 50], leader_switch_radius=30)
    early = follower_waypoint(*args, **corner)  # switch in 20/13 s > age + latency: straight
    assert early["slot_n"][0] == pytest.approx(plain["slot_n"][0])
    late = follower_waypoint([0, 0], 80, math.pi / 2, 13, 13, 3.0, [-20, -30], p, **corner)
    # 3.5 s ahead the leader is 2 s into a right turn (0.53 rad/s): the slot swung, the
    # waypoint points south of east
    assert late["n"][0] < plain["n"][0] - 20
    # a corner far ahead changes nothing
    far = dict(leader_target_ne=[0, 400], leader_next_ne=[-400, 400], leader_switch_radius=30)
    assert follower_waypoint(*args, **far)["n"][0] == pytest.approx(plain["n"][0])


def _fly(loss: float, seed: int, tmp_path, minutes: float = 5.0, right: float = -20.0):
    params = FollowerParams(behind=30, right=right, above=10)
    st = UavStation(f"sim://?aircraft=2&wind=2,1&loss={loss}&seed={seed}", logs_dir=tmp_path)
    w = st.world
    r, fm = start_formation(st, 1, 2, params)
    assert r.ok, r.message
    L, F = w.aircraft(1), w.aircraft(2)
    errs, dmin = [], math.inf
    for k in range(int(60 + minutes * 60)):
        for _ in range(5):  # separation sampled at 5 Hz
            st.run_for(0.2)
            dmin = min(dmin, math.hypot(F.n - L.n, F.e - L.e))
        slot = slot_position([L.n, L.e], L.chi, params)[0]
        if k >= 60:
            errs.append(math.hypot(F.n - slot[0], F.e - slot[1]))
    return st, fm, rms(errs), dmin


def _check_ack_gating(st, fm, follower=2):
    # station side: the waypoint log (every waypoint sent, with its ack time)
    fm.close()
    wp_log = next(st.run_folder.glob(f"aircraft{follower}-follower-waypoints-*.txt"))
    log = read_log(wp_log)
    t, t_ack = log["t"], log["t_ack"]
    acked = np.isfinite(t_ack)
    assert acked.mean() > 0.95
    assert np.all(t[1:] >= np.where(np.isfinite(t_ack[:-1]), t_ack[:-1], t[:-1]))
    # simulator side: no new follower waypoint reached the radio before the previous was acked
    last_pid, acked_pid = None, None
    for rec in st.world.radio_log:
        if rec.addr != follower:
            continue
        if rec.direction == "up" and rec.type == PT.WAYPOINT:
            if rec.pid != last_pid:
                assert last_pid is None or acked_pid == last_pid, "sent before ack"
                last_pid = rec.pid
        elif rec.direction == "down" and rec.type == PT.ACK and rec.pid == last_pid:
            acked_pid = rec.pid
    return len(t)


@SIDES
def test_station_keeping_light_wind(right, tmp_path):
    st, fm, err, dmin = _fly(0.0, 4, tmp_path, right=right)
    print(f"right={right:+.0f} m: follower RMS error {err:.1f} m, closest approach {dmin:.1f} m")
    assert err <= 15.0
    assert dmin >= 10.0
    n = _check_ack_gating(st, fm)
    assert n >= 300
    # both telemetry logs exist, named by role
    names = sorted(p.name for p in st.run_folder.iterdir())
    assert any("leader-telemetry" in n for n in names)
    assert any("follower-telemetry" in n for n in names)
    st.close()


@SIDES
def test_station_keeping_with_20_percent_loss(right, tmp_path):
    st, fm, err, dmin = _fly(0.2, 5, tmp_path, right=right)
    print(
        f"right={right:+.0f} m at 20% loss: follower RMS error {err:.1f} m, "
        f"closest approach {dmin:.1f} m"
    )
    assert err <= 25.0
    assert dmin >= 10.0
    _check_ack_gating(st, fm)
    assert fm.active
    st.close()


def test_stale_leader_puts_follower_into_loiter(tmp_path):
    st = UavStation("sim://?aircraft=2&state=airborne", logs_dir=tmp_path)
    r, fm = start_formation(st, 1, 2, PARAMS)
    assert r.ok, r.message
    st.run_for(20.0)
    ap2 = st.world.autopilots[2]
    assert ap2.mode == Mode.NAV
    t0 = st.now()
    st.world.silent.add(1)  # the leader's radio dies
    assert st.wait_until(lambda: ap2.mode == Mode.LOITER, 6.0)
    assert st.now() - t0 <= st.links.lost_after + 1.0
    # suspended (not stopped) with an alert saying why; it loiters at its altitude
    assert fm.suspended and not fm.active
    alert = next(e for e in st.alerts() if e.kind == "follower")
    assert "leader 1 link lost" in alert.text and "suspended" in alert.text
    assert ap2.hold_alt > 60
    st.close()


def test_comm_outage_failsafe_and_link_events(tmp_path):
    st = UavStation("sim://?aircraft=1&state=airborne", poll=[1], logs_dir=tmp_path)
    w = st.world
    ap = w.autopilots[1]
    assert st.set_failsafes(1, comm_timeout=5.0).ok
    st.start_telemetry_log(1)
    st.run_for(5.0)
    t_cut = st.now()
    w.up_faults.cfg.outages.append((t_cut, t_cut + 10.0))
    w.down_faults.cfg.outages.append((t_cut, t_cut + 10.0))
    last_rx = ap.last_rx
    last_tel = st.client.link_health(1).last_telemetry
    st.run_for(12.0)
    # the aircraft: its configured action, timeout +/- 0.5 s after its last packet
    t_act, bit = ap.failsafe_actions[0]
    assert bit == P.Failsafe.COMM_LOSS
    assert abs((t_act - last_rx) - 5.0) <= 0.5
    assert ap.mode == Mode.HOME
    # the station: lost link within 1 s of two missed polls, then recovery
    lost = [e for e in st.events if e.kind == "link" and "lost" in e.text]
    rec = [e for e in st.events if e.kind == "link" and "recovered" in e.text]
    assert lost and rec and rec[0].t > lost[0].t
    assert lost[0].t - (last_tel + 2 * st.client.poll_period) <= 1.0
    assert rec[0].t - (t_cut + 10.0) <= 1.5
    st.run_for(2.0)
    assert not ap.failsafe_status & (1 << P.Failsafe.COMM_LOSS)
    st.close()
    text = (st.run_folder / "events.log").read_text()
    assert "link lost" in text and "link recovered" in text


@pytest.mark.parametrize(
    "name,setup,mode",
    [
        ("low_battery", lambda ac: setattr(ac, "soc", 0.3), Mode.HOME),
        ("critical_battery", lambda ac: setattr(ac, "soc", 0.05), Mode.LAND),
        ("gps_loss", lambda ac: setattr(ac, "gps_available", False), Mode.LOITER),
        ("altitude", lambda ac: setattr(ac, "h", 400.0), Mode.LOITER),
    ],
)
def test_failsafes_act_and_raise_status_bit(name, setup, mode, tmp_path):
    st = UavStation("sim://?aircraft=1&state=airborne", poll=[1], logs_dir=tmp_path)
    ap = st.world.autopilots[1]
    assert st.set_failsafes(
        1, gps_timeout=2.0, low_battery=10.5, critical_battery=9.9, alt_min=20, alt_max=300
    ).ok
    assert st.nav(1).ok is False  # no list: stays in loiter
    st.run_for(2.0)
    assert ap.failsafe_status == 0
    setup(ap.aircraft)
    st.run_for(4.0)
    bit = 1 << P.Failsafe[name.upper()]
    assert ap.failsafe_status & bit
    assert ap.mode == mode
    tel = st.telemetry(1)
    assert int(tel.std["failsafe_status"]) & bit  # the station sees the bit in telemetry
    if name == "low_battery":
        assert tel.status(P.SS_LOW_BATTERY)
    st.close()


def test_killed_station_leaves_complete_logs_and_aircraft_failsafe(served_world, tmp_path):
    import signal
    import subprocess
    import time

    from sim.uav.link import prepare

    srv = served_world(2)
    with srv.world.lock:
        prepare(srv.world, "airborne")
    ep = srv.endpoints[0]
    logs = tmp_path / "logs"
    proc = subprocess.Popen(
        [*GCS, *follow_args(ep, logs, 120, "--comm-timeout", "3")],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        cwd=tmp_path,
        env=ENV,
    )
    try:
        deadline = time.monotonic() + 30
        wp = []
        while time.monotonic() < deadline:
            wp = list(logs.glob("*/aircraft2-follower-waypoints-*.txt"))
            if wp and len(wp[0].read_text().splitlines()) > 8:
                break
            time.sleep(0.2)
        assert wp, "follower never started"
        time.sleep(1.3)
        proc.send_signal(signal.SIGKILL)
        proc.wait(5)
        t_kill = srv.now()
    finally:
        if proc.poll() is None:
            proc.kill()
    folder = wp[0].parent
    files = sorted(folder.glob("*.txt"))
    assert len([f for f in files if "telemetry" in f.name]) == 2
    for f in files:
        cols = read_log(f)
        n = len(next(iter(cols.values())))
        assert n > 0, f.name
        lines = [ln for ln in f.read_text().splitlines() if ln and not ln.startswith("%")]
        assert f.read_text().endswith("\n")
        assert all(len(ln.split()) == len(cols) for ln in lines), f.name
    # both aircraft take their loss-of-communication action (3 s after their last packet)
    aps = srv.world.autopilots
    ok = False
    end = time.monotonic() + 8
    while time.monotonic() < end:
        with srv.world.lock:
            ok = all(
                any(b == P.Failsafe.COMM_LOSS for _, b in ap.failsafe_actions)
                for ap in aps.values()
            )
        if ok:
            break
        time.sleep(0.1)
    assert ok
    for ap in aps.values():
        t_act = next(t for t, b in ap.failsafe_actions if b == P.Failsafe.COMM_LOSS)
        assert t_act - t_kill <= 3.0 + 0.5
        assert ap.mode == Mode.HOME


def test_a_long_follow_keeps_the_newest_commands_and_counts_all(tmp_path):
    """A follower sends a waypoint a second for as long as it flies: the station keeps the
    newest records only (the console's memory over hours), and still counts every send."""
    from gcs.uav.core import CommandHistory

    st = UavStation("sim://?state=airborne", logs_dir=tmp_path)
    st.commands = CommandHistory(keep=50)
    try:
        assert st.enable_follower(1, 2).ok
        st.run_for(90.0)
        first, records = st.commands.newest(1000)
        assert len(st.commands) > 80 and len(records) == 50
        assert first == len(st.commands) - 50
        assert all(r.addr == 2 for r in records) and records[-1].t > 85.0
    finally:
        st.close()
