"""Language metrics over token sequences: edit distance, LS, topsim, PosDis, BosDis, MI.

Messages are sequences of integer tokens ``0 .. vocab_size - 1``. Episodes end at different
times, so a batch of sequences is either a list of 1-D sequences or a 2-D integer array padded
with :data:`PAD` (``-1``) after each sequence's end (pads must be trailing). Everything here is
plain NumPy/SciPy, batched over sequence pairs so that the population LS matrix (225 pairs x
1000 episodes) and topsim over 1000 messages (~5e5 pairs) take well under a second or two.

Definitions follow the spec's "Metrics" section and EGG (Kharitonov et al. 2019):

- ``normalised_edit_distance(a, b) = levenshtein(a, b) / max(len(a), len(b))`` (0 for two empty
  sequences: they are identical), used for LS as in the paper's appendix. LS itself leaves out the
  episodes where both sequences are empty (the paper's normalised distance is 0/0 there: nothing
  was said to compare), and is NaN when every episode is left out.
- ``topsim`` uses EGG's ``TopographicSimilarity.compute_topsim``: Spearman correlation of the
  condensed (i < j) pairwise distances; EGG's default message distance ``"edit"`` normalises
  Levenshtein by the **mean** length ``(len(a) + len(b)) / 2``, and its meaning distance
  ``"hamming"`` is SciPy's fraction of differing attributes. We follow EGG (``"edit"``); the
  max-length normalisation of LS is available as ``"edit_max"``. For equal-length messages the
  two normalisations are the same constant scale, so topsim is unchanged.
- ``posdis`` / ``bosdis`` follow EGG's ``Disent`` (Chaabouni et al. 2020): for each message
  position (PosDis) or symbol count (BosDis) with non-zero entropy, the gap between the largest
  and second-largest mutual information with an attribute, divided by its entropy; averaged over
  the non-constant positions / symbols (NaN if there are none, as in EGG's 0/0).
- Entropies and mutual information are plug-in estimates in **bits** by default (``base=2``,
  EGG's unit); pass ``base=np.e`` for nats. Ratios (PosDis, BosDis) do not depend on the unit.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence

import numpy as np
from scipy.spatial.distance import pdist, squareform
from scipy.stats import spearmanr

#: Padding value after the end of a sequence in a 2-D message array.
PAD = -1

# Pairs per chunk in the batched edit distance (bounds memory at ~ chunk * (L + 1) * 2 bytes * 4).
_CHUNK = 1 << 17


# ----------------------------------------------------------------------------- sequence batches


def pad_sequences(seqs, lengths=None, pad: int = PAD) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(tokens (n, L) int64, lengths (n,) int64)`` for a batch of sequences.

    ``seqs`` is a list of 1-D integer sequences, or a 2-D integer array. For an array without
    ``lengths``, each row's length is its number of non-negative entries (pads must be trailing);
    with ``lengths``, entries past each length are overwritten with ``pad``.
    """
    if isinstance(seqs, np.ndarray) and seqs.ndim == 2:
        arr = np.array(seqs, dtype=np.int64, copy=True)
        n, width = arr.shape
        if lengths is None:
            valid = arr >= 0
            lens = valid.sum(axis=1).astype(np.int64)
            if not np.array_equal(valid, np.arange(width)[None, :] < lens[:, None]):
                raise ValueError("seqs: negative (pad) entries must be trailing in every row")
        else:
            lens = np.asarray(lengths, dtype=np.int64).reshape(-1)
            if lens.shape[0] != n:
                raise ValueError(f"lengths: expected {n} entries, got {lens.shape[0]}")
            if lens.min(initial=0) < 0 or lens.max(initial=0) > width:
                raise ValueError(f"lengths: values must lie in [0, {width}], got {lens}")
            arr[np.arange(width)[None, :] >= lens[:, None]] = pad
        valid = np.arange(width)[None, :] < lens[:, None]
        if (arr[valid] < 0).any():
            raise ValueError("seqs: tokens must be non-negative integers")
        return arr, lens
    if isinstance(seqs, np.ndarray) and seqs.ndim not in (1, 2):
        raise ValueError(f"seqs: expected a 2-D array or a list of sequences, got ndim={seqs.ndim}")
    rows = [np.asarray(s, dtype=np.int64).reshape(-1) for s in seqs]
    if lengths is not None:
        lens_in = np.asarray(lengths, dtype=np.int64).reshape(-1)
        if lens_in.shape[0] != len(rows):
            raise ValueError(f"lengths: expected {len(rows)} entries, got {lens_in.shape[0]}")
        rows = [r[:k] for r, k in zip(rows, lens_in)]
    lens = np.array([r.shape[0] for r in rows], dtype=np.int64)
    width = int(lens.max(initial=0))
    arr = np.full((len(rows), width), pad, dtype=np.int64)
    for k, r in enumerate(rows):
        if r.size and r.min() < 0:
            raise ValueError(f"seqs: tokens must be non-negative integers, row {k} has {r.min()}")
        arr[k, : r.shape[0]] = r
    return arr, lens


