"""PettingZoo ``ParallelEnv`` view of a Foraging Game: both seats act at once, as in the core.

Agent ``"agent_i"`` plays seat ``i`` of a ``B = 1`` game. Both agents leave ``agents`` together
when the episode ends (every game ends for both seats at once; T_max is a termination, never a
truncation, as in the spec).
"""

from __future__ import annotations

from copy import deepcopy
from typing import Any, Optional

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from sb3_foraging.envs.seat_env import (
    RENDER_MODES,
    as_action,
    copy_semantics,
    make_core,
    outcome_name,
    seat_observation,
)

__all__ = ["ForagingParallelEnv", "parallel_env", "env", "AGENTS"]

#: Agent names; ``AGENTS[i]`` plays seat ``i``.
AGENTS = ("agent_0", "agent_1")


class ForagingParallelEnv(ParallelEnv):
    """Both seats of a ``B = 1`` Foraging Game as a PettingZoo parallel environment.

    :param game: ``"ScoreG"``, ``"TemporalG"``, ``"IndividualG"`` or ``"ScoreRG"``.
    :param render_mode: ``None``, ``"ansi"`` or ``"rgb_array"``.
    :param game_kwargs: passed to the game core; ``seed`` seeds it at construction.
    """

    metadata = {
        "name": "foraging_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": 4,
        "is_parallelizable": True,
    }

    def __init__(self, game: str = "ScoreG", render_mode: Optional[str] = None, **game_kwargs: Any):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode={render_mode!r} is not one of {RENDER_MODES} or None")
        self.game_name = game
        self.game = make_core(game, **game_kwargs)
        self.metadata = dict(type(self).metadata, name=f"{game.lower()}_v0")
        self.render_mode = render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        # One space object per agent (PettingZoo seeds them per agent), the same one every call.
        self._observation_spaces = {a: deepcopy(self.game.observation_space) for a in AGENTS}
        self._action_spaces = {a: deepcopy(self.game.action_space) for a in AGENTS}
        self._nvec = np.asarray(self.game.action_space.nvec, dtype=np.int64)
        self._batch_obs: Optional[dict] = None

    def observation_space(self, agent: str) -> gym.spaces.Space:
        return self._observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> gym.spaces.Space:
        return self._action_spaces[self._check_agent(agent)]

    def _check_agent(self, agent: str) -> str:
        if agent not in self._observation_spaces:
            raise ValueError(f"unknown agent={agent!r}; agents: {list(AGENTS)}")
        return agent

    def _observations(self) -> dict:
        return {a: seat_observation(self._batch_obs, i) for i, a in enumerate(AGENTS)}

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        """Start an episode (re-seeding the core when ``seed`` is given); returns (obs, infos)."""
        if seed is not None:
            self.game.seed(seed)
        self._batch_obs = self.game.reset()
        self.agents = list(AGENTS)
        infos = {
            a: {"seat": i, "t": 0, "semantics": copy_semantics(self.game.semantics())} for i, a in enumerate(AGENTS)
        }
        return self._observations(), infos

    def step(self, actions: dict):
        """Apply both agents' actions ``{agent: (env action, token)}`` simultaneously."""
        if not self.agents:
            raise RuntimeError("step() called with no live agents: call reset()")
        if set(actions) != set(self.agents):
            raise ValueError(
                f"actions must hold exactly the live agents {self.agents}; got keys {sorted(actions, key=str)}"
            )
        batch = np.empty((1, 2, 2), dtype=np.int64)
        for i, agent in enumerate(AGENTS):
            batch[0, i] = as_action(actions[agent], self._nvec, f"actions[{agent!r}]")
        self._batch_obs, rewards, terminated, info = self.game.step(batch)
        done = bool(terminated[0])
        code = int(info["outcome"][0])
        obs = self._observations()
        rews = {a: float(rewards[0, i]) for i, a in enumerate(AGENTS)}
        terms = {a: done for a in AGENTS}
        truncs = {a: False for a in AGENTS}
        infos = {
            a: {
                "seat": i,
                "t": int(info["t"][0]),
                "success": bool(info["success"][0]),
                "outcome": outcome_name(code),
                "outcome_code": code,
                "bumps": np.array(info["bumps"][0], dtype=np.int64),
                "semantics": copy_semantics(self.game.semantics()),
            }
            for i, a in enumerate(AGENTS)
        }
        if done:
            self.agents = []
        return obs, rews, terms, truncs, infos

    def render(self):
        """The game's rendering of the copy (``None`` without a render mode)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode: pass render_mode='ansi' or 'rgb_array'")
            return None
        return self.game.render(self.render_mode, 0)

    def close(self) -> None:
        """Nothing to release (idempotent)."""


def parallel_env(game: str = "ScoreG", render_mode: Optional[str] = None, **game_kwargs: Any) -> ForagingParallelEnv:
    """PettingZoo-convention factory of the parallel view."""
    return ForagingParallelEnv(game=game, render_mode=render_mode, **game_kwargs)


def env(game: str = "ScoreG", render_mode: Optional[str] = None, **game_kwargs: Any):
    """PettingZoo-convention factory of the AEC view (the parallel view, turned into turns)."""
    return parallel_to_aec(parallel_env(game=game, render_mode=render_mode, **game_kwargs))
