"""Scripted agents with the :class:`~sb3_foraging.agents.PolicyBank` ``act`` protocol.

Why: the evaluation pipeline needs agents whose behaviour is known in advance, to test it on
cases with known answers (a perfect pair must reach SR = 1, a uniformly random pair the rate
derived for it, ablations must change only what is delivered). Both classes act on the batched
per-seat observations exactly like a bank of networks:

``initial_state(n) -> state``; ``act(obs, policy_ids, state, episode_starts, deterministic=False,
return_embeddings=False) -> (actions (M, 2), state[, embeddings (M, embed_dim)])``;
``embed_messages(tokens, policy_ids) -> (M, embed_dim)`` (the tokens through the same fixed
'embedding').

The state is a NumPy ``(M, F)`` int64 array (rows are indexed like the LSTM state rows), so the
rollout runner treats scripted agents and networks alike. Everything is vectorised over rows.

:class:`SignallingAgents` is a hand-written ScoreG protocol (vocabulary >= 4, grid side 4 or 5):

* token stream: step 0 sends ``score >> 6``; step 1 the **target column** ``tc`` (the column, next
  to or on its item's column, where a partner should stand on the row adjacent to the item,
  closest to the centre and never the sender's own cell); steps 2, 3, 4 send ``(score >> 4) & 3``,
  ``(score >> 2) & 3``, ``score & 3``; later steps repeat ``tc``. The score is thus spelled in
  base 4, most significant digit first, interleaved with the column.
* both agents compare the digits as they arrive; the first differing digit decides (the two
  scores of an episode are distinct). The agent with the higher score is the *owner*: it never
  moves and chooses pick_up every step (harmless while the partner is elsewhere: a pick-up needs
  both agents next to the same item). The other is the *traveller*: it walks to
  ``(row next to the owner's item, tc)`` through the item-free middle rows, where it can meet
  neither an item nor the owner, and then picks up, in sync with the owner by construction.
* before the decision both agents "wait" with pick_up, which cannot collect anything because
  they stand next to different items.

With ``max_steps=20`` this pair always succeeds (worst case: decided at step 5, 6 moves, pick-up at
step 12). At the default ``T_max = 10`` it fails only when the scores share their top 4 bits and
the walk is long.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ScriptedAgents", "RandomAgents", "SignallingAgents", "ACTION_UP", "ACTION_DOWN",
           "ACTION_LEFT", "ACTION_RIGHT", "ACTION_PICK_UP"]

#: Environment action codes of the navigation games (spec order: up, down, left, right, pick_up).
ACTION_UP, ACTION_DOWN, ACTION_LEFT, ACTION_RIGHT, ACTION_PICK_UP = range(5)


def _obs_rows(obs) -> int:
    grid = np.asarray(obs["grid"])
    if grid.ndim != 4:
        raise ValueError(f"obs['grid']: expected (M, C, K, K) per-row observations, got {grid.shape}")
    return grid.shape[0]


class ScriptedAgents:
    """Base of the scripted banks: ``n_agents`` ids that all follow the same rule.

    :param n_agents: number of policy ids this bank answers to (``0 .. n_agents - 1``).
    :param vocab_size: tokens ``0 .. vocab_size - 1``; the received field has ``vocab_size + 1``
        values (``vocab_size`` = nothing received).
    :param embed_dim: width of the returned "message embedding": the one-hot of the received
        token (``vocab_size + 1`` values) zero-padded to ``embed_dim``.
    """

    state_width = 1

    def __init__(self, n_agents: int = 1, vocab_size: int = 4, embed_dim: int = 16) -> None:
        if int(n_agents) < 1:
            raise ValueError(f"n_agents must be >= 1, got {n_agents}")
        if int(vocab_size) < 1:
            raise ValueError(f"vocab_size must be >= 1, got {vocab_size}")
        if int(embed_dim) < int(vocab_size) + 1:
            raise ValueError(f"embed_dim must be >= vocab_size + 1 = {int(vocab_size) + 1}, got {embed_dim}")
        self.n_agents = int(n_agents)
        self.vocab_size = int(vocab_size)
        self.embed_dim = int(embed_dim)

    @property
    def n_policies(self) -> int:
        return self.n_agents

    def initial_state(self, n: int) -> np.ndarray:
        return np.zeros((int(n), self.state_width), dtype=np.int64)

    def _check(self, obs, policy_ids, state, episode_starts):
        m = _obs_rows(obs)
        ids = np.asarray(policy_ids).reshape(-1)
        if ids.shape[0] != m:
            raise ValueError(f"policy_ids has {ids.shape[0]} rows, obs has {m}")
        if m and (ids.min() < 0 or ids.max() >= self.n_agents):
            raise ValueError(f"policy_ids must lie in [0, {self.n_agents}), got [{ids.min()}, {ids.max()}]")
        state = np.asarray(state)
        if state.shape != (m, self.state_width):
            raise ValueError(f"state must have shape {(m, self.state_width)}, got {state.shape}")
        starts = np.asarray(episode_starts, dtype=bool).reshape(-1)
        if starts.shape[0] != m:
            raise ValueError(f"episode_starts has {starts.shape[0]} rows, obs has {m}")
        return m, ids, state, starts

    def embeddings(self, obs) -> np.ndarray:
        """One-hot of the received token, zero-padded to ``embed_dim`` (a fixed 'embedding')."""
        return self._one_hot(obs["message"])

    def embed_messages(self, tokens, policy_ids) -> np.ndarray:
        """``(M, embed_dim)`` float32: each token through the fixed 'embedding' of :meth:`embeddings`
        (the same table for every id), as :meth:`PolicyBank.embed_messages` maps tokens through
        each policy's lookup table."""
        tokens = np.asarray(tokens).reshape(-1)
        ids = np.asarray(policy_ids).reshape(-1)
        if ids.shape[0] != tokens.shape[0]:
            raise ValueError(f"policy_ids has {ids.shape[0]} rows, tokens has {tokens.shape[0]}")
        if ids.size and (ids.min() < 0 or ids.max() >= self.n_agents):
            raise ValueError(f"policy_ids must lie in [0, {self.n_agents}), got [{ids.min()}, {ids.max()}]")
        if tokens.size and (tokens.min() < 0 or tokens.max() > self.vocab_size):
            raise ValueError(f"tokens must lie in [0, {self.vocab_size}], got [{tokens.min()}, {tokens.max()}]")
        return self._one_hot(tokens)

    def _one_hot(self, message) -> np.ndarray:
        msg = np.asarray(message).reshape(-1).astype(np.int64)
        out = np.zeros((msg.shape[0], self.embed_dim), dtype=np.float32)
        out[np.arange(msg.shape[0]), np.clip(msg, 0, self.vocab_size)] = 1.0
        return out

    def _policy(self, obs, ids, state, starts, deterministic):  # pragma: no cover - abstract
        raise NotImplementedError

    def act(self, obs, policy_ids, state, episode_starts, deterministic: bool = False,
            return_embeddings: bool = False):
        """Actions ``(M, 2)`` int64 (env action, token) for M rows; see the module docstring."""
        m, ids, state, starts = self._check(obs, policy_ids, state, episode_starts)
        actions, new_state = self._policy(obs, ids, state, starts, deterministic)
        if return_embeddings:
            return actions, new_state, self.embeddings(obs)
        return actions, new_state


