"""A robot link for the runner over ARCOS (MobileSim, our simulator's endpoint, a real AmigoBot).

The runner is synchronous (a 100 ms wall-clock tick in its own thread); the ARCOS client is
asyncio. Each link runs its client on a private event loop in a daemon thread and exposes the
runner's blocking/non-blocking calls on top of it.

A link is healthy while SIPs arrive: it is lost at the end of the stream or after
`link_timeout` s without a SIP, and from then on `pose()` and `velocity()` are NaN (never the
last pose as if fresh) until the link has reconnected, which it tries every second. Each loss and
each regain is one log line; nothing of asyncio's machinery reaches the operator.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import threading
import time

from drivers.arcos.client import ArcosClient
from drivers.arcos.codec import ArcosError
from drivers.urls import parse_robot_link_url

log = logging.getLogger(__name__)

LINK_TIMEOUT = 2.0


class ArcosRobotLink:
    """`RobotLink` over ARCOS for one robot at `url` (tcp://, serial://, pyserial URLs)."""

    def __init__(
        self,
        url: str,
        *,
        open_timeout: float = 10.0,
        link_timeout: float = LINK_TIMEOUT,
        reconnect: bool = True,
        simulator: bool | None = None,
    ) -> None:
        parse_robot_link_url(url)  # ValueError with one line for a malformed URL
        self.url = url
        self.open_timeout = open_timeout
        self.link_timeout = link_timeout
        self.reconnect = reconnect
        self.simulator = simulator  # None: decide from the robot's identity
        self.client: ArcosClient | None = None
        self.identity = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._reconnect_task: asyncio.Task | None = None
        self._command: tuple[float, float] = (0.0, 0.0)
        self._closed = False

    # ------------------------------------------------------------------ loop plumbing

    def _start_loop(self) -> None:
        if self._loop is not None:
            return
        loop = asyncio.new_event_loop()
        ready = threading.Event()

        def run() -> None:
            asyncio.set_event_loop(loop)
            loop.call_soon(ready.set)
            loop.run_forever()

        self._thread = threading.Thread(target=run, name=f"arcos-link {self.url}", daemon=True)
        self._thread.start()
        ready.wait(2.0)
        self._loop = loop

    def _run(self, coro, timeout: float):
        """Run `coro` on the link's loop; its timeout (and cancellation) happen in the loop, so
        nothing is left half-cancelled when this returns."""
        assert self._loop is not None
        fut = asyncio.run_coroutine_threadsafe(asyncio.wait_for(coro, timeout), self._loop)
        return fut.result(timeout + 5.0)

    # ------------------------------------------------------------------ RobotLink

    def open(self, initial_pose: tuple[float, float, float] | None) -> None:
        """Connect, handshake, ENABLE; on a simulator place the robot at `initial_pose` with
        SIM_SET_POSE (thesis alg. 2.4, like ServerTest); then SETO so that odometry reads
        `initial_pose` there (the client frame is the world frame)."""
        self._start_loop()
        try:
            self._run(self._open(initial_pose), self.open_timeout)
        except TimeoutError:
            raise ArcosError(f"{self.url}: no ARCOS session within {self.open_timeout} s") from None

    async def _open(self, initial_pose) -> None:
        client = ArcosClient(self.url, link_timeout=self.link_timeout, on_lost=self._on_lost)
        self.identity = await client.connect()
        self.client = client
        if self.simulator is None:
            serial = client.config.serial if client.config else ""
            self.simulator = self.identity.name in ("MobileSim", "AMRISim", "gcs-sim") or (
                serial == "SIM"
            )
        await client.enable(True)
        if initial_pose is not None:
            await self._place(client, initial_pose)
        else:
            await client.wait_sip(1.0)

    async def _place(self, client: ArcosClient, pose) -> None:
        """On a simulator put the robot at `pose` (SIM_SET_POSE); then SETO with `pose` as the
        origin, so that odometry reads `pose` there."""
        pose = tuple(float(v) for v in pose)
        if self.simulator:
            # SIM_SET_POSE carries whole mm and degrees: use exactly what it sets
            pose = (
                round(pose[0] * 1000) / 1000,
                round(pose[1] * 1000) / 1000,
                math.radians(round(math.degrees(pose[2]))),
            )
            client.sim_set_pose(*pose)
        await client.set_odometry(pose)

    def _on_lost(self, reason: str) -> None:
        self._command = (0.0, 0.0)  # never resume an old command by itself after a reconnect
        if self._closed or not self.reconnect or self._loop is None:
            return
        if self._reconnect_task is None or self._reconnect_task.done():
            self._reconnect_task = self._loop.create_task(self._reconnect_loop())

    async def _reconnect_loop(self) -> None:
        while not self._closed:
            await asyncio.sleep(1.0)
            client = self.client
            if client is None or self._closed:
                return
            last = client.pose
            try:
                await client.reconnect()
                await client.enable(True)
                if self.simulator:  # a restarted simulator has the robot at its start: put
                    await self._place(client, last)  # it back where the run last saw it
                v, w = self._command
                client.set_velocity(v, w)
                log.warning("%s: link regained", self.url)
                return
            except (ArcosError, OSError) as exc:
                log.debug("%s: reconnect failed: %s", self.url, exc)

    def command(self, v: float, omega: float) -> None:
        """Non-blocking VEL/RVEL (m/s, rad/s); the client refreshes it every 400 ms."""
        if not (math.isfinite(v) and math.isfinite(omega)):
            v, omega = 0.0, 0.0
        self._command = (float(v), float(omega))
        if self._loop is None or self.client is None:
            return
        self._loop.call_soon_threadsafe(self._send_command, float(v), float(omega))

    def _send_command(self, v: float, omega: float) -> None:
        client = self.client
        if client is None or not client.healthy:
            return
        with contextlib.suppress(ArcosError, OSError):
            client.set_velocity(v, omega)

    def pose(self) -> tuple[float, float, float]:
        """Latest odometry (m, m, rad); NaN while the link is not healthy."""
        if not self.healthy():
            return (math.nan, math.nan, math.nan)
        return self.client.pose

    def velocity(self) -> tuple[float, float]:
        """Latest measured (v m/s, ω rad/s); NaN while the link is not healthy."""
        if not self.healthy():
            return (math.nan, math.nan)
        return self.client.velocity

    def healthy(self) -> bool:
        c = self.client
        return bool(c is not None and c.healthy and c.seconds_since_sip <= self.link_timeout)

    def close(self) -> None:
        """ENABLE 0, CLOSE, disconnect; stops the link's thread."""
        if self._closed:
            return
        self._closed = True
        if self._loop is None:
            return
        try:
            self._run(self._close(), 3.0)
        except (TimeoutError, ArcosError, OSError) as exc:
            log.warning("%s: close: %s", self.url, exc)
        finally:
            loop = self._loop
            loop.call_soon_threadsafe(loop.stop)
            if self._thread is not None:
                self._thread.join(2.0)
            if not loop.is_running():
                loop.close()
            self._loop = None

    async def _close(self) -> None:
        """End a reconnect in progress (waiting for it: no task is destroyed pending), then
        ENABLE 0 and CLOSE the session."""
        task = self._reconnect_task
        if task is not None:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
        if self.client is not None:
            await self.client.close()

    def __enter__(self) -> ArcosRobotLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def wait_until(pred, timeout: float, interval: float = 0.02) -> bool:
    """Poll `pred` until true or `timeout` s (a helper for synchronous callers and tests)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(interval)
    return bool(pred())
