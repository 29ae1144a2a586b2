"""The bus between agents: it applies the communication matrix (and, when asked, loss).

Robot i hears robot j in a tick only when a_ij = 1 in the stage's matrix, both robots are
connected (code != 0) and, with loss on, the message survived. The result is the sparse
matrix the controllers read neighbours through. A delay (which tick's messages travel over
these links) is the team's: `gcs/runner/team.py` keeps the last published messages.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from controllers.base import Topology


class Bus:
    def __init__(self, loss: float = 0.0, seed: int = 0):
        if not 0.0 <= loss < 1.0:
            raise ValueError("bus loss must be in [0, 1)")
        self.loss = loss
        self._rng = np.random.default_rng(seed)
        self._matrix: object = None
        self._codes = np.zeros(0)
        self._topology: Topology | None = None

    def links(self, matrix: np.ndarray | sp.sparray, codes: np.ndarray) -> Topology:
        """The matrix of messages delivered this tick: dense or sparse (N, N) `matrix`, the
        stage's, kept as long as the same matrix object and codes come."""
        if matrix is not self._matrix or not np.array_equal(codes, self._codes):
            self._matrix, self._codes = matrix, np.array(codes)
            self._topology = Topology(connected_links(matrix, codes))
        assert self._topology is not None
        if self.loss == 0.0:
            return self._topology
        kept = self._topology.A.copy()
        kept.data = kept.data * (self._rng.random(kept.data.shape) >= self.loss)
        kept.eliminate_zeros()
        return Topology(kept)


def connected_links(matrix: np.ndarray | sp.sparray, codes: np.ndarray):
    """The links a_ij between connected robots (both codes != 0), no self-links, as floats."""
    connected = np.asarray(codes) != 0
    if sp.issparse(matrix):
        coo = sp.coo_array(matrix)
        i, j = coo.row, coo.col
        keep = (i != j) & connected[i] & connected[j] & (coo.data != 0)
        data = coo.data[keep].astype(float)
        return sp.csr_array((data, (i[keep], j[keep])), shape=coo.shape)
    a = matrix.astype(float) * connected[:, None] * connected[None, :]
    np.fill_diagonal(a, 0.0)
    return a
