"""Enumerated placement distributions, sampled with one uniform per copy.

Why: the reset placements of ScoreG and TemporalG are small finite distributions built from a
few nested uniform choices ("a random column, then a random free neighbour, ..."). Drawing
them step by step costs dozens of NumPy calls per reset; enumerating every outcome once with
its exact probability and sampling by inverse CDF (``searchsorted``) gives the same
distribution in a handful of calls. Tables are cached per (grid_size, padding).
"""

from __future__ import annotations

import functools

import numpy as np


class LayoutTable:
    """Rows ``(M, F)`` of integers with probabilities ``(M,)``; :meth:`sample` maps uniforms."""

    def __init__(self, rows, probs):
        self.rows = np.asarray(rows, dtype=np.intp)
        probs = np.asarray(probs, dtype=np.float64)
        if len(self.rows) == 0:
            raise ValueError("empty layout table")
        self.probs = probs / probs.sum()
        self.cdf = np.cumsum(self.probs)
        self.cdf[-1] = 1.0

    def sample(self, u: np.ndarray) -> np.ndarray:
        """``(n, F)`` rows for uniforms ``u (n,)`` in [0, 1)."""
        k = np.searchsorted(self.cdf, u, side="right")
        return self.rows[np.minimum(k, len(self.rows) - 1)]


def _flat(r: int, c: int, h: int, P: int) -> int:
    return (r + h) * P + c + h


def _inside(r: int, c: int, G: int) -> bool:
    return 0 <= r < G and 0 <= c < G


@functools.lru_cache(maxsize=32)
def scoreg_table(G: int, h: int) -> LayoutTable:
    """ScoreG: item 0 on a random column of row 0, item 1 on a random column of row G-1; a
    random permutation says which item each seat sees (``seen0`` = item seen by seat 0); the
    two seats' start cells are a uniformly random pair of distinct free cells, each at
    Manhattan 1 from the item its seat sees.

    The pair is drawn jointly so that no seat is favoured: on a 3x3 grid both items can share
    a neighbour, and drawing seat 0 first would give it that cell more often. From
    ``grid_size >= 4`` on the two neighbourhoods never meet, the joint draw is two independent
    uniform draws, and the table is the one of the sequential definition, bit for bit.

    Rows: ``(item0, item1, seen0, agent0, agent1)`` as padded flat cells (``P = G + 2h``).
    """
    P = G + 2 * h
    rows, probs = [], []
    for c0 in range(G):
        for c1 in range(G):
            items = [(0, c0), (G - 1, c1)]

            def free_nbrs(item):
                r, c = item
                out = []
                for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                    cell = (r + dr, c + dc)
                    if _inside(*cell, G) and cell not in items:
                        out.append(cell)
                return out

            for seen0 in (0, 1):
                pairs = [(a0, a1) for a0 in free_nbrs(items[seen0]) for a1 in free_nbrs(items[1 - seen0])
                         if a1 != a0]
                for a0, a1 in pairs:
                    rows.append((_flat(*items[0], h, P), _flat(*items[1], h, P), seen0,
                                 _flat(*a0, h, P), _flat(*a1, h, P)))
                    probs.append(1.0 / (G * G * 2 * len(pairs)))
    return LayoutTable(rows, probs)


@functools.lru_cache(maxsize=32)
def temporalg_table(G: int, h: int) -> LayoutTable:
    """TemporalG: a random seat on row 0 (the other on row G-1), columns uniform in 1..G-2;
    the two items are a uniformly random pair of cells, item ``s`` on a free cell of the 3x3
    block around seat ``s``, the items at Manhattan distance >= 2.

    The pair is drawn jointly so that neither item is favoured: on a 4x4 grid the blocks meet
    and drawing item 0 first would leave item 1 the constrained draw. From ``grid_size >= 5``
    on the distance rule never binds, the joint draw is two independent uniform draws, and the
    table is the one of the sequential definition, bit for bit.

    Rows: ``(agent0, agent1, item0, item1)`` as padded flat cells.
    """
    P = G + 2 * h
    rows, probs = [], []
    ring = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]
    ncol = G - 2
    for top in (0, 1):
        for c0 in range(1, G - 1):
            for c1 in range(1, G - 1):
                r0, r1 = (0, G - 1) if top else (G - 1, 0)
                agents = [(r0, c0), (r1, c1)]

                def free_ring(agent):
                    out = []
                    for dr, dc in ring:
                        cell = (agent[0] + dr, agent[1] + dc)
                        if _inside(*cell, G) and cell not in agents:
                            out.append(cell)
                    return out

                pairs = [(i0, i1) for i0 in free_ring(agents[0]) for i1 in free_ring(agents[1])
                         if abs(i1[0] - i0[0]) + abs(i1[1] - i0[1]) >= 2]
                for i0, i1 in pairs:
                    rows.append((_flat(*agents[0], h, P), _flat(*agents[1], h, P),
                                 _flat(*i0, h, P), _flat(*i1, h, P)))
                    probs.append(1.0 / (2 * ncol * ncol * len(pairs)))
    return LayoutTable(rows, probs)


def distinct_pair(u_i: np.ndarray, u_j: np.ndarray, m: int) -> tuple:
    """Two distinct uniformly random indices in ``[0, m)`` from two uniforms (ordered pair)."""
    i = np.minimum((u_i * m).astype(np.intp), m - 1)
    j = np.minimum((u_j * (m - 1)).astype(np.intp), m - 2)
    return i, j + (j >= i)


def near_index(i: np.ndarray, u: np.ndarray, m: int, steps: int) -> np.ndarray:
    """An index in ``[0, m)`` other than ``i``, uniformly among those at most ``steps`` from it."""
    lo, hi = np.maximum(i - steps, 0), np.minimum(i + steps, m - 1)
    count = hi - lo  # candidates in [lo, hi] without i
    j = lo + np.minimum((u * count).astype(np.intp), count - 1)
    return j + (j >= i)


def random_cells(keys: np.ndarray, cells: np.ndarray, blocked: np.ndarray | None, k: int):
    """``k`` distinct uniformly random cells per row, none in ``blocked``.

    ``keys (n, m)`` uniforms rank the candidate ``cells (m,)``; ``blocked (n, m)`` bool marks
    candidates to skip (ranked last). Returns ``(n, k)`` cells.
    """
    if blocked is not None:
        keys = np.where(blocked, 2.0, keys)
    order = np.argsort(keys, axis=1, kind="stable")[:, :k]
    return cells[order]
