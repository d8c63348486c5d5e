"""Social networks over a population of N agents: who may be paired with whom.

Every network is an undirected simple graph returned as a ``frozenset`` of edges ``(i, j)`` with
``i < j``. The paper used N = 15; every builder here is defined for any N >= 2:

- ``fc``   fully connected: every pair.
- ``ring`` edges ``(i, i+1 mod N)``.
- ``clq``  ring plus triangle-closing edges ``(3k, 3k+2)`` for every ``3k + 2 < N``. For N = 15 these
  are the paper's (0,2), (3,5), (6,8), (9,11), (12,14): five triangles hung on the ring.
- ``ws``   Watts-Strogatz small world, ``k = 4`` nearest neighbours, rewiring probability
  ``beta = 0.2``, drawn from a NumPy ``Generator`` seeded with ``seed`` (the reference code
  regenerated it unseeded at every import). A draw that leaves the graph disconnected is
  rejected and redrawn from the same generator, so the result is connected and reproducible.
  For small N the lattice degree is the largest even ``k <= min(4, N - 1)`` (N = 3, 4: the
  lattice is a ring, then rewired the same way).
- ``lrc``  ring plus N long-range chords: all non-ring pairs are ranked by their circular
  distance ``min(|i-j|, N-|i-j|)``, farthest first, ties by the start node ``i`` of the chord
  ``(i, i+d mod N)``, and the first N are added (fewer when fewer non-ring pairs exist). For
  N = 15 that is the 15 chords ``(i, i+7 mod 15)``, giving every agent degree 4; the start-node
  tie-break spreads chords evenly round the ring for other N.

For N = 2 every network is the single edge (0, 1).
"""

from __future__ import annotations

from typing import Iterable, Optional

import numpy as np

__all__ = ["NETWORKS", "make_network", "neighbours", "is_connected", "edges_to_list"]

#: Network names accepted by :func:`make_network`.
NETWORKS = ("fc", "ring", "clq", "ws", "lrc")

Edges = frozenset  # frozenset[tuple[int, int]]


def _edge(i: int, j: int) -> tuple[int, int]:
    return (int(min(i, j)), int(max(i, j)))


def _check_n(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n={n!r} must be an integer >= 2 (a population needs two agents)")
    return int(n)


def _ring(n: int) -> set[tuple[int, int]]:
    return {_edge(i, (i + 1) % n) for i in range(n)}


def _fc(n: int) -> set[tuple[int, int]]:
    return {(i, j) for i in range(n) for j in range(i + 1, n)}


def _clq(n: int) -> set[tuple[int, int]]:
    edges = _ring(n)
    edges.update(_edge(3 * k, 3 * k + 2) for k in range(n) if 3 * k + 2 < n)
    return edges


def _lrc(n: int) -> set[tuple[int, int]]:
    edges = _ring(n)
    candidates = []
    for d in range(n // 2, 1, -1):  # farthest circular distance first; d = 1 is the ring itself
        for i in range(n):
            j = (i + d) % n
            if 2 * d == n and i >= j:  # the diameter chord (i, i+n/2) would be listed twice
                continue
            candidates.append(_edge(i, j))
    chords = 0
    for edge in candidates:
        if chords >= n:
            break
        if edge not in edges:
            edges.add(edge)
            chords += 1
    return edges


def _ws(n: int, seed: Optional[int], k: int = 4, beta: float = 0.2, max_tries: int = 1000) -> set[tuple[int, int]]:
    k = min(k, n - 1)
    k -= k % 2
    if k < 2:
        return {(0, 1)}
    rng = np.random.default_rng(seed)
    for _ in range(max_tries):
        adjacency = [set() for _ in range(n)]
        for i in range(n):
            for step in range(1, k // 2 + 1):
                j = (i + step) % n
                adjacency[i].add(j)
                adjacency[j].add(i)
        # rewire each lattice edge (i, i+step) with probability beta, lattice order as in WS 1998
        for step in range(1, k // 2 + 1):
            for i in range(n):
                j = (i + step) % n
                if rng.random() >= beta or j not in adjacency[i]:
                    continue
                choices = [w for w in range(n) if w != i and w not in adjacency[i]]
                if not choices:
                    continue
                w = choices[int(rng.integers(len(choices)))]
                adjacency[i].discard(j)
                adjacency[j].discard(i)
                adjacency[i].add(w)
                adjacency[w].add(i)
        edges = {_edge(i, j) for i in range(n) for j in adjacency[i]}
        if is_connected(edges, n):
            return edges
    raise RuntimeError(f"no connected Watts-Strogatz graph in {max_tries} draws for n={n}")  # pragma: no cover


def make_network(name: str, n: int, seed: Optional[int] = None) -> frozenset:
    """The edge set of network ``name`` over ``n`` agents (``seed`` is used by ``ws`` only).

    :raises ValueError: unknown ``name`` or ``n < 2``, naming the value.
    """
    if not isinstance(name, str) or name.lower() not in NETWORKS:
        raise ValueError(f"unknown network={name!r}; valid networks: {list(NETWORKS)}")
    n = _check_n(n)
    name = name.lower()
    if n == 2:
        return frozenset({(0, 1)})
    builders = {"fc": _fc, "ring": _ring, "clq": _clq, "lrc": _lrc}
    edges = _ws(n, seed) if name == "ws" else builders[name](n)
    return frozenset(edges)


def _check_edges(edges: Iterable, n: int) -> list[tuple[int, int]]:
    out = []
    for edge in edges:
        i, j = (int(v) for v in edge)
        if not (0 <= i < n and 0 <= j < n) or i == j:
            raise ValueError(f"edge {tuple(edge)!r} is not a pair of distinct agents in 0..{n - 1}")
        out.append(_edge(i, j))
    return out


def neighbours(edges: Iterable, n: int) -> list[np.ndarray]:
    """Sorted neighbour ids (int64 arrays) of each of the ``n`` agents."""
    n = _check_n(n)
    adjacency = [set() for _ in range(n)]
    for i, j in _check_edges(edges, n):
        adjacency[i].add(j)
        adjacency[j].add(i)
    return [np.array(sorted(a), dtype=np.int64) for a in adjacency]


def is_connected(edges: Iterable, n: int) -> bool:
    """Whether every agent can reach every other through ``edges``."""
    from sb3_foraging.analysis.social import shortest_path_lengths

    return bool(np.all(shortest_path_lengths(n, edges)[0] >= 0))


def edges_to_list(edges: Iterable) -> list[list[int]]:
    """Edges as a sorted list of ``[i, j]`` lists (for YAML manifests)."""
    return [list(e) for e in sorted(_edge(*e) for e in edges)]
