"""The sparse form of experiment files: generated topologies, edge lists, leader rules."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp

from gcs.experiment.edf import EdfError, format_edf, parse_edf
from gcs.experiment.topology import sparse_text

TAIL = "DF1\n0 0 0 0\nCO1\n0 0 0 0 0 0\n"


def _matrix(text: str) -> np.ndarray:
    stage = parse_edf(text, "t.edf").stage(1)
    assert sp.issparse(stage.matrix)
    return stage.matrix.toarray()


def test_ring_and_grid_by_their_definitions():
    a = _matrix("ROBOTS 6\nCM1 ring\nLA1 rule\n1 1=3\n" + TAIL)
    for i in range(6):
        assert set(np.flatnonzero(a[i])) == {(i - 1) % 6, (i + 1) % 6}
    g = _matrix("ROBOTS 7\nCM1 grid\nLA1 rule\n1\n" + TAIL)  # rows of 3: 0 1 2 / 3 4 5 / 6
    assert set(np.flatnonzero(g[4])) == {1, 3, 5} and set(np.flatnonzero(g[6])) == {3}
    assert (g == g.T).all() and not g.diagonal().any()


def test_knn_and_disk_use_the_initial_placement():
    from sim.placement import team_placement

    points = team_placement(30)[:, :2]
    k = _matrix("ROBOTS 30\nCM1 knn:4\nLA1 rule\n1\n" + TAIL)
    d = _matrix("ROBOTS 30\nCM1 disk:1.1\nLA1 rule\n1\n" + TAIL)
    dist = np.hypot(*(points[:, None] - points[None]).transpose(2, 0, 1))
    for i in range(30):
        nearest = np.argsort(dist[i])[1:5]
        assert set(np.flatnonzero(k[i])) == set(nearest)
        assert set(np.flatnonzero(d[i])) == set(np.flatnonzero((dist[i] <= 1.1) & (dist[i] > 0)))


def test_edges_and_leader_rules():
    exp = parse_edf("ROBOTS 5\nCM1 edges\n2 1 3 2\n4 3\nLA1 rule\n1 1=3 4-5=0\n" + TAIL, "e")
    stage = exp.stage(1)
    expected = np.zeros((5, 5), dtype=int)
    expected[1, 0] = expected[2, 1] = expected[3, 2] = 1
    np.testing.assert_array_equal(stage.matrix.toarray(), expected)
    np.testing.assert_array_equal(stage.leaders, [3, 1, 1, 0, 0])
    again = parse_edf(format_edf(exp), "again")  # a run folder's copy reads back the same
    assert again.stages == exp.stages


@pytest.mark.parametrize(
    ("text", "line", "message"),
    [
        ("ROBOTS x\n", 1, "whole number N"),
        ("ROBOTS 5\nCM1 star\nLA1 rule\n1\n" + TAIL, 2, "expected a topology"),
        ("ROBOTS 5\nCM1 edges\n1 2\n3 9\nLA1 rule\n1\n" + TAIL, 4, "robot number 1-5"),
        ("ROBOTS 5\nCM1 edges\n1 1\nLA1 rule\n1\n" + TAIL, 3, "receive from itself"),
        ("ROBOTS 5\nCM1 ring\nLA1 rule\n1 2=99\n" + TAIL, 4, "leader code"),
        ("CM1 ring\nLA1\n1\n" + TAIL, 1, "section header"),
    ],
)
def test_errors_name_the_line(text, line, message):
    with pytest.raises(EdfError, match=message) as err:
        parse_edf(text, "bad.edf")
    assert err.value.line == line


def test_generate_writes_a_file_run_takes(tmp_path):
    out = tmp_path / "knn.edf"
    cmd = [sys.executable, "-m", "gcs", "edf", "generate", "--robots", "200"]
    done = subprocess.run(
        [*cmd, "--topology", "knn:4", "--leader", "7", "--code", "4", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    exp = parse_edf(out.read_text(), str(out))
    assert len(exp.stages) == 9 and exp.n == 200
    assert exp.stage(9).leaders[6] == 3 and (np.delete(exp.stage(9).leaders, 6) == 4).all()
    assert (exp.stage(1).matrix.sum(axis=1) == 4).all()
    bad = subprocess.run([*cmd, "--topology", "disk:-1", "--out", str(out)], capture_output=True)
    assert bad.returncode == 2 and b"disk:R" in bad.stderr and b"Traceback" not in bad.stderr


def test_sparse_text_matches_its_arguments():
    text = sparse_text(10, "ring", leader=2, code=4, stages=3)
    exp = parse_edf(text, "r")
    assert len(exp.stages) == 3
    np.testing.assert_array_equal(exp.stage(1).leaders, [4, 3] + [4] * 8)
