"""Small fakes with the game-core and PolicyBank contracts, for tests that must know every value.

``FakeGame``: B copies, per-seat rewards ``reward[b, s] = (env action of s == 0)``; the grid of
seat ``s`` shows its own last env action (``grid[0, 0, 0] = (a + 1) / 10``, 0 at reset) and its
``position`` is ``(s, t / 100)``; the received message is the token the other seat sent (value
``vocab`` at reset). Copy ``b``'s episode lasts ``lengths[b]`` steps, drawn per episode from the
copy's own generator. ``bumps[b, s] = (env action of s == 1)``; success when both seats chose
env action 0 on the last step. Every joint action is logged in ``action_log``.

``FakeBank``: partner actions ``(4 if constant else id % n_actions, token 3)``; logs every call.
"""

from __future__ import annotations

import numpy as np
import torch as th
from gymnasium import spaces


class FakeGame:
    name = "FakeG"
    n_agents = 2

    def __init__(self, num_envs=4, seed=0, vocab_size=4, n_actions=5, min_len=2, max_len=6):
        self.num_envs, self.vocab_size, self.n_actions = num_envs, vocab_size, n_actions
        self.min_len, self.max_len, self.max_steps = min_len, max_len, max_len
        self.kwargs = {"vocab_size": vocab_size}
        self.observation_space = spaces.Dict({
            "grid": spaces.Box(0.0, 1.0, (1, 3, 3), np.float32),
            "position": spaces.Box(0.0, 1.0, (2,), np.float32),
            "message": spaces.Discrete(vocab_size + 1),
        })
        self.action_space = spaces.MultiDiscrete([n_actions, vocab_size])
        self.seed(seed)
        B = num_envs
        self.t = np.zeros(B, np.int64)
        self.lengths = np.full(B, max_len, np.int64)
        self.last = np.full((B, 2), -1, np.int64)
        self.delivered = np.full((B, 2), vocab_size, np.int64)
        self.done = np.ones(B, bool)
        self.action_log = []
        self.reset_log = []

    def seed(self, seed=None):
        self._seed = 0 if seed is None else int(seed)
        self.rngs = [np.random.default_rng([self._seed, b]) for b in range(self.num_envs)]
        return self._seed

    def _obs(self):
        B = self.num_envs
        grid = np.zeros((B, 2, 1, 3, 3), np.float32)
        grid[:, :, 0, 0, 0] = (self.last + 1) / 10.0
        position = np.zeros((B, 2, 2), np.float32)
        position[:, 1, 0] = 1.0
        position[:, :, 1] = (self.t / 100.0)[:, None]
        return {"grid": grid, "position": position, "message": self.delivered.copy()}

    def reset(self, mask=None):
        idx = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        self.reset_log.append(idx.copy())
        for b in idx:
            self.lengths[b] = self.rngs[b].integers(self.min_len, self.max_len + 1)
        self.t[idx] = 0
        self.last[idx] = -1
        self.delivered[idx] = self.vocab_size
        self.done[idx] = False
        return self._obs()

    def step(self, actions):
        actions = np.asarray(actions)
        assert actions.shape == (self.num_envs, 2, 2)
        self.action_log.append(actions.copy())
        live = ~self.done
        self.t += live
        a, tok = actions[..., 0], actions[..., 1]
        rewards = ((a == 0) & live[:, None]).astype(np.float32)
        terminated = live & (self.t >= self.lengths)
        success = terminated & (a == 0).all(axis=1)
        outcome = np.where(terminated, np.where(success, 1, 4), 0).astype(np.int8)
        self.last[live] = a[live]
        self.delivered[live] = tok[live][:, ::-1]
        self.done |= terminated
        info = {"success": success, "outcome": outcome, "bumps": (a == 1).astype(np.int64),
                "t": self.t.copy(), "delivered": self.delivered.copy()}
        return self._obs(), rewards, terminated, info

    def semantics(self):
        return {"lengths": self.lengths.copy(), "t": self.t.copy()}

    def render(self, mode="ansi", index=0):
        if mode == "ansi":
            return f"copy {index}: t={self.t[index]}"
        return np.zeros((4, 4, 3), np.uint8) + index


class FakeBank:
    def __init__(self, n_policies=3, hidden=8, constant=True, n_actions=5):
        self.n_policies, self.hidden, self.constant, self.n_actions = n_policies, hidden, constant, n_actions
        self.calls = []  # (policy_ids, episode_starts, obs) per act call
        self.refreshes = 0
        self.device = "cpu"

    def refresh(self, models, ids=None):
        self.refreshes += 1

    def initial_state(self, n):
        return th.zeros(1, n, self.hidden), th.zeros(1, n, self.hidden)

    def act(self, obs, policy_ids, state, episode_starts, deterministic=False):
        ids = np.asarray(policy_ids).copy()
        self.calls.append((ids, np.asarray(episode_starts).copy(), {k: np.array(v) for k, v in obs.items()}))
        h, c = state
        keep = th.as_tensor(1.0 - np.asarray(episode_starts, np.float32)).reshape(1, -1, 1)
        h = h * keep + 1.0  # counts steps since the partner's episode start
        actions = np.empty((len(ids), 2), np.int64)
        actions[:, 0] = 4 if self.constant else ids % self.n_actions
        actions[:, 1] = 3
        return actions, (h, c * keep)
