"""One value, one frame, one client cannot take the CommBox link down (issue 16 items 3, 5, 7).

Station side: a value the station cannot encode is refused with the field named and the client
thread goes on polling; bogus telemetry and a failing listener are survived. Simulator side:
malformed and out-of-range frames are answered or dropped and counted, never fatal; the TCP
server serves past 1024 descriptors, caps its stations with a clear refusal; logs are bounded.
"""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import time

import pytest

from drivers.commbox import packets as P
from drivers.commbox.client import CmdState, CommBoxClient
from drivers.commbox.framing import Decoder, Frame, encode_frame
from drivers.commbox.packets import COMMBOX_ADDR, GCS_ADDR, PT, Mode, Status
from drivers.commbox.transport import open_transport
from gcs.uav.station import UavStation
from sim.uav import world as world_mod
from sim.uav.link import prepare
from sim.uav.serve import CommBoxServer
from sim.uav.world import UavWorld


def _polls_answered_grow(client: CommBoxClient, addr: int, timeout: float = 5.0) -> bool:
    start = client.link_health(addr).polls_answered
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if client.link_health(addr).polls_answered >= start + 4:
            return True
        time.sleep(0.02)
    return False


def test_unencodable_values_are_refused_and_the_link_goes_on(served_world):
    srv = served_world(1)
    client = CommBoxClient(open_transport(srv.endpoints[0]), seed=1)
    events = []
    client.listeners.append(lambda kind, addr, obj, t: events.append((kind, obj)))
    client.set_polling([1])
    client.start()
    try:
        bad = [
            P.FailsafeConfig(low_battery_cv=100000),  # u16 field
            P.Waypoint(P.WpSlot.TAKEOFF, 0, P.WpKind.TAKEOFF, alt=1e40),  # float32 field
            P.Waypoint(P.WpSlot.TAKEOFF, 0, P.WpKind.TAKEOFF, lat=math.nan),  # int32 1e-7 deg
            P.Waypoint(P.WpSlot.TAKEOFF, 0, P.WpKind.TAKEOFF, lon=math.inf),
            P.Waypoint(P.WpSlot.TAKEOFF, 0, P.WpKind.TAKEOFF, lat=1e30),
        ]
        cmds = [client.submit(1, pkt) for pkt in bad]
        assert [c.state for c in cmds] == [CmdState.REFUSED] * len(bad)
        assert "FailsafeConfig.low_battery_cv = 100000 does not fit" in cmds[0].reason
        assert "Waypoint.alt = 1e+40" in cmds[1].reason and "Waypoint.lat = nan" in cmds[2].reason
        assert [obj for kind, obj in events if kind == "refused"] == cmds
        # nothing of it went on the air, and the link is alive: polling, then a command
        assert srv.world.autopilots[1].executed == []
        assert _polls_answered_grow(client, 1)
        t0 = time.monotonic()
        ok = client.submit(1, P.ZeroPressure())
        assert ok.wait(2.0) and ok.ok and time.monotonic() - t0 < 1.0
        assert client._thread is not None and client._thread.is_alive()
    finally:
        client.stop()
        client.transport.close()


def test_bogus_telemetry_and_a_failing_listener_are_survived(served_world, tmp_path):
    """lat 1e30 and inf reported by the aircraft: decoded, take-off on them refused with a
    reason (not a traceback, not a dead link); a listener that raises is an error event."""
    srv = served_world(1)
    with srv.world.lock:
        prepare(srv.world, "ready")
        srv.world.aircraft(1).gps_latlon = lambda: (1e30, math.inf)
    st = UavStation(srv.endpoints[0], poll=[1], logs_dir=tmp_path, seed=2)
    try:

        def broken(kind, addr, obj, t):
            if kind == "nav":
                raise RuntimeError("listener bug")

        st.client.listeners.insert(0, broken)
        assert st.wait_until(lambda: (tel := st.telemetry(1)) is not None and tel.nav, 5)
        assert (
            st.telemetry(1).nav["lat"] == pytest.approx(1e30, rel=1e-7)
            and st.telemetry(1).nav["lon"] == math.inf
        )
        r = st.takeoff(1)
        # Refused at the station's limits (gcs/uav/limits.py), before any encoding.
        assert not r.ok and "refused before sending" in r.message and "lat 1e+30" in r.message
        assert any("listener bug" in e.text for e in st.events)
        st.client.listeners.remove(broken)
        assert _polls_answered_grow(st.client, 1)
        assert st.zero_pressure(1).ok
    finally:
        st.close()


def _frame(ptype: int, payload: bytes, dst: int, pid: int = 7) -> bytes:
    return encode_frame(Frame(ptype, GCS_ADDR, dst, payload, pid))


def _acks(sock: socket.socket, want: int, timeout: float = 3.0) -> list[P.Ack]:
    dec, acks = Decoder(), []
    end = time.monotonic() + timeout
    while len(acks) < want and time.monotonic() < end:
        sock.settimeout(max(end - time.monotonic(), 0.01))
        try:
            data = sock.recv(65536)
        except TimeoutError:
            break
        acks += [P.decode_packet(f) for f in dec.feed(data) if f.type == PT.ACK]
    return acks


