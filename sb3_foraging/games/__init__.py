"""Batched NumPy game core of the Foraging Games (no gym, no torch at step time).

Public API (see ``docs/architecture.md``, "Game core contract"):

- :class:`ForagingGame` base class; games :class:`ScoreGame` (``"ScoreG"``),
  :class:`TemporalGame` (``"TemporalG"``), :class:`IndividualGame` (``"IndividualG"``),
  :class:`ScoreRefGame` (``"ScoreRG"``); :data:`GAMES` and :func:`make_game`.
- Outcome codes ``OUTCOME_NONE .. OUTCOME_TIMEOUT`` and their names :data:`OUTCOMES`.
- Action codes of the navigation games (``UP, DOWN, LEFT, RIGHT, PICK_UP``) and of ScoreRG
  (``IDLE, SELECT_MINE, SELECT_OTHER``).
"""

from sb3_foraging.games.core import (
    ACTION_NAMES,
    DOWN,
    LEFT,
    NAV_ACTIONS,
    OUTCOME_NONE,
    OUTCOME_SUCCESS,
    OUTCOME_TIMEOUT,
    OUTCOME_WRONG_ITEM,
    OUTCOME_WRONG_ORDER,
    OUTCOMES,
    PICK_UP,
    RIGHT,
    UP,
    ForagingGame,
)
from sb3_foraging.games.individual import IndividualGame
from sb3_foraging.games.referential import (
    IDLE,
    REF_ACTION_NAMES,
    SELECT_MINE,
    SELECT_OTHER,
    ScoreRefGame,
)
from sb3_foraging.games.render import render_ansi, render_rgb
from sb3_foraging.games.rng import CounterRNG
from sb3_foraging.games.score import ScoreGame
from sb3_foraging.games.scores import HARD_SCORES, SCORE_SPLITS, TEST_SCORES, TRAIN_SCORES
from sb3_foraging.games.temporal import TemporalGame

#: game name -> class
GAMES = {
    "ScoreG": ScoreGame,
    "TemporalG": TemporalGame,
    "IndividualG": IndividualGame,
    "ScoreRG": ScoreRefGame,
}


def make_game(name: str, num_envs: int = 1, seed=None, **kwargs) -> ForagingGame:
    """Build game ``name`` (a key of :data:`GAMES`) with ``num_envs`` batched copies."""
    if name not in GAMES:
        raise ValueError(f"unknown game name {name!r}; valid names: {sorted(GAMES)}")
    return GAMES[name](num_envs=num_envs, seed=seed, **kwargs)


__all__ = [
    "ACTION_NAMES", "CounterRNG", "DOWN", "ForagingGame", "GAMES", "HARD_SCORES", "IDLE",
    "IndividualGame", "LEFT", "NAV_ACTIONS", "OUTCOMES", "OUTCOME_NONE", "OUTCOME_SUCCESS",
    "OUTCOME_TIMEOUT", "OUTCOME_WRONG_ITEM", "OUTCOME_WRONG_ORDER", "PICK_UP",
    "REF_ACTION_NAMES", "RIGHT", "SCORE_SPLITS", "SELECT_MINE", "SELECT_OTHER", "ScoreGame",
    "ScoreRefGame", "TEST_SCORES", "TRAIN_SCORES", "TemporalGame", "UP", "make_game",
    "render_ansi", "render_rgb",
]
