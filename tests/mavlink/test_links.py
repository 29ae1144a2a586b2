"""MAVLink link URLs, and the client over a real pty and a real UDP socket."""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from drivers.mavlink.client import open_client
from drivers.mavlink.transport import parse_mavlink_url
from sim.mavlink.link import parse_mavlink_sim_url
from sim.mavlink.world import MavWorld
from sim.uav.serve import CommBoxServer


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("mavlink+tcp://127.0.0.1:5760", ("tcp:127.0.0.1:5760", 57600)),
        ("mavlink+udp://0.0.0.0:14550", ("udpin:0.0.0.0:14550", 57600)),
        ("mavlink+udp://127.0.0.1:14550", ("udpin:127.0.0.1:14550", 57600)),
        ("mavlink+udp://10.0.0.7:14550", ("udpout:10.0.0.7:14550", 57600)),
        ("mavlink+serial:///dev/ttyUSB0?baud=115200", ("/dev/ttyUSB0", 115200)),
        ("mavlink+serial:///dev/ttyUSB0", ("/dev/ttyUSB0", 57600)),
        ("mavlink:udpin:0.0.0.0:14550", ("udpin:0.0.0.0:14550", 57600)),
        ("mavlink:/dev/ttyACM0,115200", ("/dev/ttyACM0", 115200)),
    ],
)
def test_urls_name_pymavlink_connections(url, expected):
    assert parse_mavlink_url(url) == expected


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("mavlink+tcp://127.0.0.1", "expected mavlink+tcp://HOST:PORT"),
        ("mavlink+serial://ttyUSB0", "expected mavlink+serial:///dev/X?baud=N"),
        ("mavlink+serial:///dev/ttyUSB0?baud=fast", "baud must be a positive integer"),
        ("tcp://127.0.0.1:5760", "not a MAVLink link"),
        ("mavlink:", "empty pymavlink connection string"),
    ],
)
def test_bad_urls_get_one_line(url, message):
    with pytest.raises(ValueError, match=re.escape(message)) as info:
        parse_mavlink_url(url)
    assert "\n" not in str(info.value)


def test_client_flies_over_a_serial_pty():
    server = CommBoxServer(MavWorld(1), commbox_pty=True)  # type: ignore[arg-type]
    thread = threading.Thread(target=server.serve, daemon=True)
    thread.start()
    client = open_client(f"mavlink+serial://{server.pty_path}?baud=57600")
    try:
        deadline = time.monotonic() + 10
        while client.systems() != [1] and time.monotonic() < deadline:
            time.sleep(0.02)
        op = client.set_param(1, "TKOFF_ALT", 42)
        assert op.wait(10) and op.ok, op.reason
        assert server.world.vehicles[1].params["TKOFF_ALT"] == 42
    finally:
        client.close()
        server.stop_event.set()
        thread.join(5)


def test_udp_listens_where_local():
    client = open_client("mavlink+udp://127.0.0.1:27010")
    vehicle = mavutil.mavlink_connection("udpout:127.0.0.1:27010", source_system=7,
                                         source_component=1)  # fmt: skip
    try:
        deadline = time.monotonic() + 10
        while client.systems() != [7] and time.monotonic() < deadline:
            vehicle.mav.heartbeat_send(1, 3, 0, 12, 3)
            time.sleep(0.05)
        assert client.systems() == [7]
        assert client.mode_name(7) == "LOITER"
        gcs = vehicle.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert (gcs.get_srcSystem(), gcs.type) == (255, 6)  # our ground-station heartbeat
    finally:
        vehicle.close()
        client.close()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--aircraft", "1"],
         "--aircraft needs --commbox-port P, --commbox-pty or --mavlink-port P"),
        (["--aircraft", "1", "--mavlink-port", "0", "--time-scale", "0"],
         "argument --time-scale: expected a finite number > 0"),
    ],
)  # fmt: skip
def test_gcs_sim_refuses_bad_options(args, message):
    gcs = Path(sys.executable).with_name("gcs")
    proc = subprocess.run([str(gcs), "sim", *args], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and message in proc.stderr


def test_a_link_that_cannot_open_says_why_in_one_line():
    with pytest.raises(ConnectionError) as info:
        open_client("mavlink+serial:///dev/no-such-radio?baud=57600")
    assert str(info.value).startswith("mavlink+serial:///dev/no-such-radio?baud=57600: ")
    assert "No such file or directory" in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("mavlink+sim://?baud=57600", "the MAVLink simulator has no baud option"),
        ("mavlink+sim://?speed=3", "unknown sim:// option(s) ['speed']"),
    ],
)
def test_bad_mavlink_sim_urls(url, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        parse_mavlink_sim_url(url)
