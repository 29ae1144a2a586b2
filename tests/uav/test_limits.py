"""Values that cannot be flown are refused before they are sent (issue 16 items 2 and 3)."""

from __future__ import annotations

import math

import pytest

from drivers.commbox.packets import PT, Waypoint
from gcs.cli import main
from gcs.uav.station import UavStation


def _uplink_types(world):
    return [
        r.type
        for r in world.radio_log
        if r.direction == "up" and r.type not in (PT.REQ_STD, PT.REQ_NAV)
    ]


@pytest.fixture
def st(tmp_path):
    s = UavStation("sim://?aircraft=1&state=ready", poll=[1], logs_dir=tmp_path)
    s.run_for(1.0)
    yield s
    s.close()


@pytest.mark.parametrize(
    "call",
    [
        lambda s: s.takeoff(1, alt=math.nan),
        lambda s: s.takeoff(1, alt=1e40),
        lambda s: s.takeoff(1, alt=60, airspeed=math.inf),
        lambda s: s.takeoff(1, alt=60, lat=91.0, lon=0.0),
        lambda s: s.land(1, descent_rate=math.nan),
        lambda s: s.land(1, radius=-5),
        lambda s: s.set_failsafes(1, low_battery=1000),
        lambda s: s.set_failsafes(1, comm_timeout=math.nan),
        lambda s: s.set_failsafes(1, alt_min=300, alt_max=100),
        lambda s: s.set_rc_sticks(aileron=200),
        lambda s: s.set_rc_sticks(throttle=-1),
        lambda s: s.upload_waypoints(1, [Waypoint(lat=40.2, lon=-111.6, alt=math.inf)]),
        lambda s: s.enable_follower(1, 2, behind=math.nan),
    ],
)
def test_refused_before_anything_is_sent(st, call):
    before = list(_uplink_types(st.world))
    r = call(st)
    assert not r.ok and "refused before sending" in r.message
    assert _uplink_types(st.world) == before  # nothing went on the air
    assert any(e.kind == "refused" for e in st.events)
    st.run_for(1.0)  # and the link carries on
    assert st.link_state(1) == "ok"


def test_bogus_position_in_telemetry_is_refused_not_a_traceback(st):
    ac = st.world.aircraft(1)
    ac.gps_latlon = lambda: (1e30, math.inf)  # the aircraft reports nonsense
    st.run_for(1.5)
    r = st.takeoff(1, alt=60)
    assert not r.ok and "not a valid position" in r.message
    assert st.world.autopilots[1].takeoff_wp is None
    st.run_for(1.0)
    assert st.link_state(1) == "ok"


@pytest.mark.parametrize(
    "argv,word",
    [
        (["takeoff", "--alt", "nan"], "takeoff_alt"),
        (["takeoff", "--alt", "1e40"], "out of range"),
        (["land", "--descent-rate", "nan"], "descent_rate"),
        (["failsafe", "--low-battery", "1000"], "low_battery"),
        (["--addr", "0", "home"], "addr"),
        (["--timeout", "inf", "home"], "ack_timeout"),
        (["telemetry", "--seconds", "-1"], "seconds"),
        (["follow", "--leader", "1", "--follower", "2", "--duration", "nan"], "duration"),
        (["follow", "--leader", "1", "--follower", "2", "--min-alt", "5"], "follower_floor"),
    ],
)
def test_command_line_values_checked_where_parsed(capsys, argv, word):
    with pytest.raises(SystemExit) as e:
        main(["uav", "--link", "sim://?state=ready", *argv])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert word in err and "Traceback" not in err


def test_waypoint_file_with_nan_is_bad_input(capsys, tmp_path):
    f = tmp_path / "plan.txt"
    f.write_text("% alt airspeed lat lon radius\n60 13 40.2 -111.6 30\nnan 13 40.2 -111.6 30\n")
    code = main(["uav", "--link", "sim://?state=airborne", "upload", str(f)])
    assert code == 2 and "plan.txt:3" in capsys.readouterr().err


def test_limits_table_is_documented():
    from pathlib import Path

    from gcs.uav.limits import FIELDS

    doc = (Path(__file__).parents[2] / "docs" / "uav.md").read_text()
    for name in FIELDS:
        assert f"`{name}`" in doc, name


@pytest.mark.parametrize(
    "url",
    [
        "sim://?aircraft=0",
        "sim://?aircraft=100000000",
        "sim://?loss=nan",
        "sim://?loss=2",
        "sim://?delay=inf",
        "sim://?wind=nan,0",
        "sim://?baud=0",
    ],
)
def test_sim_link_options_checked(capsys, url):
    assert main(["uav", "--link", url, "status"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "out of range" in err and "Traceback" not in err
