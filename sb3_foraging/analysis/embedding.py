"""t-SNE of message-embedding chains (paper appendix: chains of two agents separate in 2-XP).

Chains are flattened and zero-padded as in :func:`sb3_foraging.analysis.decoding.embedding_features`
(an ``(n, F)`` array is used as is, so token one-hot features work too). The plot colours the
points by the speaking agent (:func:`sb3_foraging.analysis.plots.plot_tsne`).
"""

from __future__ import annotations

import numpy as np

from sb3_foraging.analysis.decoding import embedding_features


def effective_perplexity(n: int, perplexity: float = 30.0) -> float:
    """Perplexity guarded for small ``n``: ``min(perplexity, max(1, (n - 1) / 3))`` (< ``n``)."""
    if n < 2:
        raise ValueError(f"n: t-SNE needs at least 2 points, got {n}")
    return float(min(perplexity, max(1.0, (n - 1) / 3.0)))


def tsne_embed(chains, seed: int = 0, perplexity: float = 30.0, lengths=None,
               max_iter: int = 1000) -> np.ndarray:
    """2-D t-SNE coordinates ``(n, 2)`` of ``n`` message-embedding chains (seeded)."""
    from sklearn.manifold import TSNE

    if perplexity <= 0:
        raise ValueError(f"perplexity: expected > 0, got {perplexity}")
    x = embedding_features(chains, lengths=lengths).astype(np.float64)
    n = x.shape[0]
    if n == 1:
        return np.zeros((1, 2))
    init = "pca" if min(x.shape) >= 2 else "random"
    tsne = TSNE(n_components=2, perplexity=effective_perplexity(n, perplexity), init=init,
                random_state=int(seed), max_iter=max(250, int(max_iter)))
    return tsne.fit_transform(x)