# ----------------------------------------------------------------------------- edit distance


def edit_distance(a: Sequence[int], b: Sequence[int]) -> int:
    """Levenshtein distance between two token sequences (unit insert / delete / substitute)."""
    tokens, lens = pad_sequences([a, b])
    return int(batch_edit_distance(tokens[:1], tokens[1:], lens[:1], lens[1:])[0])


def normalised_edit_distance(a: Sequence[int], b: Sequence[int]) -> float:
    """``edit_distance(a, b) / max(len(a), len(b))``, in [0, 1]; 0 for two empty sequences."""
    denom = max(len(a), len(b))
    return 0.0 if denom == 0 else edit_distance(a, b) / denom


def batch_edit_distance(a, b, len_a=None, len_b=None) -> np.ndarray:
    """Levenshtein distances of the row pairs ``(a[p], b[p])``; returns ``(P,)`` int64.

    ``a (P, La)`` and ``b (P, Lb)`` are padded token arrays (see :func:`pad_sequences`) with
    optional lengths. The Wagner-Fischer table is filled cell by cell, each cell one vector
    operation over all pairs, so the cost is ``La * Lb`` NumPy calls on ``P``-vectors.
    """
    a, len_a = pad_sequences(a, len_a)
    b, len_b = pad_sequences(b, len_b)
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"b: expected {a.shape[0]} rows like a, got {b.shape[0]}")
    return _edit_padded(a, b, len_a, len_b)


def _edit_padded(a, b, len_a, len_b, index_a=None, index_b=None) -> np.ndarray:
    """Chunked kernel on validated arrays; pairs are ``(a[index_a[p]], b[index_b[p]])``."""
    n_pairs = a.shape[0] if index_a is None else index_a.shape[0]
    out = np.empty(n_pairs, dtype=np.int64)
    for lo in range(0, n_pairs, _CHUNK):
        sl = slice(lo, lo + _CHUNK)
        if index_a is None:
            out[sl] = _edit_chunk(a[sl], b[sl], len_a[sl], len_b[sl])
        else:
            ia, ib = index_a[sl], index_b[sl]
            out[sl] = _edit_chunk(a[ia], b[ib], len_a[ia], len_b[ib])
    return out


def _edit_chunk(a, b, len_a, len_b) -> np.ndarray:
    # DP rows are stored transposed, (Lb + 1, P), so that every operation runs over contiguous
    # vectors of pairs; the only Python loops are over the (short) message positions.
    n_pairs = a.shape[0]
    la, lb = int(len_a.max(initial=0)), int(len_b.max(initial=0))
    dtype = np.int16 if max(la, lb) < 16000 else np.int32
    a_t = np.ascontiguousarray(a[:, :la].T)
    b_t = np.ascontiguousarray(b[:, :lb].T)
    cols = np.arange(lb + 1, dtype=dtype)[:, None]
    prev = np.repeat(cols, n_pairs, axis=1)
    out = np.empty(n_pairs, dtype=np.int64)
    pairs = np.arange(n_pairs)
    done = len_a == 0
    out[done] = len_b[done]
    tmp = np.empty_like(prev)
    cost = np.empty((lb, n_pairs), dtype=dtype)
    step = np.empty(n_pairs, dtype=dtype)
    for i in range(1, la + 1):
        np.not_equal(a_t[i - 1][None, :], b_t, out=cost, casting="unsafe")
        tmp[0] = i
        np.add(prev[:-1], cost, out=tmp[1:])
        np.minimum(tmp[1:], prev[1:] + 1, out=tmp[1:])
        for j in range(1, lb + 1):  # left neighbour: d[j] = min(t[j], d[j - 1] + 1)
            np.add(tmp[j - 1], 1, out=step)
            np.minimum(tmp[j], step, out=tmp[j])
        sel = len_a == i
        if sel.any():
            out[sel] = tmp[len_b[sel], pairs[sel]]
        prev, tmp = tmp, prev
    return out


