"""ScoreRG: the no-body referential variant of ScoreG (spec: "No-body referential game").

Placement exactly as ScoreG (also ``unseen_positions``); the agents never move. Actions:
``IDLE`` (0), ``SELECT_MINE`` (1: the item whose score this seat sees), ``SELECT_OTHER`` (2).
Episodes have the fixed length ``max_steps=6``; messages are delivered fresh at every step.

Interpretation points: a non-idle action by either seat before the last step ends the episode
at once as a failure (-1) with outcome ``OUTCOME_WRONG_ORDER`` (acting at the wrong time); at
the last step success (+1; the time bonus is off by default and would add 0 at t = T_max) needs
both seats to select the higher-score item, each from its own viewpoint; any other selection at
the last step is ``OUTCOME_WRONG_ITEM`` (-1), and no selection at all is ``OUTCOME_TIMEOUT`` (-1).
Bumps are always 0. ``info["picked"]`` holds each seat's selected item index on the last step.
"""

from __future__ import annotations

import numpy as np

from sb3_foraging.games.core import OUTCOME_SUCCESS, OUTCOME_WRONG_ITEM, OUTCOME_WRONG_ORDER
from sb3_foraging.games.score import ScoreGame

IDLE, SELECT_MINE, SELECT_OTHER = range(3)
REF_ACTION_NAMES = ("idle", "select_mine", "select_other")


class ScoreRefGame(ScoreGame):
    """ScoreRG (``ScoreRG-v0``)."""

    name = "ScoreRG"
    n_actions = 3
    DEFAULTS = {**ScoreGame.DEFAULTS, "max_steps": 6, "time_bonus": False}

    def _move(self, a: np.ndarray, act: np.ndarray) -> np.ndarray:
        return np.zeros((self.num_envs, 2), dtype=bool)

    def _rules(self, a, act, rewards, outcome, picked) -> None:
        chose = a != IDLE
        any_choice = chose.any(1)
        last = act & (self.t >= self.max_steps)
        early = act & ~last & any_choice
        outcome[early] = OUTCOME_WRONG_ORDER
        rewards[early] = -1.0
        sel = np.where(a == SELECT_MINE, self.seen, 1 - self.seen)
        correct = (chose & (sel == self.goal[:, None])).all(1)
        win = last & correct
        lose = last & ~correct & any_choice
        outcome[win] = OUTCOME_SUCCESS
        outcome[lose] = OUTCOME_WRONG_ITEM
        if win.any():
            rewards[win] = self._success_reward(self.t[win])[:, None]
        rewards[lose] = -1.0
        final = last & any_choice
        picked[final] = np.where(chose[final], sel[final], -1)
