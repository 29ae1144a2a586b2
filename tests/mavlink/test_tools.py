"""Standard MAVLink tools against `gcs sim --mavlink-port`: a spec-only pymavlink script,
MAVProxy, and mavlogdump.py reading the station's .tlog."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mav

from drivers.mavlink.client import open_client
from drivers.mavlink.mission import home_item, waypoint

HERE = Path(__file__).parent
BIN = Path(sys.executable).parent


def test_spec_script_uploads_flies_and_sees_the_aircraft_follow(gcs_sim):
    url = gcs_sim("--time-scale", "10")
    port = url.rsplit(":", 1)[1]
    proc = subprocess.run(
        [sys.executable, str(HERE / "spec_client.py"), f"tcp:127.0.0.1:{port}", "2", "30"],
        capture_output=True, text=True, timeout=90,
    )  # fmt: skip
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert proc.returncode == 0, out
    assert (out["type"], out["autopilot"]) == (mav.MAV_TYPE_FIXED_WING, 3)
    assert out["reached"] == [1, 2, 3, 4]  # take-off, then the three waypoints in order
    assert out["max_alt"] > 24.0
    assert out["max_north"] > 395.0  # the third waypoint is 450 m north (acceptance 50 m)
    assert all(abs(e) < 30.0 for _, e, _ in out["track"])  # along the line of the mission


def test_mavproxy_lists_the_mission_our_client_uploaded(gcs_sim, tmp_path):
    url = gcs_sim()
    client = open_client(url)
    try:
        deadline = time.monotonic() + 10
        while 2 not in client.systems() and time.monotonic() < deadline:
            time.sleep(0.05)
        lat, lon = 40.2338, -111.6585
        items = [home_item(lat, lon, 1400.0)]
        items += [waypoint(k, lat + 0.001 * k, lon - 0.0005 * k, 60.0 + k) for k in (1, 2, 3)]
        upload = client.upload_mission(2, items)
        assert upload.wait(15) and upload.ok, upload.reason
    finally:
        client.close()
    proc = subprocess.Popen(
        [str(BIN / "mavproxy.py"), f"--master=tcp:{url.split('//')[1]}", "--target-system=2",
         "--non-interactive", "--cmd=wp list"],
        cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    lines: list[str] = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line.strip())
            if line.startswith("Saved 4 waypoints"):
                break
    finally:
        proc.terminate()
        proc.wait(10)
    assert any(x.startswith("Saved 4 waypoints") for x in lines), lines
    rows = [x.split() for x in lines if x.startswith("16 6 ")]
    assert [(float(r[2]), float(r[3]), float(r[4])) for r in rows] == [
        (round(lat + 0.001 * k, 7), round(lon - 0.0005 * k, 7), 60.0 + k) for k in (1, 2, 3)
    ]


def test_tlog_loads_in_mavlogdump_with_the_count_received(gcs_sim, tmp_path):
    url = gcs_sim()
    tlog = tmp_path / "session.tlog"
    t0 = time.time()
    client = open_client(url, tlog=tlog)
    client.start_polling([1, 2])
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and not all(
        client.latest(s, "VFR_HUD") and client.latest(s, "HEARTBEAT") for s in (1, 2)
    ):
        time.sleep(0.05)
    client.close()
    received = client.received
    assert received > 20
    data = tlog.read_bytes()
    (first_usec,) = struct.unpack(">Q", data[:8])
    assert t0 - 1 <= first_usec / 1e6 <= time.time()
    proc = subprocess.run(
        [str(BIN / "mavlogdump.py"), str(tlog)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    lines = [x for x in proc.stdout.splitlines() if x.strip()]
    assert len(lines) == received
    assert sum("GLOBAL_POSITION_INT" in x for x in lines) >= 2
