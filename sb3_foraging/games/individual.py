"""IndividualG: the non-cooperative control game (spec: "IndividualG").

Placement: agents and ``n_items`` items on distinct random cells of a ``grid_size`` grid.
Rules: one seat's pick_up within Chebyshev 1 of an uncollected item collects it for +1 to that
seat alone (rewards are per seat). Interpretation points: a seat next to several items collects
a uniformly random one of them; when both seats pick the same item on the same step a uniformly
random seat gets it (the other gets nothing that step). The episode ends when every item is
collected (``OUTCOME_SUCCESS``) or at ``max_steps`` (``OUTCOME_TIMEOUT`` with reward 0: the game
has no failure penalty and no time bonus). The score channel exists and stays zero.
"""

from __future__ import annotations

import numpy as np

from sb3_foraging.games.core import OUTCOME_SUCCESS, PICK_UP, ForagingGame
from sb3_foraging.games.validation import check_int
from sb3_foraging.games.layouts import random_cells


class IndividualGame(ForagingGame):
    """IndividualG (``IndividualG-v0``)."""

    name = "IndividualG"
    cooperative = False
    timeout_reward = 0.0
    DEFAULTS = {
        **ForagingGame.DEFAULTS,
        "grid_size": 6,
        "n_items": 4,
        "view_size": 5,
        "max_steps": 20,
    }

    def _validate(self, kw: dict) -> dict:
        kw = super()._validate(kw)
        kw["n_items"] = check_int("n_items", kw["n_items"], 1)
        if kw["grid_size"] ** 2 < kw["n_items"] + 2:
            raise ValueError(
                f"grid_size={kw['grid_size']} is too small for n_items={kw['n_items']} items "
                f"and 2 agents"
            )
        return kw

    @property
    def _n_draws(self) -> int:
        return self.grid_size**2  # one random key per cell

    def _place(self, idx: np.ndarray, u: np.ndarray) -> None:
        chosen = random_cells(u, self.geom.inner_cells, None, self.n_items + 2)
        self.ipos[idx] = chosen[:, : self.n_items]  # items first, then the two agents
        self.apos[idx] = chosen[:, self.n_items :]
        self.scores[idx] = 0
        self.spawn[idx] = 0
        self.seen[idx] = -1
        self.goal[idx] = -1

    def _rules(self, a, act, rewards, outcome, picked) -> None:
        pick = (a == PICK_UP) & act[:, None]
        for s in range(2):
            idx = np.flatnonzero(pick[:, s])
            if len(idx):
                near = self.geom.cheb(self.apos[idx, s][:, None], self.ipos[idx]) <= 1
                picked[idx, s] = self._choose(idx, near & self.alive[idx])
        clash = np.flatnonzero((picked[:, 0] >= 0) & (picked[:, 0] == picked[:, 1]))
        if len(clash):
            winner = self.event_rng.integers(clash, 2, 1)[:, 0]
            picked[clash, 1 - winner] = -1
        for s in range(2):
            idx = np.flatnonzero(picked[:, s] >= 0)
            if len(idx):
                self._collect(idx, picked[idx, s], s)
                rewards[idx, s] += 1.0
        cleared = act & ~self.alive.any(1)
        outcome[cleared] = OUTCOME_SUCCESS
