"""Which autopilot adapter a link URL names: ``mavlink+tcp://``, ``mavlink+udp://``,
``mavlink+serial://`` and ``mavlink:<pymavlink connection string>`` open the MAVLink adapter
(`gcs.uav.mavlink_adapter.open_mavlink`); everything else (``sim://``, ``tcp://``, serial,
pty, pyserial URLs) the CommBox/Kestrel one.

Each opener takes ``(link, *, ack_timeout, retries, poll_period, seed, clock_t)`` and returns
``(adapter, world, lockstep, clock)``: the `AutopilotAdapter`, the in-process simulator (or
None), whether the station runs lock-step (then `clock_t` is its clock), and the station
clock (s)."""

from __future__ import annotations

import importlib


def is_mavlink(link: str) -> bool:
    return link.startswith(("mavlink+", "mavlink:"))


def open_adapter(link: str, **kw):
    if is_mavlink(link):
        try:
            mod = importlib.import_module("gcs.uav.mavlink_adapter")
        except ModuleNotFoundError as exc:
            if exc.name != "gcs.uav.mavlink_adapter":
                raise
            raise ValueError(f"{link}: MAVLink links are not part of this build") from None
        return mod.open_mavlink(link, **kw)
    from gcs.uav.commbox_adapter import open_commbox

    return open_commbox(link, **kw)
