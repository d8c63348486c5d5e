"""Gymnasium seat view, PettingZoo parallel view and registration of the Foraging Games ids.

The views are imported lazily, so that ``import sb3_foraging`` (which registers the ids) does not
import the game core or PettingZoo. PettingZoo-style factories live in the module
``sb3_foraging.envs.parallel_env``: ``parallel_env(game=..., **kwargs)`` and ``env(...)`` (AEC).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from sb3_foraging.envs.registration import ENV_IDS, game_name, register_envs
from sb3_foraging.utils.lazy import lazy_attributes

_LAZY = {
    "ForagingSeatEnv": "sb3_foraging.envs.seat_env",
    "ForagingParallelEnv": "sb3_foraging.envs.parallel_env",
}

__all__ = ["ENV_IDS", "game_name", "register_envs", "make_env", *_LAZY]


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)`` for a Foraging Games id, with a clear error otherwise.

    Unlike ``gymnasium.make``, an unknown id raises a ``ValueError`` naming it and listing the ids
    of this package.
    """
    game_name(env_id)
    register_envs()
    return gym.make(env_id, **kwargs)


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY)
