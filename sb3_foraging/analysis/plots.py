"""PNG plots of the evaluation report (SR / LS matrices, decoding, t-SNE, distance, rendezvous).

Each function draws on its own ``matplotlib.figure.Figure`` with the Agg canvas (no pyplot, no
global backend switch, safe in scripts and tests without a display), writes a PNG to ``path``
(parent folders created) and returns ``path`` as a string.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sb3_foraging.analysis.social import by_distance_stats


def _figure(width: float = 5.0, height: float = 4.0):
    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot(1, 1, 1)


def _save(fig, path) -> str:
    path = os.fspath(path)
    parent = os.path.dirname(path)
    if parent:
        os.makedirs(parent, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path


def plot_matrix(matrix, path, title: str, cbar_label: str, labels: Sequence[str] | None = None,
                vmin: float = 0.0, vmax: float = 1.0, xlabel: str = "agent j",
                ylabel: str = "agent i", annotate: bool = True) -> str:
    """Heatmap of an ``(N, N)`` pair matrix with a colour bar and optional cell values."""
    m = np.asarray(matrix, dtype=np.float64)
    if m.ndim != 2:
        raise ValueError(f"matrix: expected a 2-D array, got shape {m.shape}")
    n_rows, n_cols = m.shape
    if labels is not None and len(labels) != max(n_rows, n_cols):
        raise ValueError(f"labels: expected {max(n_rows, n_cols)} labels, got {len(labels)}")
    fig, ax = _figure(1.5 + 0.45 * max(n_cols, 6), 1.0 + 0.4 * max(n_rows, 6))
    im = ax.imshow(m, vmin=vmin, vmax=vmax, cmap="viridis")
    fig.colorbar(im, ax=ax, label=cbar_label)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    names = [str(k) for k in range(max(n_rows, n_cols))] if labels is None else list(labels)
    ax.set_xticks(range(n_cols), names[:n_cols])
    ax.set_yticks(range(n_rows), names[:n_rows])
    if annotate and n_rows * n_cols <= 400:
        mid = (vmin + vmax) / 2.0
        for i in range(n_rows):
            for j in range(n_cols):
                if np.isfinite(m[i, j]):
                    ax.text(j, i, f"{m[i, j]:.2f}", ha="center", va="center", fontsize=7,
                            color="black" if m[i, j] > mid else "white")
    return _save(fig, path)


def plot_sr_matrix(sr_matrix, path, title: str = "Success rate SR(i, j)",
                   labels: Sequence[str] | None = None) -> str:
    """SR matrix heatmap (rows: agent i, columns: partner j), colour scale 0..1."""
    return plot_matrix(sr_matrix, path, title, "success rate", labels)


def plot_ls_matrix(ls_matrix, path, title: str = "Language similarity LS(i, j)",
                   labels: Sequence[str] | None = None) -> str:
    """LS matrix heatmap, colour scale 0..1."""
    return plot_matrix(ls_matrix, path, title, "LS", labels)


def _as_result(r) -> dict:
    d = r.to_dict() if hasattr(r, "to_dict") else dict(r)
    if "accuracy_mean" not in d:
        raise ValueError(f"results: decoding entries need 'accuracy_mean', got keys {sorted(d)}")
    return d


def plot_decoding(results: Mapping, path, title: str = "Decoding accuracy") -> str:
    """Bars of decoding accuracy (error bars: std over seeds) with a chance line on each bar.

    ``results`` maps attribute -> result (a :class:`DecodingResult` or its dict), or attribute ->
    {feature source -> result} for grouped bars (e.g. "Integer Msg" vs "Embedding"). The dashed
    line on each bar is its majority-class chance level (uniform 1/n_classes when absent).
    """
    if not results:
        raise ValueError("results: expected at least one attribute")
    attrs = list(results)
    grouped = not all(hasattr(results[a], "to_dict") or "accuracy_mean" in results[a]
                      for a in attrs)
    table = {a: ({s: _as_result(r) for s, r in results[a].items()} if grouped
                 else {"": _as_result(results[a])}) for a in attrs}
    sources = list(dict.fromkeys(s for a in attrs for s in table[a]))
    width = 0.8 / len(sources)
    fig, ax = _figure(1.5 + 1.2 * len(attrs) * max(1, len(sources) / 2), 4.0)
    colours = [f"C{k}" for k in range(len(sources))]
    chance_labelled = False
    for k, src in enumerate(sources):
        xs, means, stds, chances = [], [], [], []
        for x, a in enumerate(attrs):
            if src not in table[a]:
                continue
            r = table[a][src]
            xs.append(x - 0.4 + width * (k + 0.5))
            means.append(r["accuracy_mean"])
            stds.append(r.get("accuracy_std", 0.0))
            chances.append(r.get("chance_majority", r.get("chance_uniform", np.nan)))
        ax.bar(xs, means, width=width * 0.9, yerr=stds, capsize=3, color=colours[k],
               label=src if src else None)
        for x, c in zip(xs, chances):
            if np.isfinite(c):
                ax.hlines(c, x - width * 0.45, x + width * 0.45, colors="black",
                          linestyles="--", label=None if chance_labelled else "chance")
                chance_labelled = True
    ax.set_xticks(range(len(attrs)), [str(a) for a in attrs])
    ax.set_ylim(0.0, 1.05)
    ax.set_xlabel("attribute")
    ax.set_ylabel("test accuracy")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def plot_tsne(points, agent_ids, path, title: str = "t-SNE of message-embedding chains",
              agent_names: Mapping | None = None) -> str:
    """Scatter of ``(n, 2)`` t-SNE points coloured by the speaking agent."""
    pts = np.asarray(points, dtype=np.float64)
    ids = np.asarray(agent_ids).reshape(-1)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points: expected (n, 2), got shape {pts.shape}")
    if ids.shape[0] != pts.shape[0]:
        raise ValueError(f"agent_ids: expected {pts.shape[0]} ids like points, got {ids.shape[0]}")
    fig, ax = _figure(5.5, 4.5)
    for k, agent in enumerate(np.unique(ids)):
        sel = ids == agent
        name = agent_names.get(agent, agent) if agent_names else agent
        ax.scatter(pts[sel, 0], pts[sel, 1], s=8, alpha=0.6, color=f"C{k % 10}",
                   label=f"agent {name}")
    ax.set_title(title)
    ax.set_xlabel("t-SNE 1")
    ax.set_ylabel("t-SNE 2")
    ax.legend(loc="best", fontsize=7, markerscale=2)
    return _save(fig, path)


def plot_vs_distance(series, dist, path, ylabel: str = "LS",
                     title: str | None = None) -> str:
    """Mean (+- std over pairs) of pair matrices against shortest-path distance.

    ``series`` is one ``(N, N)`` matrix or a mapping name -> matrix (e.g. several networks or
    training regimes), all against the same ``dist`` (or a mapping name -> dist).
    """
    items = series.items() if isinstance(series, Mapping) else [("", series)]
    fig, ax = _figure(5.0, 3.8)
    for k, (name, matrix) in enumerate(items):
        d_mat = dist[name] if isinstance(dist, Mapping) else dist
        stats = by_distance_stats(matrix, d_mat)
        xs = list(stats)
        ax.errorbar(xs, [stats[x]["mean"] for x in xs], yerr=[stats[x]["std"] for x in xs],
                    marker="o", capsize=3, color=f"C{k % 10}", label=name if name else None)
    ax.set_xlabel("shortest-path distance")
    ax.set_ylabel(ylabel)
    ax.set_title(title if title is not None else f"{ylabel} vs social distance")
    ax.xaxis.get_major_locator().set_params(integer=True)
    if isinstance(series, Mapping):
        ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def rendezvous_counts(cells, grid_size: int) -> np.ndarray:
    """``(grid_size, grid_size)`` counts of ``(row, col)`` cells (rows with -1 are skipped)."""
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    c = c[(c >= 0).all(axis=1)]
    if c.size and c.max() >= grid_size:
        raise ValueError(f"cells: coordinates must lie in [0, {grid_size}), got max {c.max()}")
    counts = np.zeros((grid_size, grid_size), dtype=np.int64)
    np.add.at(counts, (c[:, 0], c[:, 1]), 1)
    return counts


def plot_rendezvous(data, path, grid_size: int | None = None,
                    title: str = "Rendezvous map") -> str:
    """Heatmap of where agents first meet (TemporalG): each cell's share of the agents' cells at
    their first meetings (both agents of a meeting count, so the shares of a met episode add to 1
    over its two cells, and a cell one agent always meets in reads 0.5).

    ``data`` is a ``(K, K)`` count grid, or ``(n, 2)`` first-meeting cells with ``grid_size``.
    """
    arr = np.asarray(data)
    if grid_size is not None:
        counts = rendezvous_counts(arr, grid_size)
    elif arr.ndim == 2 and arr.shape[0] == arr.shape[1]:
        counts = arr.astype(np.float64)
    else:
        raise ValueError(f"grid_size: needed for (n, 2) cells, got data of shape {arr.shape}")
    total = counts.sum()
    share = counts / total if total > 0 else counts.astype(np.float64)
    fig, ax = _figure(5.0, 4.2)
    im = ax.imshow(share, cmap="magma", vmin=0.0)
    fig.colorbar(im, ax=ax, label="share of agent cells at first meeting")
    ax.set_title(title)
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    k = share.shape[0]
    ax.set_xticks(range(k))
    ax.set_yticks(range(k))
    return _save(fig, path)
