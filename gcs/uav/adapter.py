"""The autopilot adapter: what the link-independent UAV station core needs from one autopilot
family (CommBox/Kestrel in `gcs.uav.commbox_adapter`, MAVLink beside it). `gcs.uav.links`
picks the adapter by the link URL and says what its opener takes and returns.

The core speaks one vocabulary whatever the family:

- **modes** are `drivers.commbox.packets.Mode` numbers (manual, nav, home, rally, loiter,
  take-off, land); an adapter maps them to its autopilot's modes and back;
- **waypoints** are `drivers.commbox.packets.Waypoint` records (alt m above home, airspeed m/s,
  lat/lon deg, radius m, landing fields), `slot` saying list / take-off / landing / go-to;
- **telemetry** reaches the core through the listeners as ``("std", addr, values, t)`` and
  ``("nav", addr, values, t)`` with the field names and units of Kestrel packets 249 and 248
  (`drivers.commbox.packets.STD_LAYOUT` / `NAV_LAYOUT`: altitude m, airspeed m/s, rad, V,
  ``system_status`` with the ``SS_*`` bits, ``failsafe_status`` with the `Failsafe` bits,
  ``mode`` a `Mode` number; lat, lon, course, ground_speed, home_lat, home_lon,
  desired_lat/lon ...); ``("cycle", addr, kinds, t)`` once a poll cycle of that aircraft is
  complete (one telemetry log line);
- **sends** return a `Pending`: the core waits on it (pumping simulated time in lock-step) and
  reports ``acked`` / ``failed`` with the adapter's reason. The adapter also emits
  ``("acked" | "refused" | "failed", addr, pending, t)`` and ``("error", 0, text, t)``.

Every value handed to an adapter has passed `gcs.uav.limits` already; an adapter that still
cannot encode a value fails that one `Pending` with the reason and keeps its link.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from drivers.commbox.packets import Mode, Waypoint

Listener = Callable[[str, int, object, float], None]
"""(kind, aircraft address, object, station time s)."""


@runtime_checkable
class Pending(Protocol):
    """One send in flight: done once acknowledged, refused, failed or cancelled."""

    desc: str
    reason: str
    reply: object
    state: object
    """queued / pending / acked / failed / cancelled (an Enum whose value is that text)."""

    @property
    def done(self) -> bool: ...

    @property
    def ok(self) -> bool: ...

    def wait(self, timeout: float | None = None) -> bool:
        """Wall clock: block until done or `timeout` s; True when done."""
        ...


@dataclass
class FailsafeSettings:
    """Failsafe thresholds (None: that failsafe off). Units: s, V, m; comm_action home|land."""

    gps_timeout: float | None = 10.0
    low_battery: float | None = 10.5
    critical_battery: float | None = 9.9
    comm_timeout: float | None = 10.0
    alt_min: float | None = 20.0
    alt_max: float | None = 300.0
    comm_action: str = "home"


@dataclass
class PollHealth:
    """What the core reads of one aircraft's telemetry link (station time s)."""

    last_telemetry: float
    polls_sent: int
    polls_answered: int
    misses: int
    """Telemetry requests (or expected heartbeats) that went unanswered so far: a counter
    that only grows; the core compares it with its value at the last telemetry."""


class AutopilotAdapter(Protocol):
    """One autopilot family behind the station core; see the module docstring."""

    family: str
    """"commbox" or "mavlink"."""
    listeners: list[Listener]
    poll_period: float
    """Seconds between two telemetry cycles of one aircraft."""

    # --- running ---------------------------------------------------------------------------
    def start(self) -> None:
        """Wall clock: start the adapter's own threads."""
        ...

    def service(self, now: float) -> None:
        """Lock-step: do all the work that is due at station time `now` (s)."""
        ...

    def close(self) -> None: ...

    def wait_bound(self, pending: Pending) -> float | None:
        """Longest the core waits for `pending` (s), None for as long as it takes."""
        ...

    def cancel(self, pending: Pending, reason: str) -> None:
        """Give up on `pending` (the core stopped waiting): it ends cancelled."""
        ...

    # --- telemetry -------------------------------------------------------------------------
    def set_polling(self, addrs: Sequence[int], period: float | None = None) -> None: ...

    @property
    def poll_addrs(self) -> list[int]: ...

    def poll_health(self, addr: int) -> PollHealth: ...

    def health_summary(self, addr: int, now: float) -> str:
        """One line for the operator: telemetry age, polls answered, retries, failures."""
        ...

    @property
    def known(self) -> set[int]:
        """Addresses heard from so far."""
        ...

    def set_broadcast(self, addr: int, on: bool) -> Pending: ...

    # --- preflight -------------------------------------------------------------------------
    def zero_pressure(self, addr: int) -> Pending: ...

    def check_sensors(self, addr: int) -> Pending: ...

    def sensor_results(self, pending: Pending) -> dict[str, bool]:
        """Of an acknowledged `check_sensors`: sensor name -> good, tested sensors only."""
        ...

    def set_failsafes(self, addr: int, settings: FailsafeSettings) -> Pending: ...

    def set_home(self, addr: int) -> Pending: ...

    # --- modes and waypoints ---------------------------------------------------------------
    def set_mode(self, addr: int, mode: Mode) -> Pending: ...

    def send_waypoint(self, addr: int, wp: Waypoint) -> Pending:
        """A single take-off, landing or go-to (follower) waypoint, by `wp.slot`."""
        ...

    def upload_waypoints(
        self,
        addr: int,
        wps: Sequence[Waypoint],
        wait: Callable[[Pending], None],
        retries: int = 20,
    ) -> tuple[bool, str]:
        """Transactional list upload; `wait(pending)` blocks (pumping in lock-step); each
        item resent at most `retries` times.
        Returns (ok, reason); on failure the aircraft keeps its previous list."""
        ...

    def download_waypoints(
        self, addr: int, wait: Callable[[Pending], None], retries: int = 20
    ) -> tuple[list[Waypoint] | None, str]:
        """The aircraft's list, or (None, reason)."""
        ...

    # --- RC ---------------------------------------------------------------------------------
    def set_rc_destination(self, addr: int) -> Pending: ...

    def set_rc_sticks(self, aileron: int, elevator: int, throttle: int, rudder: int) -> Pending: ...


def since_now() -> Callable[[], float]:
    """The station clock of a real link: seconds since the link was opened (monotonic)."""
    t0 = time.monotonic()
    return lambda: time.monotonic() - t0
