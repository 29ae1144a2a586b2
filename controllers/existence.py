"""The existence algorithm: each robot counts the team from its neighbours (thesis §3.3.1).

Every robot i keeps a confidence array C_i = (c_i1 … c_in) and a membership array with
hysteresis. The thesis averages confidences over the neighbours (algorithm 3.1); that version
oscillates for ever on a bipartite graph with synchronous updates (robot 1 with neighbours 2
and 4 in eq. 3.1), and an average can settle anywhere in (0, 1) on a loop, so it can keep a
departed robot in the team. This module builds the version we use instead, a *decaying
maximum* (a bounded hop count, like a routing table's time-to-live):

    c_ii = 1;  c_ij = 1 if a_ij = 1;
    otherwise c_ij[k+1] = max(0, max_{l: a_il = 1} c_lj[k] − ε)

- A robot h hops away (along received links) has confidence 1 − (h − 1)ε at every robot
  that hears it: agreement in h − 1 ticks after the links appear.
- When a robot leaves, nobody holds a 1 for it any more, so the largest confidence anywhere
  in the team falls by at least ε per tick, loops included: zero after at most 1/ε ticks.
- When one link goes but another path remains, the other path's values are already in the
  neighbours' arrays, so c_ij drops straight to 1 − (h' − 1)ε and never below: with the
  lower threshold under 1 − (n − 2)ε the robot is never counted out, not even for one tick.
  (Resetting the lost link's confidence to zero, as the thesis describes, would count a
  still-connected robot out for several ticks and reshuffle the formation for nothing.)

Membership has hysteresis: j joins when c_ij >= upper and leaves when c_ij < lower. Defaults
ε = 1/32, upper = 0.5, lower = 0.25: join within h − 1 ticks for h <= 17 hops, leave within
24 ticks of the last link going.

`thesis_step` is algorithm 3.1 as printed, kept for comparison in the tests and the docs.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from controllers.base import Topology

EPSILON = 1.0 / 32.0
UPPER = 0.5
LOWER = 0.25


def existence_step(
    A: Topology | sp.csr_array | np.ndarray,
    rows: np.ndarray,
    conf: np.ndarray,
    member: np.ndarray,
    epsilon: float = EPSILON,
    upper: float = UPPER,
    lower: float = LOWER,
) -> tuple[np.ndarray, np.ndarray]:
    """New confidence and membership rows (len(rows), N) for `rows`.

    `A`: the tick's delivered messages (a `Topology` or a plain matrix; a stored 0 is no
    link). `conf` and `member` are last tick's published arrays (N, N); robot i reads only
    its own row and the rows of robots j with A[i, j] = 1. NaN (never published) counts as 0.
    """
    links = A if isinstance(A, Topology) else Topology(A)
    rows = np.asarray(rows)
    new = confidence(links, np.nan_to_num(np.asarray(conf, dtype=float), nan=0.0), epsilon)
    new = new[rows]
    old = np.asarray(member, dtype=float)[rows] > 0.5  # NaN (never published) is not > 0.5
    mem = np.where(old, new >= lower, new >= upper)
    return new, mem.astype(float)


def confidence(links: Topology, conf: np.ndarray, epsilon: float) -> np.ndarray:
    """Every robot's new confidence array (N, N) from last tick's (finite) arrays `conf`:
    1 for itself and the robots it hears, else the best of what those heard, less ε, not
    below 0."""
    n = len(conf)
    i, j = links.edges
    best = np.full((n, n), -np.inf)  # robots that hear nobody: 0 below
    np.maximum.at(best, i, conf[j])
    new = np.maximum(best - epsilon, 0.0)
    new[i, j] = 1.0
    new.flat[:: n + 1] = 1.0  # c_ii = 1
    return new


def rank_and_count(member_rows: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each row's rank by robot ID among the robots it believes present, and the count."""
    rows = np.asarray(rows)
    m = np.asarray(member_rows) > 0.5
    m[np.arange(len(rows)), rows] = True
    count = np.count_nonzero(m, axis=1)
    before = np.arange(m.shape[1]) < rows[:, None]  # robot IDs below the row's own
    rank = np.count_nonzero(m & before, axis=1)
    return rank, count


def thesis_step(A: np.ndarray, conf: np.ndarray) -> np.ndarray:
    """Algorithm 3.1 as printed in the thesis, for all robots at once (comparison only).

    c_j^i = 1 on a direct link; else the neighbour average Σ_k a_ik c_j^k / Σ_k a_ik, and when
    that average rose above the previous value it is recomputed with a 0 added,
    Σ_k a_ik c_j^k / (1 + Σ_k a_ik). (The text says the 0 is added when the value falls; the
    pseudo-code says when it rises: both are reproduced by the caller's choice of sign.)
    """
    A = np.asarray(A, dtype=float)
    deg = A.sum(axis=1)
    total = A @ conf
    with np.errstate(invalid="ignore", divide="ignore"):
        avg = np.where(deg[:, None] > 0, total / deg[:, None], 0.0)
        avg0 = np.where(deg[:, None] > 0, total / (1.0 + deg[:, None]), 0.0)
    new = np.where(avg > conf, avg0, avg)
    new = np.where(A > 0, 1.0, new)
    np.fill_diagonal(new, 1.0)
    return new
