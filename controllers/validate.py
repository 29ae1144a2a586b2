"""Configuration warnings for one stage, before a run (the communication each code needs).

`validate_stage(matrix, codes, shape, co)` returns human-readable warnings (empty when the
stage is sound). Robots are numbered from 1 in the messages. What is checked:

- a stage whose robots need the planner but that has no leader (codes 4 and 5 can run
  leaderless; every other code needs a leader somewhere in the team);
- codes 1-4, 6-11 and 15-16: every such robot must be reachable from a leader along received
  links (a directed spanning tree rooted at the leaders); leaderless code 4/5 teams need a
  directed spanning tree from some robot;
- codes 12-14: the existence algorithm needs undirected links (a_ij = a_ji) that connect
  every dynamic-formation robot;
- parameters: a, b, poe, shift and the CO values must be finite; a, b and poe must not be
  negative, poe at least 1 and whole for dynamic formations; α > 0 for the oscillators;
- PD-like (codes 2 and 13) discrete stability: ρ of the update at Tγ (optional `gamma_T`
  argument; β = `beta` for code 2, `df_beta` or 1 − Tγ for code 13) — warns when ρ >= 1
  (control-laws §2.1.4), for teams up to `PD_CHECK_LIMIT` robots (it needs the eigenvalues of
  a dense N x N matrix).

The matrix may be dense or a `scipy.sparse` array: the graph checks cost O(robots + links).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components

from controllers.base import CODE_NAMES, LEADER_CODES

LEADER_ROOTED = frozenset({1, 2, 3, 6, 7, 8, 9, 10, 11, 15, 16})
LEADERLESS_OK = frozenset({4, 5})
DYNAMIC = frozenset({12, 13, 14})
OSCILLATOR = frozenset({15, 16})
PD_CHECK_LIMIT = 1000
"""Largest team whose PD-like stability is checked."""


def _robots(idx) -> str:
    """ "robot 3" / "robots 1, 2" (numbered from 1); a long list is cut after ten."""
    idx = [int(i) + 1 for i in idx]
    word = "robot" if len(idx) == 1 else "robots"
    if len(idx) > 12:
        return f"{word} {', '.join(map(str, idx[:10]))}, … {idx[-1]} ({len(idx)} robots)"
    return f"{word} {', '.join(map(str, idx))}"


def _links(matrix) -> sp.csr_array:
    """The matrix as CSR with only its non-zero entries (a_ij != 0: i receives from j)."""
    a = sp.csr_array(matrix, dtype=float, copy=True)
    a.eliminate_zeros()
    a.sort_indices()
    return a


def reachable(matrix, sources: Sequence[int]) -> np.ndarray:
    """Robots reachable from `sources` along received links (j -> i when a_ij != 0)."""
    a = _links(matrix)
    seen = np.zeros(a.shape[0], dtype=bool)
    follow = a.T.tocsr()  # row j: the robots that receive from j
    for source in sources:
        if not seen[source]:
            seen[breadth_first_order(follow, int(source), directed=True)[0]] = True
    return seen


def _has_spanning_tree(a: sp.csr_array) -> bool:
    """Some robot reaches every robot along received links: exactly one strongly connected
    component receives from no other."""
    count, label = connected_components(a, directed=True, connection="strong")
    i, j = a.nonzero()
    fed = np.zeros(count, dtype=bool)
    fed[label[i][label[i] != label[j]]] = True
    return int(np.count_nonzero(~fed)) == 1


def pd_spectral_radius(matrix: np.ndarray, codes: np.ndarray, T_gamma: float, beta: float = 1.0):
    """ρ of the PD-like consensus error update on this stage (leaders pinned to the planner)."""
    a = (np.asarray(matrix) != 0).astype(float)
    codes = np.asarray(codes)
    active = codes != 0
    lead = np.isin(codes, tuple(LEADER_CODES)).astype(float)
    eta = a.sum(axis=1) + lead
    fol = active & (eta > 0) & ~lead.astype(bool)
    if not fol.any():
        return 0.0
    p = (a / np.where(eta > 0, eta, 1.0)[:, None])[np.ix_(fol, fol)]
    lam = np.linalg.eigvals(p)
    rho = 0.0
    for lm in lam:
        roots = np.roots([1.0, -((1 - T_gamma) + (beta + T_gamma) * lm), beta * lm])
        rho = max(rho, float(np.max(np.abs(roots))))
    return rho


def validate_stage(
    stage_matrix,
    codes,
    shape=(0.0, 0.0, 0.0, 0.0),
    co=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    gamma_T: float | None = None,
    beta: float = 1.0,
    df_beta: float | None = None,
) -> list[str]:
    """Warnings for one stage: matrix (N, N), leader-array codes (N,), DF and CO values."""
    warnings: list[str] = []
    a = _links(stage_matrix)
    codes = np.asarray(codes, dtype=int)
    n = len(codes)
    if a.shape != (n, n):
        return [f"the communication matrix is {a.shape[0]}x{a.shape[1]} but there are {n} codes"]
    if not np.isfinite(a.data).all():
        warnings.append("the communication matrix has entries that are not numbers")
        a.data = np.nan_to_num(a.data)
        a.eliminate_zeros()
    unknown = [i for i, c in enumerate(codes) if int(c) not in CODE_NAMES]
    if unknown:
        warnings.append(f"{_robots(unknown)}: unknown leader-array code (valid: 0-16)")
    active = codes != 0
    leaders = np.flatnonzero(np.isin(codes, tuple(LEADER_CODES)))
    needs = np.flatnonzero(np.isin(codes, tuple(LEADER_ROOTED | DYNAMIC)))
    if needs.size and not leaders.size:
        warnings.append(
            f"no leader in this stage: {_robots(needs)} need one "
            "(leader codes are 3, 7, 9, 11, 14, 16)"
        )
    # Directed spanning tree rooted at the leaders.
    rooted = np.flatnonzero(
        np.isin(codes, tuple(LEADER_ROOTED)) | (np.isin(codes, (4,)) & bool(leaders.size))
    )
    if leaders.size and rooted.size:
        seen = reachable(a, leaders)
        lost = [i for i in rooted if not seen[i]]
        if lost:
            warnings.append(
                f"{_robots(lost)} cannot be reached from a leader through the communication "
                "matrix (codes 1-4, 6-11 and 15-16 need a directed spanning tree rooted at a "
                "leader)"
            )
    free = np.flatnonzero(np.isin(codes, tuple(LEADERLESS_OK)))
    if free.size and not leaders.size and not _has_spanning_tree(a[free][:, free]):
        warnings.append(
            f"{_robots(free)}: no robot reaches all the others (leaderless codes 4 and 5 "
            "need a directed spanning tree)"
        )
    # Undirected connectivity for the dynamic formation.
    dyn = np.flatnonzero(np.isin(codes, tuple(DYNAMIC)))
    if dyn.size:
        sub = (a[dyn][:, dyn] != 0).astype(int)
        one = _links(sub - sub.T > 0)
        one_way = [(dyn[i], dyn[j]) for i, j in zip(*one.nonzero(), strict=True)]
        if one_way:
            pairs = ", ".join(f"{i + 1}<-{j + 1}" for i, j in one_way[:6])
            warnings.append(
                f"dynamic-formation links must go both ways (the existence algorithm needs "
                f"an undirected graph): one-way links {pairs}"
            )
        both = sub.multiply(sub.T)
        # A robot with no link at all is out of the formation on purpose (fig. 3.9).
        linked = (sub.sum(axis=0) > 0) | (sub.sum(axis=1) > 0)
        part = np.flatnonzero(linked)
        if len(part) > 1 and not reachable(both[part][:, part], [0]).all():
            warnings.append(
                f"the dynamic-formation robots ({_robots(dyn[part])}) are not connected by "
                "two-way links: each group will count and place only itself"
            )
    # Parameters.
    shape = np.asarray(shape, dtype=float)
    co = np.asarray(co, dtype=float)
    names = ("a", "b", "poe", "shift")
    if dyn.size or not np.all(shape == 0):
        bad = [names[i] for i in range(len(shape)) if not np.isfinite(shape[i])]
        if bad:
            warnings.append(f"formation parameters {', '.join(bad)} are not finite numbers")
        neg = [names[i] for i in range(3) if np.isfinite(shape[i]) and shape[i] < 0]
        if neg:
            warnings.append(f"formation parameters {', '.join(neg)} are negative")
        if dyn.size and np.isfinite(shape[2]) and (shape[2] < 1 or shape[2] != round(shape[2])):
            warnings.append(
                f"poe = {shape[2]:g}: the positions on the ellipse must be a whole number >= 1"
            )
    co_names = ("xinit", "yinit", "vxinit", "vyinit", "alphax", "alphay")
    bad = [co_names[i] for i in range(len(co)) if not np.isfinite(co[i])]
    if bad:
        warnings.append(f"oscillator parameters {', '.join(bad)} are not finite numbers")
    if np.isin(codes, tuple(OSCILLATOR)).any():
        nonpos = [co_names[i] for i in (4, 5) if np.isfinite(co[i]) and co[i] <= 0]
        if nonpos:
            warnings.append(
                f"oscillator gains {', '.join(nonpos)} must be positive for codes 15-16"
            )
    elif np.isfinite(co[4:]).all() and (co[4:] < 0).any():
        warnings.append("oscillator gains alphax/alphay are negative")
    # PD-like stability.
    if gamma_T is not None and active.any() and n <= PD_CHECK_LIMIT:
        b13 = max(0.0, 1.0 - gamma_T) if df_beta is None else df_beta
        for code, b in ((2, beta), (13, b13)):
            if not np.isin(codes, (code,)).any():
                continue
            rho = pd_spectral_radius(a.toarray(), codes, gamma_T, b)
            if rho >= 1.0:
                warnings.append(
                    f"the intelligent-follower (PD-like, code {code}) update is unstable on "
                    f"this matrix at Tγ = {gamma_T:g}, β = {b:g} (ρ = {rho:.3f}); lower γ or "
                    "use the damped β = 1 − Tγ"
                )
    return warnings
