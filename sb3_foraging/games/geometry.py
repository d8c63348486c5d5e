"""Grid geometry shared by all copies: padded flat cell indices and lookup tables.

Why: every position is kept as one integer index into a grid padded by ``h = view_size // 2``
wall cells on each side (side ``P = grid_size + 2h``). Then a move is one addition
(``+-P`` or ``+-1``), the wall test is a lookup, the observation crop is one gather, and
Chebyshev distances / crop offsets between two cells are lookups in ``(P*P, P*P)`` tables
(computed arithmetically instead when the grid is too large for tables).
"""

from __future__ import annotations

import numpy as np

#: the largest ``P*P`` for which the pairwise tables are built (1600**2 int16 = 5 MB each)
TABLE_LIMIT = 1600


class Geometry:
    """Padded-grid index arithmetic for a ``grid_size`` grid seen through ``view_size`` crops."""

    def __init__(self, grid_size: int, view_size: int, table_limit: int = TABLE_LIMIT):
        self.G = G = int(grid_size)
        self.K = K = int(view_size)
        self.h = h = K // 2
        self.P = P = G + 2 * h
        self.PP = PP = P * P
        self.rows, self.cols = np.divmod(np.arange(PP), P)
        self.inside = (
            (self.rows >= h) & (self.rows < h + G) & (self.cols >= h) & (self.cols < h + G)
        )
        self.wall = ~self.inside
        #: observation ``position`` of every padded cell: (row, col) / grid_size
        self.pos_obs = np.stack([(self.rows - h) / G, (self.cols - h) / G], -1).astype(np.float32)
        #: flat index offset of up, down, left, right, pick_up (no move)
        self.delta = np.array([-P, P, -1, 1, 0], dtype=np.intp)
        #: padded flat index of every inner cell, row-major
        self.inner_cells = np.flatnonzero(self.inside)
        self.has_tables = PP <= table_limit
        if self.has_tables:
            dr = self.rows[None, :] - self.rows[:, None]
            dc = self.cols[None, :] - self.cols[:, None]
            self._cheb = np.maximum(np.abs(dr), np.abs(dc)).astype(np.int16)
            inview = (np.abs(dr) <= h) & (np.abs(dc) <= h)
            self._rel = np.where(inview, (dr + h) * K + (dc + h), -1).astype(np.int16)

    def to_flat(self, rc: np.ndarray) -> np.ndarray:
        """(..., 2) (row, col) inner coordinates -> padded flat indices."""
        rc = np.asarray(rc, dtype=np.intp)
        return (rc[..., 0] + self.h) * self.P + rc[..., 1] + self.h

    def to_rc(self, p: np.ndarray) -> np.ndarray:
        """Padded flat indices -> (..., 2) int64 (row, col) inner coordinates."""
        p = np.asarray(p)
        return np.stack([self.rows[p] - self.h, self.cols[p] - self.h], -1).astype(np.int64)

    def cheb(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Chebyshev distance between padded cells ``p`` and ``q`` (broadcasting)."""
        if self.has_tables:
            return self._cheb[p, q]
        return np.maximum(
            np.abs(self.rows[q] - self.rows[p]), np.abs(self.cols[q] - self.cols[p])
        )

    def manhattan(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Manhattan distance between padded cells (used only at reset)."""
        return np.abs(self.rows[q] - self.rows[p]) + np.abs(self.cols[q] - self.cols[p])

    def rel(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Flat index ``i*K + j`` of cell ``q`` inside the crop centred on ``p``; -1 if outside."""
        if self.has_tables:
            return self._rel[p, q]
        h, K = self.h, self.K
        dr = self.rows[q] - self.rows[p]
        dc = self.cols[q] - self.cols[p]
        inview = (np.abs(dr) <= h) & (np.abs(dc) <= h)
        return np.where(inview, (dr + h) * K + (dc + h), -1)

