"""Scripted TemporalG partners for the learnability probes (``benchmarks/probes.py``).

Why: TemporalG populations sat at Cross-SR 0 (every evaluation episode a timeout). A probe
trains ONE learner against a scripted partner, so it separates the halves of the task:

* :class:`TemporalLeader` (**listening**): the partner knows the spawn order (it reads the
  spawn times and the item cells), meets the learner near the centre, says which item is first
  and where its own item is, then walks to the first item, picks up there, then to the second.
  The learner has to come within ``comm_range``, listen and act. Ceiling ~1.0
  (:class:`TemporalListener`).
* :class:`TemporalFollower` (**speaking**): the partner knows only where items are; it meets the
  learner, reads the learner's first token it receives as "whose item first" and goes there,
  then to the other. The learner knows only its own item's spawn time: the best it can say is a
  threshold on it (``s <= spawn_steps / 2``: "mine first"), right in 80 % of the episodes
  (spawn times 1..6: ``(5 + 4 + 3 + 3 + 4 + 5) / 30``); a constant speaker is right in 50 %
  (:class:`SpawnSpeaker`).

Tokens (both partners): ``YOURS = 0`` "the first item is yours" (the listener saw it), and
``1 + g`` "my item is in column group ``g``" (0: left of the centre column, 1: on it, 2: right
of it). The leader sends ``YOURS`` until it has heard the learner once, then ``1 + g``, when the
learner's item is first; ``1 + g`` all along when its own is. The follower sends ``1 + g``
all along (where its item is, nothing about when it spawned). A learner's token means "my
item first" below ``vocab_size / 2`` and "your item first" from it on (the ScoreG follower's
convention). Messages pass only within Chebyshev ``comm_range`` (the game's rule), so the
partner knows the learner is in range exactly when it receives anything.

Meeting: the learner's meeting cell is the centre (row 2 of the 5x5 grid holds no item). The
partner walks to a free cell next to the centre (not next to the second item, so it never
joins a wrong-order lift while waiting) and waits there (pick_up) until it has heard what it
needs: the leader at most until step ``freeze_steps + patience`` (then it goes on anyway), the
follower until the learner's token arrives. Pick-up cells are free cells next to the target
and, where possible, on the target's row and not next to the other item; the partners read the
learner's cell only to walk around it (as the ScoreG probes do) and never the learner's network.

The learner-seat agents (:class:`TemporalListener`, :class:`SpawnSpeaker`) use only what that
seat observes: its cell, its own item's cell and spawn time (in view during the freeze), the
items in its 3x3 view, received tokens and the step count. They find the partner's item from the
column group: from the middle row at the group's column (1, 2, 3) they see the partner's row
next to the middle; if the item is not there, one step further they see the edge row.

All four follow the :class:`~sb3_foraging.agents.PolicyBank` ``act`` protocol (partners) or a
``predict``-like ``act(obs, starts)`` (learners) and must be :meth:`bind`-ed to a TemporalG
:class:`~sb3_foraging.population.vec_env.PartnerVecEnv` (5x5, view 3, vocabulary >= 4).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_foraging.analysis.scripted import ACTION_PICK_UP

__all__ = ["TemporalLeader", "TemporalFollower", "TemporalListener", "SpawnSpeaker", "TEMPORAL_PROBES",
           "YOURS", "column_group", "next_moves"]

#: "the first item is yours"; ``1 + g``: "my item is in column group g"
YOURS = 0
_INF = 1 << 20


def column_group(col: np.ndarray, grid_size: int) -> np.ndarray:
    """0 left of the centre column, 1 on it, 2 right of it."""
    centre = (int(grid_size) - 1) // 2
    col = np.asarray(col)
    return np.where(col < centre, 0, np.where(col == centre, 1, 2))


def next_moves(geom: Any, pos: np.ndarray, goal: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """First move of a shortest path from ``pos (M,)`` to any cell of ``goal (M, PP)``.

    ``blocked (M, PP)``: cells that cannot be entered (walls are added here). Cells are padded flat
    indices (:class:`~sb3_foraging.games.geometry.Geometry`). Returns pick_up where ``pos`` is a
    goal or no goal can be reached. A distance field relaxed over all rows at once (no loop over
    rows); ties between moves go up, down, left, right in that order.
    """
    M, PP = goal.shape
    blocked = blocked | geom.wall[None, :]
    rows = np.arange(M)
    blocked[rows, pos] = False
    dist = np.where(goal & ~blocked, 0, _INF)
    deltas = geom.delta[:4]
    for _ in range(PP):
        best = dist.copy()
        for d in deltas:
            shifted = np.full_like(dist, _INF)
            if d > 0:
                shifted[:, :-d] = dist[:, d:]
            else:
                shifted[:, -d:] = dist[:, :d]
            np.minimum(best, shifted + 1, out=best)
        best[blocked] = _INF
        best = np.minimum(best, _INF)
        if np.array_equal(best, dist):
            break
        dist = best
    here = dist[rows, pos]
    around = np.stack([dist[rows, pos + d] for d in deltas], axis=1)
    action = np.argmin(around, axis=1).astype(np.int64)
    stay = (here == 0) | (around.min(axis=1) >= _INF) | (around.min(axis=1) >= here)
    action[stay] = ACTION_PICK_UP
    return action


def _prefer(goal: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``goal & keep`` in the rows where that leaves a cell, else ``goal``."""
    narrowed = goal & keep
    return np.where(narrowed.any(1, keepdims=True), narrowed, goal)


