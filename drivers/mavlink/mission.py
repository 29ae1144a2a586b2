"""Mission items as the MAVLink mission protocol carries them (MISSION_ITEM_INT)."""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav


@dataclass(frozen=True)
class MissionItem:
    """One mission item; x, y are latitude, longitude in degrees x 1e7, z metres."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1

    @classmethod
    def from_msg(cls, m) -> MissionItem:
        """From MISSION_ITEM_INT, or the deprecated float MISSION_ITEM."""
        x, y = m.x, m.y
        if m.get_type() == "MISSION_ITEM":
            x, y = round(m.x * 1e7), round(m.y * 1e7)
        return cls(
            m.seq, m.frame, m.command, m.param1, m.param2, m.param3, m.param4, int(x), int(y),
            float(m.z), m.autocontinue,
        )  # fmt: skip

    def encode(self, link: mav.MAVLink, target: tuple[int, int], current: int = 0):
        return link.mission_item_int_encode(
            target[0], target[1], self.seq, self.frame, self.command, current, self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z,
            mav.MAV_MISSION_TYPE_MISSION,
        )  # fmt: skip

    def encode_float(self, link: mav.MAVLink, target: tuple[int, int], current: int = 0):
        """The deprecated MISSION_ITEM, for a peer that asked with MISSION_REQUEST."""
        return link.mission_item_encode(
            target[0], target[1], self.seq, self.frame, self.command, current, self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, self.x / 1e7, self.y / 1e7,
            self.z, mav.MAV_MISSION_TYPE_MISSION,
        )  # fmt: skip


def waypoint(seq: int, lat: float, lon: float, alt: float, **params: float) -> MissionItem:
    """A NAV_WAYPOINT at `alt` metres above home."""
    return MissionItem(seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT,
                       x=round(lat * 1e7), y=round(lon * 1e7), z=alt, **params)  # fmt: skip


def home_item(lat: float, lon: float, alt_msl: float) -> MissionItem:
    """Item 0 of an ArduPilot mission: home (the autopilot replaces it with its own)."""
    return MissionItem(0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, x=round(lat * 1e7),
                       y=round(lon * 1e7), z=alt_msl)  # fmt: skip
