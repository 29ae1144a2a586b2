"""Preflight (thesis 5.4.1): zero pressure, sensor check, failsafes, GPS home."""

from __future__ import annotations

from gcs.uav import limits
from gcs.uav.adapter import FailsafeSettings
from gcs.uav.core import StationCore
from gcs.uav.results import OpResult


def zero_pressure(core: StationCore, addr: int) -> OpResult:
    cmd = core.command(addr, core.adapter.zero_pressure(addr))
    return core.result(cmd, f"aircraft {addr}: pressures zeroed")


def check_sensors(core: StationCore, addr: int) -> OpResult:
    cmd = core.command(addr, core.adapter.check_sensors(addr))
    if not cmd.ok:
        return core.result(cmd, "")
    res = core.adapter.sensor_results(cmd)
    bad = [n for n, ok in res.items() if not ok]
    msg = "all sensors good" if not bad else "bad sensors: " + ", ".join(bad)
    return OpResult(not bad, f"aircraft {addr}: {msg}", res)


def check_failsafes(fs: FailsafeSettings) -> None:
    """Raises LimitError for thresholds that cannot be stored or make no sense together."""
    for name in (
        "gps_timeout",
        "low_battery",
        "critical_battery",
        "comm_timeout",
        "alt_min",
        "alt_max",
    ):
        if getattr(fs, name) is not None:
            limits.check(name, getattr(fs, name))
    if fs.alt_min is not None and fs.alt_max is not None and fs.alt_min >= fs.alt_max:
        raise limits.LimitError(f"alt_min {fs.alt_min:g} m must be below alt_max {fs.alt_max:g} m")
    low, critical = fs.low_battery, fs.critical_battery
    if low is not None and critical is not None and critical > low:
        raise limits.LimitError(
            f"critical_battery {fs.critical_battery:g} V must not exceed "
            f"low_battery {fs.low_battery:g} V"
        )
    if fs.comm_action not in ("home", "land"):
        raise limits.LimitError(f"comm action must be home or land, not {fs.comm_action!r}")


def set_failsafes(core: StationCore, addr: int, fs: FailsafeSettings) -> OpResult:
    """Enable the failsafes whose threshold is given (None disables that one)."""
    try:
        check_failsafes(fs)
    except limits.LimitError as exc:
        return core.refuse(addr, "failsafe set-up", exc)
    cmd = core.command(addr, core.adapter.set_failsafes(addr, fs))
    on = [
        name
        for name, v in (
            ("gps_loss", fs.gps_timeout),
            ("low_battery", fs.low_battery),
            ("critical_battery", fs.critical_battery),
            ("comm_loss", fs.comm_timeout),
            ("altitude", fs.alt_min if fs.alt_min is not None else fs.alt_max),
        )
        if v is not None
    ]
    msg = f"aircraft {addr}: failsafes set ({', '.join(on) or 'none'})"
    return core.result(cmd, msg, getattr(cmd, "packet", fs))


def set_home(core: StationCore, addr: int) -> OpResult:
    cmd = core.command(addr, core.adapter.set_home(addr))
    return core.result(cmd, f"aircraft {addr}: GPS home set")
