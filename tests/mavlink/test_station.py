"""`gcs uav` and the UAV station over MAVLink: every operation against a `gcs sim
--mavlink-port` subprocess on a real TCP socket, the follower and a lossy radio on lock-step
`mavlink+sim://`, the session's .tlog read back by pymavlink's mavlogdump.py."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from drivers.commbox.packets import Mode
from drivers.mavlink.client import open_client
from gcs.cli import main
from gcs.commands.uav import read_waypoint_file
from gcs.uav.station import TLOG_NAME, UavStation

PLAN = (
    "% alt airspeed lat lon radius\n"
    "60 13 40.2350 -111.6585 30\n70 14 40.2350 -111.6560 30\n65 13.5 40.2338 -111.6560 25\n"
)


SYS_STATUS, MISSION_ACK = 1, 47
"""MAVLink message ids, as a MAVLink 2 frame carries them at bytes 7-9."""


def drop_first(world, msg_id: int, count: int) -> list[bytes]:
    """Make the simulated radio lose the vehicle's first `count` frames of one message;
    returns the list the lost frames are appended to."""
    downlink, dropped = world._downlink, []

    def lossy(frames):
        for f in frames:
            if f[7:10] == msg_id.to_bytes(3, "little") and len(dropped) < count:
                dropped.append(f)
            else:
                downlink([f])

    world._downlink = lossy
    return dropped


def gcs_uav(capsys, link: str, *argv: str, logs: Path) -> tuple[int, str]:
    code = main(["uav", "--link", link, "--logs", str(logs), *argv])
    return code, capsys.readouterr().out


def test_every_operation_over_tcp_against_gcs_sim(gcs_sim, capsys, tmp_path):
    link = gcs_sim("--time-scale", "10")  # the take-off run takes a second, not ten
    plan, down = tmp_path / "plan.txt", tmp_path / "down.txt"
    plan.write_text(PLAN)
    steps = [  # (argv, exit status, what the output says); refusals as over the CommBox
        (("takeoff",), 1, "take-off without GPS home"),
        (("zero-pressure",), 0, "pressures zeroed"),
        (("check-sensors",), 0, "all sensors good"),
        (("failsafe",), 0, "failsafes set"),
        (("home",), 0, "GPS home set"),
        (("status",), 0, "pressure zeroed, home set"),
        (("takeoff", "--alt", "70"), 0, "taking off to 70 m"),
        (("status",), 0, "airborne"),  # (repeated until it is)
        (("nav",), 1, "navigation without waypoints"),
        (("upload", str(plan)), 0, "3 waypoints uploaded"),
        (("download", str(down)), 0, "3 waypoints downloaded"),
        (("loiter",), 0, "mode loiter"),
        (("nav",), 0, "mode nav"),
        (("rc",), 1, "rc refused: over MAVLink"),  # the sticks live in the console
        (("manual",), 0, "mode manual"),
        (("telemetry", "--seconds", "1.5"), 0, "telemetry: "),
        (("land",), 0, "landing"),
    ]
    for argv, status, said in steps:
        for _ in range(20 if argv == ("status",) and said == "airborne" else 1):
            code, out = gcs_uav(capsys, link, "--addr", "2", *argv, logs=tmp_path / "logs")
            if said in out:
                break
        assert (code, said in out) == (status, True), (argv, out)
    got = [(w.lat, w.lon, w.alt) for w in read_waypoint_file(down)]
    assert got == [(w.lat, w.lon, w.alt) for w in read_waypoint_file(plan)]
    code, out = gcs_uav(capsys, link, "--addr", "1", "status", logs=tmp_path / "logs")
    assert code == 0 and "PRESSURE NOT ZEROED, no GPS home" in out  # aircraft 1 untouched
    assert "mode manual, on the ground" in out


def test_a_dead_port_is_one_line_exit_2(capsys, tmp_path):
    code = main(["uav", "--link", "mavlink+tcp://127.0.0.1:1", "--logs", str(tmp_path), "home"])
    assert code == 2 and "mavlink+tcp://127.0.0.1:1" in capsys.readouterr().err


def test_refusals_are_the_commbox_ones(capsys, tmp_path):
    """The same refusing sequence over sim:// and mavlink+sim://: the same exit statuses."""
    ops = [("takeoff",), ("check-sensors",), ("land",), ("nav",), ("zero-pressure",), ("home",),
           ("nav",)]  # fmt: skip
    statuses = {}
    for family, link in (("commbox", "sim://"), ("mavlink", "mavlink+sim://")):
        statuses[family] = [gcs_uav(capsys, link, *op, logs=tmp_path)[0] for op in ops]
    assert statuses["mavlink"] == statuses["commbox"] == [1, 1, 1, 1, 0, 0, 1]


