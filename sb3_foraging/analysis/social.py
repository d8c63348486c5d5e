"""Shortest-path distances in a population's social network, and metrics grouped by distance.

The paper plots LS and SR against the shortest-path distance between two agents (distance 1:
co-trained; more: never paired). Networks are undirected edge sets over agents ``0 .. n-1``
(``sb3_foraging.population.networks.make_network``). BFS from all sources at once with boolean
matrix products, so no ``networkx`` dependency.
"""

from __future__ import annotations

import numpy as np

#: Distance of a pair that no path connects.
UNREACHABLE = -1


def adjacency(n: int, edges) -> np.ndarray:
    """Symmetric boolean ``(n, n)`` adjacency of an undirected edge list (self-loops dropped)."""
    if int(n) < 1:
        raise ValueError(f"n: expected >= 1 agents, got {n}")
    e = np.asarray(list(edges), dtype=np.int64).reshape(-1, 2)
    if e.size and (e.min() < 0 or e.max() >= n):
        raise ValueError(f"edges: agent ids must lie in [0, {n}), got {e.min()}..{e.max()}")
    adj = np.zeros((n, n), dtype=bool)
    adj[e[:, 0], e[:, 1]] = True
    adj[e[:, 1], e[:, 0]] = True
    np.fill_diagonal(adj, False)
    return adj


def shortest_path_lengths(n: int, edges) -> np.ndarray:
    """``(n, n)`` int64 hop distances; 0 on the diagonal, :data:`UNREACHABLE` where disconnected."""
    adj = adjacency(n, edges).astype(np.int64)
    dist = np.full((n, n), UNREACHABLE, dtype=np.int64)
    np.fill_diagonal(dist, 0)
    frontier = np.eye(n, dtype=bool)
    visited = frontier.copy()
    hops = 0
    while frontier.any():
        hops += 1
        frontier = ((frontier.astype(np.int64) @ adj) > 0) & ~visited
        dist[frontier] = hops
        visited |= frontier
    return dist


def _pairs(matrix, dist) -> tuple[np.ndarray, np.ndarray]:
    m = np.asarray(matrix, dtype=np.float64)
    d = np.asarray(dist, dtype=np.int64)
    if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape != d.shape:
        raise ValueError(f"matrix/dist: expected equal square shapes, got {m.shape} and {d.shape}")
    keep = ~np.eye(m.shape[0], dtype=bool) & (d != UNREACHABLE)
    return m[keep], d[keep]


def by_distance(matrix, dist) -> dict[int, float]:
    """Mean of ``matrix[i, j]`` over ordered pairs ``i != j`` at each shortest-path distance.

    Unreachable pairs are left out. Keys are sorted distances ``1, 2, ...``.
    """
    return {d: s["mean"] for d, s in by_distance_stats(matrix, dist).items()}


def by_distance_stats(matrix, dist) -> dict[int, dict]:
    """Per distance: ``{"mean", "std", "count"}`` over ordered pairs ``i != j`` (for error bars).

    NaN entries (e.g. an LS with nothing said to compare) are left out; a distance whose pairs
    are all NaN has mean and std NaN and count 0.
    """
    values, d = _pairs(matrix, dist)
    out = {}
    for k in np.unique(d):
        v = values[(d == k) & np.isfinite(values)]
        if v.size == 0:
            out[int(k)] = {"mean": float("nan"), "std": float("nan"), "count": 0}
            continue
        out[int(k)] = {"mean": float(v.mean()), "std": float(v.std()), "count": int(v.size)}
    return out
