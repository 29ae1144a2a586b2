"""`gcs uav` stops cleanly on Ctrl-C and says promptly when its link died (issues 12, 16)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from gcs.cli import main

ENV = {**os.environ, "PYTHONPATH": os.getcwd(), "PYTHONUNBUFFERED": "1"}


def test_sigint_mid_follow_leaves_whole_logs_and_a_summary(tmp_path):
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcs",
            "uav",
            "--link",
            "sim://?state=airborne",
            "--logs",
            str(tmp_path),
            "follow",
            "--leader",
            "1",
            "--follower",
            "2",
            "--duration",
            "3000",
        ],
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
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    out = "".join(lines) + rest
    assert proc.returncode == 130, out
    assert "Traceback" not in out and "interrupted" in out
    assert "station-keeping error:" in out and "waypoints acknowledged:" in out
    folder = Path(out.strip().splitlines()[-1])
    assert folder.is_dir()
    for f in folder.glob("*.txt"):
        assert f.read_text().endswith("\n")
        assert np.loadtxt(f, comments="%").size > 0, f.name
    assert "follower disabled by the operator" in (folder / "events.log").read_text()


def test_follow_whose_link_died_says_so_promptly(capsys, tmp_path):
    port = 22413
    sim = subprocess.Popen(
        [sys.executable, "-m", "gcs", "sim", "--aircraft", "2", "--commbox-port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=ENV,
    )
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), 0.2).close()
                break
            except OSError:
                time.sleep(0.1)
        import threading

        threading.Timer(4.0, sim.kill).start()  # dies during the take-off climb
        t0 = time.monotonic()
        code = main(
            [
                "uav",
                "--link",
                f"tcp://127.0.0.1:{port}",
                "--logs",
                str(tmp_path),
                "follow",
                "--leader",
                "1",
                "--follower",
                "2",
                "--duration",
                "60",
            ]
        )
        took = time.monotonic() - t0
    finally:
        sim.kill()
        sim.wait(5)
    out = capsys.readouterr().out
    assert code == 1 and "link" in out.lower() and "did not reach" not in out
    assert took < 4.0 + 10.0, took
