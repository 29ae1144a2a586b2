"""A MobileSim-like ARCOS endpoint: serves the simulator's robots over TCP (one port per robot,
from 8101) or a pty, so ARIA programs and our own client drive the same pymunk robots.

Behaviour follows ARIA and MobileSim (docs/protocols/arcos.md, "Simulator endpoint"):

* before OPEN: SYNC0/SYNC1 echoed, SYNC2 answered with name/class/subclass; out-of-order SYNCs
  tolerated; OPEN and CLOSE accepted with or without an argument;
* SIP 0x32 every 100 ms after OPEN (pose, wheel speeds, battery, stall bits, flags, all eight
  sonar, optional fields up to STATE OF CHARGE), in the subclass's units ("amigo-sh" plain mm,
  "amigo" through DistConvFactor/VelConvFactor);
* CONFIG answered with a 0x20 packet; ENCODER 1/2 answered with 0x90 packets;
* motion ignored while motors are disabled; the 2 s watchdog stops the robot (like a real
  ARCOS robot; MobileSim only warns); unknown commands ignored (62 BATTERYINFO is not an exit);
  0xFE/0xFF are never sent;
* one client per TCP port: the listening socket is closed during a session and reopened after;
  a TCP client is dropped (one log line) when it sends no packet for `idle_timeout` (8 s, ARIA's
  own connection timeout), has not sent OPEN within `handshake_timeout` (10 s, MobileSim's), or
  leaves more than `MAX_UNSENT` bytes unread;
* every client-set value is clamped as the firmware would: SETV/SETRV/SETA/SETRA to the model's
  top values (reported in CONFIG), BATTEST to the SIP's one-byte decivolt field (1-255); a packet
  whose handling fails is dropped with one log line, never fatal.

In-process use (tests): ``async with ArcosSimulator(world, first_port=0) as sim: sim.urls``.
Blocking use (``gcs sim``): :func:`serve_robots`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import os
import sys
import threading
import time
import tty
from collections.abc import Callable, Sequence

import numpy as np

from drivers.arcos import codec
from drivers.arcos.codec import Cmd, CodecError, Packet, PacketDecoder, RobotConfig, Sip
from drivers.arcos.units import factors_for

log = logging.getLogger(__name__)

DEFAULT_FIRST_PORT = 8101
SIP_INTERVAL = 0.1
WATCHDOG = 2.0
IDLE_TIMEOUT = 8.0
"""s without a packet before a TCP client is dropped: ARIA's own link timeout (myTimeoutTime)."""
HANDSHAKE_TIMEOUT = 10.0
"""s from accept to OPEN before a TCP client is dropped (MobileSim's SYNC_TIMEOUT)."""
MAX_UNSENT = 256 * 1024
"""bytes queued in the endpoint for a TCP client that does not read before it is dropped: about
7 min of 65-byte SIPs at 10 Hz, after what the kernel buffers."""
BATTERY_DV = 125
"""simulated battery (decivolts) while no BATTEST value is set."""
SONAR_MAX_MM = 5000
ENCODER_TICKS_PER_MM = 1.0
"""Simulated encoder resolution (CONFIG TICKSMM reports 0 like MobileSim)."""

_MOTION = {Cmd.VEL, Cmd.RVEL, Cmd.ROTATE, Cmd.VEL2, Cmd.MOVE, Cmd.HEAD, Cmd.DHEAD}