def _search_cells(game: Any, learner: np.ndarray, group: np.ndarray) -> np.ndarray:
    """(B, PP): the two cells from which a learner seat looks for the partner's item of ``group``:
    the middle row at column ``1 + group``, and the partner-side cell next to it."""
    g, rows = game.geom, np.arange(game.num_envs)
    mid = (game.grid_size - 1) // 2
    start_row = g.to_rc(game.start[rows, learner])[:, 0]
    col = 1 + np.maximum(group, 0)
    first = g.to_flat(np.stack([np.full_like(col, mid), col], 1))
    second = g.to_flat(np.stack([mid + np.where(start_row > mid, -1, 1), col], 1))
    cells = np.arange(g.PP)[None, :]
    return (cells == first[:, None]) | (cells == second[:, None])


class _TemporalView:
    """The TemporalG state a scripted seat may read, from the vector env it is bound to."""

    def __init__(self) -> None:
        self.vec_env: Any = None

    def bind(self, vec_env: Any) -> "_TemporalView":
        """Read the game and seats of ``vec_env`` (a TemporalG ``PartnerVecEnv``); returns self."""
        game_name = getattr(vec_env, "game_name", None)
        if game_name != "TemporalG":
            raise ValueError(f"the TemporalG probe agents play TemporalG, got a {game_name!r} env")
        game = vec_env.game
        if game.grid_size != 5 or game.view_size != 3:
            raise ValueError(f"the TemporalG probe agents need grid_size 5 and view_size 3 (their search), "
                             f"got grid_size {game.grid_size}, view_size {game.view_size}")
        if game.vocab_size < 4:
            raise ValueError(f"the TemporalG probes' tokens need vocab_size >= 4, got {game.vocab_size}")
        if game.comm_range is None or game.comm_range < 1 or game.direction != "both" or not game.talk:
            raise ValueError("the TemporalG probes need two-way talk within comm_range >= 1 "
                             f"(got comm_range {game.comm_range}, direction {game.direction!r}, talk {game.talk})")
        self.vec_env = vec_env
        return self

    def _game(self) -> Any:
        if self.vec_env is None:
            raise RuntimeError(f"{type(self).__name__} is not bound to an env: call bind(vec_env) first")
        return self.vec_env.game

    def _seats(self, seat_of: str) -> np.ndarray:
        vec = self.vec_env
        return vec.seats if seat_of == "learner" else 1 - vec.seats

    def _pickup_goal(self, target: np.ndarray, avoid: np.ndarray) -> np.ndarray:
        """(B, PP) free cells next to item ``target`` (B,), not next to the other item while that one
        is uncollected (where possible), never the ``avoid`` (B,) cell (the learner's), and, for the
        partner's own item, not the learner's search cells (where possible)."""
        game = self._game()
        g, rows = game.geom, np.arange(game.num_envs)
        item_cell = game.ipos[rows, target]
        other = game.ipos[rows, 1 - target]
        other_alive = game.alive[rows, 1 - target]
        cells = np.arange(g.PP)[None, :]
        near = g.cheb(cells, item_cell[:, None]) <= 1
        free = ~g.wall[None, :] & (cells != game.ipos[:, :1]) & (cells != game.ipos[:, 1:]) & (cells != avoid[:, None])
        goal = near & free
        goal = _prefer(goal, ~((g.cheb(cells, other[:, None]) <= 1) & other_alive[:, None]))
        mine = target == game.seen[rows, self._seats("partner")]
        search = _search_cells(game, self._seats("learner"), column_group(g.to_rc(item_cell)[:, 1], game.grid_size))
        return _prefer(goal, ~(search & mine[:, None]))

    def _items_blocked(self) -> np.ndarray:
        game = self._game()
        cells = np.arange(game.geom.PP)[None, :]
        return ((cells == game.ipos[:, :1]) & game.alive[:, :1]) | ((cells == game.ipos[:, 1:]) & game.alive[:, 1:])