def follow(capsys, link: str, tmp_path: Path) -> tuple[float, float, int]:
    argv = ("follow", "--leader", "1", "--follower", "2", "--duration", "60")
    code, out = gcs_uav(capsys, link, *argv, logs=tmp_path)
    assert code == 0, out
    rms = float(re.search(r"station-keeping error: RMS ([\d.]+) m", out).group(1))
    sep = float(re.search(r"minimum separation: ([\d.]+) m", out).group(1))
    acked, sent = map(int, re.search(r"waypoints acknowledged: (\d+) of (\d+)", out).groups())
    return rms, sep, sent - acked


@pytest.mark.parametrize("seed", [1, 2])
def test_follower_keeps_station_over_mavlink_as_over_the_commbox(capsys, tmp_path, seed):
    state = f"aircraft=2&state=airborne&seed={seed}"
    rms_mav, sep_mav, unacked = follow(capsys, f"mavlink+sim://?{state}", tmp_path)
    rms_cb, sep_cb, _ = follow(capsys, f"sim://?{state}", tmp_path)
    print(f"seed {seed}: RMS {rms_mav} m / {rms_cb} m, min separation {sep_mav} / {sep_cb} m")
    assert unacked <= 1  # the last one may be in flight when the run ends
    assert rms_mav < 1.5 * rms_cb + 5.0 and sep_mav > 5.0


@pytest.mark.parametrize("seed", [3, 7, 11])
def test_station_operations_delivered_once_over_a_lossy_radio(tmp_path, seed):
    link = f"mavlink+sim://?aircraft=2&loss=0.3&duplicate=0.05&corrupt=0.01&seed={seed}"
    st = UavStation(link, logs_dir=tmp_path, poll=[1, 2])
    try:
        wps = read_waypoint_file_text(tmp_path)
        results = [
            st.zero_pressure(2),
            st.set_failsafes(2, comm_timeout=12.0),
            st.set_home(2),
            st.takeoff(2, 60.0),
            st.upload_waypoints(2, wps),
            st.set_mode(2, Mode.LOITER),
        ]
        assert [r.message for r in results if not r.ok] == []  # 0 lost: every one acked
        v2, v1 = st.world.vehicles[2], st.world.vehicles[1]
        once = [mav.MAV_CMD_PREFLIGHT_CALIBRATION, mav.MAV_CMD_DO_SET_HOME,
                mav.MAV_CMD_COMPONENT_ARM_DISARM]  # fmt: skip
        executed = [e.command for e in v2.executed]
        assert [executed.count(c) for c in once] == [1, 1, 1]  # 0 duplicated
        assert v2.params["FS_LONG_TIMEOUT"] == 12.0 and v2.armed and v2.custom_mode == 12
        assert [(round(i.x / 1e7, 6), round(i.y / 1e7, 6)) for i in v2.mission[1:4]] == [
            (w.lat, w.lon) for w in wps
        ]
        reads = (mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_GET_HOME_POSITION)  # its polls
        misaddressed = [e for e in v1.executed if e.command not in reads]
        assert misaddressed == [] and not v1.armed and not v1.ap.home_set
        faults = st.world.up_faults.counts, st.world.down_faults.counts
        assert all(sum(c[k] for c in faults) > 0 for k in ("lost", "duplicated", "corrupted"))
    finally:
        st.close()


def read_waypoint_file_text(folder: Path):
    path = folder / "plan.txt"
    path.write_text(PLAN)
    return read_waypoint_file(path)


def test_session_tlog_loads_in_mavlogdump(gcs_sim, tmp_path):
    st = UavStation(gcs_sim(), logs_dir=tmp_path, poll=[1, 2])
    try:
        assert st.zero_pressure(1).ok
        st.run_for(1.5)
    finally:
        st.close()
    received = st.adapter.client.received - st.adapter.tlog_base
    assert st.tlog_path == st.run_folder / TLOG_NAME
    dump = Path(sys.executable).with_name("mavlogdump.py")
    out = subprocess.run(
        [sys.executable, str(dump), str(st.tlog_path)],
        capture_output=True, text=True, check=True, timeout=60,
    ).stdout.splitlines()  # fmt: skip
    assert received > 20 and len(out) == received
    assert out[0].startswith(time.strftime("%Y-"))  # our receive times, read back
    types = {line.split(": ", 1)[1].split()[0] for line in out}
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "COMMAND_ACK", "SYS_STATUS"} <= types


