"""`gcs run --distributed --host N=DEST`: agent N started through a real OpenSSH server.

The test runs its own sshd on 127.0.0.1 (a temporary host key, a client key of its own, public
keys only) and points the station's ssh client at it with GCS_SSH_COMMAND, never ~/.ssh. The
agent then runs in a fresh login session of the current user, as it would on a lab machine.
"""

from __future__ import annotations

import contextlib
import getpass
import json
import os
import select
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from gcs.logbook import read_log

GCS = [sys.executable, "-m", "gcs"]
SSHD = shutil.which("sshd") or next(
    (p for p in ("/usr/sbin/sshd", "/usr/local/sbin/sshd") if os.access(p, os.X_OK)), None
)
REMOTE_GCS = f"{shlex.quote(sys.executable)} -m gcs"
"""How the "remote" login shell finds this very gcs (an operator gives a venv's bin/gcs)."""

needs_sshd = pytest.mark.skipif(SSHD is None, reason="sshd not installed (Debian: openssh-server)")
needs_ssh = pytest.mark.skipif(shutil.which("ssh") is None, reason="no ssh client (openssh-client)")


class Sshd:
    def __init__(self, root: Path):
        self.root = root
        for name in ("host_key", "client_key"):
            subprocess.run(
                ["ssh-keygen", "-q", "-t", "ed25519", "-N", "", "-f", str(root / name)], check=True
            )
        (root / "authorized_keys").write_text((root / "client_key.pub").read_text())
        if os.geteuid() == 0:  # sshd run by root insists on its privilege-separation directory
            os.makedirs("/run/sshd", mode=0o755, exist_ok=True)
        self.port = _free_port()
        (root / "sshd_config").write_text(
            f"ListenAddress 127.0.0.1\nPort {self.port}\nHostKey {root / 'host_key'}\n"
            f"AuthorizedKeysFile {root / 'authorized_keys'}\nPasswordAuthentication no\n"
            f"KbdInteractiveAuthentication no\nStrictModes no\nUsePAM no\n"
            f"PidFile {root / 'sshd.pid'}\n"
        )
        host_key = (root / "host_key.pub").read_text().split()[:2]
        (root / "known_hosts").write_text(f"[127.0.0.1]:{self.port} {' '.join(host_key)}\n")
        self.proc = subprocess.Popen(
            [SSHD, "-D", "-e", "-f", str(root / "sshd_config")],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        self.log: list[str] = []
        listening = threading.Event()

        def read() -> None:
            for line in self.proc.stderr:
                self.log.append(line.rstrip())
                if "Server listening on" in line:
                    listening.set()

        threading.Thread(target=read, daemon=True).start()
        if not listening.wait(10.0):
            self.close()
            pytest.fail(f"sshd did not start: {self.log}")
        self.destination = f"ssh://{getpass.getuser()}@127.0.0.1:{self.port}"

    def env(self) -> dict[str, str]:
        """The station's environment: its ssh client uses our key and known_hosts only."""
        env = {k: v for k, v in os.environ.items() if k != "SSH_AUTH_SOCK"}
        env["GCS_SSH_COMMAND"] = shlex.join(
            ["ssh", "-F", "none", "-i", str(self.root / "client_key"), "-o", "IdentitiesOnly=yes",
             "-o", f"UserKnownHostsFile={self.root / 'known_hosts'}",
             "-o", "GlobalKnownHostsFile=/dev/null", "-o", "StrictHostKeyChecking=yes"]
        )  # fmt: skip
        return env

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)


