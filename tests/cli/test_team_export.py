"""A large run's team.npy (more than 64 robots) exports to .mat and .csv like the per-robot
logs."""

from __future__ import annotations

import numpy as np
import scipy.io

from tests.cli.conftest import gcs


def test_team_file_exports_to_mat_and_csv(tmp_path):
    edf = tmp_path / "ring.edf"
    made = gcs("edf", "generate", "--robots", "70", "--topology", "ring", "--out", str(edf))
    assert made.returncode == 0, made.stderr
    run = gcs("run", str(edf), "--duration", "1", "--logs", str(tmp_path / "logs"))
    assert run.returncode == 0, run.stderr
    folder = tmp_path / "logs" / run.stdout.strip().splitlines()[-1].split("/")[-1]
    team = np.load(folder / "team.npy")
    assert team.shape == (10, 70)

    assert gcs("logs", "export", str(folder), "--mat").returncode == 0
    mat = scipy.io.loadmat(next(folder.glob("*.mat")))
    assert mat["team_x"].shape == (10, 70)
    np.testing.assert_array_equal(mat["team_x"], team["x"])
    assert "robot" in [str(c[0]) for c in mat["team_columns"].ravel()]

    assert gcs("logs", "export", str(folder), "--csv").returncode == 0
    rows = np.loadtxt(folder / "team.csv", delimiter=",", skiprows=1)
    assert rows.shape == (10 * 70, len(team.dtype.names))
    x = list(team.dtype.names).index("x")
    np.testing.assert_array_equal(rows[:, x], team["x"].reshape(-1))
