"""Issue 12 item 6 (run): a wall-clock `gcs run` shows progress and ends with a summary that
says what happened to the links; a degraded run exits 3; "nan" never appears."""

from __future__ import annotations

import os
import pty
import signal
import subprocess

from tests.cli.conftest import gcs, gcs_command
from tests.cli.test_signals import start, wait_for_line


def test_piped_progress_is_plain_lines(tmp_path):
    out = gcs("run", "chapter2", "--realtime", "--duration", "0.5", "--logs", str(tmp_path))
    assert out.returncode == 0, out.stderr
    progress = [line for line in out.stderr.splitlines() if "stage 1" in line]
    assert progress and progress[0].startswith("t ") and "of 0.5 s" in progress[0]
    assert "\r" not in out.stderr and "\x1b" not in out.stderr


def test_progress_on_a_terminal_is_one_line_rewritten(tmp_path):
    main_fd, term_fd = pty.openpty()
    proc = subprocess.Popen(
        [
            *gcs_command(),
            "run",
            "chapter2",
            "--realtime",
            "--duration",
            "0.6",
            "--logs",
            str(tmp_path),
        ],
        stdout=subprocess.PIPE,
        stderr=term_fd,
        text=True,
    )
    os.close(term_fd)
    seen = b""
    while True:
        try:
            chunk = os.read(main_fd, 4096)
        except OSError:  # the terminal closed with the process
            break
        if not chunk:
            break
        seen += chunk
    proc.communicate(timeout=30)
    os.close(main_fd)
    assert proc.returncode == 0
    assert b"\r\x1b[Kt " in seen and b"stage 1" in seen
    assert seen.endswith(b"\r\x1b[K")  # the progress line is cleared at the end


def test_summary_says_n_a_and_why_never_nan(tmp_path):
    out = gcs("run", "oscillator", "--duration", "2", "--logs", str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert "nan" not in out.stdout.lower()
    assert "worst virtual-centre estimate error: n/a (no robot estimated" in out.stdout


def test_a_lost_link_is_reported_and_exits_3(tmp_path):
    sim = start("sim", "--robots", "1", "--port", "0")
    url = wait_for_line(sim.stdout, "robot 1:").split(": ", 1)[1].strip()
    run = start(
        "run", "chapter2", "--robot", f"1={url}", "--duration", "3", "--logs", str(tmp_path)
    )
    wait_for_line(run.stderr, "stage 1")
    sim.send_signal(signal.SIGKILL)
    sim.communicate(timeout=10)
    out, err = run.communicate(timeout=60)
    assert run.returncode == 3, err
    assert "links: 1 lost" in out and "robot 1 lost at" in out and "Traceback" not in err
