"""The CommBox/Kestrel autopilot adapter: `AutopilotAdapter` over `CommBoxClient` (one
ack-gated queue per aircraft and the polling scheduler); the bytes on the wire are the ones
the station always sent (docs/protocols/commbox.md)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence

from drivers.commbox import packets as P
from drivers.commbox.client import Command, CommBoxClient
from drivers.commbox.packets import COMMBOX_ADDR, Mode, WpSlot
from drivers.commbox.transport import open_transport
from gcs.uav.adapter import FailsafeSettings, PollHealth, since_now

SENSOR_NAMES = {s: s.name.lower() for s in P.Sensor}


class CommBoxAdapter:
    family = "commbox"

    def __init__(
        self,
        transport,
        clock: Callable[[], float],
        *,
        ack_timeout: float = 0.5,
        retries: int = 8,
        poll_period: float = 0.5,
        seed: int | None = None,
        world=None,
    ) -> None:
        self.transport = transport
        self.world = world
        """The in-process simulator behind ``sim://`` (advanced by `service` in lock-step)."""
        self.client = CommBoxClient(
            transport,
            clock=clock,
            ack_timeout=ack_timeout,
            retries=retries,
            poll_period=poll_period,
            seed=seed,
        )
        self.listeners = self.client.listeners

    # --- running ---------------------------------------------------------------------------
    @property
    def poll_period(self) -> float:
        return self.client.poll_period

    def start(self) -> None:
        self.client.start()

    def service(self, now: float) -> None:
        if self.world is not None:
            self.world.advance(now)
        self.client.service(now=now)

    def close(self) -> None:
        self.client.stop()
        with contextlib.suppress(OSError):
            self.transport.close()

    def wait_bound(self, pending: Command) -> float | None:
        if pending.guaranteed:
            return None
        return pending.timeout * (pending.retries + 2) + 2.0

    def cancel(self, pending: Command, reason: str) -> None:
        self.client.cancel(pending, reason)

    # --- telemetry -------------------------------------------------------------------------
    def set_polling(self, addrs: Sequence[int], period: float | None = None) -> None:
        self.client.set_polling(list(addrs), period)

    @property
    def poll_addrs(self) -> list[int]:
        return list(self.client.poll_addrs)

    @property
    def known(self) -> set[int]:
        return set(self.client.known)

    def poll_health(self, addr: int) -> PollHealth:
        h = self.client.link_health(addr)
        return PollHealth(h.last_telemetry, h.polls_sent, h.polls_answered, h.poll_losses)

    def health_summary(self, addr: int, now: float) -> str:
        return self.client.link_health(addr).summary(now)

    def submit(self, addr: int, packet: P.Packet, desc: str, **kw) -> Command:
        return self.client.submit(addr, packet, desc=desc, **kw)

    def set_broadcast(self, addr: int, on: bool) -> Command:
        return self.submit(addr, P.Broadcast(int(on)), "broadcast " + ("on" if on else "off"))

    # --- preflight -------------------------------------------------------------------------
    def zero_pressure(self, addr: int) -> Command:
        return self.submit(addr, P.ZeroPressure(), "zero pressure")

    def check_sensors(self, addr: int) -> Command:
        return self.submit(addr, P.SensorCheck(), "check sensors")

    def sensor_results(self, pending: Command) -> dict[str, bool]:
        rep: P.SensorReport = pending.reply  # type: ignore[assignment]
        return {
            name: bool(rep.good >> int(s) & 1)
            for s, name in SENSOR_NAMES.items()
            if rep.tested >> int(s) & 1
        }

    def set_failsafes(self, addr: int, fs: FailsafeSettings) -> Command:
        F = P.Failsafe
        enabled = 0
        for bit, v in (
            (F.GPS_LOSS, fs.gps_timeout),
            (F.LOW_BATTERY, fs.low_battery),
            (F.CRITICAL_BATTERY, fs.critical_battery),
            (F.COMM_LOSS, fs.comm_timeout),
            (F.ALTITUDE, fs.alt_min if fs.alt_min is not None else fs.alt_max),
        ):
            if v is not None:
                enabled |= 1 << int(bit)
        action = {"home": P.CommLossAction.HOME_LOITER, "land": P.CommLossAction.LAND_RALLY}
        pkt = P.FailsafeConfig(
            enabled=enabled,
            comm_action=int(action[fs.comm_action]),
            gps_timeout_ds=round((fs.gps_timeout or 0) * 10),
            low_battery_cv=round((fs.low_battery or 0) * 100),
            critical_battery_cv=round((fs.critical_battery or 0) * 100),
            comm_timeout_ds=round((fs.comm_timeout or 0) * 10),
            alt_min_m=round(fs.alt_min or 0),
            alt_max_m=round(fs.alt_max or 0),
        )
        return self.submit(addr, pkt, "failsafe set-up")

    def set_home(self, addr: int) -> Command:
        return self.submit(addr, P.SetHome(), "set GPS home")

    # --- modes and waypoints ---------------------------------------------------------------
    def set_mode(self, addr: int, mode: Mode) -> Command:
        return self.submit(addr, P.ModeCmd(int(mode)), f"mode {Mode(mode).name.lower()}")

    def send_waypoint(self, addr: int, wp: P.Waypoint) -> Command:
        desc = {
            WpSlot.TAKEOFF: "take-off waypoint",
            WpSlot.LANDING: "landing waypoint",
            WpSlot.GOTO: "follower waypoint",
        }.get(WpSlot(wp.slot), "waypoint")
        return self.submit(addr, wp, desc)

    def upload_waypoints(
        self,
        addr: int,
        wps: Sequence[P.Waypoint],
        wait: Callable[[Command], None],
        retries: int = 20,
    ) -> tuple[bool, str]:
        """Transactional: begin, every item, commit with a list check."""
        items = list(wps)
        cmd = self.submit(addr, P.WpListBegin(len(items)), "waypoint upload start", retries=retries)
        wait(cmd)
        if not cmd.ok:
            return False, f"{cmd.desc} failed: {cmd.reason}"
        for w in items:
            cmd = self.submit(addr, w, f"waypoint {w.index + 1}/{len(items)}", retries=retries)
            wait(cmd)
            if not cmd.ok:
                return False, (
                    f"upload failed at waypoint {w.index + 1}: {cmd.reason}; "
                    "the aircraft keeps its previous list"
                )
        crc = P.waypoint_list_crc(items)
        cmd = self.submit(
            addr, P.WpListCommit(len(items), crc), "waypoint upload commit", retries=retries
        )
        wait(cmd)
        if not cmd.ok:
            return (
                False,
                f"upload not committed: {cmd.reason}; the aircraft keeps its previous list",
            )
        return True, ""

    def download_waypoints(
        self, addr: int, wait: Callable[[Command], None], retries: int = 20
    ) -> tuple[list[P.Waypoint] | None, str]:
        cmd = self.submit(addr, P.WpListInfoReq(), "waypoint list size", retries=retries)
        wait(cmd)
        if not cmd.ok:
            return None, f"{cmd.desc} failed: {cmd.reason}"
        info: P.WpListInfo = cmd.reply  # type: ignore[assignment]
        out: list[P.Waypoint] = []
        for i in range(info.count):
            cmd = self.submit(
                addr, P.WpReq(WpSlot.LIST, i), f"waypoint {i + 1}/{info.count}", retries=retries
            )
            wait(cmd)
            if not cmd.ok:
                return None, f"download failed at waypoint {i + 1}: {cmd.reason}"
            out.append(cmd.reply)  # type: ignore[arg-type]
        if P.waypoint_list_crc(out) != info.crc:
            return None, "download check mismatch: the list changed during download"
        return out, ""

    # --- RC ---------------------------------------------------------------------------------
    def set_rc_destination(self, addr: int) -> Command:
        return self.submit(COMMBOX_ADDR, P.RcDest(addr), f"RC destination {addr}")

    def set_rc_sticks(self, aileron: int, elevator: int, throttle: int, rudder: int) -> Command:
        return self.submit(
            COMMBOX_ADDR, P.RcSticks(aileron, elevator, throttle, rudder), "RC sticks"
        )


def open_commbox(link: str, *, ack_timeout, retries, poll_period, seed, clock_t):
    """Open a CommBox link: (adapter, sim world or None, lock-step?, station clock).

    ``sim://`` is the in-process simulator (lock-step unless clock=wall): `clock_t` is the
    station's simulated time for lock-step."""
    world = None
    lockstep = False
    if link.startswith("sim://"):
        from gcs.uav.limits import check_sim_url
        from sim.uav.link import open_sim

        check_sim_url(link)
        world, transport, spec = open_sim(link)
        lockstep = spec.clock == "sim"
        clock = clock_t if lockstep else transport.now
    else:
        transport = open_transport(link)
        clock = since_now()
    adapter = CommBoxAdapter(
        transport,
        clock,
        ack_timeout=0.5 if ack_timeout is None else ack_timeout,
        retries=retries,
        poll_period=poll_period,
        seed=seed,
        world=world if lockstep else None,
    )
    return adapter, world, lockstep, clock
