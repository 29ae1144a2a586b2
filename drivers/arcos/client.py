"""Asyncio ARCOS client: handshake, session, odometry, motion, keep-alive, link loss.

Usage::

    client = ArcosClient("tcp://127.0.0.1:8101")
    identity = await client.connect()          # SYNC0/1/2, OPEN, CONFIG (optional reply)
    await client.enable()
    client.set_velocity(0.2, 0.0)              # m/s, rad/s -> VEL, RVEL (refreshed every 400 ms)
    await client.wait_sip(timeout=1)
    x, y, th = client.pose                     # m, m, rad
    await client.close()                       # ENABLE 0, CLOSE 1, disconnect

The session and the SIP units are those of ARIA and the AmigoBot firmware, as written down in
docs/protocols/arcos.md.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from drivers.arcos import codec
from drivers.arcos.codec import (
    SIP_TYPES,
    ArcosError,
    Cmd,
    CodecError,
    Identity,
    Packet,
    PacketDecoder,
    RobotConfig,
    Sip,
)
from drivers.arcos.transport import ByteTransport, LinkClosed, open_transport
from drivers.arcos.units import ConversionFactors, factors_for

log = logging.getLogger(__name__)

SERIAL_PREAMBLE = b"WMS2\r"
"""What ARIA writes first on a serial port (for an old radio modem); robots skip it."""


class HandshakeError(ArcosError):
    """The robot did not complete SYNC0/1/2 and OPEN."""


class LinkLost(ArcosError):
    """The session ended (silence over the link timeout, or the stream closed)."""


def wrap15(delta: int) -> int:
    """Unwrap a difference of two 15-bit counters into -0x4000 .. 0x3FFF."""
    delta &= 0x7FFF
    return delta - 0x8000 if delta >= 0x4000 else delta


def normalize_angle(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def compose(origin: tuple[float, float, float], rel: tuple[float, float, float]):
    """origin (+) rel: rel expressed in the frame of origin."""
    x0, y0, t0 = origin
    x, y, t = rel
    c, s = math.cos(t0), math.sin(t0)
    return (x0 + c * x - s * y, y0 + s * x + c * y, normalize_angle(t0 + t))


@dataclass(frozen=True, slots=True)
class SipSample:
    """One SIP, converted: the client's odometry in its (possibly offset) frame."""

    t: float  # time.monotonic() at receipt
    seq: int
    x: float  # m
    y: float  # m
    th: float  # rad
    v: float  # m/s
    omega: float  # rad/s
    left: float  # m/s
    right: float  # m/s
    battery: float  # V
    motors_enabled: bool
    stalled: tuple[bool, bool]
    sonar: dict  # sonar number -> range (m)
    raw: Sip


