"""Telemetry logging: one ASCII log per aircraft and role in the run folder, a line per
completed poll cycle (written by the core's scribe, never on the polling thread)."""

from __future__ import annotations

from gcs.uav.core import StationCore
from gcs.uav.results import OpResult
from gcs.uav.telemetry import TelemetryLogger


def start(core: StationCore, addr: int, role: str = "") -> OpResult:
    if addr in core.loggers:
        lg = core.loggers[addr]
        return OpResult(True, str(lg.path), lg.path)
    folder = core.ensure_run_folder()
    lg = TelemetryLogger(folder, addr, role, meta=[f"link {core.link}"])
    core.loggers[addr] = lg
    if addr not in core.adapter.poll_addrs:
        core.adapter.set_polling(list(core.adapter.poll_addrs) + [addr])
    core.event(addr, "log", f"telemetry log started: {lg.path}")
    return OpResult(True, str(lg.path), lg.path)


def stop(core: StationCore, addr: int) -> OpResult:
    lg = core.loggers.pop(addr, None)
    if lg is None:
        return OpResult(False, f"aircraft {addr}: no telemetry log running")
    core.scribe.submit(lg.close)
    core.scribe.sync()
    core.event(addr, "log", f"telemetry log stopped: {lg.lines} lines in {lg.path}")
    return OpResult(True, f"{lg.lines} lines in {lg.path}", lg.path)