class RandomAgents(ScriptedAgents):
    """Uniformly random environment actions and tokens, independent of everything.

    ``deterministic`` is ignored (a random agent has no mode). Draws come from one seeded
    NumPy generator, so results depend on the batch layout; use them for rates, not for
    row-by-row comparisons.
    """

    def __init__(self, n_agents: int = 1, n_actions: int = 5, vocab_size: int = 4,
                 embed_dim: int = 16, seed: int | None = None) -> None:
        super().__init__(n_agents, vocab_size, embed_dim)
        if int(n_actions) < 1:
            raise ValueError(f"n_actions must be >= 1, got {n_actions}")
        self.n_actions = int(n_actions)
        self.rng = np.random.default_rng(seed)

    def _policy(self, obs, ids, state, starts, deterministic):
        m = ids.shape[0]
        actions = np.stack([self.rng.integers(self.n_actions, size=m),
                            self.rng.integers(self.vocab_size, size=m)], axis=1).astype(np.int64)
        return actions, state.copy()


# State columns of SignallingAgents.
_K, _SCORE, _IR, _IC, _TC, _ROLE, _PTC = range(7)
_PD = 7  # partner digits, 4 columns (-1: not received yet)
_N_DIGITS = 4
_STATE_WIDTH = _PD + _N_DIGITS
# Position in the token stream of each score digit, and of the (first) column token.
_DIGIT_STEPS = np.array([0, 2, 3, 4])
_COLUMN_STEP = 1
_UNDECIDED, _OWNER, _TRAVELLER = -1, 0, 1


