"""Counter-based per-copy random numbers.

Why: the batched game must make copy ``b`` of a batch behave exactly like a ``B=1`` game built
with ``seed=seed, copy_offset=b``. A single shared generator cannot do that (the draws of copy
``b`` would depend on how many copies drew before it), so every copy owns a 64-bit key and a
draw counter, and the ``j``-th draw of copy ``b`` is ``splitmix64(key_b + (j + 1) * GOLDEN)``:
a pure function of ``(seed, copy index, draw count)``. Everything is vectorised over uint64
arrays, so drawing for a subset of copies costs a handful of NumPy operations.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_MASK64 = (1 << 64) - 1
_TO_UNIT = 1.0 / float(1 << 53)


def splitmix64(x: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser applied elementwise to a uint64 array (wrapping arithmetic)."""
    z = np.asarray(x, dtype=np.uint64) + _GOLDEN
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


def resolve_seed(seed: int | None) -> int:
    """Return a non-negative Python int seed; ``None`` draws fresh OS entropy."""
    if seed is None:
        return int(np.random.SeedSequence().entropy)
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an int or None, got {seed!r}")
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    return seed


def _fold_seed(seed: int) -> np.uint64:
    """Fold an arbitrary-size non-negative int into one well-mixed 64-bit word."""
    acc = np.array([0x6A09E667F3BCC909], dtype=np.uint64)
    chunks = []
    while True:
        chunks.append(seed & _MASK64)
        seed >>= 64
        if seed == 0:
            break
    for chunk in chunks:
        acc = splitmix64(acc ^ np.array([chunk], dtype=np.uint64))
    return acc[0]


class CounterRNG:
    """Per-copy counter-based generator for ``num_envs`` copies starting at ``copy_offset``.

    ``stream`` (0..255) selects an independent family of streams for the same seed (the games
    keep layout, in-episode events and ablation noise apart). ``idx`` arguments select copies
    (an int index array, or ``None`` for all); every method advances only the selected copies'
    counters, by exactly the number of values drawn per copy.
    """

    def __init__(self, seed: int | None, num_envs: int, copy_offset: int = 0, stream: int = 0):
        self.num_envs = int(num_envs)
        self.copy_offset = int(copy_offset)
        if not 0 <= int(stream) < 256:
            raise ValueError(f"stream must be in [0, 256), got {stream}")
        self.stream = int(stream)
        self.reseed(seed)

    def reseed(self, seed: int | None, copy_ids=None) -> None:
        """Re-key every copy from ``seed`` (None: fresh entropy) and zero the counters.

        ``copy_ids (num_envs,)`` (non-negative ints) key copy ``m`` as copy ``copy_ids[m]``
        instead of ``copy_offset + m``.
        """
        self.seed = resolve_seed(seed)
        base = _fold_seed(self.seed)
        if copy_ids is None:
            copies = np.arange(self.copy_offset, self.copy_offset + self.num_envs)
        else:
            copies = np.asarray(copy_ids)
            if copies.shape != (self.num_envs,) or copies.dtype.kind not in "iu":
                raise ValueError(f"copy_ids must be {self.num_envs} integers")
            if (copies < 0).any():
                raise ValueError("copy_ids must be non-negative")
        copies = copies.astype(np.uint64)
        lane = copies * np.uint64(256) + np.uint64(self.stream)
        self.keys = splitmix64(base ^ splitmix64(lane))
        self.counters = np.zeros(self.num_envs, dtype=np.uint64)

    def raw(self, idx: np.ndarray | None, n: int) -> np.ndarray:
        """``(len(idx), n)`` uint64 draws for the selected copies."""
        if idx is None:
            keys, ctr = self.keys, self.counters
        else:
            keys, ctr = self.keys[idx], self.counters[idx]
        steps = np.arange(1, n + 1, dtype=np.uint64)
        state = keys[:, None] + (ctr[:, None] + steps[None, :]) * _GOLDEN
        if idx is None:
            self.counters += np.uint64(n)
        else:
            self.counters[idx] += np.uint64(n)
        return splitmix64(state)

    def random(self, idx: np.ndarray | None, n: int) -> np.ndarray:
        """``(len(idx), n)`` float64 uniforms in [0, 1) (53-bit resolution)."""
        return (self.raw(idx, n) >> _S11).astype(np.float64) * _TO_UNIT

    def integers(self, idx: np.ndarray | None, high, n: int) -> np.ndarray:
        """``(len(idx), n)`` int64 uniforms in ``[0, high)``; ``high`` broadcasts (>= 1)."""
        u = self.random(idx, n)
        return np.minimum((u * high).astype(np.int64), np.asarray(high, dtype=np.int64) - 1)

