"""Batched multi-pair episode runner with per-episode message logs.

Why: evaluation plays many pairs of agents on the same initial states. One batched game holds
``M`` copies (one episode each); copy ``m`` is keyed by ``episode_ids[m]``, so the same episode
id gives the same initial state whichever pair plays it and wherever it sits in the batch. Each
step makes **one** ``bank.act`` call over both seats of all unfinished copies, so the bank runs
one forward per distinct agent per step (as in training). Every episode runs to completion:
finished copies are dropped from the act batch (the core treats stepping them as a no-op) until
all are done, so no early-finishing subset is ever counted alone (the reference code's bias).

The bank is anything with the :class:`~sb3_foraging.agents.PolicyBank` protocol
(``initial_state(n)``, ``act(obs, policy_ids, state, episode_starts, deterministic,
return_embeddings)``), e.g. a bank of networks or :mod:`sb3_foraging.analysis.scripted` agents.
Recurrent states are kept only for the active rows (rows ``2 m + seat``), compacted as copies
finish: NumPy states along axis 0, torch ``(layers, rows, hidden)`` tensors along axis 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Callable, Optional, Sequence

import numpy as np

__all__ = ["EpisodeLog", "run_episodes", "start_episodes", "RECORD_OPTIONS", "PAD"]

#: Padding of token arrays after an episode's end (matches ``analysis.language.PAD``).
PAD = -1
#: What :func:`run_episodes` can record besides the always-kept per-episode scalars.
RECORD_OPTIONS = ("messages", "embeddings", "actions", "memory")


# ----------------------------------------------------------------------------- the log
@dataclass
class EpisodeLog:
    """Per-episode records of a batch of completed episodes (all NumPy arrays, leading dim E).

    Token arrays are padded with :data:`PAD` after ``length`` steps: ``sent[e, s, t]`` is the
    token seat ``s`` sent at step ``t`` (0-based), ``received[e, s, t]`` the value seat ``s``
    read in its observation at step ``t`` (``vocab_size`` = nothing received).
    ``embeddings[e, s, t]`` is seat ``s``'s embedding of what it received at step ``t``
    (zeros after the end). ``actions[e, s, t]`` is seat ``s``'s environment action at step
    ``t`` (PAD after the end; recorded with ``"actions"``). ``memory[e, s, t]`` is seat ``s``'s
    recurrent memory after it read step ``t``'s observation: the last LSTM layer's hidden state
    (zeros after the end; recorded with ``"memory"``, banks of networks only). ``rendezvous_step`` is the first
    step count ``k`` (0 = the initial state) after which the agents stand within Chebyshev
    distance 1, ``-1`` if never; ``rendezvous_cells`` are both agents' cells then (the spec's
    rendezvous map). ``talk_start`` is the first 0-based step ``t`` whose token was sent within
    the game's ``comm_range``: the agents stand within Chebyshev ``comm_range`` after step
    ``t``'s move, so the core delivers that token and the partner reads it at step ``t + 1``
    (``t = k - 1`` for the first such step count ``k >= 1``); ``0`` for every episode of a game
    without a range (``comm_range`` None or absent, e.g. ScoreG), ``-1`` if never. It is geometry
    only: ``listen`` masks and message ablations do not change it (a silenced speaker still has a
    window). With ``comm_range = 1``, ``talk_start = rendezvous_step - 1`` for episodes that
    start apart. ``semantics`` holds the game's :meth:`semantics` arrays at reset (scores,
    item_cells, seen_item, spawn_times, ...).
    """

    seat_ids: np.ndarray
    episode_ids: np.ndarray
    success: np.ndarray
    outcome: np.ndarray
    length: np.ndarray
    returns: np.ndarray
    bumps: np.ndarray
    rendezvous_step: np.ndarray
    rendezvous_cells: np.ndarray
    semantics: dict = field(default_factory=dict)
    sent: Optional[np.ndarray] = None
    received: Optional[np.ndarray] = None
    embeddings: Optional[np.ndarray] = None
    actions: Optional[np.ndarray] = None
    memory: Optional[np.ndarray] = None
    talk_start: Optional[np.ndarray] = None
    vocab_size: int = 0
    max_steps: int = 0
    grid_size: int = 0

    def __len__(self) -> int:
        return int(self.success.shape[0])

    def select(self, index) -> "EpisodeLog":
        """The episodes ``index`` (bool mask or integer indices), as a new log."""
        index = np.asarray(index)
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                out[f.name] = value[index]
            elif isinstance(value, dict):
                out[f.name] = {k: v[index] for k, v in value.items()}
            else:
                out[f.name] = value
        return EpisodeLog(**out)

    @staticmethod
    def concatenate(logs: Sequence["EpisodeLog"]) -> "EpisodeLog":
        """Join logs of the same game configuration (same fields recorded)."""
        logs = list(logs)
        if not logs:
            raise ValueError("logs: expected at least one EpisodeLog")
        if len(logs) == 1:
            return logs[0]
        out = {}
        for f in fields(EpisodeLog):
            values = [getattr(log, f.name) for log in logs]
            first = values[0]
            if isinstance(first, np.ndarray):
                if any(v is None for v in values):
                    raise ValueError(f"logs: field {f.name!r} recorded in some logs only")
                out[f.name] = np.concatenate(values)
            elif isinstance(first, dict):
                out[f.name] = {k: np.concatenate([v[k] for v in values]) for k in first}
            elif first is None:
                if any(v is not None for v in values):
                    raise ValueError(f"logs: field {f.name!r} recorded in some logs only")
                out[f.name] = None
            else:
                out[f.name] = first
        return EpisodeLog(**out)

    def tokens_sent_by(self, seat, window: bool = False,
                       from_rendezvous: Optional[bool] = None) -> tuple[np.ndarray, np.ndarray]:
        """``(tokens (E, T) int64 padded with PAD, lengths (E,))`` sent by ``seat`` (int or (E,)).

        ``window``: each chain is ``sent[talk_start .. length - 1]``, shifted to the front: it
        starts with the first token the partner received (the token of the step whose move
        brought the agents within ``comm_range``) and goes on to the episode's end. An episode
        with ``talk_start == -1`` (never within range) has an empty chain; a game without a range
        has ``talk_start == 0``, so its windowed chain is the whole episode. The paper collects
        TemporalG's messages this way ("we begin collecting messages only after their first
        adjacency"): tokens sent out of range never reach the partner. ``from_rendezvous`` is
        the older name of ``window``.
        """
        if from_rendezvous is not None:
            window = bool(from_rendezvous)
        if self.sent is None:
            raise ValueError("this log has no messages: run with record=('messages', ...)")
        seat = np.broadcast_to(np.asarray(seat, dtype=np.int64), (len(self),))
        tokens = self.sent[np.arange(len(self)), seat].astype(np.int64)
        if not window:
            return tokens, self.length.astype(np.int64)
        return self._window(tokens, PAD)

    def embeddings_of(self, seat) -> np.ndarray:
        """``(E, T, D)`` embeddings computed by ``seat`` (int or (E,)) of what it read at each step:
        ``embeddings[e, s, t]`` is of ``received[e, s, t]`` (the partner's token of step ``t - 1``,
        or nothing), one step behind the tokens sent. The decoding sources do not use it: they map
        the speaker's own token chain through the receiver's table (the bank's ``embed_messages``)."""
        if self.embeddings is None:
            raise ValueError("this log has no embeddings: run with record=('embeddings', ...)")
        seat = np.broadcast_to(np.asarray(seat, dtype=np.int64), (len(self),))
        return self.embeddings[np.arange(len(self)), seat]

    def _window(self, chains: np.ndarray, pad) -> tuple[np.ndarray, np.ndarray]:
        """Steps ``talk_start .. length - 1`` of each ``(E, T, ...)`` chain, moved to the front and
        padded with ``pad``; and their counts (0 where ``talk_start`` is -1)."""
        if self.talk_start is None:
            raise ValueError("this log has no talk_start, so it has no message window: play it with "
                             "run_episodes, or give talk_start (E,) when building an EpisodeLog by hand")
        length = self.length.astype(np.int64)
        talk = np.asarray(self.talk_start, dtype=np.int64)
        start = np.where(talk >= 0, np.minimum(talk, length), length)
        counts = length - start
        t = np.arange(chains.shape[1])
        source = np.minimum(start[:, None] + t[None, :], chains.shape[1] - 1)  # (E, T)
        index = source.reshape(source.shape + (1,) * (chains.ndim - 2))
        out = np.take_along_axis(chains, np.broadcast_to(index, chains.shape), axis=1).copy()
        out[t[None, :] >= counts[:, None]] = pad
        return out, counts

    def memory_of(self, seat, at) -> np.ndarray:
        """``(E, H)``: ``seat``'s (int or (E,)) memory after reading step ``at`` of each episode.

        ``at`` is a step index (an episode shorter than that gives its last step), or
        ``"rendezvous"``: the first step the agents stand within Chebyshev 1, when a token can
        first pass under TemporalG's range (an episode where they never meet gives its last step).
        """
        if self.memory is None:
            raise ValueError("this log has no memory: run with record=('memory', ...)")
        last = np.maximum(self.length.astype(np.int64) - 1, 0)
        if isinstance(at, str):
            if at != "rendezvous":
                raise ValueError(f"at: expected a step index or 'rendezvous', got {at!r}")
            step = np.where(self.rendezvous_step >= 0, np.minimum(self.rendezvous_step, last), last)
        else:
            if isinstance(at, bool) or int(at) != at or int(at) < 0:
                raise ValueError(f"at: expected a step index >= 0 or 'rendezvous', got {at!r}")
            step = np.minimum(int(at), last)
        e = np.arange(len(self))
        seat = np.broadcast_to(np.asarray(seat, dtype=np.int64), (len(self),))
        return self.memory[e, seat, step]


# ----------------------------------------------------------------------------- helpers
def start_episodes(game, seed: int, episode_ids) -> dict:
    """Reset every copy of ``game`` to the episode keyed by ``episode_ids[m]``; returns obs.

    Copy ``m`` then behaves exactly like copy ``episode_ids[m]`` of a game seeded with ``seed``
    (initial state and every later random event), wherever it sits in the batch: the same
    episode id gives the same episode for every pair.
    """
    ids = np.asarray(episode_ids, dtype=np.int64).reshape(-1)
    if ids.shape[0] != game.num_envs:
        raise ValueError(f"episode_ids: expected {game.num_envs} ids, got {ids.shape[0]}")
    if ids.size and ids.min() < 0:
        raise ValueError(f"episode_ids must be non-negative, got min {ids.min()}")
    game.seed(seed, copy_ids=ids)
    return game.reset()


def _take_rows(state, rows: np.ndarray):
    """Rows ``rows`` of a recurrent state (NumPy: axis 0; torch (L, n, H): axis 1)."""
    if state is None:
        return None
    if isinstance(state, (tuple, list)):
        return type(state)(_take_rows(s, rows) for s in state)
    if isinstance(state, np.ndarray):
        return state[rows]
    import torch as th

    if isinstance(state, th.Tensor):
        index = th.as_tensor(rows, device=state.device, dtype=th.long)
        return state.index_select(1 if state.dim() == 3 else 0, index)
    raise ValueError(f"state: unsupported recurrent state type {type(state).__name__}")


def _last_hidden(state) -> np.ndarray:
    """``(rows, H)``: the last layer's hidden state of a bank's LSTM state ``(h, c)``."""
    import torch as th

    h = state[0] if isinstance(state, (tuple, list)) and state else None
    if not isinstance(h, th.Tensor) or h.dim() != 3:
        raise ValueError("record 'memory' needs a bank of networks with an LSTM state (h, c) of shape "
                         f"(layers, rows, hidden); got a state of type {type(state).__name__}")
    return h[-1].detach().float().cpu().numpy()


def _check_ids(name: str, ids, n: int | None = None) -> np.ndarray:
    arr = np.asarray(ids)
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name}: expected a 1-D integer array, got shape {arr.shape} dtype {arr.dtype}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name}: expected {n} entries, got {arr.shape[0]}")
    if arr.size and arr.min() < 0:
        raise ValueError(f"{name}: ids must be non-negative, got {arr.min()}")
    return arr.astype(np.int64)