def test_malformed_and_out_of_range_frames_are_answered_and_counted(served_world):
    srv = served_world(1)
    with srv.world.lock:
        prepare(srv.world, "airborne")
    bad = [
        _frame(PT.RC_DEST, b"", COMMBOX_ADDR, 1),  # ended the process on main
        _frame(PT.RC_STICKS, b"\x01\x02", COMMBOX_ADDR, 2),
        _frame(PT.RC_STICKS, bytes([0, 0, 250, 0]), COMMBOX_ADDR, 3),  # throttle 250 %
        _frame(PT.WAYPOINT, P.Waypoint(P.WpSlot.GOTO, alt=math.nan).encode(), 1, 4),
        _frame(PT.WAYPOINT, P.Waypoint(P.WpSlot.GOTO, airspeed=math.inf).encode(), 1, 5),
        _frame(PT.MODE, b"\x05\x05", 1, 6),  # wrong length
    ]
    with socket.create_connection(("127.0.0.1", srv.port)) as s:
        s.sendall(b"".join(bad))
        acks = _acks(s, len(bad))
        assert [(a.acked_type, a.status) for a in acks] == [
            (PT.RC_DEST, Status.BAD_PACKET),
            (PT.RC_STICKS, Status.BAD_PACKET),
            (PT.RC_STICKS, Status.REFUSED),
            (PT.WAYPOINT, Status.REFUSED),
            (PT.WAYPOINT, Status.REFUSED),
            (PT.MODE, Status.BAD_PACKET),
        ]
        assert "alt nan outside" in acks[3].reason
        # still serving, and the aircraft still flying what it flew
        s.sendall(_frame(PT.MODE, P.ModeCmd(Mode.LOITER).encode(), 1, 9))
        assert [(a.acked_type, a.status) for a in _acks(s, 1)] == [(PT.MODE, Status.OK)]
    assert srv.world.malformed == 2 and srv.world.internal_errors == 0
    assert srv.world.rc_sticks == P.RcSticks(0, 0, 0, 0)
    assert srv.world.autopilots[1].goto_wp is None


def test_gcs_sim_survives_a_short_rc_frame():
    """The reported case end to end: `gcs sim --aircraft` and one RC_DEST without payload."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", "sim", "--aircraft", "1", "--commbox-port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()  # "commbox 1: tcp://127.0.0.1:PORT"
        port = int(line.rsplit(":", 1)[1])
        with socket.create_connection(("127.0.0.1", port)) as s:
            s.sendall(_frame(PT.RC_DEST, b"", COMMBOX_ADDR, 1))
            s.sendall(_frame(PT.RC_DEST, P.RcDest(1).encode(), COMMBOX_ADDR, 2))
            assert [a.status for a in _acks(s, 2, 10.0)] == [Status.BAD_PACKET, Status.OK]
        assert proc.poll() is None
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert "Traceback" not in err


def test_server_serves_past_1024_descriptors_and_caps_its_stations():
    """1100 connections at once: on main select() failed (silently) once a descriptor passed
    1024 and the server never served anyone again."""
    srv = CommBoxServer(UavWorld(1), commbox_port=0)
    cap = 32  # docs/protocols/commbox.md §2.7
    idle = []
    try:
        for _ in range(1100):
            idle.append(socket.create_connection(("127.0.0.1", srv.port)))
            srv.poll_once(0)
        for _ in range(50):
            srv.poll_once(0.001)
        assert len(srv.clients) == cap and srv.refused_connections == 1100 - cap
        idle[-1].settimeout(2.0)
        assert idle[-1].recv(200) == f"CommBox: busy, {cap} stations connected already\n".encode()
        for s in idle:
            s.close()
        idle.clear()
        client = CommBoxClient(open_transport(f"tcp://127.0.0.1:{srv.port}"), seed=1)
        cmd = client.submit(1, P.ZeroPressure())
        end = time.monotonic() + 5
        while not cmd.done and time.monotonic() < end:
            srv.poll_once(0.001)
            client.service(read_timeout=0.001)
        assert cmd.ok, cmd.reason
        assert len(srv.clients) == 1
        client.transport.close()
    finally:
        for s in idle:
            s.close()
        srv.close()


def test_radio_log_is_bounded(monkeypatch):
    monkeypatch.setattr(world_mod, "RADIO_LOG_MAX", 500, raising=False)
    world = UavWorld(2)
    for a in (1, 2):
        world.autopilots[a].broadcast = True  # 6 Hz of 248 and 249 each: 24 records/s
    world.advance(60.0)
    assert len(world.radio_log) == 500
    assert world.radio_log[-1].t > 59.5 and world.radio_log[0].t > 35.0


def test_telemetry_fields_carry_any_value_the_aircraft_has():
    """On main a NaN in any integer telemetry field (e.g. the desired altitude after a NaN
    take-off altitude) raised in the simulator's telemetry encoder and ended the process."""
    values = {
        "altitude": math.nan,
        "airspeed": math.inf,
        "roll": -math.inf,
        "battery": 1e40,
        "avionics_timer": 1e40,
        "desired_altitude": math.nan,
    }
    back = P.decode_packet(P.make_frame(P.StdTelemetry(values), 1, GCS_ADDR)).values
    assert back["altitude"] == back["desired_altitude"] == -1000.0  # raw 0: the field's floor
    assert back["airspeed"] == 65535 / 20 - 10 and back["roll"] == -32.768
    assert back["battery"] == 255 / 5 and back["avionics_timer"] == math.inf
