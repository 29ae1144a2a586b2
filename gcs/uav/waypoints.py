"""Waypoint lists (thesis 5.4.3): transactional upload, checked download, and the single go-to
waypoint of follower mode."""

from __future__ import annotations

from collections.abc import Sequence

from drivers.commbox.packets import Waypoint, WpSlot
from gcs.uav import limits
from gcs.uav.core import StationCore
from gcs.uav.results import OpResult

MAX_LIST = 1000


def as_list_items(wps: Sequence[Waypoint]) -> list[Waypoint]:
    """Copies numbered 0..n-1 in the list slot."""
    return [
        Waypoint(
            WpSlot.LIST,
            i,
            w.kind,
            w.alt,
            w.airspeed,
            w.lat,
            w.lon,
            w.radius,
            w.descent_rate,
            w.break_alt,
            w.rally_lat,
            w.rally_lon,
        )
        for i, w in enumerate(wps)
    ]


def upload(
    core: StationCore, plans: dict, addr: int, wps: Sequence[Waypoint], retries: int = 20
) -> OpResult:
    """The aircraft keeps its old list unless the whole new one is committed."""
    items = as_list_items(wps)
    if not 0 < len(items) <= MAX_LIST:
        return OpResult(False, f"waypoint list of {len(items)} items (1..{MAX_LIST} allowed)")
    try:
        for w in items:
            limits.check_waypoint(w, f"waypoint {w.index + 1}")
    except limits.LimitError as exc:
        return core.refuse(addr, "waypoint upload", exc)
    t0 = core.now()
    ok, reason = core.adapter.upload_waypoints(
        addr, items, lambda c: core.command(addr, c), retries
    )
    if not ok:
        return OpResult(False, reason)
    plans[addr] = list(items)
    return OpResult(
        True,
        f"aircraft {addr}: {len(items)} waypoints uploaded in {core.now() - t0:.2f} s",
        [w.canonical() for w in items],
    )


def download(core: StationCore, plans: dict, addr: int, retries: int = 20) -> OpResult:
    t0 = core.now()
    out, reason = core.adapter.download_waypoints(addr, lambda c: core.command(addr, c), retries)
    if out is None:
        return OpResult(False, reason)
    plans[addr] = list(out)
    return OpResult(
        True, f"aircraft {addr}: {len(out)} waypoints downloaded in {core.now() - t0:.2f} s", out
    )


def goto(core: StationCore, addr: int, wp: Waypoint, wait: bool = True):
    """Send one go-to waypoint (follower mode). Raises LimitError (nothing sent) for a
    waypoint that cannot be flown."""
    wp.slot = WpSlot.GOTO
    limits.check_waypoint(wp, "follower waypoint")
    return core.command(addr, core.adapter.send_waypoint(addr, wp), wait=wait)