def _normalise(dist: np.ndarray, len_a: np.ndarray, len_b: np.ndarray, how: str) -> np.ndarray:
    """Divide edit distances by ``max`` or ``mean`` length; 0 where both sequences are empty."""
    if how == "max":
        denom = np.maximum(len_a, len_b).astype(np.float64)
    elif how == "mean":
        denom = (len_a + len_b) / 2.0
    else:  # pragma: no cover - internal
        raise ValueError(how)
    return np.divide(dist, denom, out=np.zeros(dist.shape, dtype=np.float64), where=denom > 0)


def pairwise_edit_distance(messages, lengths=None, normalise: str | None = "mean") -> np.ndarray:
    """Condensed (``i < j``, SciPy ``pdist`` order) edit distances between ``n`` messages.

    ``normalise``: ``"mean"`` (EGG's ``"edit"``), ``"max"`` (the LS normalisation) or ``None``
    (raw Levenshtein). Duplicate messages are computed once, which makes trained (repetitive)
    languages cheap.
    """
    if normalise not in ("mean", "max", None):
        raise ValueError(f"normalise: expected 'mean', 'max' or None, got {normalise!r}")
    tokens, lens = pad_sequences(messages, lengths)
    n = tokens.shape[0]
    if n < 2:
        return np.zeros(0, dtype=np.float64)
    keys = np.concatenate([lens[:, None], tokens], axis=1)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    u_len, u_tok = uniq[:, 0], uniq[:, 1:]
    n_uniq = uniq.shape[0]
    if n_uniq > 1:
        iu, ju = np.triu_indices(n_uniq, 1)
        d = _edit_padded(u_tok, u_tok, u_len, u_len, iu, ju).astype(np.float64)
        if normalise is not None:
            d = _normalise(d, u_len[iu], u_len[ju], normalise)
        square = squareform(d)
    else:
        square = np.zeros((1, 1))
    i, j = np.triu_indices(n, 1)
    return square[inverse[i], inverse[j]]


# ----------------------------------------------------------------------------- language similarity


def _agents_episodes(messages, lengths=None) -> tuple[np.ndarray, np.ndarray]:
    """``messages[i][e]`` -> padded ``(N, E, L)`` tokens and ``(N, E)`` lengths."""
    if isinstance(messages, np.ndarray) and messages.ndim == 3:
        n_agents, n_ep, width = messages.shape
        flat_len = None if lengths is None else np.asarray(lengths).reshape(-1)
        tok, lens = pad_sequences(messages.reshape(n_agents * n_ep, width), flat_len)
        return tok.reshape(n_agents, n_ep, width), lens.reshape(n_agents, n_ep)
    per_agent = list(messages)
    if not per_agent:
        raise ValueError("messages: expected at least one agent")
    lens_in = None if lengths is None else np.asarray(lengths)
    padded = [pad_sequences(m, None if lens_in is None else lens_in[k])
              for k, m in enumerate(per_agent)]
    n_ep = padded[0][0].shape[0]
    if any(t.shape[0] != n_ep for t, _ in padded):
        counts = [t.shape[0] for t, _ in padded]
        raise ValueError(f"messages: every agent needs the same number of episodes, got {counts}")
    width = max(t.shape[1] for t, _ in padded)
    tok = np.full((len(padded), n_ep, width), PAD, dtype=np.int64)
    for k, (t, _) in enumerate(padded):
        tok[k, :, : t.shape[1]] = t
    return tok, np.stack([ln for _, ln in padded])


