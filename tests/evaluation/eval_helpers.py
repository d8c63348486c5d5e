"""Helpers of the evaluation tests: fresh agents, population folders, an open-loop replay bank."""

from __future__ import annotations

import os

import numpy as np


def make_models(n: int, env_id: str = "ScoreG-v0", seed: int = 0, **env_kwargs):
    """``n`` freshly initialised paper agents (``ForagingRPPO``, one env)."""
    import gymnasium as gym

    import sb3_foraging  # noqa: F401
    from sb3_foraging.agents import ForagingRPPO

    env = gym.make(env_id, **env_kwargs)
    return [ForagingRPPO("ForagingLstmPolicy", env, n_steps=32, batch_size=32, seed=seed + k, device="cpu")
            for k in range(n)]


def make_run_folder(root, n: int = 3, env_id: str = "ScoreG-v0", env_kwargs=None, network: str = "ring",
                    exp_id: int = 1) -> str:
    """``<root>/rppo/<env_id>_<exp_id>/`` with ``agent_<i>.zip`` and ``population.yml``."""
    from sb3_foraging.utils.run_folder import PopulationManifest
    from sb3_foraging.population.networks import make_network

    env_kwargs = dict(env_kwargs or {})
    folder = os.path.join(os.fspath(root), "rppo", f"{env_id}_{exp_id}")
    os.makedirs(folder, exist_ok=True)
    for k, model in enumerate(make_models(n, env_id, **env_kwargs)):
        model.save(os.path.join(folder, f"agent_{k}.zip"))
    edges = sorted(make_network(network, n, seed=0))
    PopulationManifest(n_agents=n, regime="xp", network=network, network_edges=[list(e) for e in edges],
                       env_id=env_id, seed=0, env_kwargs=env_kwargs).save(folder)
    return folder


class ReplayAgents:
    """Open-loop test bank: row ``2 m + s`` plays ``table[m, s, t]`` whatever it observes.

    The state carries the row's original index (rows are compacted as copies finish) and its
    step count, so the replay survives the runner's reordering.
    """

    def __init__(self, table: np.ndarray):
        self.table = np.asarray(table, dtype=np.int64)  # (M, 2, T, 2)
        self.calls = []

    def initial_state(self, n):
        return np.stack([np.arange(n), np.zeros(n, dtype=np.int64)], axis=1)

    def act(self, obs, policy_ids, state, episode_starts, deterministic=False, return_embeddings=False):
        self.calls.append((len(policy_ids), np.unique(policy_ids).size))
        row, step = state[:, 0], state[:, 1]
        actions = self.table[row // 2, row % 2, step]
        new = state.copy()
        new[:, 1] += 1
        if return_embeddings:
            return actions, new, np.zeros((len(row), 16), np.float32)
        return actions, new


def random_table(m, t_max=10, seed=0, vocab=4):
    rng = np.random.default_rng(seed)
    return np.stack([rng.integers(0, 5, (m, 2, t_max)), rng.integers(0, vocab, (m, 2, t_max))], axis=-1)