class SignallingAgents(ScriptedAgents):
    """Hand-written ScoreG protocol: spell the score (base 4) and a column, then meet.

    :param grid_size: side of the ScoreG grid (4 or 5: the target column must fit a token).
    :param view_size: side K of the observation crop (odd, >= 3).
    :param score_channel: index of the score channel in ``obs['grid']`` (ScoreG: the last).
    :param dialects: optional per-agent shift ``d`` in ``0..3``: agent ``k`` sends
        ``(token + d_k) % 4`` and reads ``(received - d_k) % 4``. Agents of one dialect
        understand each other perfectly; mixed pairs misread every token (a population with a
        known interchangeability structure).
    See the module docstring for the protocol; ``deterministic`` is ignored.
    """

    state_width = _STATE_WIDTH

    def __init__(self, n_agents: int = 1, grid_size: int = 5, view_size: int = 3,
                 vocab_size: int = 4, score_channel: int = -1, embed_dim: int = 16,
                 dialects=None) -> None:
        super().__init__(n_agents, vocab_size, embed_dim)
        if dialects is None:
            dialects = np.zeros(self.n_agents, dtype=np.int64)
        dialects = np.asarray(dialects)
        if dialects.shape != (self.n_agents,) or not np.issubdtype(dialects.dtype, np.integer) \
                or dialects.min() < 0 or dialects.max() > 3:
            raise ValueError(f"dialects must be {self.n_agents} integers in 0..3, got {dialects.tolist()}")
        self.dialects = dialects.astype(np.int64)
        if int(vocab_size) < 4:
            raise ValueError(f"vocab_size must be >= 4 for the base-4 score code, got {vocab_size}")
        if int(grid_size) not in (4, 5):
            raise ValueError(f"grid_size must be 4 or 5 (target column must fit a token), got {grid_size}")
        if int(view_size) < 3 or int(view_size) % 2 == 0:
            raise ValueError(f"view_size must be odd and >= 3, got {view_size}")
        self.grid_size = int(grid_size)
        self.view_size = int(view_size)
        self.score_channel = int(score_channel)

    # --------------------------------------------------------------------------- perception
    def _perceive(self, obs, rows):
        """Own cell, own item cell and its score for ``rows`` (from the score channel)."""
        g, half = self.grid_size, self.view_size // 2
        score_grid = np.asarray(obs["grid"])[rows, self.score_channel]  # (R, K, K)
        flat = score_grid.reshape(len(rows), -1)
        where = flat.argmax(axis=1)
        score = np.rint(flat[np.arange(len(rows)), where] * 255.0).astype(np.int64)
        if (score <= 0).any():
            raise ValueError("SignallingAgents: no scored item in view at episode start "
                             "(is this ScoreG, and score_channel right?)")
        pos = np.rint(np.asarray(obs["position"])[rows] * g).astype(np.int64)
        item = pos + np.stack([where // self.view_size - half, where % self.view_size - half], axis=1)
        return pos, item, score

    def _target_column(self, pos, item):
        """Column a traveller should stand in, next to ``item`` on the row towards the centre.

        Candidates: the item's column and its neighbours inside the grid, minus the item's own
        column when the sender stands exactly there; the candidate nearest the centre wins
        (ties: the lower column). The result lies in ``1 .. 3`` for a 5x5 grid.
        """
        g = self.grid_size
        cand = item[:, 1:2] + np.array([-1, 0, 1])[None, :]
        approach_row = np.where(item[:, 0] == 0, 1, item[:, 0] - 1)
        blocked = (cand == item[:, 1:2]) & (pos[:, 0:1] == approach_row[:, None]) & (pos[:, 1:2] == item[:, 1:2])
        valid = (cand >= 0) & (cand < g) & ~blocked
        cost = np.abs(2 * cand - (g - 1)) * 4 + (cand - cand.min(axis=1, keepdims=True))
        cost = np.where(valid, cost, np.iinfo(np.int64).max)
        return cand[np.arange(len(cand)), cost.argmin(axis=1)]

    # --------------------------------------------------------------------------- policy
    def _policy(self, obs, ids, state, starts, deterministic):
        st = state.copy()
        m = st.shape[0]
        rows = np.arange(m)
        g = self.grid_size
        pos = np.rint(np.asarray(obs["position"]) * g).astype(np.int64)
        if starts.any():
            r0 = np.flatnonzero(starts)
            p0, item, score = self._perceive(obs, r0)
            st[r0] = -1
            st[r0, _K] = 0
            st[r0, _SCORE] = score
            st[r0, _IR], st[r0, _IC] = item[:, 0], item[:, 1]
            st[r0, _TC] = self._target_column(p0, item)
            st[r0, _ROLE] = _UNDECIDED
        k = st[:, _K]
        my_digits = (st[:, _SCORE:_SCORE + 1] >> (2 * np.arange(_N_DIGITS - 1, -1, -1))[None, :]) & 3

        # What arrived now is what the partner sent at step k - 1.
        raw = np.asarray(obs["message"]).reshape(-1).astype(np.int64)
        dialect = self.dialects[ids]
        heard = (k >= 1) & (raw < self.vocab_size)
        msg = (raw - dialect) % 4
        prev = k - 1
        for d, step in enumerate(_DIGIT_STEPS):
            sel = heard & (prev == step)
            st[sel, _PD + d] = msg[sel]
        sel = heard & (prev == _COLUMN_STEP)
        st[sel, _PTC] = msg[sel]

        # Decide at the first differing digit (scores are distinct, so one exists).
        partner = st[:, _PD:_PD + _N_DIGITS]
        known = partner >= 0
        equal = known & (partner == my_digits)
        prefix_equal = np.cumprod(np.concatenate([np.ones((m, 1), bool), equal[:, :-1]], axis=1), axis=1).astype(bool)
        decisive = prefix_equal & known & (partner != my_digits)
        undecided = st[:, _ROLE] == _UNDECIDED
        has = decisive.any(axis=1) & undecided
        first = decisive.argmax(axis=1)
        mine_higher = my_digits[rows, first] > partner[rows, first]
        st[has, _ROLE] = np.where(mine_higher[has], _OWNER, _TRAVELLER)

        # Tokens: the fixed stream.
        token = st[:, _TC].copy()
        for d, step in enumerate(_DIGIT_STEPS):
            token = np.where(k == step, my_digits[:, d], token)

        token = (token + dialect) % 4

        # Environment actions: owners and undecided agents pick up (a wait that cannot collect).
        action = np.full(m, ACTION_PICK_UP, dtype=np.int64)
        trav = st[:, _ROLE] == _TRAVELLER
        if trav.any():
            action[trav] = self._walk(pos[trav], st[trav])
        st[:, _K] += 1
        return np.stack([action, token], axis=1), st

    def _walk(self, pos, st):
        """Travellers' moves to ``(row next to the partner's item, partner's column)``."""
        g = self.grid_size
        own_row = st[:, _IR]
        partner_row = (g - 1) - own_row
        going_down = partner_row > own_row
        target_row = np.where(going_down, partner_row - 1, partner_row + 1)
        # Middle band: rows strictly between the own item row and the target row; no item and no
        # partner (the owner stands on the target row or the partner item's row) can be there.
        band_lo = np.where(going_down, own_row + 1, target_row + 1)
        band_hi = np.where(going_down, target_row - 1, own_row - 1)
        in_band = (pos[:, 0] >= band_lo) & (pos[:, 0] <= band_hi)
        tc = st[:, _PTC]
        col_known = tc >= 0
        vertical = np.where(going_down, ACTION_DOWN, ACTION_UP)
        horizontal = np.where(tc > pos[:, 1], ACTION_RIGHT, ACTION_LEFT)
        at_target = col_known & (pos[:, 0] == target_row) & (pos[:, 1] == tc)
        next_row = pos[:, 0] + np.where(going_down, 1, -1)
        next_in_band = (next_row >= band_lo) & (next_row <= band_hi)
        action = np.full(pos.shape[0], ACTION_PICK_UP, dtype=np.int64)
        # Column unknown: advance only while the next row is still in the safe band.
        wait_move = ~col_known & (~in_band | next_in_band)
        action[wait_move] = vertical[wait_move]
        # Column known: enter the band, line up the column inside it, then step onto the target row.
        go = col_known & ~at_target
        line_up = go & in_band & (pos[:, 1] != tc)
        action[go] = vertical[go]
        action[line_up] = horizontal[line_up]
        return action
