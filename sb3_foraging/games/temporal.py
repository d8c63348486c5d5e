"""TemporalG: pick up the two items in the order they spawned (spec: "TemporalG").

Timing conventions (the spec leaves the exact step indexing open; this is the one used):

- ``t`` counts every step taken, frozen ones included (``max_steps=20`` counts the freeze).
- Steps ``k = 1 .. freeze_steps`` are frozen: their moves and pick-ups are ignored (tokens are
  still sent; with the agents on opposite edge rows they are normally out of ``comm_range``).
  The first step whose action counts is ``freeze_steps + 1``.
- An item with spawn time ``s`` (distinct values drawn from ``{1 .. spawn_steps}``,
  ``spawn_steps`` defaulting to ``freeze_steps``) is visible in the observation the agents act
  on at step ``s`` (``s = 1``: already in the reset observation; generally in the observation
  returned by step ``s - 1``), so every item is visible before the first step that can move.
  Before that it reads as empty but already blocks its cell.

Placement: one seat (random) starts on row 0, the other on the last row, each on a column in
``1 .. grid_size - 2``; item ``s`` belongs to seat ``s`` (``seen_item[s] = s``) and lies on a
free cell of the 3x3 block around seat ``s``'s start, items at Manhattan distance >= 2.

Placement on a 4x4 grid, where the two 3x3 blocks meet: the two item cells are drawn as one
uniformly random valid pair, so neither item's cell is drawn under the other's constraint (from
5x5 on the distance rule never binds and this is two independent uniform draws).

Rules: pick-up as in ScoreG (both seats, Chebyshev 1, same step). Every lift **in order** gives
both seats ``lift_reward``; lifting an item while an earlier-spawned one is still uncollected is
``OUTCOME_WRONG_ORDER`` and ends the episode with exactly -1 (a failure pays -1 like a timeout:
the failing lift earns no ``lift_reward``, spec "TemporalG"); collecting the last item in order
is success (``1 + (T_max - t)/T_max``, plus that lift's ``lift_reward``). A lift in order on
the step that reaches ``max_steps`` keeps its ``lift_reward`` and the timeout adds -1, as it
would one step later. Messages pass only when the agents are within Chebyshev ``comm_range``
after the move (None: always).

``far_talk=p`` (not in the paper) lets the tokens of a share ``p`` of the episodes pass at any
distance, drawn per episode at reset: a training mixture of the range-4 game, whose populations
say the spawn order, and the range-1 game, whose populations drop what the tokens say once
arrival alone tells them that the partner is near (docs/plateau.md, TemporalG). A test-time
condition (``analysis.evaluation.condition_kwargs``) sets it to 0.
"""

from __future__ import annotations

import numpy as np

from sb3_foraging.games.core import OUTCOME_WRONG_ORDER, ForagingGame
from sb3_foraging.games.validation import check_bool, check_float, check_int, check_share
from sb3_foraging.games.layouts import distinct_pair, temporalg_table


