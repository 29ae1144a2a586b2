"""Headless UAV station: every operation of thesis chapter 5 as one call (the façade).

`UavStation(link_url)` opens the autopilot adapter for the link (``sim://...`` in-process,
``tcp://``, serial or pty: CommBox/Kestrel) and sits on the link-independent core
(`gcs.uav.core.StationCore`: clock, command records, telemetry store, link state, alerts,
event log). Each operation lives in its feature module (preflight, modes, waypoints,
telemetry_log, follow); this class only gathers them. Every operation returns an `OpResult`
(ok, message, data); nothing is kept in a UI. With a ``sim://`` link in lock-step (the
default) waiting advances simulated time, so scripted operations run faster than real time.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from controllers.geodesy import EARTH_R, latlon_offset, offset_latlon
from drivers.commbox import packets as P
from drivers.commbox.packets import Mode
from gcs.uav import limits, modes, preflight, telemetry_log, waypoints
from gcs.uav.adapter import FailsafeSettings
from gcs.uav.core import CommandRecord, StationCore
from gcs.uav.events import Event
from gcs.uav.links import open_adapter
from gcs.uav.results import OpResult

__all__ = [
    "EARTH_R",
    "CommandRecord",
    "Event",
    "OpResult",
    "UavStation",
    "latlon_offset",
    "offset_latlon",
]


TLOG_NAME = "mavlink.tlog"
"""A MAVLink session's .tlog (every message received), in the run folder it opens at once."""


