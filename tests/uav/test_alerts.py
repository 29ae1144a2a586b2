"""Failsafes and uncommanded mode changes become alerts (issue 12 item 4), in lock-step."""

from __future__ import annotations

from drivers.commbox import packets as P
from drivers.commbox.packets import Mode
from gcs.uav.station import UavStation


def _first_telemetry(st, addr, pred):
    """Station time of the first standard telemetry of `addr` for which pred(values) holds."""
    seen: list[float] = []

    def listen(kind, a, obj, t):
        if kind == "std" and a == addr and not seen and pred(obj):
            seen.append(t)

    st.client.listeners.append(listen)
    return seen


def test_low_battery_failsafe_and_its_mode_change_are_alerts_within_1s(tmp_path):
    st = UavStation("sim://?aircraft=1&state=airborne", poll=[1], logs_dir=tmp_path)
    ap = st.world.autopilots[1]
    assert st.set_failsafes(1).ok
    st.start_telemetry_log(1)
    st.run_for(2.0)
    assert st.alerts() == []
    bit = 1 << P.Failsafe.LOW_BATTERY
    seen = _first_telemetry(st, 1, lambda v: int(v["failsafe_status"]) & bit)
    ap.aircraft.soc = 0.3  # below 10.5 V: the autopilot goes home on its own
    st.run_for(4.0)
    assert ap.mode == Mode.HOME and seen
    alerts = st.alerts()
    fs = [e for e in alerts if e.kind == "failsafe"]
    mode = [e for e in alerts if e.kind == "mode"]
    assert fs and "low_battery" in fs[0].text and fs[0].t - seen[0] <= 1.0
    assert mode and "loiter to home" in mode[0].text and "not commanded" in mode[0].text
    assert mode[0].t - seen[0] <= 1.0
    assert all(e.alert for e in fs + mode)
    assert [e.seq for e in alerts] == sorted(e.seq for e in alerts)
    # acknowledged alerts leave the banner list but stay in the event log
    st.acknowledge_alerts(fs[0].seq)
    assert fs[0] not in st.alerts() and mode[0] in st.alerts()
    st.acknowledge_alerts()
    assert st.alerts() == [] and fs[0] in st.events
    st.close()
    text = (st.run_folder / "events.log").read_text()
    assert "failsafe triggered: low_battery" in text and "switched itself" in text
    assert "ALERT" in text


def test_a_commanded_mode_change_is_a_plain_event(tmp_path):
    st = UavStation("sim://?aircraft=1&state=airborne", poll=[1], logs_dir=tmp_path)
    st.run_for(1.0)
    home = st.home(1)
    assert home is not None
    from controllers.geodesy import offset_latlon

    wps = [
        P.Waypoint(lat=la, lon=lo, alt=70, radius=30)
        for la, lo in (offset_latlon(*home, 200, 0), offset_latlon(*home, 200, 200))
    ]
    assert st.upload_waypoints(1, wps).ok
    assert st.nav(1).ok
    st.run_for(2.0)
    changes = [e for e in st.events if e.kind == "mode"]
    assert changes and "loiter -> nav (commanded)" in changes[0].text
    assert not changes[0].alert and st.alerts() == []
    # a refused take-off expects nothing; a change the aircraft makes itself is an alert
    assert not st.set_mode(1, Mode.TAKEOFF).ok
    st.world.autopilots[1].mode = Mode.LOITER
    st.run_for(1.0)
    alert = [e for e in st.alerts() if e.kind == "mode"]
    assert alert and "from nav to loiter" in alert[0].text
    st.close()


def test_a_failsafe_fired_before_the_station_started_is_an_alert(tmp_path):
    st = UavStation("sim://?aircraft=1&state=airborne", logs_dir=tmp_path)
    ap = st.world.autopilots[1]
    ap.failsafe_status = 1 << P.Failsafe.GPS_LOSS
    st.start_polling([1])
    st.run_for(1.5)
    assert any(e.kind == "failsafe" and "gps_loss" in e.text for e in st.alerts())
    assert st.airborne(1)
    st.close()


def test_an_alert_reaches_events_log_without_any_telemetry_log(tmp_path):
    st = UavStation("sim://?aircraft=1&state=airborne", poll=[1], logs_dir=tmp_path)
    assert st.set_failsafes(1, gps_timeout=1.0).ok
    st.world.aircraft(1).gps_available = False
    st.run_for(4.0)
    assert any(e.kind == "failsafe" for e in st.alerts())
    st.close()
    (folder,) = tmp_path.iterdir()
    text = (folder / "events.log").read_text()
    assert "ALERT failsafe triggered: gps_loss" in text


def test_a_failed_log_write_is_an_alert_and_polling_goes_on(tmp_path):
    st = UavStation("sim://?aircraft=1&state=airborne", poll=[1], logs_dir=tmp_path)
    st.start_telemetry_log(1)
    lg = st.loggers[1]

    def full_disk(row):
        raise OSError(28, "No space left on device")

    lg.write_row = full_disk  # type: ignore[method-assign]
    st.run_for(3.0)
    errs = [e for e in st.alerts() if e.kind == "error"]
    assert len(errs) == 1 and "No space left" in errs[0].text
    assert st.link_state(1) == "ok" and lg.lines >= 5
    st.close()
