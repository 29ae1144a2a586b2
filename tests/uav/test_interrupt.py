"""`gcs uav` stops cleanly on Ctrl-C and says promptly when its link died (issues 12, 16)."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from gcs.cli import main
from tests.uav.processes import ENV, GCS, commbox_sim, follow_args


@pytest.mark.parametrize(
    "signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: signal.Signals(s).name
)
def test_a_stop_signal_mid_follow_leaves_whole_logs_and_a_summary(tmp_path, signum):
    """Issue 12 item 14, issue 16 item 9: exit 128 + signal, the follower told to loiter, the
    summary, whole logs, the early stop in metadata.json (before: SIGTERM killed it with no
    summary and the buffered rows lost)."""
    proc = subprocess.Popen(
        [*GCS, *follow_args("sim://?state=airborne", tmp_path, 3000)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=ENV,
    )
    lines = []
    try:
        for line in proc.stdout:  # type: ignore[union-attr]
            lines.append(line)
            if line.startswith("t ") and "waypoints" in line:
                break
        proc.send_signal(signum)
        rest, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    out = "".join(lines) + rest
    assert proc.returncode == 128 + signum, out
    assert "Traceback" not in out and "interrupted" in out
    assert "station-keeping error:" in out and "waypoints acknowledged:" in out
    folder = Path(out.strip().splitlines()[-1])
    assert folder.is_dir()
    for f in folder.glob("*.txt"):
        assert f.read_text().endswith("\n")
        assert np.loadtxt(f, comments="%").size > 0, f.name
    name = signal.Signals(signum).name
    assert f"follower disabled: interrupted by {name}" in (folder / "events.log").read_text()
    meta = json.loads((folder / "metadata.json").read_text())
    assert meta["stopped_early"] is True
    assert meta["stop_reason"] == f"interrupted by {signal.Signals(signum).name}"


def test_follow_whose_link_died_says_so_promptly(capsys, tmp_path):
    import threading

    with commbox_sim(2) as (sim, url):
        threading.Timer(4.0, sim.kill).start()  # dies during the take-off climb
        t0 = time.monotonic()
        code = main(follow_args(url, tmp_path, 60))
        took = time.monotonic() - t0
    out = capsys.readouterr().out
    assert code == 1 and "link" in out.lower() and "did not reach" not in out
    assert took < 4.0 + 10.0, took


def _under_fsize(args: list[str], limit: int) -> subprocess.CompletedProcess:
    import resource

    def limit_size() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run(
        [*GCS, *args], preexec_fn=limit_size, capture_output=True, text=True, env=ENV, timeout=120
    )


@pytest.mark.parametrize("operation", ["follow", "telemetry"])
def test_a_uav_run_that_cannot_write_its_logs_stops_and_says_why(tmp_path, operation):
    """Issue 16 item 10 for `gcs uav`: under a file-size limit `telemetry` went on, said
    "6000 lines" of a log holding 143 and exited 0; `follow` flew on and ended in a traceback
    with its metadata never finished. Now: stopped, one line why, exit 1, logs whole, the
    early stop in metadata.json, the follower told to loiter."""
    if operation == "follow":
        args = follow_args("sim://?state=airborne", tmp_path, 3000)
    else:
        args = ["uav", "--link", "sim://?state=airborne", "--logs", str(tmp_path), "telemetry",
                "--seconds", "3000"]  # fmt: skip
    out = _under_fsize(args, 16 * 1024)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "Traceback" not in out.stderr, out.stderr
    stopped = [ln for ln in out.stdout.splitlines() if "STOPPED" in ln]
    assert len(stopped) == 1 and "cannot write the log" in stopped[0], out.stdout
    assert "lines in" not in out.stdout  # no count of lines that never reached the file
    (folder,) = tmp_path.iterdir()
    for f in folder.glob("*.txt"):
        assert f.read_text().endswith("\n"), f.name
        assert np.loadtxt(f, comments="%", ndmin=2).size > 0, f.name
    meta = json.loads((folder / "metadata.json").read_text())
    assert meta["stopped_early"] is True and "cannot write the log" in meta["stop_reason"]
    assert meta["duration"] < 3000
    if operation == "follow":
        events = (folder / "events.log").read_text()  # why, not "by the operator"
        assert "follower disabled: " in events and "cannot write the log" in events