def language_similarity(msgs_i, msgs_j, lengths_i=None, lengths_j=None) -> float:
    """LS(i, j) = mean over episodes of ``1 - normalised_edit_distance(M_i^e, M_j^e)``.

    ``msgs_i[e]`` and ``msgs_j[e]`` must come from the same episode initial state (and the same
    reference partner), so the lists have equal lengths. Episodes where both sequences are empty
    are left out of the mean (nothing was said to compare); NaN when that is every episode.
    """
    a, la = pad_sequences(msgs_i, lengths_i)
    b, lb = pad_sequences(msgs_j, lengths_j)
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"msgs_j: expected {a.shape[0]} episodes like msgs_i, got {b.shape[0]}")
    if a.shape[0] == 0:
        raise ValueError("msgs_i: expected at least one episode")
    ned = _normalise(batch_edit_distance(a, b, la, lb).astype(np.float64), la, lb, "max")
    said = (la > 0) | (lb > 0)
    return float(1.0 - ned[said].mean()) if said.any() else float("nan")


def ls_matrix(messages, lengths=None) -> np.ndarray:
    """``(N, N)`` LS matrix; ``messages[i][e]`` is agent ``i``'s sequence in episode ``e``.

    Accepts a list (agents) of lists (episodes) of sequences, or a padded ``(N, E, L)`` array with
    optional ``(N, E)`` lengths. Symmetric; the diagonal is 1 (a log compared with itself). All
    ``N (N - 1) / 2 * E`` sequence pairs go through one batched edit distance. As in
    :func:`language_similarity`, episodes where both chains of a pair are empty are left out of
    that pair's mean; NaN for a pair where every episode is.
    """
    tok, lens = _agents_episodes(messages, lengths)
    n_agents, n_ep, _ = tok.shape
    if n_ep == 0:
        raise ValueError("messages: expected at least one episode per agent")
    out = np.eye(n_agents)
    if n_agents < 2:
        return out
    iu, ju = np.triu_indices(n_agents, 1)
    a = tok[iu].reshape(iu.size * n_ep, -1)
    b = tok[ju].reshape(iu.size * n_ep, -1)
    la, lb = lens[iu].reshape(-1), lens[ju].reshape(-1)
    ned = _normalise(batch_edit_distance(a, b, la, lb).astype(np.float64), la, lb, "max")
    said = ((la > 0) | (lb > 0)).reshape(iu.size, n_ep)
    counts = said.sum(axis=1)
    total = np.where(said, 1.0 - ned.reshape(iu.size, n_ep), 0.0).sum(axis=1)
    ls = np.divide(total, counts, out=np.full(iu.size, np.nan), where=counts > 0)
    out[iu, ju] = ls
    out[ju, iu] = ls
    return out


def population_ls(ls: np.ndarray) -> float:
    """Population LS: mean of an LS matrix over ordered pairs ``i != j`` with a finite LS (a NaN
    entry is a pair with nothing said to compare); NaN if there is none."""
    ls = np.asarray(ls, dtype=np.float64)
    if ls.ndim != 2 or ls.shape[0] != ls.shape[1] or ls.shape[0] < 2:
        raise ValueError(f"ls: expected a square matrix with N >= 2, got shape {ls.shape}")
    off = ls[~np.eye(ls.shape[0], dtype=bool)]
    off = off[np.isfinite(off)]
    return float(off.mean()) if off.size else float("nan")


# ----------------------------------------------------------------------------- topsim

_MESSAGE_DISTANCES = ("edit", "edit_max", "levenshtein", "hamming")