def test_a_fresh_station_keeps_the_list_when_it_lands_and_the_landing_when_it_uploads(
    gcs_sim, capsys, tmp_path
):
    """Each `gcs uav` a new process: the landing sequence one adds to the mission must not
    erase the list another uploaded, nor a new list the landing sequence (bench/README.md,
    bench_mavlink_station.py found the first)."""
    link = gcs_sim("--time-scale", "10")
    plan = tmp_path / "plan.txt"
    plan.write_text(PLAN)
    for argv in (("home",), ("upload", str(plan)), ("land",), ("upload", str(plan))):
        code, out = gcs_uav(capsys, link, "--addr", "2", *argv, logs=tmp_path)
        assert code == 0 or argv == ("land",), (argv, out)  # (on the ground: AUTO may refuse)
    client = open_client(link)
    try:
        op = client.download_mission(2)
        assert op.wait(60) and op.ok, op
    finally:
        client.close()
    wp, land = mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LAND
    jump, land_start = mav.MAV_CMD_DO_JUMP, mav.MAV_CMD_DO_LAND_START
    assert [i.command for i in op.result] == [wp, wp, wp, wp, jump, land_start, wp, land]
    got = [(round(i.x / 1e7, 6), round(i.y / 1e7, 6)) for i in op.result[1:4]]
    assert got == [(w.lat, w.lon) for w in read_waypoint_file(plan)]


def test_follow_from_the_ground_over_mavlink(capsys, tmp_path):
    """ArduPlane's TAKEOFF mode has no orbit point: the follower, climbed out where it took
    off, is sent to its take-off orbit 150 m south of the leader's (it waited there 180 s for
    an orbit it would never fly, and `follow` failed, from the ground, over MAVLink)."""
    argv = ("follow", "--leader", "1", "--follower", "2", "--duration", "20")
    code, out = gcs_uav(capsys, "mavlink+sim://?aircraft=2", *argv, logs=tmp_path)
    assert code == 0, out
    assert "aircraft 2 following aircraft 1" in out
    sep = float(re.search(r"minimum separation: ([\d.]+) m", out).group(1))
    assert sep > 15.0


def test_the_leader_flies_its_plan_after_its_take_off_orbit(tmp_path):
    """The leader, too, may be sent to its take-off orbit (a go-to: GUIDED); the plan
    uploaded after it makes NAV fly the plan (AUTO), not that go-to again (GUIDED, shown as
    nav: the leader of a bench follow circled its orbit instead of flying its rectangle)."""
    from drivers.commbox.packets import Waypoint, WpKind, WpSlot

    st = UavStation("mavlink+sim://?aircraft=2&state=airborne", logs_dir=tmp_path, poll=[1])
    try:
        st.run_for(1.0)
        lat, lon, _ = st.world.position(1)
        orbit = Waypoint(WpSlot.GOTO, 0, WpKind.LOITER, 80.0, 13.0, lat - 0.001, lon, 50.0)
        assert st.goto(1, orbit).ok and st.world.vehicles[1].custom_mode == 15
        assert st.upload_waypoints(1, read_waypoint_file_text(tmp_path)).ok
        assert st.set_mode(1, Mode.NAV).ok
        assert st.world.vehicles[1].custom_mode == 10  # AUTO: the plan
    finally:
        st.close()


def test_nav_after_a_go_to_keeps_flying_to_it(tmp_path):
    """The follower's NAV after its first go-to: DO_SET_MODE GUIDED again would start GUIDED
    anew, loitering where the aircraft is (60 m circles, for a second, beside the leader: the
    MAVLink follower's closest approach was 10-13 m against the CommBox's 17-20 m)."""
    from drivers.commbox.packets import Waypoint, WpKind, WpSlot

    st = UavStation("mavlink+sim://?aircraft=2&state=airborne", logs_dir=tmp_path, poll=[2])
    try:
        st.run_for(1.0)
        lat, lon, _ = st.world.position(2)
        wp = Waypoint(WpSlot.GOTO, 0, WpKind.WAYPOINT, 75.0, 12.0, lat + 0.003, lon, 10.0)
        assert st.goto(2, wp).ok
        assert st.set_mode(2, Mode.NAV).ok
        target = st.world.vehicles[2].ap.goto_wp
        assert (target.lat, target.lon, target.alt) == pytest.approx((wp.lat, wp.lon, 75.0))
        assert st.world.vehicles[2].custom_mode == 15  # GUIDED
    finally:
        st.close()


