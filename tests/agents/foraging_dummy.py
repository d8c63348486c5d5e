"""A tiny Gymnasium env with exactly the Foraging seat spaces, for the agents tests.

Each step the grid shows a cue cell (one of ``n_actions``) on channel 0; reward +1 when the
environment action names the cue, +0.5 when the token sent equals ``cue % vocab``. The token
sent comes back as the next received message (``vocab`` = nothing, on the first step).
Episodes last 3-10 steps (random), so rollouts hold episode starts mid-sequence like ScoreG.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class CueEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, channels: int = 2, view: int = 3, vocab: int = 4, n_actions: int = 5, min_len: int = 3, max_len: int = 10):
        super().__init__()
        self.vocab, self.n_actions, self.min_len, self.max_len = vocab, n_actions, min_len, max_len
        self.observation_space = spaces.Dict(
            {
                "grid": spaces.Box(0.0, 1.0, (channels, view, view), np.float32),
                "position": spaces.Box(0.0, 1.0, (2,), np.float32),
                "message": spaces.Discrete(vocab + 1),
            }
        )
        self.action_space = spaces.MultiDiscrete([n_actions, vocab])

    def _obs(self) -> dict:
        grid = np.zeros(self.observation_space["grid"].shape, np.float32)
        grid[0].reshape(-1)[self.cue] = 1.0
        if grid.shape[0] > 1:
            grid[1] = self.np_random.random(grid.shape[1:]) * 0.1
        position = self.np_random.random(2).astype(np.float32)
        return {"grid": grid, "position": position, "message": int(self.message)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.message = 0, self.vocab
        self.length = int(self.np_random.integers(self.min_len, self.max_len + 1))
        self.cue = int(self.np_random.integers(self.n_actions))
        return self._obs(), {}

    def step(self, action):
        action = np.asarray(action).reshape(-1)
        reward = float(action[0] == self.cue) + 0.5 * float(action[1] == self.cue % self.vocab)
        self.t += 1
        self.message = int(action[1])
        self.cue = int(self.np_random.integers(self.n_actions))
        return self._obs(), reward, self.t >= self.length, False, {}
