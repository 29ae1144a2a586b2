"""Configuration warnings before a run."""

from __future__ import annotations

from importlib.resources import files

import numpy as np

from controllers.validate import pd_spectral_radius, validate_stage
from gcs.experiment.edf import read_edf

EXAMPLES = files("gcs.experiment") / "examples"


def test_examples_are_clean():
    for name in ("chapter2", "dynamic_formation", "dynamic_membership", "oscillator"):
        exp = read_edf(EXAMPLES / f"{name}.edf")
        for s in exp.stages:
            assert validate_stage(s.matrix, s.leaders, s.df, s.co, gamma_T=0.5) == []


def test_no_leader():
    w = validate_stage(np.array([[0, 1], [1, 0]]), [1, 2])
    assert any("no leader" in x for x in w)
    assert validate_stage(np.array([[0, 1], [1, 0]]), [5, 5]) == []  # leaderless code


def test_follower_not_reached_from_leader():
    m = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0]])
    w = validate_stage(m, [3, 1, 15], co=(1.5, 0, 0, 0.1, 0.0044, 0.0044))
    assert len(w) == 1 and "robot 3" in w[0] and "spanning tree" in w[0]


def test_dynamic_formation_needs_two_way_connected_links():
    one_way = np.array([[0, 1, 0], [0, 0, 1], [0, 1, 0]])
    w = validate_stage(one_way, [14, 13, 13], (10, 10, 3, 0))
    assert any("both ways" in x and "1<-2" in x for x in w)
    split = np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]])
    w = validate_stage(split, [14, 13, 13, 13], (10, 10, 4, 0))
    assert any("not connected" in x for x in w)


def test_bad_parameters():
    w = validate_stage(np.zeros((1, 1)), [14], (np.nan, -1, 0, 0))
    text = " ".join(w)
    assert "a are not finite" in text and "b are negative" in text and "poe = 0" in text
    w = validate_stage(np.zeros((1, 1)), [16], co=(1.5, 0, 0, 0.1, 0.0, np.inf))
    text = " ".join(w)
    assert "alphay are not finite" in text and "alphax must be positive" in text


def test_pd_like_unstable_on_undirected_chain():
    # A leader (the planner's stand-in) heard by the first of an undirected chain of four.
    m = np.zeros((5, 5), int)
    m[1, 0] = 1
    for i in range(1, 4):
        m[i, i + 1] = m[i + 1, i] = 1
    codes = [3, 2, 2, 2, 2]
    # control-laws §7.3: ρ = 1.021 for n = 4 at Tγ = 0.1 with β = 1, stable with β = 1 − Tγ.
    assert pd_spectral_radius(m, codes, 0.1) > 1.0
    assert pd_spectral_radius(m, codes, 0.1, beta=0.9) < 1.0
    assert any("unstable" in x for x in validate_stage(m, codes, gamma_T=0.1))


def test_sparse_stage_of_10000_robots():
    """A directed ring from the leader: every robot reached; cut one link, the rest are not."""
    import scipy.sparse as sp

    n = 10_000
    i = np.arange(1, n)
    ring = sp.csr_array((np.ones(n - 1), (i, i - 1)), shape=(n, n))  # i hears i - 1
    codes = np.ones(n, dtype=int)
    codes[0] = 3
    assert validate_stage(ring, codes, gamma_T=0.5) == []
    cut = ring.tolil()
    cut[5000, 4999] = 0
    w = validate_stage(cut.tocsr(), codes, gamma_T=0.5)
    assert len(w) == 1 and "robots 5001, 5002," in w[0] and "(5000 robots)" in w[0]
    leaderless = validate_stage(ring, np.full(n, 5))
    assert leaderless == []  # robot 1 reaches everyone
    assert validate_stage(cut.tocsr(), np.full(n, 5)) != []