def _norm(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class ArcosEndpoint:
    """ARCOS robot side for robot `index` of `world`. Owns no clock: the simulator calls
    :meth:`tick` after each world step; sessions run on the asyncio loop of the caller.
    The world must only be touched from that loop's thread."""

    def __init__(
        self,
        world,
        index: int,
        *,
        host: str = "127.0.0.1",
        port: int = DEFAULT_FIRST_PORT,
        subclass: str = "amigo-sh",
        name: str = "gcs-sim",
        robot_class: str = "Pioneer",
        model=None,
        watchdog: float = WATCHDOG,
        idle_timeout: float = IDLE_TIMEOUT,
        handshake_timeout: float = HANDSHAKE_TIMEOUT,
        sip_interval: float = SIP_INTERVAL,
        start_pose: Sequence[float] | None = None,
        on_exit: Callable[[int], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.world = world
        self.index = index
        self.host = host
        self.port = port
        self.subclass = subclass
        self.name = name
        self.robot_class = robot_class
        self.factors = factors_for(subclass)
        self.model = model
        self.watchdog = watchdog
        self.idle_timeout = idle_timeout
        self.handshake_timeout = handshake_timeout
        self.sip_interval = sip_interval
        self.on_exit = on_exit
        self.clock = clock
        if start_pose is None:
            start_pose = tuple(float(v) for v in np.asarray(world.true_poses())[index])
        self.start_pose = tuple(float(v) for v in start_pose)
        self.device: str | None = None  # pty slave path when served on a pty
        self.sessions = 0  # sessions opened so far (statistics/tests)
        self.commands_seen: list[int] = []  # command IDs of the current session
        self.watchdog_trips = 0
        self.dropped_clients = 0  # TCP clients dropped for silence or not reading
        self.bad_packets = 0  # packets whose handling failed (dropped)
        self.rx_bytes = 0  # bytes received from clients, all sessions
        self._server: asyncio.base_events.Server | None = None
        self._busy = False
        self._closing = False
        self._write: Callable[[bytes], None] | None = None
        self._writer: asyncio.StreamWriter | None = None
        self._accepted = 0.0
        self._pty_fds: tuple[int, int] | None = None
        self._sip_task: asyncio.Task | None = None
        self._session_task: asyncio.Task | None = None
        self._tcp_decoder: PacketDecoder | None = None
        self._rx_time = 0.0
        self._encoder_lr = [0.0, 0.0]
        self._battery_dv = BATTERY_DV
        self._reset_session()

    # ------------------------------------------------------------------ state

    def _reset_session(self) -> None:
        self.sync_state = 0  # next SYNC expected; 3 = handshake done
        self.is_open = False
        self.motors = False
        self.sonar_on = True  # "ARIA assumes sonar are on"
        self.v_cmd = 0.0  # mm/s
        self.rv_cmd = 0.0  # deg/s
        self.mode: str | None = None  # None, "vel", "vel2", "head", "move"
        self.head_target = 0.0  # rad, odometry frame
        self.move_start: tuple[float, float] | None = None
        self.move_dist = 0.0  # m
        self.encoder_mode = 0
        self.last_command = self.clock()
        self.commands_seen = []
        self.max_vel, self.max_rvel = self._top_speeds()
        mdl = self._model()
        if mdl is not None:  # each connection starts from the model's limits (like MobileSim)
            with contextlib.suppress(Exception):
                self.world.set_limits(
                    self.index,
                    max_speed=mdl.max_speed,
                    max_rot_speed=mdl.max_rot_speed,
                    accel=mdl.accel,
                    decel=mdl.decel,
                    rot_accel=mdl.rot_accel,
                    rot_decel=mdl.rot_decel,
                )

    def _top_speeds(self) -> tuple[float, float]:
        """The model's absolute maxima (mm/s, deg/s): the firmware's TransVelTop/RotVelTop."""
        mdl = self._model()
        if mdl is None:
            return 750.0, 50.0
        return mdl.max_speed * 1000.0, math.degrees(mdl.max_rot_speed)

    def _model(self):
        if self.model is not None:
            return self.model
        try:
            from sim.amigobot import MODELS

            return MODELS.get(self.subclass) or MODELS.get("amigo-sh")
        except ImportError:  # pragma: no cover
            return None

    @property
    def url(self) -> str:
        if self.device is not None:
            return f"serial://{self.device}"
        return f"tcp://{self.host}:{self.port}"

    @property
    def busy(self) -> bool:
        return self._busy

    # ------------------------------------------------------------------ serving: TCP

    async def start(self) -> None:
        """Listen on host:port (port 0 picks a free port, then kept for reopening)."""
        await self._listen(retries=3)

    async def _listen(self, retries: int = 20) -> None:
        for attempt in range(retries):
            try:
                self._server = await asyncio.start_server(
                    self._on_client, self.host, self.port, backlog=1, reuse_address=True
                )
                break
            except OSError:
                if attempt == retries - 1:
                    raise
                await asyncio.sleep(0.1)
        sock = self._server.sockets[0]
        self.port = sock.getsockname()[1]

    async def _on_client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter):
        if self._busy or self._closing:
            writer.close()
            return
        self._busy = True
        self._session_task = asyncio.current_task()
        # one client per port: stop listening while this client is connected (like MobileSim)
        if self._server is not None:
            self._server.close()
            self._server = None
        peer = writer.get_extra_info("peername")
        log.info("robot %d: client %s on port %d", self.index + 1, peer, self.port)

        def write(data: bytes) -> None:
            if writer.is_closing():
                return
            if writer.transport.get_write_buffer_size() > MAX_UNSENT:
                self._drop_client(f"client does not read ({MAX_UNSENT // 1024} KiB unsent)")
                return
            writer.write(data)

        self._begin(write)
        self._writer = writer
        self._accepted = self.clock()
        decoder = PacketDecoder()
        self._tcp_decoder = decoder
        try:
            while not self._closing:
                data = await reader.read(4096)  # no wait_for: cancelling it can hang on 3.11
                if not data:
                    break
                self.rx_bytes += len(data)
                self._rx_time = time.monotonic()
                for pkt in decoder.feed(data):
                    if self._handle(pkt) == "close":
                        return
        except (ConnectionError, OSError):
            pass
        finally:
            self._end("client left")
            writer.close()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(writer.wait_closed(), 0.5)
            self._busy = False
            self._session_task = None
            self._tcp_decoder = None
            self._writer = None
            if not self._closing:
                await self._listen()

    # ------------------------------------------------------------------ serving: pty

    def start_pty(self) -> str:
        """Serve on a new pseudo-terminal; returns the slave device path for the client."""
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line discipline: bytes pass as they are
        os.set_blocking(master, False)
        self._pty_fds = (master, slave)  # keep our slave fd open: no EIO when clients leave
        self.device = os.ttyname(slave)
        decoder = PacketDecoder()
        loop = asyncio.get_running_loop()

        def write(data: bytes) -> None:
            with contextlib.suppress(BlockingIOError, OSError):
                os.write(master, data)

        self._pty_write = write
        self._pty_decoder = decoder
        self._pty_last_rx = time.monotonic()

        def readable() -> None:
            try:
                data = os.read(master, 4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            self.rx_bytes += len(data)
            self._pty_last_rx = time.monotonic()
            if self._write is None:
                self._begin(write)
            for pkt in decoder.feed(data):
                self._handle(pkt)

        loop.add_reader(master, readable)
        self._begin(write)
        return self.device

    def _drop_client(self, why: str) -> None:
        """End the TCP session now (unsent bytes discarded); its loop then cleans up."""
        writer = self._writer
        if writer is None or writer.is_closing():
            return
        log.warning("robot %d: %s: client dropped", self.index + 1, why)
        self.dropped_clients += 1
        writer.transport.abort()

    def _check_client(self) -> None:
        """Drop a TCP client that went silent or never finished the handshake."""
        if self._writer is None:
            return
        now = self.clock()
        if now - self.last_command > self.idle_timeout:
            self._drop_client(f"no packet for {self.idle_timeout:g} s")
        elif not self.is_open and now - self._accepted > self.handshake_timeout:
            self._drop_client(f"no OPEN within {self.handshake_timeout:g} s")

    def _idle_flush(self) -> None:
        """Abandon a frame that got no byte for 100 ms (ARIA's receiver does the same)."""
        now = time.monotonic()
        if self._pty_fds is not None:
            if self._pty_decoder.pending and now - self._pty_last_rx > 0.1:
                for pkt in self._pty_decoder.flush():
                    self._handle(pkt)
        elif (
            self._tcp_decoder is not None
            and self._tcp_decoder.pending
            and now - self._rx_time > 0.1
        ):
            for pkt in self._tcp_decoder.flush():
                if self._handle(pkt) == "close" and self._session_task is not None:
                    self._session_task.cancel()

    # ------------------------------------------------------------------ session

    def _begin(self, write: Callable[[bytes], None]) -> None:
        self._reset_session()
        self._write = write

    def _end(self, why: str) -> None:
        if self.is_open or self.mode is not None:
            log.info("robot %d: session ended (%s)", self.index + 1, why)
        self._stop_robot()
        self.is_open = False
        self.motors = False
        if self._sip_task is not None:
            self._sip_task.cancel()
            self._sip_task = None
        write = self._write if self._pty_fds is not None else None
        self._reset_session()
        self._write = write

    def _send(self, data: bytes) -> None:
        if self._write is not None:
            self._write(data)

    def _stop_robot(self, emergency: bool = False) -> None:
        self.v_cmd = 0.0
        self.rv_cmd = 0.0
        self.mode = None
        with contextlib.suppress(Exception):
            self.world.stop(self.index, emergency=emergency)

    def _handle(self, pkt: Packet) -> str | None:
        """Handle one client packet. Returns "close" when the session must end."""
        self.last_command = self.clock()
        pid = pkt.id
        if self.sync_state < 3 and not self.is_open:
            if pid == 0:
                self._send(codec.sync_reply(0))
                self.sync_state = 1
                return None
            if pid == 1:
                self._send(codec.sync_reply(1))
                self.sync_state = 2
                return None
            if pid == 2:
                self._send(codec.sync2_reply(self.name, self.robot_class, self.subclass))
                self.sync_state = 3
                return None
            return None  # nothing but SYNCs before the handshake
        if len(self.commands_seen) < 4096:  # for tests; bounded against a flood
            self.commands_seen.append(pid)
        try:
            return self._command(pid, pkt.payload)
        except CodecError as exc:
            log.debug("robot %d: bad argument for command %d: %s", self.index + 1, pid, exc)
        except Exception as exc:  # one packet must never take the robot down
            self.bad_packets += 1
            log.warning("robot %d: command %d dropped: %s", self.index + 1, pid, exc)
        return None

    def _command(self, pid: int, payload: bytes) -> str | None:
        w, i = self.world, self.index
        if pid == Cmd.PULSE:
            if not self.is_open:  # a SYNC0 after SYNC2: the client restarts the handshake
                self._send(codec.sync_reply(0))
                self.sync_state = 1
            return None
        if pid == Cmd.OPEN:
            if not self.is_open:
                self.is_open = True
                self.sessions += 1
                self._sip_task = asyncio.get_running_loop().create_task(self._sip_loop())
            return None
        if pid == Cmd.CLOSE:
            self._end("CLOSE")
            return "close" if self._pty_fds is None else None
        if pid in _MOTION and not self.motors:
            return None  # like MobileSim: motion ignored while motors are disabled
        if pid == Cmd.ENABLE:
            on = bool(codec.arg_int(payload) or 0)
            self.motors = on
            if not on:
                self._stop_robot()
        elif pid == Cmd.VEL:
            self.v_cmd = float(codec.arg_int(payload) or 0)
            if self.mode in ("vel2", "move"):
                self.rv_cmd = 0.0
            if self.mode != "head":
                self.mode = "vel"
            self._apply()
        elif pid in (Cmd.RVEL, Cmd.ROTATE):
            self.rv_cmd = float(codec.arg_int(payload) or 0)
            if self.mode in ("vel2", "move"):
                self.v_cmd = 0.0
            self.mode = "vel"
            self._apply()
        elif pid == Cmd.VEL2:
            left, right = codec.arg_two_bytes(payload)
            d = self.factors.vel2_divisor
            track = getattr(self._model(), "track", 2.0 / (0.011 * 1000.0))
            vl, vr = left * d, right * d  # mm/s
            self.v_cmd = (vl + vr) / 2.0
            self.rv_cmd = math.degrees((vr - vl) / 1000.0 / track)
            self.mode = "vel2"
            self._apply()
        elif pid in (Cmd.HEAD, Cmd.DHEAD):
            deg = float(codec.arg_int(payload) or 0)
            th = float(np.asarray(w.odometry())[i, 2])
            self.head_target = _norm(math.radians(deg) + (th if pid == Cmd.DHEAD else 0.0))
            self.mode = "head"
        elif pid == Cmd.MOVE:
            mm = float(codec.arg_int(payload) or 0)
            odo = np.asarray(w.odometry())[i]
            self.move_start = (float(odo[0]), float(odo[1]))
            self.move_dist = mm / 1000.0
            self.rv_cmd = 0.0
            self.mode = "move"
        elif pid == Cmd.STOP:
            self._stop_robot()
        elif pid == Cmd.ESTOP or pid == 57:
            self._stop_robot(emergency=True)
        elif pid == Cmd.SETV:
            top = self._top_speeds()[0]
            self.max_vel = min(top, float(abs(codec.arg_int(payload) or 0)))
            w.set_limits(i, max_speed=self.max_vel / 1000.0)
        elif pid == Cmd.SETRV:
            top = self._top_speeds()[1]
            self.max_rvel = min(top, float(abs(codec.arg_int(payload) or 0)))
            w.set_limits(i, max_rot_speed=math.radians(self.max_rvel))
        elif pid == Cmd.SETA:
            a = codec.arg_int(payload) or 0
            if a > 0:
                w.set_limits(i, accel=a / 1000.0)
            elif a < 0:
                w.set_limits(i, decel=-a / 1000.0)
        elif pid == Cmd.SETRA:
            a = codec.arg_int(payload) or 0
            if a > 0:
                w.set_limits(i, rot_accel=math.radians(a))
            elif a < 0:
                w.set_limits(i, rot_decel=math.radians(-a))
        elif pid == Cmd.SETO:
            pose = (0.0, 0.0, 0.0)
            if len(payload) >= 7:  # MobileSim's optional int16 x, y, th after a type byte
                x, y, th = np.frombuffer(payload[1:7], dtype="<i2").tolist()
                pose = (x / 1000.0, y / 1000.0, math.radians(th))
            w.set_odometry(i, pose=pose)
            self._encoder_lr = [0.0, 0.0]
        elif pid == Cmd.SIM_SET_POSE:
            x, y, th = codec.arg_sim_pose(payload)
            w.set_pose(i, (x / 1000.0, y / 1000.0, math.radians(th)))
        elif pid == Cmd.SIM_RESET:
            self._stop_robot()
            w.set_pose(i, self.start_pose)
            w.set_odometry(i, pose=(0.0, 0.0, 0.0))
        elif pid == Cmd.SONAR:
            self.sonar_on = bool(codec.arg_int(payload) or 0)
        elif pid == Cmd.CONFIG:
            self._send(codec.encode_config(self.config_packet()))
        elif pid == Cmd.ENCODER:
            self.encoder_mode = codec.arg_int(payload) or 0
            if self.encoder_mode == 1:
                self._send(self._encoder_packet())
                self.encoder_mode = 0
        elif pid == Cmd.BATTEST:
            dv = codec.arg_int(payload) or 0  # decivolts, 0 = the real battery
            self._battery_dv = min(dv, 255) if dv > 0 else BATTERY_DV
        elif pid == Cmd.SIM_EXIT:
            code = codec.arg_int(payload) or 0
            if self.on_exit is not None:
                self.on_exit(code)
        # everything else (BATTERYINFO 62, SAY, POLLING, JOYINFO, BUMPSTALL, HOSTBAUD, ...)
        # is ignored, like MobileSim
        return None

    def _apply(self) -> None:
        v = max(-self.max_vel, min(self.max_vel, self.v_cmd)) / 1000.0
        rv = math.radians(max(-self.max_rvel, min(self.max_rvel, self.rv_cmd)))
        self.world.command(self.index, v, rv)

    # ------------------------------------------------------------------ per-step work

    def tick(self, dt: float) -> None:
        """After each world step: servo HEAD/MOVE, integrate encoders, run the watchdog."""
        w, i = self.world, self.index
        self._idle_flush()
        self._check_client()
        ws = np.asarray(w.wheel_speeds())[i]
        self._encoder_lr[0] += float(ws[0]) * dt * 1000.0 * ENCODER_TICKS_PER_MM
        self._encoder_lr[1] += float(ws[1]) * dt * 1000.0 * ENCODER_TICKS_PER_MM
        if self.mode is not None and self.clock() - self.last_command > self.watchdog:
            log.warning(
                "robot %d: no command for %.1f s: watchdog stops the robot",
                self.index + 1,
                self.watchdog,
            )
            self.watchdog_trips += 1
            self._stop_robot()
            return
        if self.mode == "head":
            th = float(np.asarray(w.odometry())[i, 2])
            err = _norm(self.head_target - th)
            cap = math.radians(self.max_rvel)
            rv = 0.0 if abs(err) < math.radians(0.5) else max(-cap, min(cap, 2.5 * err))
            v = max(-self.max_vel, min(self.max_vel, self.v_cmd)) / 1000.0
            w.command(i, v, rv)
        elif self.mode == "move" and self.move_start is not None:
            odo = np.asarray(w.odometry())[i]
            done = math.hypot(odo[0] - self.move_start[0], odo[1] - self.move_start[1])
            rem = abs(self.move_dist) - done
            if rem <= 0.002:
                self.mode = None
                w.command(i, 0.0, 0.0)
            else:
                mdl = self._model()
                decel = mdl.decel if mdl else 0.75
                speed = min(self.max_vel / 1000.0, math.sqrt(2.0 * decel * rem), 2.0 * rem + 0.02)
                w.command(i, math.copysign(speed, self.move_dist), 0.0)

    # ------------------------------------------------------------------ packets out

    def sip(self) -> Sip:
        """The current motor SIP in the subclass's units."""
        w, i, f = self.world, self.index, self.factors
        odo = np.asarray(w.odometry())[i]
        ws = np.asarray(w.wheel_speeds())[i]
        vel = np.asarray(w.velocities())[i]
        stalled = np.asarray(w.stalled())[i]
        th_units = round(_norm(float(odo[2])) / f.angle)
        turn = round(2 * math.pi / f.angle)
        th_units = (th_units + turn // 2) % turn - turn // 2
        sonar: tuple[tuple[int, int], ...] = ()
        if self.sonar_on:
            ranges = np.asarray(w.sonar(i), dtype=float)
            mm = np.where(np.isfinite(ranges), ranges * 1000.0, SONAR_MAX_MM)
            mm = np.clip(mm, 0, SONAR_MAX_MM) / f.range
            sonar = tuple((k, round(float(r))) for k, r in enumerate(mm))

        def clamp16(x: float) -> int:
            return max(-32768, min(32767, round(x)))

        flags = (codec.FLAG_MOTORS if self.motors else 0) | (
            codec.FLAG_SONAR if self.sonar_on else 0
        )
        return Sip(
            x=round(float(odo[0]) * 1000.0 / f.dist) & 0x7FFF,
            y=round(float(odo[1]) * 1000.0 / f.dist) & 0x7FFF,
            th=th_units,
            l_vel=clamp16(float(ws[0]) * 1000.0 / f.vel),
            r_vel=clamp16(float(ws[1]) * 1000.0 / f.vel),
            battery=self._battery_dv,
            stall_bumpers=(codec.STALL_LEFT if stalled[0] else 0)
            | (codec.STALL_RIGHT if stalled[1] else 0),
            control=0,
            flags=flags,
            compass=0,
            sonar=sonar,
            ptype=0x32,
            grip_state=0,
            anport=0,
            analog=0,
            digin=0xFF,
            digout=0xFF,
            battery_x10=self._battery_dv,
            charge_state=0,
            rotvel=clamp16(math.degrees(float(vel[1])) * 10.0),
            fault_flags=0,
            latvel=0,
            temperature=-127,
            state_of_charge=0,
        )

    def config_packet(self) -> RobotConfig:
        mdl = self._model()
        top_v = round(mdl.max_speed * 1000) if mdl else 750
        top_rv = round(math.degrees(mdl.max_rot_speed)) if mdl else 50
        return RobotConfig(
            robot_class=self.robot_class,
            subclass=self.subclass,
            serial="SIM",
            name=self.name,
            rot_vel_top=top_rv,
            trans_vel_top=top_v,
            rot_acc_top=round(math.degrees(mdl.rot_accel)) if mdl else 100,
            trans_acc_top=round(mdl.accel * 1000) if mdl else 300,
            rot_vel_max=round(self.max_rvel),
            trans_vel_max=round(self.max_vel),
            rot_accel=round(math.degrees(mdl.rot_accel)) if mdl else 100,
            rot_decel=round(math.degrees(mdl.rot_decel)) if mdl else 100,
            trans_accel=round(mdl.accel * 1000) if mdl else 300,
            trans_decel=round(mdl.decel * 1000) if mdl else 300,
            watchdog=round(self.watchdog * 1000),
            sip_cycle=round(self.sip_interval * 1000),
        )

    def _encoder_packet(self) -> bytes:
        lim = 2**31 - 1
        left, right = (max(-lim, min(lim, round(v))) for v in self._encoder_lr)
        return codec.encode_encoder(left, right)

    async def _sip_loop(self) -> None:
        nxt = time.monotonic()
        failing = False
        while self.is_open:
            try:
                self._send(codec.encode_sip(self.sip()))
                if self.encoder_mode == 2:
                    self._send(self._encoder_packet())
                failing = False
            except Exception as exc:  # a broken world read must not end the session
                if not failing:
                    log.error("robot %d: SIP not sent: %s", self.index + 1, exc)
                failing = True
            nxt += self.sip_interval
            delay = nxt - time.monotonic()
            if delay < -self.sip_interval:
                nxt = time.monotonic()
                delay = 0.0
            await asyncio.sleep(max(0.0, delay))

    # ------------------------------------------------------------------ shutdown

    async def stop(self) -> None:
        self._closing = True
        task = self._session_task
        if task is not None and task is not asyncio.current_task():
            task.cancel()
            with contextlib.suppress(BaseException):
                await task
        self._end("simulator stopping")
        if self._server is not None:
            self._server.close()
            self._server = None
        if self._pty_fds is not None:
            master, slave = self._pty_fds
            with contextlib.suppress(Exception):
                asyncio.get_running_loop().remove_reader(master)
            for fd in (master, slave):
                with contextlib.suppress(OSError):
                    os.close(fd)
            self._pty_fds = None


class ArcosSimulator:
    """Steps a world on the wall clock and serves each of its robots with an ArcosEndpoint."""

    def __init__(
        self,
        world,
        *,
        indices: Sequence[int] | None = None,
        first_port: int = DEFAULT_FIRST_PORT,
        host: str = "127.0.0.1",
        subclass: str = "amigo-sh",
        pty: bool = False,
        rate: float | None = None,
        watchdog: float = WATCHDOG,
        idle_timeout: float = IDLE_TIMEOUT,
        handshake_timeout: float = HANDSHAKE_TIMEOUT,
        name: str = "gcs-sim",
    ) -> None:
        self.world = world
        n = len(np.asarray(world.true_poses()))
        self.indices = list(range(n)) if indices is None else list(indices)
        # step in whole physics steps of the world (its dt), at `rate` Hz if given
        wdt = float(getattr(world, "dt", 0.01))
        step = wdt if rate is None else max(wdt, round((1.0 / rate) / wdt) * wdt)
        self.step_dt = step
        self.pty = pty
        self.exit_code: int | None = None
        self.exit_event = asyncio.Event()
        self.endpoints = [
            ArcosEndpoint(
                world,
                i,
                host=host,
                port=(first_port + k) if first_port else 0,
                subclass=subclass,
                watchdog=watchdog,
                idle_timeout=idle_timeout,
                handshake_timeout=handshake_timeout,
                name=name,
                on_exit=self._on_exit,
            )
            for k, i in enumerate(self.indices)
        ]
        self._task: asyncio.Task | None = None

    def _on_exit(self, code: int) -> None:
        self.exit_code = code
        self.exit_event.set()

    @property
    def urls(self) -> list[str]:
        return [ep.url for ep in self.endpoints]

    async def start(self) -> ArcosSimulator:
        for ep in self.endpoints:
            if self.pty:
                ep.start_pty()
            else:
                await ep.start()
        self._task = asyncio.get_running_loop().create_task(self._run())
        return self

    async def _run(self) -> None:
        dt = self.step_dt
        nxt = time.monotonic()
        while True:
            nxt += dt
            delay = nxt - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)
            steps = 1
            lag = time.monotonic() - nxt
            if lag > dt:  # late: catch up a little, then drop the rest
                steps += min(4, int(lag / dt))
                if lag > 5 * dt:
                    nxt = time.monotonic()
                else:
                    nxt += (steps - 1) * dt
            for _ in range(steps):
                try:
                    self.world.step(dt)
                    for ep in self.endpoints:
                        ep.tick(dt)
                except Exception:
                    log.exception("simulation step failed")
            if steps == 1 and delay <= 0:
                await asyncio.sleep(0)

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(BaseException):
                await self._task
            self._task = None
        for ep in self.endpoints:
            await ep.stop()

    async def __aenter__(self) -> ArcosSimulator:
        return await self.start()

    async def __aexit__(self, *exc) -> None:
        await self.stop()


def build_world(n: int, subclass: str = "amigo-sh", world_config=None, radius: float = 1.0):
    """A World with n robots on the circle of thesis algorithm 2.4."""
    from sim.amigobot import MODELS
    from sim.placement import circle_placement
    from sim.world import World, WorldConfig

    cfg = world_config or WorldConfig(physics_rate=100.0)
    world = World(cfg)
    model = MODELS.get(subclass) or MODELS["amigo-sh"]
    for pose in np.asarray(circle_placement(n, radius=radius)):
        world.add_robot(tuple(float(v) for v in pose), model)
    return world


def serve_robots(
    n: int,
    first_port: int = DEFAULT_FIRST_PORT,
    host: str = "127.0.0.1",
    subclass: str = "amigo-sh",
    pty: bool = False,
    world_config=None,
    ready: Callable[[list[str]], None] | None = None,
    stop: threading.Event | None = None,
) -> None:
    """Blocking: n robots placed by circle_placement, each served on its own TCP port (from
    `first_port`; 0 = any free port) or pty, the world stepped at 100 Hz on the wall clock,
    until `stop` is set, a client sends SIM_EXIT, or KeyboardInterrupt. `ready` receives the
    robots' URLs (``tcp://host:port`` or ``serial:///dev/pts/N``) once all are listening."""

    async def main() -> None:
        world = build_world(n, subclass, world_config)
        sim = ArcosSimulator(world, first_port=first_port, host=host, subclass=subclass, pty=pty)
        await sim.start()
        try:
            if ready is not None:
                ready(sim.urls)
            while not sim.exit_event.is_set() and not (stop is not None and stop.is_set()):
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(sim.exit_event.wait(), 0.05)
        finally:
            await sim.stop()

    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(main())


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sim.arcos_endpoint --robots N [--port P] [--host H] [--subclass S] [--pty]``
    prints one ``ready URL ...`` line and serves until interrupted."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m sim.arcos_endpoint")
    p.add_argument("--robots", type=int, default=1)
    p.add_argument("--port", type=int, default=DEFAULT_FIRST_PORT, help="first port (0 = any)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--subclass", default="amigo-sh", choices=("amigo-sh", "amigo"))
    p.add_argument("--pty", action="store_true")
    args = p.parse_args(argv)

    def ready(urls: list[str]) -> None:
        print("ready " + " ".join(urls), flush=True)

    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    serve_robots(args.robots, args.port, args.host, args.subclass, args.pty, ready=ready)
    return 0


if __name__ == "__main__":
    sys.exit(main())
