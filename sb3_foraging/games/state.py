"""State access of :class:`~sb3_foraging.games.core.ForagingGame`: semantics and hand-built states.

Positions are exposed as (row, col) inner-grid coordinates (the core keeps padded flat cell
indices). ``set_state`` is what the tests use to hand-build situations; it rebuilds every
derived array (grids, visibility, who listens, the seen-score cache, the observation cache).
"""

from __future__ import annotations

import numpy as np


class StateMixin:
    """Mixed into ForagingGame; relies on its arrays and ``geom``."""

    def semantics(self) -> dict:
        """Arrays describing the current episodes (copies), for analysis."""
        g = self.geom
        return {
            "scores": self.scores.copy(),
            "item_cells": g.to_rc(self.ipos),
            "item_alive": self.alive.copy(),
            "seen_item": self.seen.copy(),
            "goal_item": self.goal.copy(),
            "spawn_times": self.spawn.copy(),
            "agent_cells": g.to_rc(self.apos),
            "start_cells": g.to_rc(self.start),
            "sender": self.sender.copy(),
            "collected_by": self.collected_by.copy(),
        }

    _STATE_KEYS = (
        "agent_cells", "start_cells", "item_cells", "item_alive", "scores", "seen_item",
        "goal_item", "spawn_times", "collected_by", "t", "done", "delivered", "sent", "sender",
    )

    def get_state(self) -> dict:
        """A dict of array copies that :meth:`set_state` accepts (positions as (row, col))."""
        g = self.geom
        state = {
            "agent_cells": g.to_rc(self.apos),
            "start_cells": g.to_rc(self.start),
            "item_cells": g.to_rc(self.ipos),
            "item_alive": self.alive.copy(),
            "scores": self.scores.copy(),
            "seen_item": self.seen.copy(),
            "goal_item": self.goal.copy(),
            "spawn_times": self.spawn.copy(),
            "collected_by": self.collected_by.copy(),
            "t": self.t.copy(),
            "done": self.done.copy(),
            "delivered": self.delivered.copy(),
            "sent": self.sent.copy(),
            "sender": self.sender.copy(),
        }
        state["rng_counters"] = np.stack(
            [self.rng.counters, self.event_rng.counters, self.noise_rng.counters]
        )
        return state

    def set_state(self, state: dict) -> None:
        """Load (some of) the keys of :meth:`get_state`; derived grids are rebuilt."""
        unknown = set(state) - set(self._STATE_KEYS) - {"rng_counters"}
        if unknown:
            raise ValueError(f"unknown state keys {sorted(unknown)}")
        B, N = self.num_envs, self.n_items
        shapes = {
            "agent_cells": (B, 2, 2), "start_cells": (B, 2, 2), "item_cells": (B, N, 2),
            "item_alive": (B, N), "scores": (B, N), "seen_item": (B, 2), "goal_item": (B,),
            "spawn_times": (B, N), "collected_by": (B, N), "t": (B,), "done": (B,),
            "delivered": (B, 2), "sent": (B, 2), "sender": (B,),
        }
        attrs = {
            "item_alive": "alive", "scores": "scores", "seen_item": "seen", "goal_item": "goal",
            "spawn_times": "spawn", "collected_by": "collected_by", "t": "t", "done": "done",
            "delivered": "delivered", "sent": "sent", "sender": "sender",
        }
        for key, value in state.items():
            if key == "rng_counters":
                counters = np.asarray(value, dtype=np.uint64)
                if counters.shape != (3, B):
                    raise ValueError(f"state['rng_counters'] must have shape (3, {B})")
                for rng, row in zip((self.rng, self.event_rng, self.noise_rng), counters):
                    rng.counters[...] = row
                continue
            value = np.asarray(value)
            if value.shape != shapes[key]:
                raise ValueError(f"state[{key!r}] must have shape {shapes[key]}, got {value.shape}")
            if key in ("agent_cells", "start_cells", "item_cells"):
                if (value < 0).any() or (value >= self.grid_size).any():
                    raise ValueError(f"state[{key!r}] has cells outside the grid")
                target = {"agent_cells": "apos", "start_cells": "start", "item_cells": "ipos"}
                getattr(self, target[key])[...] = self.geom.to_flat(value)
            else:
                arr = getattr(self, attrs[key])
                arr[...] = value.astype(arr.dtype)
        idx = np.arange(B)
        self._never_reset[...] = False  # a hand-built state is an episode to step
        self.visible[...] = self.alive & (self.spawn <= self.t[:, None] + 1)
        self._rebuild_grids(idx)
        self._update_listen(idx)
        self._refresh_seen(idx)
        self._obs_cache = None
