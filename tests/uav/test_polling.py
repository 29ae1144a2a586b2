"""Polling: 2 Hz per aircraft, one request in flight on the radio, telemetry log rates."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.commbox.packets import PT
from gcs.logbook import read_log
from gcs.uav.station import UavStation

REQ = (PT.REQ_STD, PT.REQ_NAV)
REP = {PT.REQ_STD: PT.STD, PT.REQ_NAV: PT.NAV}


def _never_two_in_flight(world, poll_timeout=0.05):
    """From the simulator's radio log: each telemetry request reaches the radio only after the
    previous one was answered (its reply left the aircraft) or had timed out at the station."""
    last = None  # (t, addr, type, pid, answered_at)
    violations = 0
    n = 0
    for rec in world.radio_log:
        if rec.direction == "up" and rec.type in REQ:
            n += 1
            if last is not None:
                answered = last[4]
                free_at = answered if answered is not None else last[0] + poll_timeout - 1e-6
                if rec.t < free_at:
                    violations += 1
            last = [rec.t, rec.addr, rec.type, rec.pid, None]
        elif (
            rec.direction == "down"
            and last is not None
            and rec.type == REP.get(last[2])
            and (rec.addr, rec.pid, last[4]) == (last[1], last[3], None)
        ):
            last[4] = rec.t
    return n, violations


def _rates(paths, seconds):
    out = []
    for p in paths:
        cols = read_log(p)
        t = cols["t"]
        assert set(cols) >= {"t", "lat", "lon", "alt", "airspeed", "course", "mode"}
        assert np.all(np.isfinite(cols["lat"])) and np.all(np.diff(t) > 0)
        out.append(len(t) / seconds)
    return out


def test_two_aircraft_2hz_for_60s_lockstep(tmp_path):
    st = UavStation("sim://?aircraft=2&state=airborne", logs_dir=tmp_path)
    paths = [st.start_telemetry_log(a, role=r).data for a, r in ((1, "leader"), (2, "follower"))]
    st.run_for(60.0)
    for a in (1, 2):
        st.stop_telemetry_log(a)
    rates = _rates(paths, 60.0)
    assert all(abs(r - 2.0) <= 0.2 for r in rates), rates
    n, bad = _never_two_in_flight(st.world)
    assert n >= 4 * 60 - 8 and bad == 0
    assert "leader" in paths[0].name and "20" in paths[0].name  # role and date in the name
    st.close()


def test_never_two_requests_in_flight_under_loss(tmp_path):
    st = UavStation("sim://?aircraft=3&state=airborne&loss=0.2&seed=3", logs_dir=tmp_path)
    st.start_polling([1, 2, 3])
    st.run_for(30.0)
    # the station's poll timeout adapts to the round trip but never drops below poll_min_timeout
    n, bad = _never_two_in_flight(st.world, poll_timeout=st.client.poll_min_timeout)
    assert n > 100 and bad == 0
    st.close()


@pytest.mark.parametrize("kind", ["tcp"])
def test_two_aircraft_2hz_wall_clock_tcp(served_world, kind, tmp_path):
    srv = served_world(2)
    from sim.uav.link import prepare

    with srv.world.lock:
        prepare(srv.world, "airborne")
    ep = srv.endpoints[0]
    st = UavStation(ep, logs_dir=tmp_path)
    paths = [st.start_telemetry_log(a).data for a in (1, 2)]
    st.run_for(6.0)
    for a in (1, 2):
        st.stop_telemetry_log(a)
    rates = _rates(paths, 6.0)  # 12 ± 1 samples each
    assert all(abs(r - 2.0) <= 0.2 for r in rates), rates
    n, bad = _never_two_in_flight(srv.world)
    assert bad == 0 and n >= 21  # of 24 polls
    st.close()


def test_broadcast_mode_warns_with_two_aircraft(tmp_path):
    st = UavStation("sim://?aircraft=2&state=airborne", poll=[1, 2], logs_dir=tmp_path)
    st.run_for(1.0)
    st.stop_polling()
    r = st.set_broadcast(1, True)
    assert r.ok and st.world.autopilots[1].broadcast
    assert any(e.kind == "warning" and "broadcast" in e.text for e in st.events)
    log = st.start_telemetry_log(1).data
    st.client.set_polling([])  # broadcast only
    st.run_for(5.0)
    st.stop_telemetry_log(1)
    assert 5.0 * 6 * 0.9 <= len(read_log(log)["t"]) <= 5.0 * 6 * 1.1
    st.close()
