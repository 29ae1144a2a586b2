"""The logbook: ASCII files numpy reads, exports that keep the numbers, whole lines at a kill."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import scipy.io

from gcs.logbook import LogWriter, export_csv, export_mat, read_log
from gcs.logbook.runs import create_run_folder


def test_header_and_nan_spelling(tmp_path):
    with LogWriter(tmp_path / "a.txt", ["t", "x"], ["made by a test"]) as log:
        log.write_rows(np.array([[0.0, 1.5], [0.1, np.nan]]))
    text = (tmp_path / "a.txt").read_text()
    assert text == "% made by a test\n% t x\n0 1.5\n0.1 NaN\n"
    cols = read_log(tmp_path / "a.txt")
    assert cols["x"][0] == 1.5 and np.isnan(cols["x"][1])


def test_mat_and_csv_exports_round_trip(chapter2_run):
    run = chapter2_run.run_dir
    mat = scipy.io.loadmat(export_mat(run))
    for name in ("robot1", "robot4", "planner"):
        cols = read_log(run / f"{name}.txt")
        names = [str(np.ravel(c)[0]) for c in np.ravel(mat[f"{name}_columns"])]  # a cell array
        assert names == list(cols)
        assert np.array_equal(mat[name], np.column_stack(list(cols.values())), equal_nan=True)
    for path in export_csv(run):
        data = np.genfromtxt(path, delimiter=",", names=True)
        cols = read_log(run / f"{path.stem}.txt")
        for name in list(cols)[:5]:
            assert np.array_equal(data[name], cols[name], equal_nan=True)


def test_run_folders_never_collide(tmp_path):
    from datetime import datetime

    when = datetime(2026, 12, 15, 8, 0, 0)
    a = create_run_folder(tmp_path, "x y", when)
    b = create_run_folder(tmp_path, "x y", when)
    assert a.name == "20261215-080000-x_y" and b.name == "20261215-080000-x_y-2"


def test_a_killed_realtime_run_leaves_whole_lines(tmp_path):
    """Lines reach the disk at least once a second; SIGKILL leaves files that still load."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcs",
            "run",
            "chapter2",
            "--realtime",
            "--logs",
            str(tmp_path),
            "--duration",
            "60",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        log = None
        deadline = time.monotonic() + 20
        sizes: list[tuple[float, int]] = []
        while time.monotonic() < deadline and len({s for _, s in sizes}) < 4:
            found = list(tmp_path.glob("*/robot1.txt"))
            if found:
                log = found[0]
                sizes.append((time.monotonic(), log.stat().st_size))
            time.sleep(0.05)
        assert log is not None, "the run never created its logs"
        growth = [t for (t, s), (_, s0) in zip(sizes[1:], sizes, strict=False) if s != s0]
        assert len(growth) >= 3 and max(np.diff(growth)) < 1.5
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    for path in log.parent.glob("*.txt"):
        raw = path.read_bytes()
        assert raw.endswith(b"\n")
        data = np.loadtxt(path, comments="%", ndmin=2)
        assert data.shape[0] >= 10 and np.isfinite(data[:, 0]).all()
