"""Linear decoding of item attributes from message chains, with chance levels.

The paper (Results, "decoding"): one-vs-rest logistic regression, trained on 3500 message chains
and tested on 1500, "using 3-fold cross-validation across 3 random seeds". We read this as: for
each seed, draw a random 3500 / 1500 train / test split; run 3-fold cross-validation on the
training part (to pick ``C`` when several are given, and to report a CV accuracy); refit on the
whole training part and score the held-out test part. The headline accuracy is the mean (and
std) of the test accuracies over the seeds.

Chance levels: ``chance_majority`` is the accuracy of always answering the most frequent class of
the test labels (averaged over seeds), ``chance_uniform`` is ``1 / n_classes``.

Features:
- :func:`token_features`: integer tokens one-hot per position; positions past a chain's end (or
  the game's "nothing received" value ``vocab_size``) are the extra "none" symbol, so chains of
  different lengths share one feature layout.
- :func:`embedding_features`: the receiver's message embeddings ``(T, D)`` per step, zero-padded
  after the chain's end and flattened.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from sb3_foraging.analysis.language import pad_sequences


def token_features(chains, vocab_size: int, lengths=None, max_len: int | None = None) -> np.ndarray:
    """One-hot ``(n, max_len * (vocab_size + 1))`` float32 features of integer message chains.

    Token ``vocab_size`` ("nothing") and padding map to the last slot of each position; chains
    longer than ``max_len`` are cut.
    """
    if int(vocab_size) < 1:
        raise ValueError(f"vocab_size: expected >= 1, got {vocab_size}")
    tokens, lens = pad_sequences(chains, lengths)
    if tokens.size and tokens.max() > vocab_size:
        raise ValueError(f"chains: token {tokens.max()} > vocab_size {vocab_size}")
    width = tokens.shape[1] if max_len is None else int(max_len)
    if width < 1:
        raise ValueError(f"max_len: expected >= 1, got {max_len}")
    grid = np.full((tokens.shape[0], width), vocab_size, dtype=np.int64)
    keep = min(width, tokens.shape[1])
    grid[:, :keep] = np.where(tokens[:, :keep] < 0, vocab_size, tokens[:, :keep])
    onehot = np.zeros((tokens.shape[0], width, vocab_size + 1), dtype=np.float32)
    np.put_along_axis(onehot, grid[..., None], 1.0, axis=2)
    return onehot.reshape(tokens.shape[0], -1)


def embedding_features(chains, lengths=None, max_len: int | None = None) -> np.ndarray:
    """Flattened, zero-padded ``(n, max_len * D)`` float32 features of embedding chains.

    ``chains`` is an ``(n, T, D)`` array (steps past ``lengths[k]`` are zeroed) or a list of
    ``(t_k, D)`` arrays; an ``(n, F)`` array is returned as is (already flat).
    """
    if isinstance(chains, np.ndarray) and chains.ndim == 2 and lengths is None:
        return chains.astype(np.float32, copy=False)
    if isinstance(chains, np.ndarray) and chains.ndim == 3:
        arr = chains.astype(np.float32, copy=True)
        n, t_max, _ = arr.shape
        if lengths is not None:
            lens = np.asarray(lengths, dtype=np.int64).reshape(-1)
            if lens.shape[0] != n:
                raise ValueError(f"lengths: expected {n} entries, got {lens.shape[0]}")
            arr[np.arange(t_max)[None, :] >= lens[:, None]] = 0.0
        rows = arr
    else:
        items = [np.asarray(c, dtype=np.float32) for c in chains]
        if not items:
            raise ValueError("chains: expected at least one chain")
        if any(c.ndim != 2 for c in items):
            raise ValueError("chains: every chain must be a (t, D) array")
        dims = {c.shape[1] for c in items}
        if len(dims) != 1:
            raise ValueError(f"chains: embedding sizes differ: {sorted(dims)}")
        if lengths is not None:
            items = [c[:k] for c, k in zip(items, np.asarray(lengths).reshape(-1))]
        t_max = max(c.shape[0] for c in items)
        rows = np.zeros((len(items), t_max, dims.pop()), dtype=np.float32)
        for k, c in enumerate(items):
            rows[k, : c.shape[0]] = c
    if max_len is not None:
        width = int(max_len)
        if width < 1:
            raise ValueError(f"max_len: expected >= 1, got {max_len}")
        fixed = np.zeros((rows.shape[0], width, rows.shape[2]), dtype=np.float32)
        keep = min(width, rows.shape[1])
        fixed[:, :keep] = rows[:, :keep]
        rows = fixed
    return rows.reshape(rows.shape[0], -1)


def score_bins(scores, width: int = 25, n_bins: int = 10) -> np.ndarray:
    """ScoreG score classes: ``(score - 1) // width`` clipped to ``0 .. n_bins - 1``.

    Scores lie in 2..250 (spec), so the 10 bins of 25 are 1-25, 26-50, ..., 226-250.
    """
    if int(width) < 1 or int(n_bins) < 1:
        raise ValueError(f"width/n_bins: expected >= 1, got {width}/{n_bins}")
    s = np.asarray(scores, dtype=np.int64)
    return np.clip((s - 1) // int(width), 0, int(n_bins) - 1)


@dataclass
class DecodingResult:
    """Accuracy of one attribute's decoder; ``to_dict`` gives JSON-ready values."""

    accuracy_mean: float
    accuracy_std: float
    cv_accuracy_mean: float
    chance_majority: float
    chance_uniform: float
    n_classes: int
    n_train: int
    n_test: int
    accuracies: list = field(default_factory=list)
    best_c: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def _make_model(c: float, max_iter: int, standardize: bool):
    from sklearn.linear_model import LogisticRegression
    from sklearn.multiclass import OneVsRestClassifier
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    clf = OneVsRestClassifier(LogisticRegression(C=c, max_iter=max_iter))
    return make_pipeline(StandardScaler(), clf) if standardize else clf


