"""One definition of a lost link, no false alarms from a stalled station (issue 12 item 5)."""

from __future__ import annotations

import threading

import pytest

from gcs.uav.station import UavStation
from tests.uav.processes import commbox_sim


def _link_events(st):
    return [e for e in st.events if e.kind == "link"]


def test_a_stalled_station_is_not_a_lost_link(tmp_path):
    """The station does not run for 2 s (a loaded CPU, the UI, a disk) while the radio and
    the aircraft carry on: no telemetry was asked for, so the link is not lost."""
    st = UavStation("sim://?aircraft=2&state=airborne", poll=[1, 2], logs_dir=tmp_path)
    st.run_for(3.0)
    st._t += 2.0  # the station's clock moves on, the client and the tickers do not run
    st.world.advance(st._t)
    st.run_for(3.0)
    assert _link_events(st) == []
    assert st.link_state(1) == st.link_state(2) == "ok"
    st.close()


def test_silent_aircraft_lost_at_the_threshold_then_recovered(tmp_path):
    st = UavStation("sim://?aircraft=2&state=airborne", poll=[1, 2], logs_dir=tmp_path)
    assert st.link_state(1) == "unknown"
    st.run_for(3.0)
    st.world.silent.add(1)
    st.run_for(st.links.lost_after + 2.0)
    lost = [e for e in _link_events(st) if "lost" in e.text]
    assert [e.addr for e in lost] == [1] and lost[0].alert
    assert st.link_state(1) == "lost" and st.link_state(2) == "ok"
    last = st.client.link_health(1).last_telemetry
    assert abs(lost[0].t - (last + st.links.lost_after)) <= 0.5
    st.world.silent.clear()
    st.run_for(2.0)
    assert st.link_state(1) == "ok"
    back = [e for e in _link_events(st) if "recovered" in e.text]
    assert back and not back[0].alert
    st.close()


def test_polling_does_not_wait_behind_a_log_write(tmp_path):
    """A telemetry log write that blocks for 2 s (a stuck disk) must not stop polling."""
    st = UavStation("sim://?aircraft=1&state=airborne&clock=wall", poll=[1], logs_dir=tmp_path)
    try:
        lg = st.start_telemetry_log(1)
        assert st.wait_until(lambda: st.loggers[1].lines > 0, 3.0)
        release = threading.Event()
        writer = st.loggers[1].writer
        real = writer.write_row
        writer.write_row = lambda row: (release.wait(2.0), real(row))  # type: ignore[method-assign]
        t0 = st.now()
        assert st.wait_until(lambda: st.now() > t0 + 2.0, 3.0)
        tel = st.telemetry(1)
        assert st.now() - max(tel.t_std, tel.t_nav) < 1.0  # telemetry kept coming
        assert st.link_state(1) == "ok" and _link_events(st) == []
        release.set()
        assert lg.ok
    finally:
        st.close()


@pytest.fixture
def sim_process():
    with commbox_sim(2, 22411) as (proc, _url):
        yield proc


def test_killed_simulator_gives_lost_link_within_threshold(sim_process, tmp_path):
    st = UavStation("tcp://127.0.0.1:22411", poll=[1, 2], logs_dir=tmp_path)
    try:
        assert st.wait_until(lambda: st.link_state(1) == st.link_state(2) == "ok", 5.0)
        st.run_for(1.0)
        sim_process.kill()
        sim_process.wait(5)
        t_kill = st.now()
        assert st.wait_until(
            lambda: sum("lost" in e.text for e in _link_events(st) if e.alert) >= 2, 5.0
        )
        for addr in (1, 2):
            ev = next(e for e in _link_events(st) if e.alert and e.addr == addr)
            last = st.client.link_health(addr).last_telemetry
            assert last <= t_kill
            assert abs(ev.t - (last + st.links.lost_after)) <= 0.5, (ev.t, last)
    finally:
        st.close()


def test_a_silent_broadcasting_aircraft_is_lost(tmp_path):
    st = UavStation("sim://?aircraft=1&state=airborne", logs_dir=tmp_path)
    assert st.set_broadcast(1, True).ok
    st.run_for(2.0)
    assert st.link_state(1) == "ok"
    st.world.silent.add(1)
    st.run_for(st.links.lost_after + 1.0)
    assert st.link_state(1) == "lost"
    assert any(e.kind == "link" and e.alert for e in st.events)
    st.close()
