"""Does a saved agent fit a game? One sentence that says what differs and what to pass.

An agent's zip records the observation and action spaces it was trained on. Game keyword
arguments change them: ``vocab_size`` (message and token widths), the opt-in inputs
``own_message`` and ``critic_scores`` (extra observation keys), and the view (grid shape).
Loading an agent for a game built with other kwargs would fail deep inside the policy (a
``KeyError: 'own_message'``); :func:`space_mismatch` names the kwarg instead.
"""

from __future__ import annotations

from typing import Any, Optional

from gymnasium import spaces

__all__ = ["OPTIONAL_KEYS", "space_mismatch", "vocab_size_of"]

#: observation keys that a game kwarg of the same name switches on
OPTIONAL_KEYS = ("own_message", "critic_scores")


def vocab_size_of(observation_space: Any, action_space: Any) -> Optional[int]:
    """The vocabulary an agent's (or a game's) spaces were made for; ``None`` if they have none."""
    if isinstance(action_space, spaces.MultiDiscrete) and len(action_space.nvec) == 2:
        return int(action_space.nvec[1])
    if isinstance(observation_space, spaces.Dict) and isinstance(observation_space.spaces.get("message"), spaces.Discrete):
        return int(observation_space["message"].n) - 1
    return None


def space_mismatch(agent_obs: Any, agent_act: Any, env_obs: Any, env_act: Any) -> Optional[str]:
    """``None`` when the agent's spaces are the env's, else why not and the kwarg to pass."""
    if agent_obs == env_obs and agent_act == env_act:
        return None
    agent_vocab, env_vocab = vocab_size_of(agent_obs, agent_act), vocab_size_of(env_obs, env_act)
    if agent_vocab != env_vocab:
        return (f"the agent has vocab_size={agent_vocab}, the game vocab_size={env_vocab}: "
                f"pass vocab_size={agent_vocab} (e.g. --env-kwargs vocab_size:{agent_vocab})")
    if isinstance(agent_obs, spaces.Dict) and isinstance(env_obs, spaces.Dict):
        agent_keys, env_keys = set(agent_obs.spaces), set(env_obs.spaces)
        for key in OPTIONAL_KEYS:
            if (key in agent_keys) != (key in env_keys):
                value = key in agent_keys
                return (f"the agent expects {key}={value} (its observation {'has' if value else 'lacks'} "
                        f"'{key}'), the game was made with {key}={not value}: pass {key}={value} "
                        f"(e.g. --env-kwargs {key}:{value}, or gym.make(env_id, {key}={value}))")
        for key in sorted(agent_keys & env_keys):
            if agent_obs[key] != env_obs[key]:
                return (f"the agent's observation {key!r} is {agent_obs[key]}, the game's is {env_obs[key]}: "
                        "pass the game kwargs the agent was trained with (its run's population.yml env_kwargs)")
        if agent_keys != env_keys:
            return (f"the agent's observation keys {sorted(agent_keys)} are not the game's {sorted(env_keys)}: "
                    "pass the game kwargs the agent was trained with (its run's population.yml env_kwargs)")
    return (f"the agent's spaces ({agent_obs}, {agent_act}) are not the game's ({env_obs}, {env_act}): "
            "pass the game kwargs the agent was trained with (its run's population.yml env_kwargs)")
