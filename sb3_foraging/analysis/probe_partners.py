"""Scripted ScoreG partners for the learnability probes (``benchmarks/probes.py``).

Why: a population never left the 0.5 plateau, and a 3e7-step population curve costs an hour. A
probe trains ONE learner against a scripted partner whose behaviour is fixed, so it isolates
one half of communication in minutes:

* :class:`LeaderPartner` (**listening**): the partner reads the game state (both scores), sends
  token 0 = "come to my item" when its own item scores higher, else token 1 = "I come to yours",
  every step, and acts on it: it stays and picks up every step, or walks next to the learner's
  item and picks up there. The learner only has to listen. Ceiling ~1.0.
* :class:`FollowerPartner` (**speaking**): the partner reads only the first token it receives
  (the learner's step-0 token): below ``vocab_size / 2`` means "come to my item": it walks next to
  the learner's item and picks up there; otherwise it stays at its own item and picks up. Before
  that token arrives (step 0) it waits (pick_up). It always sends token 0, so it tells the
  learner nothing. The learner knows only its own score: the best it can do is a score threshold
  (~0.75); a constant speaker gets 0.5.

Fairness: the partners read the game state only for what their design says (the leader: both
scores; both: the cells of the items and agents, to navigate) and never the learner's network.

Both follow the :class:`~sb3_foraging.agents.PolicyBank` ``act`` protocol, so a
:class:`~sb3_foraging.population.vec_env.PartnerVecEnv` steps them as its partner bank; they
must be :meth:`~ProbePartner.bind`-ed to that env to see its game and seats.
:class:`ListeningLearner` and :class:`ThresholdSpeaker` are hand-written *learner-seat* agents
(same helpers) that reach the ceilings; the tests use them to check the partners.

Navigation (the default layout: items on the first and last rows, agents start next to their
own item): an agent within Chebyshev distance 1 of its target item picks up; otherwise it moves
vertically while the row difference exceeds 1, then horizontally, side-stepping the other agent
when it stands in the way. The path stays in the item-free middle rows.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_foraging.analysis.scripted import (
    ACTION_DOWN,
    ACTION_LEFT,
    ACTION_PICK_UP,
    ACTION_RIGHT,
    ACTION_UP,
)

__all__ = ["ProbePartner", "LeaderPartner", "FollowerPartner", "ListeningLearner", "ThresholdSpeaker",
           "PROBES", "walk_to", "COME", "STAY"]

#: the leader's tokens
COME, STAY = 0, 1


def walk_to(pos: np.ndarray, item: np.ndarray, other: np.ndarray | None = None, grid_size: int = 5) -> np.ndarray:
    """Environment action per row that brings ``pos`` (M, 2) next to ``item`` (M, 2), or pick_up there.

    With ``other`` (the other agent's cells), a step into the other agent turns into a side step
    (towards the item's column, or the centre) so a walker never bumps into a waiting partner
    for the rest of the episode.
    """
    d = item - pos
    action = np.full(pos.shape[0], ACTION_PICK_UP, dtype=np.int64)
    far_rows = np.abs(d[:, 0]) > 1
    far_cols = ~far_rows & (np.abs(d[:, 1]) > 1)
    step = np.zeros_like(pos)
    step[far_rows, 0] = np.sign(d[far_rows, 0])
    step[far_cols, 1] = np.sign(d[far_cols, 1])
    if other is not None:
        blocked = (far_rows | far_cols) & (pos + step == other).all(axis=1)
        side = np.where(d[:, 1] != 0, np.sign(d[:, 1]), np.where(2 * pos[:, 1] < grid_size - 1, 1, -1))
        vertical_blocked = blocked & far_rows
        step[vertical_blocked] = np.stack([np.zeros_like(side), side], axis=1)[vertical_blocked]
        horizontal_blocked = blocked & far_cols
        step[horizontal_blocked] = np.stack([np.sign(d[:, 0]), np.zeros_like(side)], axis=1)[horizontal_blocked]
    action[step[:, 0] < 0] = ACTION_UP
    action[step[:, 0] > 0] = ACTION_DOWN
    action[step[:, 1] < 0] = ACTION_LEFT
    action[step[:, 1] > 0] = ACTION_RIGHT
    return action


class _SeatView:
    """The game state a scripted seat may read, from the vector env it is bound to."""

    def __init__(self) -> None:
        self.vec_env: Any = None

    def bind(self, vec_env: Any) -> "_SeatView":
        """Read the game and seats of ``vec_env`` (a ``PartnerVecEnv``); returns self."""
        game_name = getattr(vec_env, "game_name", None)
        if game_name != "ScoreG":
            raise ValueError(f"the probe agents play ScoreG, got a {game_name!r} env")
        self.vec_env = vec_env
        return self

    def _state(self, seat_of: str) -> dict:
        vec = self.vec_env
        if vec is None:
            raise RuntimeError(f"{type(self).__name__} is not bound to an env: call bind(vec_env) first")
        game = vec.game
        rows = np.arange(game.num_envs)
        me = vec.seats if seat_of == "learner" else 1 - vec.seats
        other = 1 - me
        cells, items = game.geom.to_rc(game.apos), game.geom.to_rc(game.ipos)
        my_item, other_item = game.seen[rows, me], game.seen[rows, other]
        return {
            "grid_size": int(game.grid_size),
            "other_pos": cells[rows, other],
            "pos": cells[rows, me],
            "my_item": items[rows, my_item],
            "other_item": items[rows, other_item],
            "my_score": game.scores[rows, my_item],
            "other_score": game.scores[rows, other_item],
            "t": game.t,
        }


class ProbePartner(_SeatView):
    """Base of the scripted partners: ``PolicyBank``-style ``act`` over the partner seats.

    :param vocab_size: tokens ``0 .. vocab_size - 1``; the received field has ``vocab_size + 1``
        values (``vocab_size`` = nothing received).
    State per row (NumPy int64): ``[steps taken, first token received or -1]``.
    """

    n_policies = 1
    state_width = 2

    def __init__(self, vocab_size: int = 4) -> None:
        super().__init__()
        if int(vocab_size) < 2:
            raise ValueError(f"vocab_size must be >= 2 for the probes' two meanings, got {vocab_size}")
        self.vocab_size = int(vocab_size)

    def initial_state(self, n: int) -> np.ndarray:
        return np.zeros((int(n), self.state_width), dtype=np.int64)

    def act(self, obs, policy_ids, state, episode_starts, deterministic: bool = False,
            return_embeddings: bool = False, return_extras: bool = False):
        if return_embeddings or return_extras:
            raise ValueError(f"{type(self).__name__} has no embeddings or log-probabilities (a scripted partner)")
        st = np.array(state, dtype=np.int64, copy=True)
        starts = np.asarray(episode_starts, dtype=bool).reshape(-1)
        st[starts] = (0, -1)
        heard = np.asarray(obs["message"]).reshape(-1).astype(np.int64)
        first = (st[:, 1] < 0) & (heard < self.vocab_size)
        st[first, 1] = heard[first]
        actions = self._policy(self._state("partner"), st)
        st[:, 0] += 1
        return actions, st

    def _policy(self, view: dict, st: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class LeaderPartner(ProbePartner):
    """Knows both scores; says (and does) who should come (module docstring)."""

    def _policy(self, view: dict, st: np.ndarray) -> np.ndarray:
        mine_higher = view["my_score"] > view["other_score"]
        token = np.where(mine_higher, COME, STAY)
        target = np.where(mine_higher[:, None], view["my_item"], view["other_item"])
        return np.stack([_walk(view, target), token], axis=1)


def _walk(view: dict, target: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
    """:func:`walk_to` for the seat of ``view`` (all rows, or the boolean selection ``rows``)."""
    if rows is None:
        return walk_to(view["pos"], target, view["other_pos"], view["grid_size"])
    return walk_to(view["pos"][rows], target[rows], view["other_pos"][rows], view["grid_size"])


class FollowerPartner(ProbePartner):
    """Obeys the first token it receives (module docstring); sends token 0 and nothing else."""

    def _policy(self, view: dict, st: np.ndarray) -> np.ndarray:
        heard = st[:, 1]
        come = (heard >= 0) & (heard < self.vocab_size // 2)
        stay = heard >= self.vocab_size // 2
        action = np.full(len(heard), ACTION_PICK_UP, dtype=np.int64)
        action[come] = _walk(view, view["other_item"], come)
        action[stay] = _walk(view, view["my_item"], stay)
        return np.stack([action, np.zeros_like(action)], axis=1)


class _ScriptedLearner(_SeatView):
    """A hand-written learner seat: ``predict``-like ``act(obs, first_step)`` on the bound env."""

    def act(self, obs: dict, starts: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class ListeningLearner(_ScriptedLearner):
    """The perfect listener to :class:`LeaderPartner`: "come" -> walk to the partner's item, else stay."""

    def __init__(self) -> None:
        super().__init__()
        self.heard: np.ndarray | None = None

    def act(self, obs: dict, starts: np.ndarray) -> np.ndarray:
        view = self._state("learner")
        received = np.asarray(obs["message"]).reshape(-1).astype(np.int64)
        if self.heard is None:
            self.heard = np.full(len(received), -1, dtype=np.int64)
        self.heard[starts] = -1
        vocab = int(self.vec_env.game.vocab_size)
        got = received < vocab
        self.heard[got] = received[got]
        come = self.heard == COME
        target = np.where(come[:, None], view["other_item"], view["my_item"])
        action = _walk(view, target)
        action[self.heard < 0] = ACTION_PICK_UP
        return np.stack([action, np.zeros_like(action)], axis=1)


class ThresholdSpeaker(_ScriptedLearner):
    """Speaker to :class:`FollowerPartner` from its own score only: above ``threshold`` says "come"
    (token 0) and stays, otherwise says "stay" (token ``vocab // 2``) and walks to the partner's item.
    ``threshold=None`` is a constant "come" speaker that never moves (the 0.5 convention)."""

    def __init__(self, threshold: float | None = 127.5) -> None:
        super().__init__()
        self.threshold = threshold

    def act(self, obs: dict, starts: np.ndarray) -> np.ndarray:
        view = self._state("learner")
        vocab = int(self.vec_env.game.vocab_size)
        high = np.ones(len(view["t"]), bool) if self.threshold is None else view["my_score"] > self.threshold
        token = np.where(high, 0, vocab // 2)
        target = np.where(high[:, None], view["my_item"], view["other_item"])
        return np.stack([_walk(view, target), token], axis=1)


#: probe name -> scripted partner class
PROBES = {"leader": LeaderPartner, "follower": FollowerPartner}