def _fit_score(x_tr, y_tr, x_te, y_te, c, max_iter, standardize) -> float:
    classes = np.unique(y_tr)
    if classes.size == 1:  # a one-class training set: the only sensible answer is that class
        return float(np.mean(y_te == classes[0]))
    model = _make_model(c, max_iter, standardize)
    model.fit(x_tr, y_tr)
    return float(np.mean(model.predict(x_te) == y_te))


def decode_attribute(
    features,
    labels,
    n_train: int | None = 3500,
    n_test: int | None = 1500,
    folds: int = 3,
    seeds: Sequence[int] = (0, 1, 2),
    Cs: Sequence[float] = (1.0,),
    max_iter: int = 1000,
    standardize: bool = True,
) -> DecodingResult:
    """Decode ``labels (n,)`` from ``features (n, F)`` with one-vs-rest logistic regression.

    ``n_train`` / ``n_test`` episodes per seed (``None`` for both: a 70 / 30 split of what is
    there); ``folds``-fold CV on the training part picks ``C`` among ``Cs`` and gives
    ``cv_accuracy_mean``. See the module docstring for the protocol and chance levels.
    """
    from sklearn.model_selection import KFold

    x = np.asarray(features, dtype=np.float64)
    y = np.asarray(labels).reshape(-1)
    if x.ndim != 2:
        raise ValueError(f"features: expected (n, F), got shape {x.shape}")
    n = x.shape[0]
    if y.shape[0] != n:
        raise ValueError(f"labels: expected {n} labels like features, got {y.shape[0]}")
    if n_train is None and n_test is None:
        n_train = int(round(0.7 * n))
        n_test = n - n_train
    if n_train is None or n_test is None or n_train < folds or n_test < 1:
        raise ValueError(f"n_train/n_test: expected n_train >= folds and n_test >= 1 (or both "
                         f"None), got {n_train}/{n_test}")
    if n_train + n_test > n:
        raise ValueError(f"n_train + n_test: {n_train} + {n_test} exceeds the {n} samples")
    if folds < 2:
        raise ValueError(f"folds: expected >= 2, got {folds}")
    if not seeds:
        raise ValueError("seeds: expected at least one seed")
    if not Cs or min(Cs) <= 0:
        raise ValueError(f"Cs: expected positive regularisation strengths, got {Cs}")

    accs, cvs, majority, best = [], [], [], []
    for seed in seeds:
        perm = np.random.default_rng(seed).permutation(n)
        tr, te = perm[:n_train], perm[n_train:n_train + n_test]
        kf = KFold(n_splits=folds, shuffle=True, random_state=seed)
        cv_by_c = []
        for c in Cs:
            scores = [_fit_score(x[tr[a]], y[tr[a]], x[tr[b]], y[tr[b]], c, max_iter, standardize)
                      for a, b in kf.split(tr)]
            cv_by_c.append(float(np.mean(scores)))
        k_best = int(np.argmax(cv_by_c))
        best.append(float(Cs[k_best]))
        cvs.append(cv_by_c[k_best])
        accs.append(_fit_score(x[tr], y[tr], x[te], y[te], Cs[k_best], max_iter, standardize))
        _, counts = np.unique(y[te], return_counts=True)
        majority.append(float(counts.max() / te.size))
    return DecodingResult(
        accuracy_mean=float(np.mean(accs)),
        accuracy_std=float(np.std(accs)),
        cv_accuracy_mean=float(np.mean(cvs)),
        chance_majority=float(np.mean(majority)),
        chance_uniform=1.0 / np.unique(y).size,
        n_classes=int(np.unique(y).size),
        n_train=int(n_train),
        n_test=int(n_test),
        accuracies=[float(a) for a in accs],
        best_c=best,
    )