@pytest.fixture(scope="module")
def sshd(tmp_path_factory):
    server = Sshd(tmp_path_factory.mktemp("sshd"))
    yield server
    server.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_run(tmp_path, env, *args, sim_port, zenoh_port, duration="2"):
    return subprocess.Popen(
        [*GCS, "run", "chapter2", "--duration", duration, "--distributed", "--logs",
         str(tmp_path), "--sim-port", str(sim_port), "--zenoh", f"tcp/127.0.0.1:{zenoh_port}",
         *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip


def run_name(first_line: str) -> str:
    return first_line.split(" run ")[1].split(";")[0]


def agents_of(run: str) -> list[int]:
    """Processes of this machine that are `gcs agent --run RUN` (local or under sshd)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                argv = (proc / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if b"agent" in argv and run.encode() in argv:
                pids.append(int(proc.name))
    return pids


def wait_gone(run: str, timeout: float) -> float:
    """Seconds until no agent of RUN is left (bounded)."""
    start = time.monotonic()
    while agents_of(run) and time.monotonic() - start < timeout:
        time.sleep(0.05)
    assert not agents_of(run), f"agents of {run} left behind: {agents_of(run)}"
    return time.monotonic() - start


@needs_sshd
def test_an_agent_started_over_ssh_runs_and_logs_as_a_local_one(tmp_path, sshd):
    local = start_run(tmp_path / "local", None, sim_port=28611, zenoh_port=28481)
    out_local, err_local = local.communicate(timeout=120)
    assert local.returncode == 0, err_local
    accepted = sum("Accepted publickey" in line for line in sshd.log)
    station = start_run(
        tmp_path / "ssh", sshd.env(), "--host", f"1={sshd.destination}",
        "--remote-gcs", REMOTE_GCS, sim_port=28621, zenoh_port=28482,
    )  # fmt: skip
    out, err = station.communicate(timeout=120)
    assert station.returncode == 0, err
    assert "Traceback" not in err, err
    assert sum("Accepted publickey" in line for line in sshd.log) == accepted + 1
    assert not agents_of(run_name(out.splitlines()[0]))  # the remote agent ended with the run
    assert "all 4 agents placed their robots" in err
    # The same run folder as the all-local run: files, columns, one row per tick.
    here, there = Path(out.splitlines()[-1]), Path(out_local.splitlines()[-1])
    assert sorted(p.name for p in here.iterdir()) == sorted(p.name for p in there.iterdir())
    meta = json.loads((here / "metadata.json").read_text())
    assert meta["hosts"] == {"1": sshd.destination}
    for robot in range(1, 5):
        log, ref = read_log(here / f"robot{robot}.txt"), read_log(there / f"robot{robot}.txt")
        assert list(log) == list(ref) and len(log["t"]) == len(ref["t"]) == 20
        assert log["link"].mean() >= 0.9  # a loaded machine may lose a message or two
        dx, dy = log["x"][-1] - ref["x"][-1], log["y"][-1] - ref["y"][-1]
        print(f"robot {robot}: link {log['link'].mean():.2f}, {dx:+.4f} {dy:+.4f} m from local")
        assert abs(dx) < 0.1 and abs(dy) < 0.1  # real time: the same path, to a few cm
    assert (read_log(here / "robot1.txt")["v"] != 0).any()  # robot 1 moved on its agent's orders


@needs_sshd
def test_stopping_the_station_hangs_up_the_remote_agent(tmp_path, sshd):
    station, run = start_remote_run(tmp_path, sshd, sim_port=28631, zenoh_port=28483)
    try:
        wait_placed(station)
        assert len(agents_of(run)) == 4
        station.send_signal(signal.SIGTERM)
        station.communicate(timeout=30)
    finally:
        station.kill()
        station.wait()
    assert station.returncode == 128 + signal.SIGTERM
    # SIGHUP through the pseudo-terminal at once, well before the agent's 5 s silence timeout.
    gone = wait_gone(run, timeout=10.0)
    print(f"the remote agent ended {gone:.2f} s after the station")
    assert gone < 2.0, f"the remote agent outlived the station by {gone:.1f} s"


def cmdline(pid: int) -> bytes:
    """The process's argv, NUL-separated; b"" once it has ended."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def exits_within(pid: int, timeout: float) -> bool:
    """Whether the process (not ours to wait for) ends within timeout s (Linux pidfd)."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return True
    try:
        return bool(select.select([fd], [], [], timeout)[0])
    finally:
        os.close(fd)


def start_remote_run(tmp_path, sshd, sim_port: int, zenoh_port: int):
    """A 60 s run whose agent 1 starts over the test's sshd: (station, its run name)."""
    station = start_run(
        tmp_path, sshd.env(), "--host", f"1={sshd.destination}", "--remote-gcs", REMOTE_GCS,
        sim_port=sim_port, zenoh_port=zenoh_port, duration="60",
    )  # fmt: skip
    return station, run_name(station.stdout.readline())


def wait_placed(station) -> None:
    """Read the station's stderr until every agent has placed its robot."""
    for line in station.stderr:
        if "placed their robots" in line:
            return


def children(pid: int) -> list[int]:
    text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    return [int(c) for c in text.split()]


@pytest.mark.slow
@needs_sshd
def test_a_station_killed_outright_leaves_no_remote_agent(tmp_path, sshd):
    station, run = start_remote_run(tmp_path, sshd, sim_port=28651, zenoh_port=28485)
    started = []
    try:
        wait_placed(station)
        started = children(station.pid)  # gcs sim, the local agents and the ssh client
        sims = [p for p in started if b"sim" in cmdline(p).split(b"\0")]
        station.kill()
        station.wait()
        # No hang-up reaches the agent (its ssh client lives on): it stops on the schedule's
        # silence, as the local agents do, and its session ends with it.
        gone = wait_gone(run, timeout=15.0)
        print(f"the agents ended {gone:.2f} s after the station was killed")
        # `gcs sim` reads the station's pipe to its end: it stops at once, freeing its ports.
        assert len(sims) == 1 and exits_within(sims[0], 10.0)
    finally:
        for pid in started:  # should the simulator not have stopped, end it here
            if b"sim" in cmdline(pid).split(b"\0"):
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGTERM)


@needs_ssh
def test_a_host_ssh_cannot_reach_is_one_line_and_a_failed_run(tmp_path):
    with socket.socket() as closed:  # bound, never listening: connections are refused
        closed.bind(("127.0.0.1", 0))
        dest = f"ssh://nobody@127.0.0.1:{closed.getsockname()[1]}"
        env = {k: v for k, v in os.environ.items() if k != "SSH_AUTH_SOCK"}
        env["GCS_SSH_COMMAND"] = "ssh -F none -o UserKnownHostsFile=/dev/null"
        station = start_run(
            tmp_path, env, "--host", f"1={dest}", sim_port=28641, zenoh_port=28484, duration="5"
        )
        out, err = station.communicate(timeout=60)
    assert station.returncode == 1, (out, err)
    assert "Traceback" not in err, err
    about = [line for line in err.splitlines() if dest in line]
    assert len(about) == 1, err
    assert about[0].startswith(f"agent 1 on {dest}: the ssh session ended (status 255)")
    assert "Connection refused" in about[0]
    assert "stopped early" in out
    assert not agents_of(run_name(out.splitlines()[0]))


def test_a_host_that_would_be_an_ssh_option_is_refused():
    result = subprocess.run(
        [*GCS, "run", "chapter2", "--distributed", "--host", "1=-oProxyCommand=touch x"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2
    assert result.stderr == (
        "gcs: error: --host: expected N=USER@HOST, found '1=-oProxyCommand=touch x'\n"
    )
