"""The log writers: whole lines only, at any team size, whatever the disk does.

Rows are written by the run's own thread, each flush opening and closing its file, so a run
needs no descriptor per robot; a write that fails is cut back to the last whole line.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs.logbook.team import read_team
from gcs.logbook.writer import LogWriteError, LogWriter, TeamLogWriter

GCS = [sys.executable, "-m", "gcs"]


def _limit(kind: int, value: int):
    return lambda: resource.setrlimit(kind, (value, value))


def _python_under_fsize(script: str, limit: int) -> subprocess.CompletedProcess:
    """`python -c script` with RLIMIT_FSIZE at `limit` bytes."""
    return subprocess.run(
        [sys.executable, "-c", script],
        preexec_fn=_limit(resource.RLIMIT_FSIZE, limit),
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_team_writer_rows_reach_their_files_in_order(tmp_path):
    team = TeamLogWriter([tmp_path / f"r{i}.txt" for i in range(3)], ["a", "b"], ["x"])
    blocks = np.arange(60.0).reshape(10, 3, 2)
    blocks[4, 1, 0] = np.nan
    for block in blocks:
        team.write_block(block)
    team.close()
    for i in range(3):
        data = np.loadtxt(tmp_path / f"r{i}.txt", comments="%")
        np.testing.assert_array_equal(data, blocks[:, i], strict=False)
    assert "NaN" in (tmp_path / "r1.txt").read_text()


@pytest.mark.skipif(sys.platform == "win32", reason="RLIMIT_FSIZE is POSIX")
def test_a_file_size_limit_leaves_whole_lines(tmp_path):
    """Writes past RLIMIT_FSIZE fail part-way: the file keeps every whole line that fitted,
    is cut after the last one, and the error names the file."""
    script = (
        "import numpy as np, sys\n"
        "from gcs.logbook.writer import LogWriter, LogWriteError\n"
        f"log = LogWriter({str(tmp_path / 'a.txt')!r}, ['t', 'x'], buffer_rows=700)\n"
        "try:\n"
        "    for k in range(100000):\n"
        "        log.write_row([k * 0.1, np.pi * k])\n"
        "except LogWriteError as exc:\n"
        "    print(exc)\n"
    )
    out = _python_under_fsize(script, 20_000)
    assert "a.txt: cannot write the log (File too large)" in out.stdout, out.stderr
    raw = (tmp_path / "a.txt").read_bytes()
    longest = max(len(line) + 1 for line in raw.splitlines())
    assert raw.endswith(b"\n") and 20_000 - longest < len(raw) <= 20_000  # lines up to the limit
    data = np.loadtxt(tmp_path / "a.txt", comments="%")
    np.testing.assert_allclose(data[:, 1], np.pi * np.arange(len(data)), rtol=1e-8)


def test_a_failed_write_raises_once_and_the_writer_goes_on(tmp_path):
    log = LogWriter(tmp_path / "a.txt", ["t"], flush_interval=0.0)
    log.write_row([1.0])
    (tmp_path / "a.txt").unlink()
    (tmp_path / "a.txt").mkdir()  # the path is now a folder: opening it fails
    with pytest.raises(LogWriteError, match="a.txt: cannot open the log"):
        log.write_row([2.0])


def _fsize_run(tmp_path: Path, limit: int, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*GCS, "run", *args, "--logs", str(tmp_path)],
        preexec_fn=_limit(resource.RLIMIT_FSIZE, limit),
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.skipif(sys.platform == "win32", reason="RLIMIT_FSIZE is POSIX")
def test_a_run_that_cannot_write_stops_and_says_why(tmp_path):
    out = _fsize_run(tmp_path, 100_000, "chapter2")  # a robot log of 90 s is ~190 kB
    (run,) = tmp_path.iterdir()
    reason = [line for line in out.stdout.splitlines() if "cannot write the log" in line]
    assert len(reason) == 1 and "File too large" in reason[0], out.stdout + out.stderr
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["stopped_early"] is True and "cannot write" in meta["stop_reason"]
    assert 0 < meta["actual_duration_s"] < 90
    robots = sorted(run.glob("robot*.txt"))
    assert len(robots) == 4
    for path in run.glob("*.txt"):
        raw = path.read_bytes()
        assert raw.endswith(b"\n") and len(raw) <= 100_000
        assert len(np.loadtxt(path, comments="%", ndmin=2)) < 900
    for path in robots:  # every row that fitted under the limit is there, in order
        raw = path.read_bytes()
        assert len(raw) > 100_000 - 2 * max(len(line) + 1 for line in raw.splitlines())
        t = np.loadtxt(path, comments="%", ndmin=2)[:, 0]
        np.testing.assert_allclose(t, 0.1 * np.arange(len(t)), atol=1e-9)


@pytest.mark.skipif(sys.platform == "win32", reason="RLIMIT_FSIZE is POSIX")
def test_a_team_file_at_its_size_limit_keeps_every_tick_that_fitted(tmp_path):
    script = (
        "import numpy as np\n"
        "from gcs.logbook.team import TeamFileWriter\n"
        "from gcs.logbook.writer import LogWriteError\n"
        f"team = TeamFileWriter({str(tmp_path / 'team.npy')!r}, ['t', 'x'], [1, 2, 3])\n"
        "try:\n"
        "    for k in range(10000):\n"
        "        team.write_block(np.array([[k * 0.1, k]] * 3))\n"
        "except LogWriteError as exc:\n"
        "    print(exc)\n"
    )
    out = _python_under_fsize(script, 20_000)
    assert "team.npy: cannot write the log (File too large)" in out.stdout, out.stderr
    x = read_team(tmp_path / "team.npy")["x"]
    tick = 3 * 3 * 8  # robots x (t, x, robot) x float64
    assert (tmp_path / "team.npy").stat().st_size > 20_000 - tick
    np.testing.assert_array_equal(x[:, 0], np.arange(len(x)))


@pytest.mark.skipif(sys.platform == "win32", reason="RLIMIT_NOFILE is POSIX")
@pytest.mark.parametrize("log_format", ["text", "team"])
def test_a_large_team_runs_to_the_end_under_ulimit_n_1024(tmp_path, log_format):
    """1100 robots (today's main dies in its log worker's select() past 1023 descriptors)."""
    from gcs.experiment.topology import sparse_text

    edf = tmp_path / "ring.edf"
    edf.write_text(sparse_text(1100, "ring"))
    logs = tmp_path / "logs"
    out = subprocess.run(
        [*GCS, "run", str(edf), "--duration", "1", "--logs", str(logs), "--log-format", log_format],
        preexec_fn=_limit(resource.RLIMIT_NOFILE, 1024),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    (run,) = logs.iterdir()
    if log_format == "text":
        files = sorted(run.glob("robot*.txt"))
        assert len(files) == 1100
        for path in files[::97]:
            data = np.loadtxt(path, comments="%")
            assert data.shape[0] == 10 and np.isfinite(data[:, 1]).all()
    else:
        team = read_team(run / "team.npy")
        assert team["x"].shape == (10, 1100)
        np.testing.assert_array_equal(team["robot"][0], np.arange(1, 1101))
        assert np.isfinite(team["x"]).all()


def test_team_file_loads_by_name_and_survives_a_cut(tmp_path):
    from gcs.logbook.team import TeamFileWriter

    path = tmp_path / "team.npy"
    team = TeamFileWriter(path, ["t", "x"], [3, 5], buffer_ticks=4)
    for k in range(10):
        team.write_block(np.array([[k * 0.1, k], [k * 0.1, -k]]))
    team.close()
    cols = read_team(path)
    assert cols["x"].shape == (10, 2)
    np.testing.assert_array_equal(cols["x"][:, 1], -np.arange(10))
    np.testing.assert_array_equal(cols["robot"], np.tile([3.0, 5.0], (10, 1)))
    assert np.load(path, mmap_mode="r")["t"][9, 0] == 0.9
    with open(path, "ab") as f:  # killed between appending a tick and counting it
        f.write(b"\x00" * 40)
    assert read_team(path)["x"].shape == (10, 2)
