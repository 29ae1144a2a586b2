"""The runner's robot link when the robot goes away mid-run (issue 16 items 4 and 8): lost
within the link timeout, NaN instead of a stale pose, regained when the robot is back, and one
plain line per event on stderr. The robot is ``python -m sim.arcos_endpoint`` in its own
process, killed (-9), stopped (SIGSTOP: silent, no end of stream) and restarted."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from gcs.runner.arcos_link import LINK_TIMEOUT, ArcosRobotLink, wait_until
from tests.arcos.test_tcp_process import ROOT

PORT = 25101  # this helper's port range; the endpoint is restarted on the same port


def start_endpoint(port: int) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim.arcos_endpoint", "--robots", "1", "--port", str(port)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    assert proc.stdout.readline().startswith("ready ")
    return proc


@pytest.fixture
def endpoint():
    procs = [start_endpoint(PORT)]
    yield procs
    for proc in procs:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGCONT)
            proc.kill()
        proc.wait()


def losing(link: ArcosRobotLink) -> float:
    """Seconds until the link reports itself lost (AssertionError after 2 link timeouts)."""
    t0 = time.monotonic()
    assert wait_until(lambda: not link.healthy(), 2 * LINK_TIMEOUT, interval=0.01)
    return time.monotonic() - t0


def test_killed_robot_is_lost_at_once_and_regained_after_restart(endpoint):
    link = ArcosRobotLink(f"tcp://127.0.0.1:{PORT}")
    link.open((0.5, 0.0, 0.0))
    try:
        assert link.healthy() and math.isclose(link.pose()[0], 0.5, abs_tol=2e-3)
        endpoint[0].kill()
        endpoint[0].wait()
        assert losing(link) < 0.5  # the end of the stream is seen at once
        assert all(math.isnan(v) for v in (*link.pose(), *link.velocity()))
        time.sleep(1.2)  # a reconnect attempt fails meanwhile: still lost, still NaN
        assert not link.healthy() and math.isnan(link.pose()[0])
        endpoint.append(start_endpoint(PORT))
        assert wait_until(link.healthy, 5.0)
        assert all(math.isfinite(v) for v in link.pose())
        link.command(0.2, 0.0)  # the operator's next command drives it again
        assert wait_until(lambda: link.velocity()[0] > 0.1, 3.0)
    finally:
        link.close()


def test_silent_robot_is_lost_within_the_link_timeout_and_regained(endpoint):
    proc = endpoint[0]
    link = ArcosRobotLink(f"tcp://127.0.0.1:{PORT}")
    link.open((0.0, 0.0, 0.0))
    try:
        os.kill(proc.pid, signal.SIGSTOP)  # no more SIPs, but the socket stays open
        waited = losing(link)
        assert LINK_TIMEOUT - 0.3 < waited < LINK_TIMEOUT + 0.3, waited
        assert math.isnan(link.pose()[0])
        os.kill(proc.pid, signal.SIGCONT)
        assert wait_until(link.healthy, 6.0)
        assert math.isfinite(link.pose()[0])
    finally:
        link.close()


SCRIPT = textwrap.dedent(
    """
    import gc, socket, subprocess, sys, time
    from gcs.runner.arcos_link import ArcosRobotLink, wait_until

    def attempt(url, timeout):
        link = ArcosRobotLink(url, open_timeout=timeout)
        try:
            link.open((0.0, 0.0, 0.0))
        except Exception as exc:
            print("open failed:", exc, file=sys.stderr)
        link.close()

    attempt("tcp://127.0.0.1:1", 2.0)                     # nobody listening
    silent = socket.create_server(("127.0.0.1", 0))        # accepts, never answers
    attempt("tcp://127.0.0.1:%d" % silent.getsockname()[1], 1.5)
    robot = subprocess.Popen(
        [sys.executable, "-m", "sim.arcos_endpoint", "--robots", "1", "--port", "0"],
        stdout=subprocess.PIPE, text=True)
    url = robot.stdout.readline().split()[1]
    link = ArcosRobotLink(url)
    link.open((0.0, 0.0, 0.0))
    link.command(0.1, 0.0)
    robot.kill(); robot.wait()
    wait_until(lambda: not link.healthy(), 3.0)
    time.sleep(2.5)                                        # two failed reconnects
    link.close()
    del link
    gc.collect()
    """
)


def test_link_errors_print_one_plain_line_each():
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    lines = out.stderr.splitlines()
    assert out.returncode == 0, out.stderr
    assert len(lines) == 3, out.stderr
    assert lines[0].startswith("open failed: cannot connect to tcp://127.0.0.1:1")
    assert lines[1].startswith("open failed: tcp://127.0.0.1:") and "no ARCOS session" in lines[1]
    assert lines[2].startswith(f"{lines[2].split(': ')[0]}: link lost: connection ")


@pytest.mark.parametrize(
    ("url", "says"),
    [
        ("serial:/dev/ttyUSB0", "did you mean serial:///dev/ttyUSB0?"),
        ("tcp://127.0.0.1", "expected tcp://HOST:PORT"),
        ("sim://", "a robot link is tcp://HOST:PORT"),
        ("mavlink+tcp://127.0.0.1:5760", "a robot link is tcp://HOST:PORT"),
    ],
)
def test_a_link_with_a_bad_url_is_refused_at_once(url, says):
    with pytest.raises(ValueError, match=says.replace("?", r"\?")):
        ArcosRobotLink(url)


def test_restarted_simulator_gets_the_robot_back_where_the_run_saw_it():
    """A simulator that restarts has the robot at its start pose; on reconnect the link puts it
    back at the last pose it reported, so the world and the run's log agree again."""
    import asyncio

    from sim.arcos_endpoint import ArcosSimulator, build_world
    from tests.arcos.conftest import wait_for

    where = (0.4, -0.3, math.radians(20))

    async def main():
        loop = asyncio.get_running_loop()
        sim = await ArcosSimulator(build_world(1), first_port=PORT + 1).start()
        link = ArcosRobotLink(sim.urls[0])
        try:
            await loop.run_in_executor(None, link.open, where)
            await sim.stop()  # the simulator goes away ...
            await wait_for(lambda: not link.healthy(), 2 * LINK_TIMEOUT)
            world = build_world(1)  # ... and comes back with the robot at its start (1, 0)
            sim = await ArcosSimulator(world, first_port=PORT + 1).start()
            await wait_for(link.healthy, 6.0)
            await wait_for(lambda: abs(link.pose()[0] - where[0]) < 0.01, 2.0)
            true = world.true_poses()[0]
            assert math.hypot(true[0] - where[0], true[1] - where[1]) < 0.01, true
            assert abs(true[2] - where[2]) < math.radians(1)
            x, y, th = link.pose()
            assert math.hypot(x - where[0], y - where[1]) < 0.01 and abs(th - where[2]) < 0.02
        finally:
            await loop.run_in_executor(None, link.close)
            await sim.stop()

    asyncio.run(main())
