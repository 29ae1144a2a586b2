"""Distributed runs: real `gcs agent` processes, a real `gcs sim`, Zenoh on 127.0.0.1."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gcs.logbook import read_log

HERE = Path(__file__).parent
GCS = [sys.executable, "-m", "gcs"]


def start_run(tmp_path, *args, sim_port, zenoh_port):
    return subprocess.Popen(
        [*GCS, "run", *args, "--distributed", "--logs", str(tmp_path),
         "--sim-port", str(sim_port), "--zenoh", f"tcp/127.0.0.1:{zenoh_port}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def run_folder(stdout: str) -> Path:
    return Path(stdout.strip().splitlines()[-1])


def test_a_client_of_its_own_decodes_the_documented_key_space(tmp_path):
    station = start_run(tmp_path, "chapter2", "--duration", "3", sim_port=28201, zenoh_port=28451)
    observer = subprocess.run(
        [sys.executable, str(HERE / "observer.py"), "tcp/127.0.0.1:28451", "120"],
        capture_output=True, text=True, timeout=150,
    )  # fmt: skip
    out, err = station.communicate(timeout=60)
    assert station.returncode == 0, err
    seen = json.loads(observer.stdout)
    robots = [f"gcs/<run>/agent/<N>/{what}" for what in ("msg", "status")]
    assert set(seen) == {"gcs/<run>/schedule", "gcs/<run>/reference", *robots}
    sched = seen["gcs/<run>/schedule"]["last"]["fields"]
    assert sched["matrix"]["shape"] == [5, 5] and sched["codes"]["shape"] == [5]
    assert sched["last"]["values"] == [1.0]
    assert seen["gcs/<run>/reference"]["last"]["fields"]["vc"]["shape"] == [3]
    assert seen["gcs/<run>/agent/<N>/msg"]["count"] >= 4 * 25  # 4 agents run, 30 ticks
    # What the observer decoded is what the station logged: the last message of the run.
    last = seen["gcs/<run>/agent/<N>/msg"]["last"]
    log = read_log(run_folder(out) / f"robot{last['robot']}.txt")
    row = np.flatnonzero(np.isclose(log["t"], last["t"]))
    assert row.size == 1
    np.testing.assert_allclose(
        [log["x"][row[0]], log["y"][row[0]]], last["fields"]["pose"]["values"][:2]
    )


def _agents_by_hand(tmp_path, experiment, duration, sim_port, zenoh_port):
    """The station with --agents external, the simulator and one process per agent."""
    sim = subprocess.Popen([*GCS, "sim", "--robots", "4", "--port", str(sim_port)])
    station = subprocess.Popen(
        [*GCS, "run", experiment, "--duration", str(duration), "--distributed",
         "--agents", "external", "--logs", str(tmp_path), "--zenoh",
         f"tcp/127.0.0.1:{zenoh_port}", "--sim-port", str(sim_port)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    commands = []
    while len(commands) < 4:
        line = station.stdout.readline()
        assert line, station.stderr.read()
        if line.startswith("  gcs agent"):
            commands.append(shlex.split(line)[1:])
    agents = {i + 1: subprocess.Popen([*GCS, *cmd]) for i, cmd in enumerate(commands)}
    return sim, station, agents, commands


@pytest.mark.slow
def test_a_killed_agent_is_counted_out_and_back_in(tmp_path):
    sim, station, agents, commands = _agents_by_hand(
        tmp_path, "dynamic_membership", 16, sim_port=28211, zenoh_port=28452
    )
    try:
        # Kill agent 2 once the run is 3 s in (its log has rows), restart it 5 s later.
        events = []
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = station.stderr.readline()
            events.append(line)
            if "placed their robots" in line:
                break
        time.sleep(3.0)
        os.kill(agents[2].pid, signal.SIGKILL)
        agents[2].wait()
        time.sleep(5.0)
        agents[2] = subprocess.Popen([*GCS, *commands[1]])
        out, err = station.communicate(timeout=120)
        assert station.returncode == 0, err
    finally:
        for proc in [*agents.values(), sim]:
            proc.terminate()
            proc.wait(10)
    folder = run_folder(out)
    r1, r2 = read_log(folder / "robot1.txt"), read_log(folder / "robot2.txt")
    gone = (r2["link"] == 0) & (r2["t"] > 1.0)
    assert gone.any() and not gone[-30:].any()  # silent for a while, back by the end
    t_gone, t_back = r2["t"][gone][0], r2["t"][gone][-1]
    # The restarted agent's robot resumes where the station last saw it (its odometry had
    # restarted at the origin with its new connection).
    before, after = np.flatnonzero(r2["t"] < t_gone)[-1], np.flatnonzero(r2["t"] > t_back)[0]
    jump = np.hypot(r2["x"][after] - r2["x"][before], r2["y"][after] - r2["y"][before])
    assert jump < 0.1, (r2["x"][[before, after]], r2["y"][[before, after]])
    team = r1["team"]
    during = (r1["t"] > t_gone) & (r1["t"] < t_back)
    assert np.nanmax(team[r1["t"] < t_gone]) == 3  # robots 1-3 (robot 4 is not connected)
    # Robot 2 counted out (a loaded machine may lose a tick of robot 3's messages too).
    assert np.median(team[during]) == 2
    assert team[-1] == 3  # and back in
    out_tick = np.flatnonzero((r1["t"] > t_gone) & (team == 2))[0]
    back_tick = np.flatnonzero((r1["t"] > t_back) & (team == 3))[0]
    print(
        f"counted out {r1['t'][out_tick] - t_gone:.1f} s after the last message; "
        f"back in {r1['t'][back_tick] - t_back:.1f} s after the first new one"
    )
    assert "agent 2 silent" in (folder / "events.log").read_text()