# ----------------------------------------------------------------------------- runner
def run_episodes(
    bank,
    game_name: str,
    game_kwargs: dict | None,
    seat0_ids,
    seat1_ids,
    episode_ids,
    seed: int = 0,
    deterministic: bool = True,
    record: Sequence[str] = ("messages", "embeddings"),
    max_batch: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> EpisodeLog:
    """Play ``M = len(seat0_ids)`` episodes to completion; returns their :class:`EpisodeLog`.

    :param bank: a PolicyBank-like object (see module docstring).
    :param game_name: ``"ScoreG"``, ``"TemporalG"``, ... (:func:`sb3_foraging.games.make_game`).
    :param game_kwargs: game keyword arguments, test-time knobs included
        (``message_ablation``, ``partner_visible``, ``score_split``, ...).
    :param seat0_ids: ``(M,)`` bank id of the agent in seat 0 of copy ``m``; ``seat1_ids`` alike.
    :param episode_ids: ``(M,)`` initial-state keys: equal ids give equal initial states.
    :param seed: the game seed the keys derive from.
    :param deterministic: passed to ``bank.act`` (argmax actions).
    :param record: any of :data:`RECORD_OPTIONS`; scalars, semantics and rendezvous always.
    :param max_batch: at most this many copies per batched game (chunks run one after another;
        results do not depend on it for deterministic agents).
    :param progress: called with the number of episodes finished in each step.
    """
    from sb3_foraging.games import make_game

    episode_ids = _check_ids("episode_ids", episode_ids)
    m_total = episode_ids.shape[0]
    seat0 = _check_ids("seat0_ids", seat0_ids, m_total)
    seat1 = _check_ids("seat1_ids", seat1_ids, m_total)
    record = tuple(record or ())
    bad = sorted(set(record) - set(RECORD_OPTIONS))
    if bad:
        raise ValueError(f"record: unknown option {bad[0]!r}; valid: {list(RECORD_OPTIONS)}")
    if m_total == 0:
        raise ValueError("episode_ids: expected at least one episode")
    if max_batch is None:
        max_batch = m_total
    if int(max_batch) < 1:
        raise ValueError(f"max_batch must be >= 1, got {max_batch}")
    kwargs = dict(game_kwargs or {})
    kwargs.pop("seed", None)
    kwargs.pop("num_envs", None)
    logs = []
    for lo in range(0, m_total, int(max_batch)):
        hi = min(lo + int(max_batch), m_total)
        game = make_game(game_name, num_envs=hi - lo, seed=seed, **kwargs)
        logs.append(_run_batch(bank, game, seat0[lo:hi], seat1[lo:hi], episode_ids[lo:hi], seed, deterministic,
                               record, progress))
    return EpisodeLog.concatenate(logs)


def _run_batch(bank, game, seat0, seat1, episode_ids, seed, deterministic, record, progress) -> EpisodeLog:
    """Play one batched game to the end: each step one ``bank.act`` over both seats of the unfinished
    copies, the records of the step, the game step, then the finished copies leave the batch."""
    m = game.num_envs
    obs = start_episodes(game, seed, episode_ids)
    semantics = game.semantics()
    records = _BatchRecords(game, record)
    active = np.arange(m)  # copies still playing, ascending
    records.positions(obs, active, 0)
    state = bank.initial_state(2 * m)
    starts = np.ones(2 * m, dtype=bool)
    for t in range(records.max_steps):
        rows, ids = _seat_rows(obs, seat0, seat1, active, m)
        out = bank.act(rows, ids, state, starts[: ids.shape[0]], deterministic=deterministic,
                       return_embeddings=records.want_embeddings)
        act_rows, state = np.asarray(out[0], dtype=np.int64).reshape(-1, 2, 2), out[1]
        records.step(t, active, rows, act_rows, out[2] if records.want_embeddings else None, state)
        obs, rewards, terminated, info = game.step(_actions_of_all_copies(act_rows, active, m))
        records.rewards(active, rewards, info)
        records.positions(obs, active, t + 1)
        done = np.asarray(terminated)[active]
        if done.any():
            records.finish(active[done], info)
            if progress is not None:
                progress(int(done.sum()))
            keep = np.flatnonzero(~done)
            active = active[keep]
            if active.shape[0] == 0:
                break
            state = _take_rows(state, np.stack([2 * keep, 2 * keep + 1], axis=1).reshape(-1))
        starts[:] = False
    if active.shape[0]:
        raise RuntimeError(f"{active.shape[0]} episodes did not end within max_steps={records.max_steps}; "
                           "the game core must terminate every episode at T_max")
    return records.log(game, seat0, seat1, episode_ids, semantics)


def _seat_rows(obs: dict, seat0: np.ndarray, seat1: np.ndarray, active: np.ndarray, m: int) -> tuple[dict, np.ndarray]:
    """Both seats' observations of the active copies as rows ``2 m + seat``, and each row's agent id."""
    if active.shape[0] == m:
        rows = {k: v.reshape((2 * m,) + v.shape[2:]) for k, v in obs.items()}
    else:
        rows = {k: v[active].reshape((2 * active.shape[0],) + v.shape[2:]) for k, v in obs.items()}
    return rows, np.stack([seat0[active], seat1[active]], axis=1).reshape(-1)


def _actions_of_all_copies(act_rows: np.ndarray, active: np.ndarray, m: int) -> np.ndarray:
    """``(m, 2, 2)`` actions for the game: the active copies' own, zeros for the finished ones
    (stepping a finished copy is a no-op in the core)."""
    if active.shape[0] == m:
        return act_rows
    actions = np.zeros((m, 2, 2), dtype=np.int64)
    actions[active] = act_rows
    return actions


class _BatchRecords:
    """The arrays of one batch's :class:`EpisodeLog`, filled as the episodes run."""

    def __init__(self, game, record: Sequence[str]) -> None:
        m = game.num_envs
        self.max_steps = t_max = int(game.max_steps)
        self.grid_size = int(game.grid_size)
        self.want_embeddings = "embeddings" in record
        self.want_memory = "memory" in record
        self.success = np.zeros(m, dtype=bool)
        self.outcome = np.zeros(m, dtype=np.int8)
        self.length = np.zeros(m, dtype=np.int64)
        self.returns = np.zeros((m, 2), dtype=np.float32)
        self.bumps = np.zeros((m, 2), dtype=np.int64)
        self.rendezvous_step = np.full(m, -1, dtype=np.int64)
        self.rendezvous_cells = np.full((m, 2, 2), -1, dtype=np.int64)
        #: the game's message range (None: unlimited, and every token from step 0 on is in range)
        self.comm_range = getattr(game, "comm_range", None)
        self.talk_start = np.full(m, 0 if self.comm_range is None else -1, dtype=np.int64)
        self.sent = np.full((m, 2, t_max), PAD, dtype=np.int8) if "messages" in record else None
        self.received = np.full((m, 2, t_max), PAD, dtype=np.int8) if "messages" in record else None
        self.actions = np.full((m, 2, t_max), PAD, dtype=np.int8) if "actions" in record else None
        self.embeddings: Optional[np.ndarray] = None  # (m, 2, t_max, D), allocated once D is known
        self.memory: Optional[np.ndarray] = None  # (m, 2, t_max, H), allocated once H is known

    def positions(self, obs: dict, copies: np.ndarray, k: int) -> None:
        """After ``k`` steps: mark the copies whose agents stand within Chebyshev distance 1 for the
        first time (rendezvous), and, for ``k >= 1``, within ``comm_range`` for the first time: the
        token of step ``k - 1`` was then sent in range (``talk_start``)."""
        cells = np.rint(obs["position"][copies] * self.grid_size).astype(np.int64)  # (n, 2, 2)
        gap = np.abs(cells[:, 0] - cells[:, 1]).max(axis=1)
        new = (gap <= 1) & (self.rendezvous_step[copies] < 0)
        if new.any():
            sel = copies[new]
            self.rendezvous_step[sel] = k
            self.rendezvous_cells[sel] = cells[new]
        if k >= 1 and self.comm_range is not None:
            heard = (gap <= self.comm_range) & (self.talk_start[copies] < 0)
            self.talk_start[copies[heard]] = k - 1

    def step(self, t: int, active: np.ndarray, rows: dict, act_rows: np.ndarray, embeddings, state) -> None:
        """What the active copies' seats received, embedded, sent, did and remembered at step ``t``."""
        if self.want_memory:
            hidden = _last_hidden(state).reshape(active.shape[0], 2, -1)
            if self.memory is None:
                self.memory = np.zeros((len(self.success), 2, self.max_steps, hidden.shape[-1]), dtype=np.float32)
            self.memory[active, :, t] = hidden
        if self.want_embeddings:
            emb = np.asarray(embeddings, dtype=np.float32).reshape(active.shape[0], 2, -1)
            if self.embeddings is None:
                self.embeddings = np.zeros((len(self.success), 2, self.max_steps, emb.shape[-1]), dtype=np.float32)
            self.embeddings[active, :, t] = emb
        if self.sent is not None:
            self.received[active, :, t] = rows["message"].reshape(-1, 2)
            self.sent[active, :, t] = act_rows[:, :, 1]
        if self.actions is not None:
            self.actions[active, :, t] = act_rows[:, :, 0]

    def rewards(self, active: np.ndarray, rewards: np.ndarray, info: dict) -> None:
        self.returns[active] += rewards[active]
        self.bumps[active] += np.asarray(info["bumps"])[active]

    def finish(self, copies: np.ndarray, info: dict) -> None:
        """The outcome of the copies whose episodes just ended."""
        self.success[copies] = np.asarray(info["success"])[copies]
        self.outcome[copies] = np.asarray(info["outcome"])[copies]
        self.length[copies] = np.asarray(info["t"])[copies]

    def log(self, game, seat0: np.ndarray, seat1: np.ndarray, episode_ids: np.ndarray, semantics: dict) -> EpisodeLog:
        embeddings = self.embeddings
        if self.want_embeddings and embeddings is None:  # pragma: no cover - every batch acts at least once
            embeddings = np.zeros((len(self.success), 2, self.max_steps, 0), dtype=np.float32)
        return EpisodeLog(
            seat_ids=np.stack([seat0, seat1], axis=1),
            episode_ids=episode_ids.copy(),
            success=self.success, outcome=self.outcome, length=self.length, returns=self.returns,
            bumps=self.bumps, rendezvous_step=self.rendezvous_step, rendezvous_cells=self.rendezvous_cells,
            semantics=semantics, sent=self.sent, received=self.received, embeddings=embeddings,
            actions=self.actions, memory=self.memory, talk_start=self.talk_start, vocab_size=int(game.vocab_size), max_steps=self.max_steps,
            grid_size=self.grid_size,
        )