def topsim(
    meanings,
    messages,
    meaning_distance: str | Callable = "hamming",
    message_distance: str | Callable = "edit",
    lengths=None,
) -> float:
    """Topographic similarity (EGG): Spearman rho of pairwise meaning vs message distances.

    ``meanings (n, n_attr)``: attribute tuples (ScoreG: score bin, row, column of the item the
    speaker sees). ``messages``: ``n`` token sequences (list or padded array). Distances over all
    pairs ``i < j``. ``meaning_distance``: any SciPy ``pdist`` metric name (EGG default
    ``"hamming"``: fraction of differing attributes) or a callable. ``message_distance``:
    ``"edit"`` (EGG: Levenshtein / mean length), ``"edit_max"`` (Levenshtein / max length, as LS),
    ``"levenshtein"`` (raw), ``"hamming"`` (equal-length messages) or a callable on two token
    lists. Returns NaN when either distance vector is constant (Spearman undefined).
    """
    meanings = np.asarray(meanings)
    if meanings.ndim == 1:
        meanings = meanings[:, None]
    if meanings.ndim != 2:
        raise ValueError(f"meanings: expected (n, n_attr), got shape {meanings.shape}")
    tokens, lens = pad_sequences(messages, lengths)
    n = meanings.shape[0]
    if tokens.shape[0] != n:
        raise ValueError(f"messages: expected {n} messages like meanings, got {tokens.shape[0]}")
    if n < 3:
        raise ValueError(f"meanings: topsim needs at least 3 items, got {n}")
    mean_d = pdist(meanings.astype(np.float64), meaning_distance)
    if callable(message_distance):
        seqs = [tokens[k, : lens[k]].tolist() for k in range(n)]
        msg_d = np.array([message_distance(seqs[i], seqs[j])
                          for i in range(n) for j in range(i + 1, n)], dtype=np.float64)
    elif message_distance == "edit":
        msg_d = pairwise_edit_distance(tokens, lens, normalise="mean")
    elif message_distance == "edit_max":
        msg_d = pairwise_edit_distance(tokens, lens, normalise="max")
    elif message_distance == "levenshtein":
        msg_d = pairwise_edit_distance(tokens, lens, normalise=None)
    elif message_distance == "hamming":
        if (lens != tokens.shape[1]).any():
            raise ValueError("message_distance: 'hamming' needs equal-length messages")
        msg_d = pdist(tokens, "hamming")
    else:
        raise ValueError(f"message_distance: expected one of {_MESSAGE_DISTANCES} or a callable, "
                         f"got {message_distance!r}")
    if np.ptp(mean_d) == 0 or np.ptp(msg_d) == 0:
        return float("nan")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(spearmanr(mean_d, msg_d, nan_policy="raise").statistic)


# ----------------------------------------------------------------------------- information theory


def _codes(x) -> np.ndarray:
    """Integer codes of the symbols in ``x``; rows of a 2-D ``x`` are joint symbols."""
    x = np.asarray(x)
    if x.ndim == 2:
        return np.unique(x, axis=0, return_inverse=True)[1].reshape(-1)
    if x.ndim != 1:
        raise ValueError(f"x: expected a 1-D (or 2-D joint) array, got shape {x.shape}")
    return np.unique(x, return_inverse=True)[1].reshape(-1)


def _entropy_codes(codes: np.ndarray, base: float) -> float:
    p = np.bincount(codes) / codes.size
    p = p[p > 0]
    return float(-(p * np.log(p)).sum() / np.log(base))


def entropy(x, base: float = 2.0) -> float:
    """Plug-in Shannon entropy of discrete samples (bits by default)."""
    codes = _codes(x)
    if codes.size == 0:
        raise ValueError("x: expected at least one sample")
    return _entropy_codes(codes, base)


def mutual_information(x, y, base: float = 2.0) -> float:
    """Plug-in mutual information ``H(x) + H(y) - H(x, y)`` of paired discrete samples.

    Bits by default (``base=2``, EGG's unit); ``base=np.e`` gives nats. The plug-in estimate is
    biased upward on small samples (independent variables give a small positive value).
    """
    cx, cy = _codes(x), _codes(y)
    if cx.size != cy.size:
        raise ValueError(f"y: expected {cx.size} samples like x, got {cy.size}")
    if cx.size == 0:
        raise ValueError("x: expected at least one sample")
    joint = cx * (cy.max() + 1) + cy
    mi = _entropy_codes(cx, base) + _entropy_codes(cy, base) - _entropy_codes(joint, base)
    return max(mi, 0.0)