class UavStation(StationCore):
    tlog_path: Path | None = None

    def __init__(
        self,
        link: str = "sim://",
        *,
        poll: Sequence[int] | None = None,
        poll_period: float = 0.5,
        ack_timeout: float | None = None,
        retries: int = 8,
        logs_dir: str | Path = "logs",
        run_name: str = "uav",
        seed: int | None = None,
    ) -> None:
        adapter, self.world, lockstep, clock = open_adapter(
            link,
            ack_timeout=ack_timeout,
            retries=retries,
            poll_period=poll_period,
            seed=seed,
            clock_t=lambda: self._t,
        )
        super().__init__(
            adapter, clock, lockstep=lockstep, link=link, logs_dir=logs_dir, run_name=run_name
        )
        if hasattr(adapter, "open_tlog"):  # a MAVLink session's .tlog, in its run folder
            self.tlog_path = adapter.open_tlog(self.ensure_run_folder() / TLOG_NAME)
        if poll:
            self.start_polling(list(poll))

    @property
    def client(self):
        """The CommBox client (queues, polling, link health) of a CommBox link; the console
        and older scripts read it. Link-independent code uses `adapter`."""
        return self.adapter.client

    @property
    def transport(self):
        return self.adapter.transport

    # --- telemetry -------------------------------------------------------------------------
    def set_broadcast(self, addr: int, on: bool) -> OpResult:
        if on and len(self.adapter.known | set(self.adapter.poll_addrs)) > 1:
            self.event(
                addr,
                "warning",
                "broadcast mode with more than one aircraft: packets will collide; use polling",
            )
        cmd = self.command(addr, self.adapter.set_broadcast(addr, on))
        return self.result(cmd, f"aircraft {addr}: telemetry broadcast {'on' if on else 'off'}")

    def start_telemetry_log(self, addr: int, role: str = "") -> OpResult:
        return telemetry_log.start(self, addr, role)

    def stop_telemetry_log(self, addr: int) -> OpResult:
        return telemetry_log.stop(self, addr)

    # --- preflight -------------------------------------------------------------------------
    def zero_pressure(self, addr: int) -> OpResult:
        return preflight.zero_pressure(self, addr)

    def check_sensors(self, addr: int) -> OpResult:
        return preflight.check_sensors(self, addr)

    def set_failsafes(
        self,
        addr: int,
        *,
        gps_timeout: float | None = 10.0,
        low_battery: float | None = 10.5,
        critical_battery: float | None = 9.9,
        comm_timeout: float | None = 10.0,
        alt_min: float | None = 20.0,
        alt_max: float | None = 300.0,
        comm_action: str = "home",
    ) -> OpResult:
        """Enable the failsafes whose threshold is given (None disables that one)."""
        fs = FailsafeSettings(
            gps_timeout, low_battery, critical_battery, comm_timeout, alt_min, alt_max, comm_action
        )
        return preflight.set_failsafes(self, addr, fs)

    def set_home(self, addr: int) -> OpResult:
        return preflight.set_home(self, addr)

    # --- modes -----------------------------------------------------------------------------
    def set_mode(self, addr: int, mode: Mode) -> OpResult:
        return modes.set_mode(self, addr, mode)

    def takeoff(self, addr, alt=60.0, airspeed=13.0, radius=50.0, lat=None, lon=None):
        """Send the take-off waypoint, and only once it is acknowledged, the take-off mode."""
        return modes.takeoff(self, addr, alt, airspeed, radius, lat, lon)

    def land(self, addr: int, *args, **kw) -> OpResult:
        """Landing waypoint (touchdown, descent rate, rally point), then land mode; the
        arguments of `gcs.uav.modes.land`."""
        return modes.land(self, addr, *args, **kw)

    def loiter(self, addr: int) -> OpResult:
        return self.set_mode(addr, Mode.LOITER)

    def nav(self, addr: int) -> OpResult:
        return self.set_mode(addr, Mode.NAV)

    def manual(self, addr: int) -> OpResult:
        return self.set_mode(addr, Mode.MANUAL)

    def set_rc_destination(self, addr: int) -> OpResult:
        return modes.set_rc_destination(self, addr)

    def set_rc_sticks(self, aileron=0, elevator=0, throttle=0, rudder=0) -> OpResult:
        return modes.set_rc_sticks(self, aileron, elevator, throttle, rudder)

    # --- waypoints -------------------------------------------------------------------------
    def goto(self, addr: int, wp: P.Waypoint, wait: bool = True):
        """One go-to waypoint (follower mode); raises LimitError for one that cannot fly."""
        return waypoints.goto(self, addr, wp, wait)

    def upload_waypoints(self, addr: int, wps: Sequence[P.Waypoint], retries: int = 20) -> OpResult:
        """Transactional upload; the aircraft keeps its old list unless committed."""
        return waypoints.upload(self, self.plans, addr, wps, retries)

    def download_waypoints(self, addr: int, retries: int = 20) -> OpResult:
        return waypoints.download(self, self.plans, addr, retries)

    # --- follower mode ---------------------------------------------------------------------
    def enable_follower(
        self,
        leader: int,
        follower: int,
        behind: float = 30.0,
        right: float = -20.0,
        above: float = 10.0,
        alt_floor: float | None = None,
    ) -> OpResult:
        """Start follower mode: polling, loggers, navigation, one ack-gated waypoint a second.
        Refused with the reason while the leader cannot be followed (gcs.uav.follow)."""
        from controllers.follower import FollowerParams
        from gcs.uav.follow import DEFAULT_ALT_FLOOR, FollowerMode

        try:
            for name, v in (("behind", behind), ("right", right), ("above", above)):
                limits.check(name, v)
            floor = limits.check(
                "follower_floor", DEFAULT_ALT_FLOOR if alt_floor is None else alt_floor
            )
        except limits.LimitError as exc:
            return self.refuse(follower, "follower mode", exc)
        if self.follower is not None and self.follower.active:
            self.follower.stop("replaced by a new follower mode")
        # The leader's plan, when this station knows it, lets the follower see corners coming.
        fm = FollowerMode(
            self,
            leader,
            follower,
            FollowerParams(behind=behind, right=right, above=above),
            leader_plan=self.plans.get(leader),
            alt_floor=floor,
        )
        self.follower = fm
        return fm.enable()

    def resume_follower(self) -> OpResult:
        """The operator's command to resume a suspended follower (guards checked again)."""
        if self.follower is None:
            return OpResult(False, "follower mode is not running")
        return self.follower.resume()

    def disable_follower(self) -> OpResult:
        """Stop sending follower waypoints and command the follower to loiter."""
        fm = self.follower
        if fm is None:
            return OpResult(False, "follower mode is not running")
        r = fm.disable()
        fm.close()
        self.follower = None
        return r

    # --- shutdown --------------------------------------------------------------------------
    def close(self) -> None:
        if self.follower is not None:
            self.follower.close()
        super().close()

    def __enter__(self) -> UavStation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
