"""A ground-station script written from the MAVLink specification alone (no project code).

Usage: spec_client.py CONNECTION SYSID SECONDS. Connects (pymavlink), waits for the vehicle's
HEARTBEAT, calibrates ground pressure, sets home here, arms, uploads a mission (home, take-off
to 25 m, three waypoints 150 m apart to the north) with the mission protocol, switches to AUTO
(MAV_CMD_DO_SET_MODE, ArduPlane custom mode 10), streams GLOBAL_POSITION_INT at 10 Hz
(MAV_CMD_SET_MESSAGE_INTERVAL) and watches it. Prints one JSON line: the commands' results,
the mission ACK, the positions seen and the mission items reached. Exit 0 when every step was
acknowledged and the aircraft climbed and flew towards the waypoints.
"""

from __future__ import annotations

import json
import math
import sys
import time

from pymavlink import mavutil

m = mavutil.mavlink


def command(conn, sysid: int, cmd: int, *params: float) -> int:
    """COMMAND_LONG, waiting for its COMMAND_ACK (resent with confirmation + 1 on timeout)."""
    p = list(params) + [0.0] * (7 - len(params))
    for confirmation in range(5):
        conn.mav.command_long_send(sysid, 1, cmd, confirmation, *p)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
            if ack is not None and ack.command == cmd and ack.get_srcSystem() == sysid:
                return ack.result
    return -1


def upload(conn, sysid: int, items: list[tuple]) -> int:
    """MISSION_COUNT, then each MISSION_ITEM_INT the vehicle requests, until MISSION_ACK."""
    conn.mav.mission_count_send(sysid, 1, len(items), m.MAV_MISSION_TYPE_MISSION)
    end = time.monotonic() + 20.0
    while time.monotonic() < end:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                              blocking=True, timeout=1.5)  # fmt: skip
        if msg is None:
            conn.mav.mission_count_send(sysid, 1, len(items), m.MAV_MISSION_TYPE_MISSION)
        elif msg.get_type() == "MISSION_ACK":
            return msg.type
        else:
            frame, cmd, lat, lon, alt = items[msg.seq]
            conn.mav.mission_item_int_send(sysid, 1, msg.seq, frame, cmd, 0, 1, 0, 0, 0, 0,
                                           int(lat * 1e7), int(lon * 1e7), alt,
                                           m.MAV_MISSION_TYPE_MISSION)  # fmt: skip
    return -1


def main() -> int:
    connection, sysid, seconds = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    conn = mavutil.mavlink_connection(connection, source_system=254, source_component=190)
    hb = conn.wait_heartbeat(timeout=10)
    while hb is not None and hb.get_srcSystem() != sysid:
        hb = conn.wait_heartbeat(timeout=10)
    if hb is None:
        print(json.dumps({"error": "no heartbeat"}))
        return 1
    out: dict = {"type": hb.type, "autopilot": hb.autopilot}
    out["interval"] = command(conn, sysid, m.MAV_CMD_SET_MESSAGE_INTERVAL,
                              m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100000)  # fmt: skip
    pos = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5)
    while pos is not None and pos.get_srcSystem() != sysid:
        pos = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5)
    lat0, lon0 = pos.lat / 1e7, pos.lon / 1e7
    out["calibrate"] = command(conn, sysid, m.MAV_CMD_PREFLIGHT_CALIBRATION, 0, 0, 1)
    out["home"] = command(conn, sysid, m.MAV_CMD_DO_SET_HOME, 1)
    out["arm"] = command(conn, sysid, m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rel = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    dlat = 150.0 / 111_320.0  # 150 m north, in degrees
    wps = [(lat0 + k * dlat, lon0) for k in (1, 2, 3)]
    items = [(m.MAV_FRAME_GLOBAL, m.MAV_CMD_NAV_WAYPOINT, lat0, lon0, 0.0),
             (rel, m.MAV_CMD_NAV_TAKEOFF, lat0, lon0, 25.0)]  # fmt: skip
    items += [(rel, m.MAV_CMD_NAV_WAYPOINT, lat, lon, 40.0) for lat, lon in wps]
    out["mission_ack"] = upload(conn, sysid, items)
    out["auto"] = command(conn, sysid, m.MAV_CMD_DO_SET_MODE,
                          m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)  # fmt: skip
    track, reached = [], []
    end = time.monotonic() + seconds
    while time.monotonic() < end and 4 not in reached:
        msg = conn.recv_match(type=["GLOBAL_POSITION_INT", "MISSION_ITEM_REACHED"],
                              blocking=True, timeout=1)  # fmt: skip
        if msg is None or msg.get_srcSystem() != sysid:
            continue
        if msg.get_type() == "MISSION_ITEM_REACHED":
            reached.append(msg.seq)
        else:
            north = (msg.lat / 1e7 - lat0) * 111_320.0
            east = (msg.lon / 1e7 - lon0) * 111_320.0 * math.cos(math.radians(lat0))
            track.append((round(north, 1), round(east, 1), msg.relative_alt / 1000.0))
    out["reached"] = reached
    out["track"] = track[:: max(1, len(track) // 50)]
    out["max_alt"] = max((t[2] for t in track), default=0.0)
    out["max_north"] = max((t[0] for t in track), default=0.0)
    print(json.dumps(out))
    acked = all(out[k] == 0 for k in ("interval", "calibrate", "home", "arm", "auto"))
    return 0 if acked and out["mission_ack"] == 0 and reached == [1, 2, 3, 4] else 1


if __name__ == "__main__":
    sys.exit(main())