class TemporalProbePartner(_TemporalView):
    """Base of the scripted partners: ``PolicyBank``-style ``act`` over the partner seats.

    State per row (NumPy int64): ``[steps taken, first token received or -1, steps with a token
    received]``.
    """

    n_policies = 1
    state_width = 3

    def __init__(self, vocab_size: int = 4, patience: int | None = None) -> None:
        super().__init__()
        if int(vocab_size) < 4:
            raise ValueError(f"vocab_size must be >= 4 for the TemporalG probes' tokens, got {vocab_size}")
        self.vocab_size = int(vocab_size)
        self.patience = patience

    def initial_state(self, n: int) -> np.ndarray:
        state = np.zeros((int(n), self.state_width), dtype=np.int64)
        state[:, 1] = -1
        return state

    def act(self, obs, policy_ids, state, episode_starts, deterministic: bool = False,
            return_embeddings: bool = False, return_extras: bool = False):
        if return_embeddings or return_extras:
            raise ValueError(f"{type(self).__name__} has no embeddings or log-probabilities (a scripted partner)")
        st = np.array(state, dtype=np.int64, copy=True)
        starts = np.asarray(episode_starts, dtype=bool).reshape(-1)
        st[starts] = (0, -1, 0)
        heard = np.asarray(obs["message"]).reshape(-1).astype(np.int64)
        got = heard < self.vocab_size
        first = (st[:, 1] < 0) & got
        st[first, 1] = heard[first]
        st[got, 2] += 1
        actions = self._policy(st)
        st[:, 0] += 1
        return actions, st

    def _policy(self, st: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _move(self, first: np.ndarray, go: np.ndarray, known_order: bool) -> np.ndarray:
        """Walk to the meeting cell and wait there, or (rows ``go``) collect ``first`` then the other.

        Meeting cells: free cells next to the centre, not the learner's; a leader (``known_order``)
        prefers those not next to the second item, then those next to the first (it can pick up
        from there at once); a follower prefers those next to no item."""
        game = self._game()
        g, rows = game.geom, np.arange(game.num_envs)
        me, learner = self._seats("partner"), self._seats("learner")
        pos, other_pos = game.apos[rows, me], game.apos[rows, learner]
        target = np.where(game.alive[rows, first], first, 1 - first)
        goal = self._pickup_goal(target, avoid=other_pos)
        centre = g.to_flat(np.array([(game.grid_size - 1) // 2] * 2))
        cells = np.arange(g.PP)[None, :]
        blocked = self._items_blocked() | (cells == other_pos[:, None])
        meet = (g.cheb(cells, np.full((1, 1), centre)) == 1) & ~g.wall[None, :] & ~blocked
        near_first = g.cheb(cells, game.ipos[rows, first][:, None]) <= 1
        near_second = g.cheb(cells, game.ipos[rows, 1 - first][:, None]) <= 1
        if known_order:
            meet = _prefer(_prefer(meet, ~near_second), near_first)
        else:
            meet = _prefer(meet, ~near_first & ~near_second)
        goal = np.where(go[:, None], goal, meet)
        action = next_moves(g, pos, goal, blocked)
        action[game.t < game.freeze_steps] = ACTION_PICK_UP
        return action

    def _my_group_token(self) -> np.ndarray:
        game = self._game()
        rows = np.arange(game.num_envs)
        mine = game.seen[rows, self._seats("partner")]
        col = game.geom.to_rc(game.ipos[rows, mine])[:, 1]
        return 1 + column_group(col, game.grid_size)


class TemporalLeader(TemporalProbePartner):
    """Knows the spawn order; meets the learner, says which item is first and where its own is,
    then collects them in order (module docstring). ``patience`` (default 8): the steps after the
    freeze it waits at the meeting cell for the learner."""

    def __init__(self, vocab_size: int = 4, patience: int | None = 8) -> None:
        super().__init__(vocab_size, 8 if patience is None else int(patience))

    def _policy(self, st: np.ndarray) -> np.ndarray:
        game = self._game()
        rows = np.arange(game.num_envs)
        first = np.argmin(game.spawn, axis=1)
        mine_first = first == game.seen[rows, self._seats("partner")]
        token = np.where(mine_first | (st[:, 2] > 0), self._my_group_token(), YOURS)
        need = np.where(mine_first, 1, 2)
        go = (st[:, 2] >= need) | (game.t >= game.freeze_steps + self.patience)
        return np.stack([self._move(first, go, True), token], axis=1)


class TemporalFollower(TemporalProbePartner):
    """Obeys the first token it receives ("whose item first"); says only where its own item is."""

    def _policy(self, st: np.ndarray) -> np.ndarray:
        game = self._game()
        rows = np.arange(game.num_envs)
        heard = st[:, 1]
        learners_item = game.seen[rows, self._seats("learner")]
        first = np.where(heard < self.vocab_size // 2, learners_item, 1 - learners_item)
        return np.stack([self._move(first, heard >= 0, False), self._my_group_token()], axis=1)


class _TemporalLearner(_TemporalView):
    """A hand-written learner seat: ``act(obs, starts)`` on the bound env, from what the seat observes."""

    def __init__(self) -> None:
        super().__init__()
        self._mem: np.ndarray | None = None  # per row: first token heard, first group heard, last bumped cell

    def act(self, obs: dict, starts: np.ndarray) -> np.ndarray:
        game = self._game()
        g, rows = game.geom, np.arange(game.num_envs)
        received = np.asarray(obs["message"]).reshape(-1).astype(np.int64)
        if self._mem is None:
            self._mem = np.full((game.num_envs, 4), -1, dtype=np.int64)
        mem = self._mem
        starts = np.asarray(starts, dtype=bool)
        mem[starts] = -1
        me = self._seats("learner")
        pos = game.apos[rows, me]
        # a move that did not happen (the partner stood there): avoid that cell for one step
        moved_to = mem[:, 3]
        bumped = (moved_to >= 0) & (moved_to != pos)
        got = received < game.vocab_size
        mem[(mem[:, 0] < 0) & got, 0] = received[(mem[:, 0] < 0) & got]
        group = got & (received >= 1) & (mem[:, 1] < 0)
        mem[group, 1] = received[group] - 1
        mine = game.seen[rows, me]
        own_first = self._own_first(mem)
        first = np.where(own_first, mine, 1 - mine)
        target = np.where(game.alive[rows, first], first, 1 - first)
        ready = self._ready(mem)
        cells = np.arange(g.PP)[None, :]
        centre = g.to_flat(np.array([(game.grid_size - 1) // 2] * 2))
        # the items it knows of: its own, and any in its view
        in_view = g.cheb(game.ipos, pos[:, None]) <= 1
        known = game.alive & (in_view | (np.arange(2)[None, :] == mine[:, None]))
        blocked = ((cells == game.ipos[:, :1]) & known[:, :1]) | ((cells == game.ipos[:, 1:]) & known[:, 1:])
        blocked |= bumped[:, None] & (cells == moved_to[:, None])
        goal = np.broadcast_to(cells == centre, blocked.shape).copy()
        own_target = ready & (target == mine)
        next_to_own = (g.cheb(cells, game.ipos[rows, mine][:, None]) <= 1) & ~blocked
        goal[own_target] = next_to_own[own_target]
        search = ready & (target != mine)
        # it picks up wherever it stands next to the target (the partner's cell is never next to the other item)
        seen_it = ready & in_view[rows, target] & game.visible[rows, target]
        look = self._search_goal(pos, mem[:, 1], me)
        goal[search] = look[search]
        action = next_moves(g, pos, goal, blocked)
        action[seen_it] = ACTION_PICK_UP
        action[game.t < game.freeze_steps] = ACTION_PICK_UP
        step = g.delta[np.minimum(action, 4)]
        mem[:, 3] = np.where(action < ACTION_PICK_UP, pos + step, -1)
        return np.stack([action, self._token(mem)], axis=1)

    def _search_goal(self, pos: np.ndarray, group: np.ndarray, me: np.ndarray) -> np.ndarray:
        """The middle-row search cell first; the partner-side one once there (:func:`_search_cells`)."""
        game = self._game()
        g = game.geom
        both = _search_cells(game, me, group)
        mid = (game.grid_size - 1) // 2
        middle = both & (g.rows[None, :] - g.h == mid)
        at = both[np.arange(game.num_envs), pos]
        return np.where(at[:, None], both & ~middle, middle)

    def _own_first(self, mem: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _ready(self, mem: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _token(self, mem: np.ndarray) -> np.ndarray:
        return np.zeros(len(mem), dtype=np.int64)


class TemporalListener(_TemporalLearner):
    """The perfect listener to :class:`TemporalLeader`: waits at the centre until it knows the order
    and where the partner's item is, then collects the items in that order."""

    def _own_first(self, mem):
        return mem[:, 0] == YOURS

    def _ready(self, mem):
        return mem[:, 1] >= 0


class SpawnSpeaker(_TemporalLearner):
    """Speaker to :class:`TemporalFollower` from its own item's spawn time: "mine first" (token 0)
    when it spawned at or before ``threshold``, else "yours first" (token ``vocab // 2``); default
    threshold ``spawn_steps / 2``. ``threshold=None``: always "mine first" (the 0.5 convention);
    ``oracle=True`` reads the true order (a check of the follower, not a learner's ceiling)."""

    def __init__(self, threshold: float | None = -1.0, oracle: bool = False) -> None:
        super().__init__()
        self.threshold, self.oracle = threshold, bool(oracle)

    def _own_first(self, mem):
        game = self._game()
        rows = np.arange(game.num_envs)
        mine = game.seen[rows, self._seats("learner")]
        if self.oracle:
            return np.argmin(game.spawn, axis=1) == mine
        if self.threshold is None:
            return np.ones(game.num_envs, dtype=bool)
        threshold = game.spawn_steps / 2 if self.threshold == -1.0 else self.threshold
        return game.spawn[rows, mine] <= threshold

    def _ready(self, mem):
        return mem[:, 1] >= 0

    def _token(self, mem):
        return np.where(self._own_first(mem), 0, self._game().vocab_size // 2)


#: probe name -> scripted partner class
TEMPORAL_PROBES = {"temporal_leader": TemporalLeader, "temporal_follower": TemporalFollower}