def _gap_mi(attributes: np.ndarray, representation: np.ndarray) -> float:
    """EGG's ``gap_mi_first_second``: mean over non-constant columns of (MI1 - MI2) / H."""
    if attributes.shape[1] < 2:
        raise ValueError(f"attributes: PosDis/BosDis need >= 2 attributes, got {attributes.shape[1]}")
    attr_codes = [_codes(attributes[:, k]) for k in range(attributes.shape[1])]
    gaps = []
    for j in range(representation.shape[1]):
        col = _codes(representation[:, j])
        h = _entropy_codes(col, 2.0)
        if h <= 0.0:
            continue
        mis = sorted((mutual_information(a, col) for a in attr_codes), reverse=True)
        gaps.append((mis[0] - mis[1]) / h)
    return float(np.mean(gaps)) if gaps else float("nan")


def _check_attr_msgs(attributes, messages, lengths, vocab_size):
    attributes = np.asarray(attributes)
    if attributes.ndim != 2:
        raise ValueError(f"attributes: expected (n, n_attr), got shape {attributes.shape}")
    tokens, lens = pad_sequences(messages, lengths)
    if tokens.shape[0] != attributes.shape[0]:
        raise ValueError(f"messages: expected {attributes.shape[0]} messages like attributes, "
                         f"got {tokens.shape[0]}")
    if vocab_size is not None:
        if int(vocab_size) < 1:
            raise ValueError(f"vocab_size: expected >= 1, got {vocab_size}")
        if tokens.size and tokens.max() >= vocab_size:
            raise ValueError(f"messages: token {tokens.max()} >= vocab_size {vocab_size}")
    return attributes, tokens, lens


def posdis(attributes, messages, vocab_size: int | None = None, lengths=None) -> float:
    """Positional disentanglement (Chaabouni et al. 2020, EGG ``Disent.posdis``).

    ``attributes (n, n_attr)`` (n_attr >= 2), ``messages``: ``n`` sequences. Positions past a
    sequence's end count as an extra "none" symbol (EGG's trailing EOS zeros play this role), so
    variable-length messages are handled. ``vocab_size`` only validates the tokens.
    """
    attributes, tokens, lens = _check_attr_msgs(attributes, messages, lengths, vocab_size)
    none = (int(tokens.max(initial=0)) + 1) if vocab_size is None else int(vocab_size)
    tokens = np.where(tokens < 0, none, tokens)
    return _gap_mi(attributes, tokens)


def symbol_histogram(messages, vocab_size: int, lengths=None) -> np.ndarray:
    """``(n, vocab_size)`` counts of each symbol in each message (pads not counted)."""
    tokens, lens = pad_sequences(messages, lengths)
    hist = np.zeros((tokens.shape[0], int(vocab_size)), dtype=np.int64)
    rows = np.broadcast_to(np.arange(tokens.shape[0])[:, None], tokens.shape)
    valid = (tokens >= 0) & (tokens < vocab_size)
    np.add.at(hist, (rows[valid], tokens[valid]), 1)
    return hist


def bosdis(attributes, messages, vocab_size: int, lengths=None,
           eos_symbol: int | None = None) -> float:
    """Bag-of-symbols disentanglement (Chaabouni et al. 2020, EGG ``Disent.bosdis``).

    Like PosDis over the per-message symbol counts of ``0 .. vocab_size - 1``. EGG drops symbol 0
    as its end-of-sequence marker; the Foraging Games have no EOS token, so by default every symbol
    counts; ``eos_symbol=0`` reproduces EGG exactly.
    """
    if vocab_size is None or int(vocab_size) < 1:
        raise ValueError(f"vocab_size: expected >= 1, got {vocab_size}")
    attributes, _, _ = _check_attr_msgs(attributes, messages, lengths, None)
    hist = symbol_histogram(messages, vocab_size, lengths)
    if eos_symbol is not None:
        if not 0 <= eos_symbol < vocab_size:
            raise ValueError(f"eos_symbol: expected in [0, {vocab_size}), got {eos_symbol}")
        hist = np.delete(hist, eos_symbol, axis=1)
    return _gap_mi(attributes, hist)