class ArcosClient:
    """One ARCOS session over one byte transport (TCP, serial, pty, pyserial URL)."""

    def __init__(
        self,
        url: str,
        *,
        sync_timeout: float = 1.0,
        max_sync_attempts: int = 50,
        max_sync_misses: int = 5,
        keepalive: float = 0.4,
        link_timeout: float = 2.0,
        request_config: bool = True,
        connect_timeout: float = 3.0,
        on_sip: Callable[[SipSample], None] | None = None,
        on_lost: Callable[[str], None] | None = None,
        transport_factory: Callable[[str], object] | None = None,
    ) -> None:
        self.url = url
        self.sync_timeout = sync_timeout
        self.max_sync_attempts = max_sync_attempts
        self.max_sync_misses = max_sync_misses
        self.keepalive = keepalive
        self.link_timeout = link_timeout
        self.request_config = request_config
        self.connect_timeout = connect_timeout
        self.on_sip = on_sip
        self.on_lost = on_lost
        self._transport_factory = transport_factory
        self.transport: ByteTransport | None = None
        self.decoder = PacketDecoder()
        self.identity: Identity | None = None
        self.factors: ConversionFactors = factors_for("amigo-sh")
        self.config: RobotConfig | None = None
        self.encoder: tuple[int, int] | None = None
        self.last: SipSample | None = None
        self.sip_count = 0
        self.lost_reason: str | None = None
        self.is_open = False
        self._closing = False
        self._handshake_q: asyncio.Queue[Packet] | None = None
        self._config_future: asyncio.Future | None = None
        self._waiters: list[tuple[asyncio.Future, Callable | None]] = []
        self._tasks: list[asyncio.Task] = []
        self._last_send = 0.0
        self._last_motion_send = 0.0
        self._last_sip_time = 0.0
        self._last_rx = 0.0
        self._motion: tuple[int, int] | None = None  # active (VEL mm/s, RVEL deg/s)
        self._vel2: tuple[int, int] | None = None
        # odometry
        self._last_raw: tuple[int, int, int] | None = None
        self._odo = (0.0, 0.0, 0.0)  # in the robot's odometry frame (m, m, rad)
        self._origin = (0.0, 0.0, 0.0)  # client frame pose of odometry (0,0,0)
        self._seto_until = 0.0

    # ---------------------------------------------------------------- connection

    async def connect(self) -> Identity:
        """Open the transport, SYNC0/1/2, read the identity, OPEN, CONFIG. Raises
        :class:`HandshakeError` or :class:`LinkClosed`."""
        await self._open_transport()
        try:
            self.identity = await self._handshake()
            self.factors = factors_for(self.identity.subclass)
            if not self.factors.known:
                log.warning(
                    "unknown robot subclass %r: using ARIA's generic conversion factors",
                    self.identity.subclass,
                )
            await self._open_session()
        except BaseException:
            await self._shutdown_transport()
            raise
        return self.identity

    async def _open_transport(self) -> None:
        self.lost_reason = None
        self._closing = False
        self.decoder.reset()
        if self._transport_factory is not None:
            self.transport = await self._transport_factory(self.url)
        else:
            self.transport = await open_transport(self.url, self.connect_timeout)
        self._last_rx = time.monotonic()
        self._tasks = [
            asyncio.create_task(self._reader(), name="arcos-reader"),
            asyncio.create_task(self._monitor(), name="arcos-monitor"),
        ]

    async def _handshake(self) -> Identity:
        tr = self.transport
        assert tr is not None
        self._handshake_q = asyncio.Queue()
        try:
            if tr.is_serial:
                self._send(SERIAL_PREAMBLE)
                await asyncio.sleep(0.05)
                tr.drain_input()
                self.decoder.reset()
            expected = 0
            misses = 0
            for _attempt in range(self.max_sync_attempts):
                self._send(codec.command(expected))
                deadline = time.monotonic() + self.sync_timeout
                while True:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        misses += 1
                        if misses > self.max_sync_misses:
                            raise HandshakeError(
                                f"{self.url}: no reply to SYNC{expected} ({misses} replies missing)"
                            )
                        break
                    try:
                        pkt = await asyncio.wait_for(self._handshake_q.get(), remaining)
                    except TimeoutError:
                        continue
                    if pkt.id in SIP_TYPES:
                        # the robot is still open from an earlier session: close and restart
                        self._send(codec.command_int(Cmd.CLOSE, 1))
                        expected = 0
                        break
                    if pkt.id == expected:
                        if expected == 2:
                            try:
                                return codec.parse_sync2(pkt.payload)
                            except CodecError as exc:
                                raise HandshakeError(f"bad SYNC2 reply: {exc}") from None
                        expected += 1
                        break
                    if pkt.id < expected:
                        continue  # a late duplicate echo
                    expected = 0  # wrong ID: restart at SYNC0 (like ARIA)
                    break
            raise HandshakeError(f"{self.url}: SYNC not finished in {self.max_sync_attempts} tries")
        finally:
            self._handshake_q = None

    async def _open_session(self) -> None:
        self._last_raw = None
        first = self._future_sip()
        try:
            self._send(codec.command_int(Cmd.OPEN, 1))
            if self.request_config:
                self.config = await self._request_config()
            await asyncio.wait_for(asyncio.shield(first), max(1.0, self.link_timeout))
        except TimeoutError:
            raise HandshakeError(f"{self.url}: no SIP after OPEN") from None
        finally:
            self._forget(first)
        self.is_open = True
        self._last_sip_time = time.monotonic()

    async def _request_config(self, timeout: float = 1.0) -> RobotConfig | None:
        loop = asyncio.get_running_loop()
        self._config_future = loop.create_future()
        deadline = time.monotonic() + timeout
        try:
            while time.monotonic() < deadline:
                self._send(codec.command_int(Cmd.CONFIG, 1))
                try:
                    return await asyncio.wait_for(asyncio.shield(self._config_future), 0.2)
                except TimeoutError:
                    continue
            return None
        finally:
            self._config_future = None

    async def reconnect(self) -> Identity:
        """Drop the current transport (without CLOSE) and connect again. Odometry continues
        from the last pose: the first SIP of the new session only sets the reference."""
        await self._shutdown_transport()
        return await self.connect()

    async def close(self) -> None:
        """ENABLE 0, CLOSE 1 and disconnect (ARIA's disconnect, with shorter pauses)."""
        if self.transport is None:
            return
        self._closing = True
        if self.is_open and self.lost_reason is None:
            with contextlib.suppress(ArcosError):
                self._send(codec.command_int(Cmd.ENABLE, 0))
                await asyncio.sleep(0.1)
                self._send(codec.command_int(Cmd.CLOSE, 1))
                await asyncio.sleep(0.1)
        await self._shutdown_transport()

    async def _shutdown_transport(self) -> None:
        self.is_open = False
        self._motion = None
        self._vel2 = None
        tasks, self._tasks = self._tasks, []
        current = asyncio.current_task()
        for t in tasks:
            if t is not current:
                t.cancel()
        for t in tasks:
            if t is not current:
                with contextlib.suppress(BaseException):
                    await t
        if self.transport is not None:
            tr, self.transport = self.transport, None
            with contextlib.suppress(Exception):
                await tr.close()
        for fut, _ in self._waiters:
            if not fut.done():
                fut.set_exception(LinkLost(self.lost_reason or "closed"))
        self._waiters.clear()

    @property
    def healthy(self) -> bool:
        return self.is_open and self.lost_reason is None

    # ---------------------------------------------------------------- background tasks

    async def _reader(self) -> None:
        tr = self.transport
        assert tr is not None
        try:
            while True:
                data = await tr.read()
                self._last_rx = time.monotonic()
                for pkt in self.decoder.feed(data):
                    self._dispatch(pkt)
        except LinkClosed as exc:
            self._lost(str(exc))
        except Exception as exc:  # any transport failure is a lost link, said once
            self._lost(f"{type(exc).__name__}: {exc}")

    async def _monitor(self) -> None:
        """Every 50 ms: abandon a frame stuck for 100 ms (like ARIA), detect link loss, and
        once open keep the robot's watchdog fed: VEL/RVEL (or VEL2) refreshed every
        `keepalive` s while moving, PULSE when nothing else was sent for `keepalive` s."""
        while True:
            await asyncio.sleep(0.05)
            now = time.monotonic()
            if self.decoder.pending and now - self._last_rx > 0.1:
                for pkt in self.decoder.flush():
                    self._dispatch(pkt)
            if not self.is_open or self.lost_reason is not None:
                continue
            if now - self._last_sip_time > self.link_timeout:
                self._lost(f"no SIP for {self.link_timeout:.1f} s")
                continue
            try:
                if self._motion is not None and now - self._last_motion_send >= self.keepalive:
                    self._send_motion()
                elif self._vel2 is not None and now - self._last_motion_send >= self.keepalive:
                    self._send(codec.vel2(*self._vel2))
                    self._last_motion_send = now
                elif now - self._last_send >= self.keepalive:
                    self._send(codec.command(Cmd.PULSE))
            except (LinkClosed, OSError) as exc:
                self._lost(str(exc))

    def _lost(self, reason: str) -> None:
        if self.lost_reason is not None:
            return
        self.lost_reason = reason
        if self._closing:
            return
        log.warning("%s: link lost: %s", self.url, reason)
        for fut, _ in self._waiters:
            if not fut.done():
                fut.set_exception(LinkLost(reason))
        self._waiters.clear()
        if self.on_lost is not None:
            try:
                self.on_lost(reason)
            except Exception:
                log.exception("on_lost callback failed")

    def _dispatch(self, pkt: Packet) -> None:
        if self._handshake_q is not None:
            self._handshake_q.put_nowait(pkt)
            return
        try:
            if pkt.id in SIP_TYPES:
                self._on_sip(codec.parse_sip(pkt.payload, pkt.id))
            elif pkt.id == codec.PacketType.CONFIG:
                cfg = codec.parse_config(pkt.payload)
                if self._config_future is not None and not self._config_future.done():
                    self._config_future.set_result(cfg)
                self.config = cfg
            elif pkt.id == codec.PacketType.ENCODER:
                self.encoder = codec.parse_encoder(pkt.payload)
        except CodecError as exc:
            log.warning("%s: dropped malformed packet 0x%02X: %s", self.url, pkt.id, exc)

    # ---------------------------------------------------------------- SIP and odometry

    def _on_sip(self, sip: Sip) -> None:
        now = time.monotonic()
        f = self.factors
        self._last_sip_time = now
        raw = (sip.x, sip.y, sip.th)
        if self._seto_until:
            # skip SIPs sent before the robot handled SETO (counters not yet near 0)
            sx, sy = wrap15(sip.x) * f.dist, wrap15(sip.y) * f.dist
            near = abs(sx) < 300 and abs(sy) < 300 and abs(sip.th * f.angle) < 0.3
            if near or now > self._seto_until:
                self._seto_until = 0.0
                self._last_raw = (0, 0, 0)
                self._odo = (0.0, 0.0, 0.0)
            else:
                return
        turn = max(1, round(2 * math.pi / f.angle))
        if self._last_raw is not None:
            lx, ly, lt = self._last_raw
            dx = wrap15(sip.x - lx) * f.dist / 1000.0
            dy = wrap15(sip.y - ly) * f.dist / 1000.0
            dt = (sip.th - lt + turn // 2) % turn - turn // 2
            ox, oy, ot = self._odo
            self._odo = (ox + dx, oy + dy, normalize_angle(ot + dt * f.angle))
        self._last_raw = raw
        left = sip.l_vel * f.vel / 1000.0
        right = sip.r_vel * f.vel / 1000.0
        v = (left + right) / 2.0
        if sip.rotvel is not None:
            omega = math.radians(sip.rotvel / 10.0)
        else:
            omega = (sip.r_vel - sip.l_vel) * f.vel / 2.0 * f.diff
        x, y, th = compose(self._origin, self._odo)
        self.sip_count += 1
        sample = SipSample(
            t=now,
            seq=self.sip_count,
            x=x,
            y=y,
            th=th,
            v=v,
            omega=omega,
            left=left,
            right=right,
            battery=(sip.battery_x10 if sip.battery_x10 else sip.battery) / 10.0,
            motors_enabled=sip.motors_enabled,
            stalled=(sip.left_stalled, sip.right_stalled),
            sonar={num: rng * f.range / 1000.0 for num, rng in sip.sonar},
            raw=sip,
        )
        self.last = sample
        if self._waiters:
            keep = []
            for fut, pred in self._waiters:
                if fut.done():
                    continue
                if pred is None or pred(sample):
                    fut.set_result(sample)
                else:
                    keep.append((fut, pred))
            self._waiters = keep
        if self.on_sip is not None:
            try:
                self.on_sip(sample)
            except Exception:
                log.exception("on_sip callback failed")

    def _forget(self, fut: asyncio.Future) -> None:
        """Drop a SIP waiter nobody awaits any more (and its exception, so asyncio keeps quiet)."""
        self._waiters = [(f, p) for f, p in self._waiters if f is not fut]
        if fut.done():
            if not fut.cancelled():
                fut.exception()
        else:
            fut.cancel()

    def _future_sip(self, predicate: Callable[[SipSample], bool] | None = None) -> asyncio.Future:
        fut = asyncio.get_running_loop().create_future()
        self._waiters.append((fut, predicate))
        return fut

    async def wait_sip(
        self, timeout: float = 1.0, predicate: Callable[[SipSample], bool] | None = None
    ) -> SipSample:
        """The next SIP (satisfying `predicate`); TimeoutError after `timeout` s."""
        if self.lost_reason is not None:
            raise LinkLost(self.lost_reason)
        fut = self._future_sip(predicate)
        try:
            return await asyncio.wait_for(fut, timeout)
        finally:
            self._forget(fut)

    @property
    def pose(self) -> tuple[float, float, float]:
        """Latest odometry (m, m, rad) in the client frame (see :meth:`set_odometry`)."""
        s = self.last
        return (s.x, s.y, s.th) if s is not None else compose(self._origin, self._odo)

    @property
    def velocity(self) -> tuple[float, float]:
        s = self.last
        return (s.v, s.omega) if s is not None else (0.0, 0.0)

    @property
    def seconds_since_sip(self) -> float:
        return time.monotonic() - self._last_sip_time if self._last_sip_time else math.inf

    # ---------------------------------------------------------------- commands

    def _send(self, data: bytes) -> None:
        if self.transport is None:
            raise LinkClosed("not connected")
        self.transport.write(data)
        self._last_send = time.monotonic()

    def send_command(self, cmd: int, arg: int | None = None) -> None:
        """Any command with no argument or an int argument."""
        self._send(codec.command(cmd) if arg is None else codec.command_int(cmd, arg))

    def pulse(self) -> None:
        self._send(codec.command(Cmd.PULSE))

    async def enable(self, on: bool = True) -> None:
        self._send(codec.command_int(Cmd.ENABLE, 1 if on else 0))

    def _send_motion(self) -> None:
        assert self._motion is not None
        v, rv = self._motion
        self._send(codec.command_int(Cmd.VEL, v) + codec.command_int(Cmd.RVEL, rv))
        self._last_motion_send = self._last_send

    def vel(self, mm_s: int, deg_s: int | None = None) -> None:
        """VEL (mm/s) and, if given, RVEL (deg/s); refreshed by the keep-alive."""
        rv = self._motion[1] if (deg_s is None and self._motion) else int(deg_s or 0)
        self._motion = (int(mm_s), rv)
        self._vel2 = None
        self._send_motion()

    def rvel(self, deg_s: int) -> None:
        v = self._motion[0] if self._motion else 0
        self.vel(v, deg_s)

    def set_velocity(self, v: float, omega: float) -> None:
        """(m/s, rad/s) -> VEL mm/s and RVEL deg/s, rounded to the protocol's units."""
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"velocity command must be finite, got {v}, {omega}")
        mm = max(-32767, min(32767, round(v * 1000.0)))
        deg = max(-32767, min(32767, round(math.degrees(omega))))
        self.vel(mm, deg)

    def vel2(self, left_mm_s: float, right_mm_s: float) -> None:
        """Independent wheel speeds (mm/s), sent in Vel2Divisor units."""
        d = self.factors.vel2_divisor
        lv = max(-128, min(127, round(left_mm_s / d)))
        rv = max(-128, min(127, round(right_mm_s / d)))
        self._vel2 = (lv, rv)
        self._motion = None
        self._send(codec.vel2(lv, rv))
        self._last_motion_send = self._last_send

    def stop(self) -> None:
        self._motion = None
        self._vel2 = None
        self._send(codec.command(Cmd.STOP))

    def estop(self) -> None:
        self._motion = None
        self._vel2 = None
        self._send(codec.command(Cmd.ESTOP))

    def set_limits(
        self,
        max_vel: int | None = None,
        accel: int | None = None,
        decel: int | None = None,
        max_rot_vel: int | None = None,
        rot_accel: int | None = None,
        rot_decel: int | None = None,
    ) -> None:
        """SETV, SETA, SETA(-), SETRV, SETRA, SETRA(-) in mm/s, mm/s², deg/s, deg/s²."""
        out = b""
        if max_vel is not None:
            out += codec.command_int(Cmd.SETV, max_vel)
        if accel is not None:
            out += codec.command_int(Cmd.SETA, abs(accel))
        if decel is not None:
            out += codec.command_int(Cmd.SETA, -abs(decel))
        if max_rot_vel is not None:
            out += codec.command_int(Cmd.SETRV, max_rot_vel)
        if rot_accel is not None:
            out += codec.command_int(Cmd.SETRA, abs(rot_accel))
        if rot_decel is not None:
            out += codec.command_int(Cmd.SETRA, -abs(rot_decel))
        if out:
            self._send(out)

    def request_encoder(self, mode: int = 1) -> None:
        self._send(codec.command_int(Cmd.ENCODER, mode))

    def sim_set_pose(self, x: float, y: float, th: float) -> None:
        """SIM_SET_POSE (simulators only): true pose in m, m, rad; odometry unchanged."""
        self._send(codec.sim_set_pose(round(x * 1000), round(y * 1000), round(math.degrees(th))))

    def sim_reset(self) -> None:
        self._send(codec.command(Cmd.SIM_RESET))
        self._seto_until = time.monotonic() + 0.5

    async def set_odometry(
        self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0), timeout: float = 1.0
    ) -> SipSample:
        """SETO (robot odometry -> 0,0,0), and report `pose` from then on at that point: the
        client frame becomes the frame in which the robot stood at `pose`."""
        self._origin = (float(pose[0]), float(pose[1]), float(pose[2]))
        self._seto_until = time.monotonic() + 0.5
        self._send(codec.command(Cmd.SETO))
        deadline = time.monotonic() + timeout
        while True:
            sample = await self.wait_sip(max(0.01, deadline - time.monotonic()))
            if not self._seto_until:
                return sample
