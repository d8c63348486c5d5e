"""ScoreG: both agents must pick up the higher-score item together (spec: "ScoreG").

Placement (default): item 0 on a random column of row 0, item 1 on a random column of the last
row; two distinct scores drawn from the ``score_split`` set (item 0 gets the first draw, so
which item is the goal is random); seat ``s`` sees the score of item ``seen_item[s]`` (a random
permutation: each seat sees a different item) and starts on a free cell at Manhattan distance 1
from it; the two start cells are drawn as one uniformly random valid pair, so no seat is drawn
first (on a 3x3 grid the items can share a neighbour; from 4x4 on this is two independent
uniform draws). With ``unseen_positions="train"/"test"`` (5x5 only) the two item cells are a uniformly
drawn ordered pair of the 17 training / 8 held-out cells at Chebyshev distance > 1, agents start
on random free cells, and ``view_size`` defaults to 5. ``agent_spawn="random"`` (not in the paper; the
authors' later code did it) starts the agents on random free cells instead of next to their item.
``close_scores=p`` (not in the paper) draws the second score of a share ``p`` of the episodes
among the :data:`CLOSE_SCORE_STEPS` nearest values of the split on either side of the first
(20 points on the training scores): populations near Cross-SR 0.95 fail where the two scores
are close (``evaluate.py``'s outcomes by score gap), and such pairs are 1 in 6 of a uniform draw.
A test-time condition (``analysis.evaluation.condition_kwargs`` with a ``score_split``) plays
the split's uniform pairs whatever the training share was.

Rules: an item is collected when both seats pick_up on the same step within Chebyshev 1 of it
(a random one when both qualify); the goal item is success (``1 + (T_max - t)/T_max`` with
``time_bonus``, else 1), the other is ``OUTCOME_WRONG_ITEM`` (-1); reaching ``max_steps`` is a
timeout (-1). Both terminate the episode.
"""

from __future__ import annotations

import numpy as np

from sb3_foraging.games.core import OUTCOME_WRONG_ITEM, ForagingGame
from sb3_foraging.games.validation import check_bool, check_share
from sb3_foraging.games.layouts import distinct_pair, near_index, random_cells, scoreg_table
from sb3_foraging.games.scores import (
    UNSEEN_GRID_SIZE,
    item_pairs,
    score_set,
    unseen_cells,
)


#: ``close_scores``: the second score is at most this many steps of the score set from the first
CLOSE_SCORE_STEPS = 4


class ScoreGame(ForagingGame):
    """ScoreG (``ScoreG-v0``); keyword arguments in ``DEFAULTS`` (spec defaults)."""

    name = "ScoreG"
    n_items = 2
    _score_obs = True
    CONFIGURABLE = ("message_ablation", "partner_visible", "talk", "score_split")
    TRAINING_SHARES = ("close_scores",)
    #: ``close_scores`` too: ``close_scores_schedule`` (:mod:`sb3_foraging.population.curriculum`)
    TRAINING_CONFIGURABLE = (*ForagingGame.TRAINING_CONFIGURABLE, "close_scores")
    DEFAULTS = {
        **ForagingGame.DEFAULTS,
        "view_size": None,  # 3, or 5 with unseen_positions
        "max_steps": 10,
        "time_bonus": True,
        "score_split": "train",
        "unseen_positions": None,
        "agent_spawn": "near",
        "close_scores": 0.0,
    }

    def _validate(self, kw: dict) -> dict:
        if kw["view_size"] is None:
            kw["view_size"] = 5 if kw["unseen_positions"] is not None else 3
        kw = super()._validate(kw)
        kw["time_bonus"] = check_bool("time_bonus", kw["time_bonus"])
        score_set(kw["score_split"])
        kw["close_scores"] = check_share("close_scores", kw["close_scores"])
        if kw["agent_spawn"] not in ("near", "random"):
            raise ValueError(f"agent_spawn must be 'near' or 'random', got {kw['agent_spawn']!r}")
        if kw["unseen_positions"] is not None:
            unseen_cells(kw["unseen_positions"])
            if kw["grid_size"] != UNSEEN_GRID_SIZE:
                raise ValueError(
                    f"grid_size must be {UNSEEN_GRID_SIZE} with unseen_positions "
                    f"(the held-out cells are defined on the 5x5 grid), got {kw['grid_size']}"
                )
        return kw

    def _unseen_layout(self):
        """(padded flat cells, ordered valid pairs) of the unseen-positions variant (cached)."""
        cache = getattr(self, "_unseen_cache", None)
        if cache is None or cache[0] != self.unseen_positions:
            cells = unseen_cells(self.unseen_positions)
            cache = (self.unseen_positions, self.geom.to_flat(np.array(cells)), item_pairs(cells))
            self._unseen_cache = cache
        return cache[1], cache[2]

    @property
    def _n_draws(self) -> int:
        # layout (or item pair), two scores; unseen: + permutation + one key per cell;
        # random spawn: + one key per cell; close scores: + one (last), so that without them
        # every other draw is what it was
        if self.unseen_positions is not None:
            n = 4 + self.grid_size**2
        else:
            n = 3 if self.agent_spawn == "near" else 3 + self.grid_size**2
        return n + (self.close_scores > 0)

    def _place(self, idx: np.ndarray, u: np.ndarray) -> None:
        g = self.geom
        values = score_set(self.score_split)
        i, j = distinct_pair(u[:, 1], u[:, 2], len(values))
        if self.close_scores > 0:
            close = u[:, -1] < self.close_scores
            j = np.where(close, near_index(i, u[:, 2], len(values), CLOSE_SCORE_STEPS), j)
        scores = np.stack([values[i], values[j]], 1)
        if self.unseen_positions is None:
            rows = scoreg_table(self.grid_size, g.h).sample(u[:, 0])
            ipos, seen0, apos = rows[:, 0:2], rows[:, 2], rows[:, 3:5]
            if self.agent_spawn == "random":
                apos = self._random_agent_cells(u[:, 3:3 + self.grid_size**2], ipos)
        else:
            cells, pairs = self._unseen_layout()
            k = np.minimum((u[:, 0] * len(pairs)).astype(np.intp), len(pairs) - 1)
            ipos = cells[pairs[k]]
            seen0 = (u[:, 3] < 0.5).astype(np.intp)
            apos = self._random_agent_cells(u[:, 4:4 + self.grid_size**2], ipos)
        self.ipos[idx] = ipos
        self.apos[idx] = apos
        self.seen[idx] = np.stack([seen0, 1 - seen0], 1)
        self.scores[idx] = scores
        self.goal[idx] = np.argmax(scores, 1)
        self.spawn[idx] = 0

    def _random_agent_cells(self, keys: np.ndarray, ipos: np.ndarray) -> np.ndarray:
        """Two distinct random grid cells per row, off both item cells."""
        inner = self.geom.inner_cells
        taken = (inner[None, :] == ipos[:, :1]) | (inner[None, :] == ipos[:, 1:])
        return random_cells(keys, inner, taken, 2)

    def _rules(self, a, act, rewards, outcome, picked) -> None:
        idx, item = self._joint_pick(a, act)
        if len(idx):
            self._collect(idx, item, 2)
            picked[idx] = item[:, None]
            good = item == self.goal[idx]
            self._end(idx, good, self.t[idx], rewards, outcome, OUTCOME_WRONG_ITEM)
