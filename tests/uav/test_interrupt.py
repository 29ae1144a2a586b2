"""`gcs uav` stops cleanly on Ctrl-C and says promptly when its link died (issues 12, 16)."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import numpy as np

from gcs.cli import main
from tests.uav.processes import ENV, GCS, commbox_sim, follow_args


def test_sigint_mid_follow_leaves_whole_logs_and_a_summary(tmp_path):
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
    import threading

    with commbox_sim(2) as (sim, url):
        threading.Timer(4.0, sim.kill).start()  # dies during the take-off climb
        t0 = time.monotonic()
        code = main(follow_args(url, tmp_path, 60))
        took = time.monotonic() - t0
    out = capsys.readouterr().out
    assert code == 1 and "link" in out.lower() and "did not reach" not in out
    assert took < 4.0 + 10.0, took
