"""The log worker: a child process formats and writes the run's log lines.

Its files must read exactly as if this process had written them, in order, and nothing may
be lost when the child cannot start or dies.
"""

from __future__ import annotations

import os
import signal

import numpy as np

from gcs.logbook.writer import FormatWorker, LogFile, LogWriter, TeamLogWriter, format_block


def _blocks(seed: int, count: int, columns: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        rows = rng.normal(scale=1e3, size=(int(rng.integers(1, 40)), columns))
        rows[rng.random(rows.shape) < 0.05] = np.nan
        rows[rng.random(rows.shape) < 0.01] = np.inf
        rows[rng.random(rows.shape) < 0.01] = -np.inf
        out.append(rows)
    return out


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal to the nine significant digits the logs keep."""
    return a.shape == b.shape and np.allclose(a, b, rtol=1e-8, atol=0, equal_nan=True)


def _matches_in_order(data: np.ndarray, rows: np.ndarray) -> list[int] | None:
    """Indices of `rows` that the lines of `data` are, in order; None if a line is not one."""
    kept, k = [], 0
    for line in data:
        while k < len(rows) and not _same(rows[k], line):
            k += 1
        if k == len(rows):
            return None
        kept.append(k)
        k += 1
    return kept


def _team(tmp_path, n: int) -> TeamLogWriter:
    return TeamLogWriter([tmp_path / f"r{i}.txt" for i in range(n)], ["a", "b", "c"], ["x"])


def test_worker_writes_what_this_process_would(tmp_path):
    team = _team(tmp_path, 3)
    planner = LogWriter(tmp_path / "p.txt", ["t", "v"], ["x"])
    worker = FormatWorker([*team.files, planner.file])
    team.use_worker(worker, batch_ticks=7)
    planner.use_worker(worker)
    ticks = np.concatenate(_blocks(1, 20, 9)).reshape(-1, 3, 3)
    for block in ticks:
        team.write_block(block)
        planner.write_row(block[0, :2])
    team.flush()
    planner.flush()
    worker.close()
    team.close()
    planner.close()
    for i in range(3):
        expected = "% x\n% a b c\n" + format_block(ticks[:, i])
        assert (tmp_path / f"r{i}.txt").read_text() == expected
    assert (tmp_path / "p.txt").read_text() == "% x\n% t v\n" + format_block(ticks[:, 0, :2])
    cols = np.loadtxt(tmp_path / "r1.txt", comments="%")
    assert np.allclose(cols, ticks[:, 1], rtol=1e-8, atol=0, equal_nan=True)


def test_rows_survive_a_worker_that_dies(tmp_path):
    team = _team(tmp_path, 2)
    worker = FormatWorker(team.files)
    team.use_worker(worker, batch_ticks=5)
    ticks = np.concatenate(_blocks(2, 30, 6)).reshape(-1, 2, 3)
    half = len(ticks) // 2
    for block in ticks[:half]:
        team.write_block(block)
    os.kill(worker._proc.pid, signal.SIGKILL)
    worker._proc.wait()
    for block in ticks[half:]:
        team.write_block(block)
    team.flush()
    worker.close()
    team.close()
    for i in range(2):
        data = np.loadtxt(tmp_path / f"r{i}.txt", comments="%", ndmin=2)
        # In order and complete, except what the child had read but not yet written.
        kept = _matches_in_order(data, ticks[:, i])
        assert kept is not None and len(kept) >= half
        assert _same(data[-len(ticks) + half :], ticks[half:, i])


def test_a_worker_that_cannot_start_leaves_the_formatting_here(tmp_path, monkeypatch):
    monkeypatch.setattr("sys.executable", str(tmp_path / "no-such-python"))
    team = _team(tmp_path, 1)
    worker = FormatWorker(team.files)
    assert worker.failed
    team.use_worker(worker, batch_ticks=2)
    ticks = np.arange(30.0).reshape(-1, 1, 3)
    for block in ticks:
        team.write_block(block)
    team.flush()
    worker.close()
    team.close()
    assert (tmp_path / "r0.txt").read_text() == "% x\n% a b c\n" + format_block(ticks[:, 0])


def test_close_kills_a_worker_that_never_exits(tmp_path):
    """A hung child (stopped here) is killed after the timeout: the run still ends."""
    team = _team(tmp_path, 1)
    worker = FormatWorker(team.files)
    proc = worker._proc
    os.kill(proc.pid, signal.SIGSTOP)
    worker.close(timeout=0.3)
    team.close()
    assert proc.returncode == -signal.SIGKILL


def _wide_file(tmp_path, columns: int = 200) -> LogFile:
    return LogFile(tmp_path / "wide.txt", [f"c{i}" for i in range(columns)])


def test_what_the_pipe_cannot_take_yet_follows_in_order(tmp_path):
    """A child that stops reading (stopped here) while more than its pipe holds is handed
    over: `send` does not wait, and once the child goes on every row arrives, in order."""
    log = _wide_file(tmp_path)
    worker = FormatWorker([log])
    os.kill(worker._proc.pid, signal.SIGSTOP)
    rows = np.random.default_rng(5).normal(size=(3000, 200))  # 4.8 MB, the pipe 1 MiB
    for start in range(0, len(rows), 100):
        assert worker.send(log, rows[start : start + 100])
    assert worker.backlog  # left for later, not waited for
    os.kill(worker._proc.pid, signal.SIGCONT)
    worker.close()
    log.close()
    data = np.loadtxt(tmp_path / "wide.txt", comments="%")
    assert _same(data, rows)


def test_a_hung_worker_is_given_up_at_close_and_the_rest_written_here(tmp_path):
    log = _wide_file(tmp_path)
    worker = FormatWorker([log])
    proc = worker._proc
    os.kill(proc.pid, signal.SIGSTOP)
    rows = np.arange(3000 * 200, dtype=float).reshape(3000, 200)
    for start in range(0, len(rows), 100):
        worker.send(log, rows[start : start + 100])
    worker.close(timeout=0.3)
    log.close()
    assert proc.returncode == -signal.SIGKILL
    data = np.loadtxt(tmp_path / "wide.txt", comments="%", ndmin=2)
    # What sat in the hung child's pipe is gone; the rest is here, whole and in order.
    kept = _matches_in_order(data, rows)
    assert kept is not None and kept[-1] == len(rows) - 1 and len(kept) >= 2000
