"""Helpers shared by the game tests: hand-built states and action arrays."""

from __future__ import annotations

import numpy as np

from sb3_foraging.games import PICK_UP, make_game


def acts(env, tok=None) -> np.ndarray:
    """Build a (B, 2, 2) action array from (B, 2) env actions and (B, 2) tokens (default 0)."""
    env = np.asarray(env, dtype=np.int64).reshape(-1, 2)
    tok = np.zeros_like(env) if tok is None else np.asarray(tok, dtype=np.int64).reshape(-1, 2)
    return np.stack([env, tok], -1)


def built(name: str, num_envs: int = 1, seed: int = 0, **state_and_kwargs):
    """A game whose copies are reset and then overwritten with the given state keys.

    State keys (those of ``get_state``) may be given for one copy (no leading batch axis);
    they are then broadcast to every copy. Other keywords go to the game constructor.
    """
    game_kwargs = {k: v for k, v in state_and_kwargs.items() if k not in STATE_KEYS}
    state_kw = {k: v for k, v in state_and_kwargs.items() if k in STATE_KEYS}
    game = make_game(name, num_envs=num_envs, seed=seed, **game_kwargs)
    game.reset()
    state = game.get_state()
    for key, value in state_kw.items():
        value = np.asarray(value)
        full = state[key]
        if value.shape != full.shape:
            value = np.broadcast_to(value, full.shape).copy()
        state[key] = value
    if "agent_cells" in state_kw and "start_cells" not in state_kw:
        state["start_cells"] = state["agent_cells"]
    game.set_state(state)
    return game


STATE_KEYS = (
    "agent_cells", "start_cells", "item_cells", "item_alive", "scores", "seen_item",
    "goal_item", "spawn_times", "collected_by", "t", "done", "delivered", "sent", "sender",
)

PICK = PICK_UP
