"""Acknowledged commands over a lossy MAVLink radio (lock-step `mavlink+sim://`)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from drivers.mavlink.client import MavlinkClient
from tests.mavlink.conftest import LockStep

FAULTS = "loss=0.3&duplicate=0.05&corrupt=0.01"


def script(lock: LockStep, sysid: int) -> list:
    """Operations a station sends one aircraft in flight: (op, command id, params)."""
    c = lock.client
    lat, lon, _ = lock.world.position(sysid)
    north = lat + 0.002 * sysid
    ops = [
        (c.set_mode(sysid, "GUIDED"), mav.MAV_CMD_DO_SET_MODE, (1.0, 15.0)),
        (
            c.command(
                sysid,
                mav.MAV_CMD_DO_REPOSITION,
                -1,
                0,
                80,
                0,
                north,
                lon,
                70,
                frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ),
            mav.MAV_CMD_DO_REPOSITION,
            None,
        ),  # fmt: skip
        (
            c.command(sysid, mav.MAV_CMD_DO_CHANGE_SPEED, 0, 15),
            mav.MAV_CMD_DO_CHANGE_SPEED,
            (0.0, 15.0),
        ),  # fmt: skip
        (c.set_param(sysid, "FS_LONG_TIMEOUT", 7 + sysid), None, None),
        (
            c.command(sysid, mav.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, lon, 1400),
            mav.MAV_CMD_DO_SET_HOME,
            None,
        ),  # fmt: skip
        (c.set_mode(sysid, "LOITER"), mav.MAV_CMD_DO_SET_MODE, (1.0, 12.0)),
        (c.set_mode(sysid, "RTL"), mav.MAV_CMD_DO_SET_MODE, (1.0, 11.0)),
    ]
    return ops


@pytest.mark.parametrize("seed", range(20))
def test_no_command_lost_duplicated_or_misaddressed(seed):
    lock = LockStep(f"mavlink+sim://?aircraft=2&state=airborne&{FAULTS}&seed={seed}")
    lock.client.start_polling([1, 2])  # telemetry polls share the radio with the commands
    lock.step(1.0)
    sent = {1: script(lock, 1), 2: script(lock, 2)}  # both queues run at once, interleaved
    for ops in sent.values():
        for op, _, _ in ops:
            lock.run(op, limit=60)
    for sysid, ops in sent.items():
        vehicle = lock.world.vehicles[sysid]
        assert [op.reason for op, _, _ in ops if not op.ok] == []  # 0 lost: all acknowledged
        polls = (mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_GET_HOME_POSITION)
        commands = [e for e in vehicle.executed if e.command not in polls]
        executed = [(e.command, e.src) for e in commands]
        expected = [(cmd, 255) for _, cmd, _ in ops if cmd is not None]
        assert executed == expected  # each exactly once, in order, and only its own
        for (_, _, params), e in zip([o for o in ops if o[1] is not None], commands, strict=True):
            if params is not None:
                assert e.params[: len(params)] == params
        assert vehicle.params["FS_LONG_TIMEOUT"] == 7 + sysid
        assert vehicle.custom_mode == 11
    target = lock.world.vehicles[1].ap.goto_wp
    assert math.isclose(target.alt, 70.0)  # the reposition target reached aircraft 1 only
    faults = [lock.world.up_faults.counts, lock.world.down_faults.counts]
    for kind in ("lost", "duplicated", "corrupted"):
        assert sum(c[kind] for c in faults) > 0, kind


def test_a_command_that_is_not_idempotent_is_sent_once():
    lock = LockStep("mavlink+sim://?aircraft=1&state=ready")
    lock.step(1.0)
    lock.run(lock.client.arm(1))
    lock.world.down_faults.cut = True  # the aircraft hears the station, its replies are lost
    takeoff = lock.run(lock.client.command(1, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 40))
    mode = lock.run(lock.client.set_mode(1, "LOITER"))
    assert not takeoff.ok and takeoff.sends == 1
    assert "not resent (not idempotent)" in takeoff.reason
    assert not mode.ok and mode.sends == lock.client.command_retries + 1
    assert mode.t_done - mode.t_start <= mode.sends * (lock.client.command_timeout + 0.02)
    executed = [e.command for e in lock.world.vehicles[1].executed]
    assert executed.count(mav.MAV_CMD_NAV_TAKEOFF) == 1
    assert executed.count(mav.MAV_CMD_DO_SET_MODE) == 1  # resends answered, not executed again
    assert lock.world.vehicles[1].retransmissions == lock.client.command_retries


def test_refusals_carry_the_autopilots_reason():
    lock = LockStep("mavlink+sim://?aircraft=2")
    lock.step(1.0)
    assert lock.run(lock.client.arm(2)).ok
    takeoff = lock.run(lock.client.set_mode(2, "TAKEOFF"))
    assert not takeoff.ok
    assert takeoff.reason == "MAV_RESULT_DENIED: refused: take-off without GPS home"
    auto = lock.run(lock.client.set_mode(2, "AUTO"))
    assert auto.reason == "MAV_RESULT_DENIED: refused: navigation without waypoints"
    unknown = lock.run(lock.client.set_param(2, "NO_SUCH_PARAM", 1))
    assert unknown.reason.startswith("no PARAM_VALUE for NO_SUCH_PARAM from aircraft 2")
    home = lock.run(lock.client.request_message(2, mav.MAVLINK_MSG_ID_HOME_POSITION))
    assert home.reason == "HOME_POSITION: MAV_RESULT_FAILED"
    assert lock.world.vehicles[1].executed == []  # nothing reached the other aircraft


def test_link_state_follows_the_heartbeat():
    lock = LockStep("mavlink+sim://?aircraft=2")
    assert lock.client.link_state(1) == "unknown"
    lock.step(1.5)
    assert lock.client.systems() == [1, 2]
    assert lock.client.link_state(1) == "ok"
    lock.world.down_faults.cut = True
    lock.step(4.0)
    assert lock.client.link_state(1) == "ok"  # four missed heartbeats: not yet
    lock.step(1.5)
    assert lock.client.link_state(1) == "lost"
    lock.world.down_faults.cut = False
    lock.step(1.1)
    assert lock.client.link_state(1) == "ok"


def test_polling_asks_each_aircraft_at_two_hertz():
    lock = LockStep("mavlink+sim://?aircraft=2&state=airborne")
    lock.client.start_polling([1, 2])
    lock.step(10.0)
    for sysid in (1, 2):
        v = lock.client.vehicles[sysid]
        assert v.polls_sent == 20 * len(lock.client.poll_messages)
        pos = lock.client.latest(sysid, "GLOBAL_POSITION_INT")
        lat, lon, h = lock.world.position(sysid)
        assert abs(pos.relative_alt / 1000 - h) < 3.0  # fresh: within 0.5 s of flight
    requests = [e for e in lock.world.vehicles[1].executed if e.command in (512, 410)]
    assert len(requests) == 20 * len(lock.client.poll_messages)


def test_a_cancelled_operation_sends_nothing_more():
    lock = LockStep("mavlink+sim://?aircraft=1")
    lock.step(1.0)
    lock.world.down_faults.cut = True
    first = lock.client.set_mode(1, "LOITER")
    second = lock.client.set_param(1, "TKOFF_ALT", 70)
    lock.step(1.2)  # the first has been sent three times
    lock.client.cancel(first, "operator gave up")
    lock.client.cancel(second, "operator gave up")
    sent = lock.client.sent
    lock.step(3.0)
    assert (first.state.value, second.state.value) == ("cancelled", "cancelled")
    assert first.reason == "operator gave up" and first.sends == 3 and second.sends == 0
    assert lock.client.sent - sent == 3  # only the 1 Hz ground-station heartbeat


def test_a_poll_lost_is_asked_again_within_the_period():
    lock = LockStep("mavlink+sim://?aircraft=1&state=airborne&loss=0.3&seed=3")
    fixes: list[float] = []
    lock.client.listeners.append(
        lambda sysid, msg, t: fixes.append(t) if msg.get_type() == "GLOBAL_POSITION_INT" else None
    )
    lock.client.start_polling([1])
    lock.step(20.0)
    periods_with_a_fix = len({int(t / 0.5) for t in fixes})
    # one request per period would bring a fix in 49 % of the 40 periods (0.7 x 0.7); asking
    # again for what is missing after half a period brings it in 74 % (1 - 0.51^2)
    assert periods_with_a_fix >= 26
    v = lock.client.vehicles[1]
    assert 40 * 5 < v.polls_sent <= 40 * 5 * 2


def test_a_resent_command_is_not_answered_by_an_old_refusal_of_the_same():
    """Every `gcs uav` process is the same source (255, 190): a take-off refused before home
    was set, then home set, then a take-off whose first send is lost. Its resend (same
    parameters, confirmation 1) is a new command, not the old refused one again (the
    vehicle answered it from that refusal's ACK; bench_mavlink_station.py found it)."""
    lock = LockStep("mavlink+sim://?aircraft=1")
    lock.step(1.0)
    v = lock.world.vehicles[1]
    v.ap.aircraft.zero_pressure()
    assert lock.run(lock.client.arm(1)).ok
    refused = lock.run(lock.client.set_mode(1, "TAKEOFF"))
    assert refused.reason == "MAV_RESULT_DENIED: refused: take-off without GPS home"
    lat, lon, _ = lock.world.position(1)
    assert lock.run(lock.client.command(1, mav.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, lon, 0)).ok
    lock.world.up_faults.cut = True  # the take-off's first send is lost
    takeoff = lock.client.set_mode(1, "TAKEOFF")
    while takeoff.sends < 1:
        lock.step(0.01)
    lock.world.up_faults.cut = False
    lock.run(takeoff)
    assert takeoff.ok and takeoff.sends == 2, takeoff
    assert v.custom_mode == 13 and v.retransmissions == 0


def test_a_new_sessions_frame_equal_to_an_old_one_is_not_a_radio_repeat():
    """Consecutive sessions (one process or several) all send as (255, 190) and number their
    frames from 0: a new session's read can be byte for byte an old session's. Seconds later
    it is a new frame, not the radio's repeat; dropping it made the read time out and its
    resend was answered from the old read, sensors and all: abs_pressure BAD right after the
    pressure was zeroed."""
    lock = LockStep("mavlink+sim://?aircraft=1")
    sent: list[bytes] = []
    write = lock.transport.write
    lock.transport.write = lambda data: (sent.append(bytes(data)), write(data))[1]
    lock.step(1.0)
    old = lock.run(lock.client.request_message(1, mav.MAVLINK_MSG_ID_SYS_STATUS))
    baro = mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    assert not old.result.onboard_control_sensors_health & baro  # not zeroed yet
    assert lock.run(lock.client.command(1, mav.MAV_CMD_PREFLIGHT_CALIBRATION, 0, 0, 1)).ok
    lock.step(2.0)
    request = next(f for f in sent if f[7:10] == bytes([76, 0, 0]))  # COMMAND_LONG
    new = MavlinkClient(lock.transport, clock=lambda: lock.world.t)
    new.mav.seq = (request[4] - 1) % 256  # its heartbeat, then the very same bytes
    lock.client = new
    read = new.request_message(1, mav.MAVLINK_MSG_ID_SYS_STATUS)
    lock.run(read)
    assert sent.count(request) == 2  # the old session's frame and the new one's
    assert read.ok and read.sends == 1, read
    assert read.result.onboard_control_sensors_health & baro


def test_a_read_answered_from_the_cached_ack_reads_the_state_of_now():
    lock = LockStep("mavlink+sim://?aircraft=1&state=airborne")
    lock.step(1.0)
    first = lock.run(lock.client.request_message(1, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT))
    lock.step(3.0)
    lock.world.up_faults.cut = True  # the first send of the next read is lost: it is resent
    again = lock.client.request_message(1, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    while again.sends < 1:
        lock.step(0.01)
    lock.world.up_faults.cut = False
    lock.run(again)
    assert again.ok and again.sends == 2 and lock.world.vehicles[1].retransmissions == 1
    assert again.result.time_boot_ms - first.result.time_boot_ms >= 3000
