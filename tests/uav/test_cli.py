"""`gcs uav` command line: exit statuses, waypoint files, telemetry log path."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gcs.cli import main
from tests.cli.conftest import call, printed_options
from tests.uav.processes import GCS, commbox_sim, follow_args


def run(capsys, *argv):
    code = main(["uav", *argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def follow(capsys, logs, duration: float):
    """`gcs uav follow` in this process, aircraft 2 behind aircraft 1 of the lock-step sim."""
    code = main(follow_args("sim://?state=airborne", logs, duration))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_help_for_every_operation(capsys):
    import pytest

    for op in (
        "zero-pressure",
        "check-sensors",
        "failsafe",
        "home",
        "takeoff",
        "land",
        "loiter",
        "nav",
        "manual",
        "rc",
        "upload",
        "download",
        "telemetry",
    ):
        with pytest.raises(SystemExit) as e:
            main(["uav", op, "--help"])
        assert e.value.code == 0
        assert "usage" in capsys.readouterr().out


def test_exit_status_success_refusal_bad_input(capsys, tmp_path):
    code, out, _ = run(capsys, "--link", "sim://?state=ready", "check-sensors")
    assert code == 0 and "all sensors good" in out and "gyros" in out
    code, out, _ = run(capsys, "--link", "sim://", "check-sensors")
    assert code == 1 and "zeroed" in out
    code, out, _ = run(capsys, "--link", "sim://", "takeoff")
    assert code == 1 and "GPS home" in out
    code, out, _ = run(capsys, "--link", "sim://?state=ready", "takeoff", "--alt", "70")
    assert code == 0 and "taking off" in out
    code, _, err = run(capsys, "--link", "sim://?bogus=1", "home")
    assert code == 2 and "unknown sim:// option" in err
    code, _, err = run(capsys, "--link", "tcp://127.0.0.1:1", "home")
    assert code == 2 and "cannot connect" in err
    bad = tmp_path / "bad.txt"
    bad.write_text("% alt airspeed lat lon radius\n50 13 40.2 -111.6\n")
    code, _, err = run(capsys, "--link", "sim://?state=airborne", "upload", str(bad))
    assert code == 2 and "bad.txt:2" in err


def test_upload_download_files(capsys, tmp_path):
    wp = tmp_path / "plan.txt"
    wp.write_text(
        "% a plan\n% alt airspeed lat lon radius\n"
        "60 13 40.2350 -111.6585 30\n70 14 40.2350 -111.6560 30\n65 13.5 40.2338 -111.6560 25\n"
    )
    code, out, _ = run(capsys, "--link", "sim://?state=airborne", "upload", str(wp))
    assert code == 0 and "3 waypoints uploaded" in out
    # a fresh sim has no list: download gives an empty but valid file
    dl = tmp_path / "down.txt"
    code, out, _ = run(capsys, "--link", "sim://?state=airborne", "download", str(dl))
    assert code == 0 and "0 waypoints" in out and dl.exists()
    code, out, _ = run(capsys, "--link", "sim://?state=airborne", "nav")
    assert code == 1 and "without waypoints" in out


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_waypoint_files_that_cannot_be_read_are_refused_at_once(capsys, tmp_path):
    """A FIFO, /dev/zero, a folder or an oversized file (issue 16 item 12 for waypoint lists:
    `upload /dev/zero` ran out of memory, a FIFO hung): exit 2 and one message, unread."""
    import os

    fifo = tmp_path / "plan.fifo"
    os.mkfifo(fifo)
    big = tmp_path / "big.txt"
    with big.open("wb") as f:
        f.truncate(2 * 1024 * 1024)
    for path in (fifo, "/dev/zero", tmp_path, big):
        code, _, err = run(capsys, "--link", "sim://?state=airborne", "upload", str(path))
        assert code == 2, (path, err)
        assert str(path) in _one_line(err)
        code, _, err = run(
            capsys, "--link", "sim://?state=airborne", "--logs", str(tmp_path / "logs"),
            "follow", "--leader", "1", "--follower", "2", "--leader-plan", str(path),
        )  # fmt: skip
        assert code == 2 and str(path) in _one_line(err), (path, err)


def test_waypoint_file_with_a_bom_and_form_feeds_names_the_right_line(capsys, tmp_path):
    wp = tmp_path / "plan.txt"
    wp.write_bytes(
        b"\xef\xbb\xbf% alt airspeed lat lon radius\n60 13 40.2350 -111.6585 30\n\f \v\n"
        b"70 14 40.2350 -111.6560 30\n"
    )
    code, out, err = run(capsys, "--link", "sim://?state=airborne", "upload", str(wp))
    assert code == 0 and "2 waypoints uploaded" in out, err
    wp.write_bytes(wp.read_bytes() + b"65 x 40.2338 -111.6560 25\n")
    code, _, err = run(capsys, "--link", "sim://?state=airborne", "upload", str(wp))
    assert code == 2 and "plan.txt:5:" in _one_line(err)


def test_download_to_a_place_that_cannot_be_written_is_refused_first(capsys, tmp_path):
    import os

    fifo = tmp_path / "down.fifo"
    os.mkfifo(fifo)
    for path in (fifo, tmp_path, tmp_path / "missing" / "down.txt", "/proc/1/down.txt"):
        code, out, err = run(capsys, "--link", "sim://?state=airborne", "download", str(path))
        assert code == 2 and str(path) in _one_line(err), (path, err)
        assert "downloaded" not in out


def test_telemetry_prints_log_path_last(capsys, tmp_path):
    code, out, _ = run(
        capsys,
        "--link",
        "sim://?state=airborne",
        "--addr",
        "2",
        "telemetry",
        "--seconds",
        "5",
        "--logs",
        str(tmp_path),
    )
    assert code == 0
    path = Path(out.strip().splitlines()[-1])
    assert path.exists() and path.parent.parent == tmp_path
    data = np.loadtxt(path, comments="%")
    assert 9 <= len(data) <= 11


OPERATIONS = (
    "zero-pressure",
    "check-sensors",
    "status",
    "failsafe",
    "home",
    "takeoff",
    "land",
    "loiter",
    "nav",
    "manual",
    "rc",
    "upload",
    "download",
    "follow",
    "telemetry",
)


def test_every_option_has_help_stating_its_default(capsys):
    checked = 0
    for argv in [(), *((op,) for op in OPERATIONS)]:
        for opt, _, text in printed_options(capsys, "uav", *argv):
            if opt == "--help":
                continue
            assert "default" in text or "required" in text, (argv, opt, text)
            checked += 1
    assert checked >= 35


def test_status_prints_one_aircraft(capsys):
    code, out, _ = run(capsys, "--link", "sim://?state=airborne", "--addr", "2", "status")
    assert code == 0
    assert "aircraft 2: mode loiter, airborne" in out
    assert "lat 40." in out and "battery" in out and "failsafes none fired" in out
    assert "link      ok" in out


def test_follow_reports_progress_and_a_summary_without_nan(capsys, tmp_path):
    code, out, _ = follow(capsys, tmp_path, 25)
    assert code == 0, out
    lines = out.splitlines()
    assert any(ln.startswith("t ") and "waypoints" in ln for ln in lines)  # progress, piped
    summary = "\n".join(lines[-4:])
    assert "station-keeping error: RMS" in summary and "worst" in summary
    assert "minimum separation:" in summary and "waypoints acknowledged:" in summary
    assert "nan" not in out.lower()
    assert Path(lines[-1]).is_dir()


def test_follow_interrupted_cleans_up(capsys, tmp_path, monkeypatch):
    """Ctrl-C (or SIGTERM/SIGHUP as gcs.commands.common.Interrupted) mid-follow: the
    follower told to loiter, the summary printed, the logs whole, exit 130."""
    from gcs.uav.station import UavStation

    calls = {"n": 0}
    real = UavStation.run_for

    def run_for(self, seconds):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(self, seconds)

    monkeypatch.setattr(UavStation, "run_for", run_for)
    code, out, _ = follow(capsys, tmp_path, 100)
    assert code == 130
    assert "interrupted" in out and "waypoints acknowledged" in out
    (folder,) = tmp_path.iterdir()
    for f in folder.glob("*.txt"):
        data = np.loadtxt(f, comments="%")
        assert data.size > 0, f.name
    assert "follower disabled: interrupted by SIGINT" in (folder / "events.log").read_text()


def test_every_log_of_a_uav_run_loads_with_numpy(capsys, tmp_path):
    code, out, _ = follow(capsys, tmp_path, 5)
    assert code == 0, out
    (folder,) = tmp_path.iterdir()
    txt = sorted(folder.glob("*.txt"))
    assert len(txt) == 3 and (folder / "events.log").exists()
    for f in txt:
        assert np.loadtxt(f, comments="%").size > 0
    # the run lists by name and exports (issue 12 item 12)
    assert main(["logs", "list", "--logs", str(tmp_path)]) == 0
    listed = capsys.readouterr().out
    assert "follow1-2" in listed and "  ?  " not in listed
    assert main(["logs", "export", str(folder), "--mat"]) == 0
    assert list(folder.glob("*.mat"))
    meta = json.loads((folder / "metadata.json").read_text())
    assert meta["kind"] == "uav" and meta["duration"] > 5 and meta["link_events"] == []


def test_telemetry_exits_nonzero_when_the_link_died(capsys, tmp_path):
    import threading

    with commbox_sim(1) as (proc, url):
        threading.Timer(1.0, proc.kill).start()
        code, out, _ = run(
            capsys, "--link", url, "telemetry", "--seconds", "4", "--logs", str(tmp_path / "logs")
        )
    assert code == 1 and "LINK LOST" in out
    assert Path(out.strip().splitlines()[-1]).exists()


def test_follow_progress_is_one_line_rewritten_on_a_terminal(tmp_path):
    import os
    import pty
    import subprocess

    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [*GCS, *follow_args("sim://?state=airborne", tmp_path, 6)],
        stdout=slave,
        stderr=slave,
        env={**os.environ, "PYTHONPATH": os.getcwd()},
    )
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(60)
    os.close(master)
    out = b"".join(chunks).decode()
    assert proc.returncode == 0, out
    assert out.count("\r\x1b[K") >= 3  # the progress line rewritten in place, once a second
    assert "station-keeping error: RMS" in out and "nan" not in out.lower()


def test_logs_folder_that_cannot_be_made_is_refused_first(capsys, tmp_path):
    """`--logs` a file, under a file or a name too long: exit 2 and one line naming it, at
    either place the option is given (it ended in a traceback after the link was open)."""
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    for logs in (a_file, a_file / "runs", tmp_path / ("n" * 300)):
        for argv in (
            ["--logs", str(logs), "telemetry", "--seconds", "1"],
            ["telemetry", "--seconds", "1", "--logs", str(logs)],
            ["follow", "--leader", "1", "--follower", "2", "--logs", str(logs)],
        ):
            code, _, err = call(capsys, "uav", "--link", "sim://?state=airborne", *argv)
            assert code == 2, (argv, err)
            assert "--logs" in _one_line(err)
