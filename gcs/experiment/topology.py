"""The sparse form of experiment files, for teams too large for an N x N matrix as text.

A sparse file starts with a line ``ROBOTS N``. A stage's ``CM#`` header may then name a rule
instead of holding N rows, and its ``LA#`` header may name a rule instead of N codes
(``docs/edf.md``, "Large teams"):

    CM# ring        i hears i - 1 and i + 1 (numbers modulo N)
    CM# knn:K       i hears the K robots nearest to it at the initial placement
    CM# disk:R      i hears every robot within R metres of it at the initial placement
    CM# grid        robots in rows of ceil(sqrt(N)) by number; i hears its 4 lattice neighbours
    CM# edges       then lines of pairs "i j" (i receives from j), numbers 1..N
    LA# rule        then one line "C [I=C | I-J=C ...]": every robot code C, the listed ones
                    (robot I, robots I to J) their own code

A stage's matrix is then a `scipy.sparse.csr_array` of 0/1 (int8). `format_matrix` and
`format_leaders` write the same forms back, so a run folder's copy of a 10 000-robot file
stays a few hundred kilobytes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

TOPOLOGIES = ("ring", "knn:K", "disk:R", "grid", "edges")
ROBOTS_KEYWORD = "ROBOTS"
MAX_ROBOTS = 1_000_000


class TopologyError(ValueError):
    """A rule that cannot be read, with the line it is on when known (the caller adds the
    file, and the header's line otherwise)."""

    def __init__(self, message: str, line: int | None = None):
        super().__init__(message)
        self.message, self.line = message, line


def team_size(tokens: Sequence[str]) -> int | None:
    """N of a ``ROBOTS N`` line, None for any other line."""
    if len(tokens) != 2 or tokens[0].upper() != ROBOTS_KEYWORD:
        return None
    try:
        n = int(tokens[1])
    except ValueError:
        raise TopologyError(
            f"expected 'ROBOTS N' with a whole number N, found {tokens[1]!r}"
        ) from None
    if not 1 <= n <= MAX_ROBOTS:
        raise TopologyError(f"expected 1 <= N <= {MAX_ROBOTS} robots, found {n}")
    return n


def _pairs_matrix(i: np.ndarray, j: np.ndarray, n: int) -> sp.csr_array:
    """0/1 matrix with a_ij = 1 for each pair (duplicates merged, self-links dropped)."""
    keep = i != j
    data = np.ones(int(keep.sum()), dtype=np.int8)
    a = sp.csr_array((data, (i[keep], j[keep])), shape=(n, n))
    a.sum_duplicates()
    a.data[:] = 1
    return a


def ring(n: int) -> sp.csr_array:
    i = np.arange(n)
    return _pairs_matrix(np.concatenate((i, i)), np.concatenate(((i - 1) % n, (i + 1) % n)), n)


def grid(n: int) -> sp.csr_array:
    cols = math.ceil(math.sqrt(n))
    i = np.arange(n)
    right = i[(i % cols != cols - 1) & (i + 1 < n)]
    down = i[i + cols < n]
    src = np.concatenate((right, right + 1, down, down + cols))
    dst = np.concatenate((right + 1, right, down + cols, down))
    return _pairs_matrix(src, dst, n)


def knn(points: np.ndarray, k: int) -> sp.csr_array:
    n = len(points)
    k = min(k, n - 1)
    if k <= 0:
        return sp.csr_array((n, n), dtype=np.int8)
    _, nearest = cKDTree(points).query(points, k=k + 1)
    i = np.repeat(np.arange(n), k + 1)
    return _pairs_matrix(i, nearest.ravel(), n)


def disk(points: np.ndarray, radius: float) -> sp.csr_array:
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    return _pairs_matrix(np.concatenate((i, j)), np.concatenate((j, i)), len(points))


def _positive(text: str, what: str, cast: Callable[[str], float]) -> float:
    try:
        value = cast(text)
    except ValueError:
        raise TopologyError(f"expected {what}, found {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise TopologyError(f"expected {what}, found {text!r}")
    return value


def generate(rule: str, n: int, points: np.ndarray | None = None) -> sp.csr_array:
    """The matrix of a generator rule (ring, knn:K, disk:R, grid) for n robots; knn and disk
    use `points` (n, 2), the initial placement by default."""
    name, _, arg = rule.partition(":")
    name = name.lower()
    if name in ("knn", "disk") and points is None:
        from sim.placement import team_placement

        points = team_placement(n)[:, :2]
    if name == "ring" and not arg:
        return ring(n)
    if name == "grid" and not arg:
        return grid(n)
    if name == "knn" and arg:
        return knn(points, int(_positive(arg, "knn:K with a whole number K >= 1", int)))
    if name == "disk" and arg:
        return disk(points, _positive(arg, "disk:R with a radius R > 0 in metres", float))
    raise TopologyError(f"expected a topology {', '.join(TOPOLOGIES)}, found {rule!r}")


def edges(lines: Sequence[tuple[int, Sequence[str]]], n: int) -> sp.csr_array:
    """The matrix of ``CM# edges`` body lines (line number, tokens): pairs "i j", 1-based."""
    src: list[int] = []
    dst: list[int] = []
    for number, tokens in lines:
        if len(tokens) % 2:
            raise TopologyError(f"expected pairs 'i j', found {len(tokens)} numbers", number)
        robots = [_robot(token, n, number) for token in tokens]
        if any(a == b for a, b in zip(robots[0::2], robots[1::2], strict=True)):
            raise TopologyError("a robot does not receive from itself", number)
        src += robots[0::2]
        dst += robots[1::2]
    return _pairs_matrix(np.array(src, dtype=int), np.array(dst, dtype=int), n)


def _robot(token: str, n: int, line: int) -> int:
    """0-based index of a robot number 1..n."""
    try:
        value = int(token)
    except ValueError:
        value = 0
    if not 1 <= value <= n:
        raise TopologyError(f"expected a robot number 1-{n}, found {token!r}", line)
    return value - 1


def leaders(tokens: Sequence[str], n: int, line: int, code: Callable[[str], int]) -> np.ndarray:
    """Codes of an ``LA# rule`` line: "C [I=C | I-J=C ...]"; `code` checks one code."""
    if not tokens:
        raise TopologyError("expected a default code", line)
    out = np.full(n, code(tokens[0]), dtype=int)
    for token in tokens[1:]:
        where, sep, value = token.partition("=")
        if not sep:
            raise TopologyError(f"expected I=C or I-J=C, found {token!r}", line)
        first, _, last = where.partition("-")
        lo, hi = _robot(first, n, line), _robot(last or first, n, line)
        if hi < lo:
            raise TopologyError(f"robots {where} run backwards", line)
        out[lo : hi + 1] = code(value)
    return out


def format_matrix(matrix: sp.sparray) -> list[str]:
    """``edges`` body lines of a sparse matrix, 8 pairs a line."""
    coo = sp.coo_array(matrix)
    order = np.lexsort((coo.col, coo.row))
    pairs = [f"{i + 1} {j + 1}" for i, j in zip(coo.row[order], coo.col[order], strict=True)]
    return [" ".join(pairs[k : k + 8]) for k in range(0, len(pairs), 8)]


def format_leaders(codes: np.ndarray) -> str:
    """An ``LA# rule`` line: the commonest code, then runs of the others."""
    values, counts = np.unique(codes, return_counts=True)
    common = int(values[np.argmax(counts)])
    parts = [str(common)]
    k = 0
    while k < len(codes):
        if codes[k] == common:
            k += 1
            continue
        end = k
        while end + 1 < len(codes) and codes[end + 1] == codes[k]:
            end += 1
        where = f"{k + 1}" if end == k else f"{k + 1}-{end + 1}"
        parts.append(f"{where}={int(codes[k])}")
        k = end + 1
    return " ".join(parts)


def stage_matrix(rule: Sequence[str], rows: Sequence[tuple[int, Sequence[str]]], n: int):
    """The matrix of a ``CM#`` header's rule (its tokens after CM#) and body rows."""
    if len(rule) == 1 and rule[0].lower() == "edges":
        return edges(rows, n)
    if len(rule) != 1:
        raise TopologyError(f"expected one topology after CM#, found {' '.join(rule)!r}")
    if rows:
        raise TopologyError(f"a generated matrix ({rule[0]}) has no rows", rows[0][0])
    return generate(rule[0], n)


def same_matrix(a, b) -> bool:
    """Equal communication matrices, dense or sparse."""
    if sp.issparse(a) or sp.issparse(b):
        return a.shape == b.shape and (sp.csr_array(a) != sp.csr_array(b)).nnz == 0
    return np.array_equal(a, b)


def hears(matrix, i: int) -> list[int]:
    """0-based robots that robot i (0-based) receives from."""
    if sp.issparse(matrix):
        row = sp.csr_array(matrix)[[i], :]
        return sorted(int(j) for j in row.indices)
    return [int(j) for j in np.flatnonzero(matrix[i])]


def sparse_text(n: int, rule: str, leader: int = 1, code: int = 1, stages: int = 9) -> str:
    """A sparse experiment file: `stages` stages of topology `rule` for n robots, robot
    `leader` a leader (code 3), the others `code`; DF and CO zero."""
    if not 1 <= stages <= 9:
        raise ValueError(f"--stages: expected 1-9, not {stages}")
    if not 1 <= leader <= n:
        raise ValueError(f"--leader: expected a robot number 1-{n}, not {leader}")
    generate(rule, min(n, 2), np.zeros((min(n, 2), 2)))  # the rule's own message if bad
    out = [f"{ROBOTS_KEYWORD} {n}"]
    for k in range(1, stages + 1):
        out += [f"CM{k} {rule}", f"LA{k} rule", f"{code} {leader}=3"]
        out += [f"DF{k}", "0 0 0 0", f"CO{k}", "0 0 0 0 0 0"]
    return "\n".join(out) + "\n"
