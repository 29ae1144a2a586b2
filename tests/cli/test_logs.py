"""Issue 12 item 12 and issue 16 items 10-11: every run folder lists and exports; damaged
folders are exported as far as they can be with a note naming the file; export never follows
a symlink planted in a run folder."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import scipy.io

from tests.cli.conftest import call, gcs


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory):
    logs = tmp_path_factory.mktemp("logs")
    out = gcs("run", "chapter2", "--duration", "3", "--logs", str(logs))
    assert out.returncode == 0, out.stderr
    return logs / out.stdout.strip().splitlines()[-1].split("/")[-1]


def _copy(run, tmp_path):
    import shutil

    target = tmp_path / "logs" / run.name
    shutil.copytree(run, target)
    return target


def uav_run(logs):
    """A UAV run folder as `gcs uav ... telemetry --logs` writes one: a telemetry log, a
    station event list (text) and metadata with a kind but no experiment."""
    run = logs / "20261221-202229-uav1"
    run.mkdir(parents=True)
    (run / "metadata.json").write_text(json.dumps({"kind": "uav", "link": "sim://"}))
    (run / "aircraft1-telemetry-20261221-202229.txt").write_text(
        "% gcs UAV telemetry, aircraft 1\n% t lat lon alt mode\n"
        "0.0 40.1 -111.6 50.0 3\n0.5 40.1 -111.6 51.0 3\n"
    )
    (run / "events.txt").write_text(
        "% t aircraft kind text\n0.000 1 log telemetry log started\n1.0 1 link polling\n"
    )
    return run


def test_a_uav_run_lists_and_exports(capsys, tmp_path):
    logs = tmp_path / "logs"
    run = uav_run(logs)
    code, listed, _ = call(capsys, "logs", "list", "--logs", str(logs))
    assert code == 0 and f"{run}  uav  " in listed  # today: '?'
    out = gcs("logs", "export", run.name, "--mat", "--logs", str(logs))
    assert out.returncode == 0, out.stderr  # today: could not convert string 'polling'
    mat = scipy.io.loadmat(out.stdout.strip())
    telemetry = mat["aircraft1_telemetry_20261221_202229"]
    assert telemetry.shape == (2, 5) and telemetry[1, 3] == 51.0
    assert f"{run / 'events.txt'}: not a numeric log" in out.stderr
    out = gcs("logs", "export", str(run), "--csv")
    assert out.returncode == 0 and out.stdout.strip().endswith(
        "aircraft1-telemetry-20261221-202229.csv"
    )


def test_a_half_line_and_a_cut_metadata_file_are_named(robot_run, tmp_path):
    run = _copy(robot_run, tmp_path)
    whole = np.loadtxt(run / "robot1.txt", comments="%", ndmin=2)
    with open(run / "robot1.txt", "a") as f:
        f.write("3.0 0.1 0.2")  # a full disk cut the last line
    lines = (run / "robot1.txt").read_text().count("\n") + 1
    (run / "metadata.json").write_text((run / "metadata.json").read_text()[:40])
    listed = gcs("logs", "list", "--logs", str(run.parent))
    assert listed.returncode == 0 and str(run) in listed.stdout
    assert f"{run / 'metadata.json'}: damaged" in listed.stderr and "Traceback" not in listed.stderr
    out = gcs("logs", "export", str(run), "--mat")
    assert out.returncode == 0, out.stderr
    assert (
        f"{run / 'robot1.txt'}: skipped 1 line(s)" in out.stderr and f"line {lines}" in out.stderr
    )
    mat = scipy.io.loadmat(out.stdout.strip())
    assert np.array_equal(mat["robot1"], whole, equal_nan=True)  # every whole row kept


def test_export_never_follows_a_planted_symlink(robot_run, tmp_path):
    run = _copy(robot_run, tmp_path)
    outside = tmp_path / "precious.txt"
    outside.write_text("keep me\n")
    (run / "robot1.csv").symlink_to(outside)
    (run / "secret.txt").symlink_to(outside)
    out = gcs("logs", "export", str(run), "--csv")
    assert out.returncode == 0, out.stderr
    assert outside.read_text() == "keep me\n"  # today: overwritten through RUN/robot1.csv
    assert not (run / "robot1.csv").is_symlink()
    assert (run / "robot1.csv").read_text().startswith("t,x,y,")
    assert f"{run / 'secret.txt'}: skipped" in out.stderr and "secret.csv" not in out.stdout
    (run / f"{run.name}.mat").symlink_to(outside)
    assert gcs("logs", "export", str(run), "--mat").returncode == 0
    assert outside.read_text() == "keep me\n"


def test_exports_are_readable_as_the_umask_allows(robot_run, tmp_path):
    """The safe writer's temporary file is 0600; an export is shared like the logs (0644
    under umask 022), for a lab's Matlab account to read."""
    import os
    import stat

    run = _copy(robot_run, tmp_path)
    old = os.umask(0o022)
    try:
        for fmt in ("--csv", "--mat"):
            assert gcs("logs", "export", str(run), fmt).returncode == 0
    finally:
        os.umask(old)
    for out in [*run.glob("*.csv"), *run.glob("*.mat")]:
        assert stat.S_IMODE(out.stat().st_mode) == 0o644, out.name


@pytest.mark.parametrize("command", [["list"], ["export", "x", "--csv"]])
def test_logs_pointing_at_a_file_or_a_long_name(capsys, tmp_path, command):
    afile = tmp_path / "file"
    afile.write_text("x")
    for where, words in ((afile, "not a folder"), (tmp_path / ("n" * 300), "longer than 255")):
        code, _, err = call(capsys, "logs", *command, "--logs", str(where))
        assert code == 2 and words in err
        assert len(err.strip().splitlines()) == 1


def test_export_to_a_folder_that_cannot_be_written_says_so(robot_run, tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    run = _copy(robot_run, tmp_path)
    run.chmod(0o555)
    try:
        out = gcs("logs", "export", str(run), "--csv")
    finally:
        run.chmod(0o755)
    assert out.returncode == 1 and "cannot write the export" in out.stderr
    assert "Traceback" not in out.stderr
