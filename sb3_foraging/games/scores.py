"""Score splits and unseen-position cell sets of ScoreG (spec: "ScoreG").

- train: {5, 10, ..., 250} (50 values);
- test: even numbers 2..248 that are not multiples of 10 (100 values, disjoint from train);
- hard: even numbers 160..240 that are not multiples of 10 (32 values, a subset of test).
The unseen-positions variant (5x5 only) uses 8 held-out item cells and the 17 others for training.
"""

from __future__ import annotations

import numpy as np

TRAIN_SCORES = np.arange(5, 251, 5, dtype=np.int64)
TEST_SCORES = np.array([s for s in range(2, 249, 2) if s % 10 != 0], dtype=np.int64)
HARD_SCORES = np.array([s for s in range(160, 241, 2) if s % 10 != 0], dtype=np.int64)
SCORE_SPLITS = {"train": TRAIN_SCORES, "test": TEST_SCORES, "hard": HARD_SCORES}

#: grid side for which the unseen-position cells are defined
UNSEEN_GRID_SIZE = 5
UNSEEN_TEST_CELLS = ((0, 4), (1, 0), (1, 2), (2, 2), (2, 4), (3, 1), (3, 3), (4, 2))
UNSEEN_TRAIN_CELLS = tuple(
    (r, c) for r in range(5) for c in range(5) if (r, c) not in UNSEEN_TEST_CELLS
)
UNSEEN_CELLS = {"train": UNSEEN_TRAIN_CELLS, "test": UNSEEN_TEST_CELLS}


def score_set(split: str) -> np.ndarray:
    """The sorted score values of ``split``; ValueError naming ``score_split`` otherwise."""
    if split not in SCORE_SPLITS:
        raise ValueError(
            f"score_split must be one of {sorted(SCORE_SPLITS)}, got {split!r}"
        )
    return SCORE_SPLITS[split]


def unseen_cells(which: str) -> tuple:
    """The (row, col) item cells of the unseen-positions variant ``which`` ("train"/"test")."""
    if which not in UNSEEN_CELLS:
        raise ValueError(
            f"unseen_positions must be None, 'train' or 'test', got {which!r}"
        )
    return UNSEEN_CELLS[which]


def item_pairs(cells) -> np.ndarray:
    """All ordered pairs (i, j) of distinct cells at Chebyshev distance > 1, as ``(n, 2)``.

    Drawing one row uniformly gives a uniform placement over valid pairs (spec: items at
    Chebyshev distance > 1 in the unseen-positions variant).
    """
    cells = np.asarray(cells)
    pairs = [
        (i, j)
        for i in range(len(cells))
        for j in range(len(cells))
        if i != j and np.abs(cells[i] - cells[j]).max() > 1
    ]
    return np.array(pairs, dtype=np.int64)
