"""Issue 12 item 14 and issue 16 item 9: Ctrl-C, SIGTERM and SIGHUP stop `gcs run --realtime`
and `gcs sim` cleanly: no traceback, a summary, whole logs, exit status 128 + signal."""

from __future__ import annotations

import json
import signal
import subprocess
import threading

import pytest

from tests.cli.conftest import gcs_command, load_whole


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*gcs_command(), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def wait_for_line(stream, words: str, timeout: float = 30) -> str:
    """Read `stream` until a line holding `words` (the event the test waits for)."""
    found: list[str] = []
    done = threading.Event()

    def read() -> None:
        for line in stream:
            if words in line:
                found.append(line)
                break
        done.set()

    threading.Thread(target=read, daemon=True).start()
    assert done.wait(timeout) and found, f"no line with {words!r}"
    return found[0]


STOPS = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP]


@pytest.mark.parametrize("signum", STOPS, ids=lambda s: signal.Signals(s).name)
def test_realtime_run_stops_cleanly(tmp_path, signum):
    proc = start("run", "chapter2", "--realtime", "--logs", str(tmp_path))
    wait_for_line(proc.stderr, "stage 1")  # the first progress line: ticks are running
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signum, err
    assert "Traceback" not in err and "Error" not in err, err
    name = signal.Signals(signum).name
    assert f"stopped early: stopped by {name}" in out
    run_dir = tmp_path / out.strip().splitlines()[-1].split("/")[-1]
    assert run_dir.is_dir()
    for number in (1, 2, 3, 4):
        rows = load_whole(run_dir / f"robot{number}.txt")
        assert len(rows) >= 1
    json.loads((run_dir / "metadata.json").read_text())


@pytest.mark.parametrize("signum", STOPS, ids=lambda s: signal.Signals(s).name)
def test_sim_stops_cleanly(signum):
    proc = start("sim", "--robots", "1", "--port", "0")
    wait_for_line(proc.stdout, "robot 1:")
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signum, err
    assert "Traceback" not in err
    assert f"stopped by {signal.Signals(signum).name}" in err