class TemporalGame(ForagingGame):
    """TemporalG (``TemporalG-v0``); 8x8 variant: ``grid_size=8, max_steps=40``."""

    name = "TemporalG"
    n_items = 2
    score_channel = False
    _has_spawn = True
    #: ``comm_range`` and ``far_talk`` too: the curricula of :mod:`sb3_foraging.population.curriculum`
    TRAINING_CONFIGURABLE = (*ForagingGame.TRAINING_CONFIGURABLE, "comm_range", "far_talk")
    TRAINING_SHARES = ("far_talk",)
    DEFAULTS = {
        **ForagingGame.DEFAULTS,
        "max_steps": 20,
        "time_bonus": True,
        "freeze_steps": 6,
        "spawn_steps": None,  # spawn times drawn from {1 .. spawn_steps}; None: freeze_steps
        "comm_range": 1,
        "lift_reward": 0.05,
        "far_talk": 0.0,
    }

    def _validate(self, kw: dict) -> dict:
        kw = super()._validate(kw)
        if kw["grid_size"] < 4:
            raise ValueError(
                f"grid_size must be >= 4 for TemporalG (agents on opposite edge rows with "
                f"their items between), got {kw['grid_size']}"
            )
        kw["time_bonus"] = check_bool("time_bonus", kw["time_bonus"])
        kw["freeze_steps"] = check_int("freeze_steps", kw["freeze_steps"], 0)
        if kw["spawn_steps"] is None:
            if kw["freeze_steps"] < self.n_items:
                raise ValueError(
                    f"freeze_steps must be >= {self.n_items} (the spawn times are distinct "
                    f"values of 1..freeze_steps), got {kw['freeze_steps']}"
                )
            kw["spawn_steps"] = kw["freeze_steps"]
        kw["spawn_steps"] = check_int("spawn_steps", kw["spawn_steps"], self.n_items)
        if kw["spawn_steps"] > kw["freeze_steps"]:
            raise ValueError(
                f"spawn_steps must be <= freeze_steps={kw['freeze_steps']} (every item must "
                f"have spawned before the agents can move), got {kw['spawn_steps']}"
            )
        if kw["max_steps"] <= kw["freeze_steps"]:
            raise ValueError(
                f"max_steps must be > freeze_steps={kw['freeze_steps']}, got {kw['max_steps']}"
            )
        if kw["comm_range"] is not None:
            kw["comm_range"] = check_int("comm_range", kw["comm_range"], 0)
        kw["lift_reward"] = check_float("lift_reward", kw["lift_reward"])
        kw["far_talk"] = check_share("far_talk", kw["far_talk"])
        if kw["far_talk"] > 0 and kw["comm_range"] is None:
            raise ValueError("far_talk needs a comm_range (with comm_range None every token "
                             f"passes already), got far_talk {kw['far_talk']}")
        return kw

    def _allocate(self) -> None:
        super()._allocate()
        #: copies whose episode lets tokens pass at any distance (``far_talk``)
        self.far = np.zeros(self.num_envs, dtype=bool)

    def _can_act(self, act: np.ndarray) -> np.ndarray:
        return act & (self.t > self.freeze_steps)

    @property
    def _n_draws(self) -> int:
        # layout, two spawn times; far talk: + one (last), so that without it every other draw
        # is what it was
        return 3 + (self.far_talk > 0)

    def _in_range(self) -> np.ndarray | None:
        near = super()._in_range()
        return near if near is None else near | self.far

    def _place(self, idx: np.ndarray, u: np.ndarray) -> None:
        rows = temporalg_table(self.grid_size, self.geom.h).sample(u[:, 0])
        self.apos[idx] = rows[:, 0:2]
        self.ipos[idx] = rows[:, 2:4]
        i, j = distinct_pair(u[:, 1], u[:, 2], self.spawn_steps)
        spawn = np.stack([i, j], 1) + 1
        self.spawn[idx] = spawn
        self.scores[idx] = 0
        self.seen[idx] = np.arange(2)
        self.goal[idx] = np.argmin(spawn, 1)
        self.far[idx] = u[:, 3] < self.far_talk if self.far_talk > 0 else False

    def _rules(self, a, act, rewards, outcome, picked) -> None:
        idx, item = self._joint_pick(a, act)
        if not len(idx):
            return
        pending = np.where(self.alive[idx], self.spawn[idx], np.iinfo(np.int64).max)
        in_order = item == np.argmin(pending, 1)
        self._collect(idx, item, 2)
        picked[idx] = item[:, None]
        # only a lift in order pays lift_reward: a wrong-order failure is exactly -1 (spec)
        rewards[idx[in_order]] += np.float32(self.lift_reward)
        finished = in_order & ~self.alive[idx].any(1)
        end = ~in_order | finished
        if end.any():
            e = idx[end]
            self._end(e, finished[end], self.t[e], rewards, outcome, OUTCOME_WRONG_ORDER)