def test_status_waits_for_the_sys_status_a_lossy_radio_dropped(tmp_path, capsys):
    """A fresh station's first cycle needs SYS_STATUS (pressure) and an answer about home:
    with the first SYS_STATUS replies lost, `status` said "PRESSURE NOT ZEROED, no GPS home"
    of an aircraft that had both (bench_mavlink_station.py at 30 % loss)."""
    from gcs.commands.uav import _status

    st = UavStation("mavlink+sim://?aircraft=1&state=ready", logs_dir=tmp_path)
    world = st.world
    dropped = drop_first(world, SYS_STATUS, 2)
    try:
        assert _status(st, 1) == 0
    finally:
        st.close()
    out = capsys.readouterr().out
    assert len(dropped) == 2 and "pressure zeroed, home set" in out, out


def _land_start_frames(frames, msg_id: int, at: int) -> bool:
    return any(f[7:10] == bytes([msg_id, 0, 0]) and f[at : at + 2] == bytes([189, 0])
               for f in frames)  # fmt: skip


@pytest.mark.parametrize("lost", ["ack", "command"])
def test_land_is_checked_not_repeated_when_its_ack_is_lost(tmp_path, lost):
    """DO_LAND_START is never resent blindly (a repeat restarts the landing sequence): when
    its ACK does not come, the aircraft's mode and current item say whether it is landing
    (ack lost: success, executed once) or not (command lost: sent again). At 30 % loss half
    the landings failed with "not resent" (bench_mavlink_station.py), some of them landing."""
    st = UavStation("mavlink+sim://?aircraft=1&state=airborne", logs_dir=tmp_path, poll=[1])
    world, dropped = st.world, []
    if lost == "ack":
        downlink = world._downlink

        def lossy(frames):
            if not dropped and _land_start_frames(frames, 77, 10):  # its COMMAND_ACK
                dropped.append(frames)
                frames = [f for f in frames if not _land_start_frames([f], 77, 10)]
            downlink(frames)

        world._downlink = lossy
    else:
        write = world.station_write

        def lossy(data: bytes):
            if not dropped and _land_start_frames([data], 76, 38):  # the COMMAND_LONG
                dropped.append(data)
                return
            write(data)

        world.station_write = lossy
    try:
        assert st.upload_waypoints(1, read_waypoint_file_text(tmp_path)).ok
        r = st.land(1)
        assert r.ok, r.message
    finally:
        st.close()
    v = world.vehicles[1]
    assert dropped and [e.command for e in v.executed].count(mav.MAV_CMD_DO_LAND_START) == 1
    assert v.custom_mode == 10 and v.mission[v.mission_seq].command != mav.MAV_CMD_DO_JUMP


def test_an_upload_whose_acks_are_lost_asks_again_until_the_station_gives_up(tmp_path):
    """The vehicle stored the list but its MISSION_ACKs were lost: the station resends the last
    item (the vehicle only acknowledges again) as often as its --retries, not the protocol's 5
    (bench_mavlink_station.py: 3 of 40 uploads at 30 % loss stored but reported failed)."""
    from drivers.commbox.packets import Waypoint, WpKind, WpSlot

    st = UavStation("mavlink+sim://?aircraft=1&state=ready", logs_dir=tmp_path, retries=8)
    world = st.world
    dropped = drop_first(world, MISSION_ACK, 7)
    try:
        lat, lon, _ = world.position(1)
        wps = [Waypoint(WpSlot.LIST, i, WpKind.WAYPOINT, 60.0, 12.0, lat + 0.002 * i, lon, 50.0)
               for i in range(1, 4)]  # fmt: skip
        r = st.upload_waypoints(1, wps)
    finally:
        st.close()
    assert len(dropped) == 7 and r.ok, r.message
    assert [round(i.x / 1e7, 6) for i in world.vehicles[1].mission[1:4]] == [
        round(w.lat, 6) for w in wps
    ]
