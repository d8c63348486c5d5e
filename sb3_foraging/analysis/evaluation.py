"""Population evaluation: pair matrix, LS via reference partners, language datasets, conditions.

Why: the paper's metrics (spec "Metrics") all compare agents **on the same seeded initial states**;
this module lays the episodes out so that they do, runs them batched across pairs with
:func:`~sb3_foraging.analysis.rollouts.run_episodes`, and hands the logs to the pure metric
functions of :mod:`.metrics`, :mod:`.language` and :mod:`.decoding`.

Pair layout (:func:`pair_layout`), used by :func:`pair_matrix`: every ordered pair ``(i, j)``,
self-pairs included, plays episodes ``e = 0 .. n_episodes - 1`` on the initial states keyed
``episode_offset + e`` -- the same states for every pair. Agent ``i`` sits in seat ``e % 2``
(seat 0 on even episodes, seat 1 on odd ones: half the episodes in each seat, balanced on every
prefix). The reversed pair ``(j, i)`` plays the same states with the seats swapped, so
``SR(i, j)`` and ``SR(j, i)`` together cover every state in both seatings (their mean is
reported as ``sr_symmetric``); each ordered pair alone still has ``n_episodes`` distinct states.

LS (:func:`ls_report`): for a reference partner ``r``, agent ``i``'s message sequence in episode
``e`` is what it sends in pair ``(i, r)``, where it sits in seat ``e % 2``: so ``i`` and ``j`` are
compared on the same initial state, from the same seat, with the same partner ``r``. The pair
matrix already holds these episodes, so LS needs no extra rollouts. ``LS(i, j)`` averages
``LS_r(i, j)`` over the references ``r`` (default: every agent) other than ``i`` and ``j``
(a partner that is one of the two compared agents would favour that agent's self-play); with
fewer than three agents, over all references. Episodes where both chains are empty are left out
of ``LS_r(i, j)``; a reference with no such episode left gives NaN there and is left out of the
mean over references (NaN when every reference is).

topsim / PosDis / BosDis (:func:`topsim_report`): per speaker ``i``, episodes ``e < n_topsim`` of
the pairs ``(i, r)``, the partner cycling over the references other than ``i`` (``r =
refs[(e // 2) % R]``, so that partner and seat ``e % 2`` vary apart), each of the ``n_topsim``
distinct initial states once. Meanings: the attributes of the item the speaker sees
(:data:`ATTRIBUTES`).

Decoding (:func:`decoding_datasets`): per speaker, ``n_train + n_test`` new episodes (ids from
``episode_offset``), speaker in seat ``e % 2``, partner cycling over the others
(``partners[(e // 2) % R]``), recording the speaker's tokens. The two sources hold the same
tokens (the paper: "Integer Msg uses raw message chains composed of integer sequences. Msg
Embedding uses chained embeddings mapped from a lookup table"): the integer chain, and that chain
mapped through the **receiver's** lookup table (the partner of that episode; the bank's
``embed_messages``), position by position, zeros after its length. Labels are the speaker's item
attributes.

TemporalG (:data:`TALK_FROM_RENDEZVOUS`): for LS, topsim and decoding, each chain is the
speaker's tokens ``sent[talk_start .. length - 1]`` (:class:`~.rollouts.EpisodeLog`):
``talk_start`` is the first step whose token was sent with the agents within the game's
``comm_range`` after that step's move, so the chain starts with the first token the partner
received (the paper: "we begin collecting messages only after their first adjacency"; with the
default ``comm_range = 1`` that is the token of the step that brings the agents adjacent). With
``comm_range`` None every token is in range and the chain is the whole episode; an episode where
the agents never come within range has an empty chain. The window is geometry only (a silenced
speaker still has one). LS leaves out the episodes where both compared chains are empty, and
topsim / PosDis / BosDis the episodes whose chain is empty: nothing was said there to compare.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from sb3_foraging.analysis import decoding as _decoding
from sb3_foraging.analysis import language as _language
from sb3_foraging.analysis import metrics as _metrics
from sb3_foraging.analysis.rollouts import EpisodeLog, run_episodes

__all__ = [
    "ATTRIBUTES", "DEFAULT_MAX_BATCH", "TALK_FROM_RENDEZVOUS", "PairMatrixResult", "check_condition", "condition_kwargs", "pair_layout",
    "pair_matrix", "evaluate_population", "item_attributes", "messages_with_reference", "ls_report", "topsim_report",
    "decoding_datasets", "decoding_report", "tsne_inputs", "rendezvous_cells", "language_report",
]

#: Decoded / topsim attributes of the item a speaker sees, per game (spec "Metrics").
ATTRIBUTES = {
    "ScoreG": ("score_bin", "row", "col"),
    "ScoreRG": ("score_bin", "row", "col"),
    "TemporalG": ("spawn_time", "row", "col"),
}
#: Games whose message chains (LS, topsim, decoding) are windowed: ``sent[talk_start .. length - 1]``,
#: from the first token sent within the game's ``comm_range`` (the first one the partner receives;
#: with ``comm_range = 1`` the token of the move into the first adjacency), as the paper collects
#: TemporalG's: before it, tokens go out of range and never reach the partner.
TALK_FROM_RENDEZVOUS = ("TemporalG",)
#: Copies per batched game (2 rows each): bounds memory (~0.5 GB with the paper network).
DEFAULT_MAX_BATCH = 1 << 15


# ----------------------------------------------------------------------------- conditions
def check_condition(score_split: str | None = "test", message_ablation: str | None = None,
                    partner_visible: bool | None = None) -> None:
    """ValueError naming the bad knob of a test-time condition (``None`` = not set).

    Used by :func:`condition_kwargs` and by the suite when its file loads, so that a typo fails
    there and not at the final evaluation of a run of hours.
    """
    if score_split is not None:
        from sb3_foraging.games.scores import score_set

        score_set(score_split)
    if message_ablation is not None:
        from sb3_foraging.games.validation import ABLATIONS

        valid = [a for a in ABLATIONS if a is not None]
        if message_ablation not in (*valid, "none"):
            raise ValueError(f"message_ablation must be None or one of {valid}, got {message_ablation!r}")
    if partner_visible is not None and not isinstance(partner_visible, (bool, np.bool_)):
        raise ValueError(f"partner_visible must be a bool or None, got {partner_visible!r}")


def condition_kwargs(game: str, game_kwargs: dict | None = None, score_split: str | None = "test",
                     message_ablation: str | None = None,
                     partner_visible: bool | None = None) -> dict:
    """Game kwargs of a test-time condition: ``game_kwargs`` updated with the given knobs.

    ``score_split`` (``"train"``, ``"test"``, ``"hard"``) applies to games with scores and is
    ignored by the others; with it (a test condition), the shares of a training mixture
    (the game's ``TRAINING_SHARES``: ScoreG's ``close_scores``, TemporalG's ``far_talk``) are
    set to 0, so that the test plays the game itself; ``message_ablation`` (``None``,
    ``"zero"``, ``"noise"``, ``"silence"``) and ``partner_visible`` (``None`` = keep) apply to
    every game. Values are checked by
    :func:`check_condition` (a bad ``score_split`` fails on every game).
    """
    from sb3_foraging.games import GAMES

    if game not in GAMES:
        raise ValueError(f"game: unknown game {game!r}; valid: {sorted(GAMES)}")
    check_condition(score_split, message_ablation, partner_visible)
    kw = dict(game_kwargs or {})
    if score_split is not None:
        kw.update({key: 0.0 for key in GAMES[game].TRAINING_SHARES if key in kw})
        if "score_split" in GAMES[game].DEFAULTS:
            kw["score_split"] = score_split
    if message_ablation is not None:
        kw["message_ablation"] = None if message_ablation == "none" else message_ablation
    if partner_visible is not None:
        kw["partner_visible"] = bool(partner_visible)
    return kw


# ----------------------------------------------------------------------------- pair matrix
def pair_layout(pairs, n_episodes: int, episode_offset: int = 0) -> dict:
    """Copy layout of ``pairs (P, 2)`` x ``n_episodes`` (see the module docstring).

    Returns ``(P * n_episodes,)`` arrays: ``pair``, ``agent_i``, ``agent_j``, ``episode``
    (0-based index within the pair), ``episode_ids`` (initial-state keys), ``seat_i`` (seat of
    agent ``i``), ``seat0``/``seat1`` (agent ids per seat). Copy ``p * n_episodes + e``.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if int(n_episodes) < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    if int(episode_offset) < 0:
        raise ValueError(f"episode_offset must be >= 0, got {episode_offset}")
    n = int(n_episodes)
    e = np.tile(np.arange(n, dtype=np.int64), pairs.shape[0])
    p = np.repeat(np.arange(pairs.shape[0], dtype=np.int64), n)
    i, j = pairs[p, 0], pairs[p, 1]
    seat_i = e % 2
    return {
        "pair": p, "agent_i": i, "agent_j": j, "episode": e,
        "episode_ids": e + int(episode_offset), "seat_i": seat_i,
        "seat0": np.where(seat_i == 0, i, j), "seat1": np.where(seat_i == 0, j, i),
    }


@dataclass
class PairMatrixResult:
    """Everything :func:`pair_matrix` measured; ``to_dict()`` gives the JSON-ready summary.

    ``log`` holds every episode (copy ``p * n_episodes + e`` of pair ``pairs[p]``);
    ``agent_i`` / ``agent_j`` / ``seat_i`` / ``episode`` describe each log row.
    """

    n_agents: int
    n_episodes: int
    game: str
    game_kwargs: dict
    pairs: np.ndarray
    sr: np.ndarray
    summary: dict
    mean_length_success: np.ndarray
    bumps: np.ndarray
    outcome_counts: np.ndarray
    stats: dict
    log: EpisodeLog
    agent_i: np.ndarray
    agent_j: np.ndarray
    seat_i: np.ndarray
    episode: np.ndarray
    pair_index: np.ndarray = field(default=None)

    @property
    def sr_symmetric(self) -> np.ndarray:
        """``(SR + SR.T) / 2``: each pair over every state in both seatings."""
        return (self.sr + self.sr.T) / 2.0

    def pair_rows(self, i: int, j: int) -> np.ndarray:
        """Log rows of the ordered pair ``(i, j)`` in episode order."""
        p = int(self.pair_index[i, j])
        if p < 0:
            raise ValueError(f"pair ({i}, {j}) was not played")
        return p * self.n_episodes + np.arange(self.n_episodes)

    def to_dict(self) -> dict:
        return {
            "n_agents": self.n_agents,
            "n_episodes_per_pair": self.n_episodes,
            "game": self.game,
            "game_kwargs": dict(self.game_kwargs),
            "sr_matrix": self.sr.tolist(),
            "sr_symmetric": self.sr_symmetric.tolist(),
            **self.summary,
            "mean_length_success_matrix": self.mean_length_success.tolist(),
            "bumps_matrix": self.bumps.tolist(),
            "outcome_names": list(_metrics.OUTCOMES),
            "outcome_counts": self.outcome_counts.tolist(),
            "episodes": self.stats,
        }


def _group_stats(log: EpisodeLog, rows: np.ndarray) -> dict:
    if rows.size == 0:
        return {}
    bumps = log.bumps[rows].sum(axis=1)
    out = _metrics.episode_stats(log.success[rows], log.length[rows], bumps)
    out["outcomes"] = _metrics.outcome_shares(log.outcome[rows])
    out["bumps_per_seat"] = log.bumps[rows].mean(axis=0).tolist()
    return out


def pair_matrix(
    bank,
    n_agents: int,
    game: str = "ScoreG",
    game_kwargs: dict | None = None,
    n_episodes: int = 1000,
    seed: int = 0,
    score_split: str | None = "test",
    message_ablation: str | None = None,
    partner_visible: bool | None = None,
    pairs=None,
    deterministic: bool = True,
    record: Sequence[str] = ("messages",),
    episode_offset: int = 0,
    max_batch: int = DEFAULT_MAX_BATCH,
    progress: Callable[[int], None] | None = None,
) -> PairMatrixResult:
    """Play every ordered pair (self-pairs included) on the same initial states; SR and friends.

    :param bank: PolicyBank-like bank whose ids ``0 .. n_agents - 1`` are the agents.
    :param game: game name; ``game_kwargs`` its keyword arguments (the training env's).
    :param n_episodes: episodes per ordered pair (the paper: 1000).
    :param seed: game seed; episode ``e`` of every pair uses key ``episode_offset + e``.
    :param score_split, message_ablation, partner_visible: test-time condition
        (:func:`condition_kwargs`; default: held-out test scores, no ablation).
    :param pairs: ``(P, 2)`` ordered pairs to play (default: all ``N * N``); the SR matrix has
        NaN where a pair was not played, and the summary needs all pairs.
    :param record: what the log keeps (``"messages"`` is needed by :func:`ls_report`).
    :param max_batch: copies per batched game; all pairs of a chunk run in one batch.
    :param progress: called with the number of episodes finished at each step.
    """
    n_agents = int(n_agents)
    if n_agents < 1:
        raise ValueError(f"n_agents must be >= 1, got {n_agents}")
    if pairs is None:
        ii, jj = np.meshgrid(np.arange(n_agents), np.arange(n_agents), indexing="ij")
        pairs = np.stack([ii.reshape(-1), jj.reshape(-1)], axis=1)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if pairs.size and (pairs.min() < 0 or pairs.max() >= n_agents):
        raise ValueError(f"pairs: agent ids must lie in [0, {n_agents}), got {pairs.min()}..{pairs.max()}")
    if len({tuple(p) for p in pairs.tolist()}) != pairs.shape[0]:
        raise ValueError("pairs: each ordered pair may appear only once")
    kwargs = condition_kwargs(game, game_kwargs, score_split, message_ablation, partner_visible)
    lay = pair_layout(pairs, n_episodes, episode_offset)
    log = run_episodes(bank, game, kwargs, lay["seat0"], lay["seat1"], lay["episode_ids"], seed=seed,
                       deterministic=deterministic, record=record, max_batch=max_batch,
                       progress=progress)

    n = n_agents
    cell = lay["agent_i"] * n + lay["agent_j"]
    count = np.bincount(cell, minlength=n * n).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        wins = np.bincount(cell, weights=log.success.astype(np.float64), minlength=n * n)
        sr = np.where(count > 0, wins / np.maximum(count, 1), np.nan).reshape(n, n)
        ok_len = np.bincount(cell, weights=np.where(log.success, log.length, 0).astype(np.float64),
                             minlength=n * n)
        mean_len = np.where(wins > 0, ok_len / np.maximum(wins, 1), np.nan).reshape(n, n)
        bumps_sum = np.bincount(cell, weights=log.bumps.sum(axis=1).astype(np.float64), minlength=n * n)
        bumps = np.where(count > 0, bumps_sum / np.maximum(count, 1), np.nan).reshape(n, n)
    n_out = len(_metrics.OUTCOMES)
    outcome_counts = np.bincount(cell * n_out + log.outcome.astype(np.int64),
                                 minlength=n * n * n_out).reshape(n, n, n_out)
    full = not np.isnan(sr).any()
    summary = _metrics.sr_summary(sr) if full else {}
    self_rows = np.flatnonzero(lay["agent_i"] == lay["agent_j"])
    cross_rows = np.flatnonzero(lay["agent_i"] != lay["agent_j"])
    stats = {"all": _group_stats(log, np.arange(len(log))), "self": _group_stats(log, self_rows),
             "cross": _group_stats(log, cross_rows)}
    pair_index = np.full((n, n), -1, dtype=np.int64)
    pair_index[pairs[:, 0], pairs[:, 1]] = np.arange(pairs.shape[0])
    return PairMatrixResult(
        n_agents=n, n_episodes=int(n_episodes), game=game, game_kwargs=kwargs, pairs=pairs, sr=sr,
        summary=summary, mean_length_success=mean_len, bumps=bumps, outcome_counts=outcome_counts,
        stats=stats, log=log, agent_i=lay["agent_i"], agent_j=lay["agent_j"], seat_i=lay["seat_i"],
        episode=lay["episode"], pair_index=pair_index,
    )


# ----------------------------------------------------------------------------- semantics
def evaluate_population(
    models: Sequence,
    env_id: str,
    env_kwargs: dict | None = None,
    n_episodes: int = 100,
    seed: int = 0,
    *,
    bank=None,
    device: str = "cpu",
    deterministic: bool = True,
    score_split: str | None = "test",
) -> dict:
    """Success rates of every ordered pair of ``models`` (self-pairs included): the training-time evaluation.

    The population's counterpart of SB3's ``evaluate_policy``: :func:`pair_matrix` (same seeded
    initial states for every pair, both seats, every episode counted to completion, one batched
    forward per agent per step, no messages recorded) summarised with :mod:`.metrics`.

    :param bank: a ``PolicyBank`` to refresh with ``models`` (default: a new one on ``device``).
    :param score_split: ``"test"`` (held-out scores) by default; ``None`` keeps ``env_kwargs``'s.
    :return: ``sr`` (N, N) symmetric (mean of both seatings), ``sr_ordered``, ``self_sr``,
        ``cross_sr``, ``ic`` (of ``sr``, :func:`~.metrics.ic`), ``mean_return`` (cross pairs,
        both seats), ``outcome_shares`` (cross pairs, outcome name -> share), ``n_episodes``.
    """
    from sb3_foraging.agents import PolicyBank
    from sb3_foraging.envs.registration import game_name

    n_agents = len(models)
    if n_agents < 1:
        raise ValueError("models must hold at least one model")
    if isinstance(n_episodes, bool) or int(n_episodes) != n_episodes or n_episodes < 1:
        raise ValueError(f"n_episodes={n_episodes!r} must be an integer >= 1")
    if bank is None:
        bank = PolicyBank(models, device=device, seed=seed)
    else:
        bank.refresh(models)
    result = pair_matrix(bank, n_agents, game_name(env_id), dict(env_kwargs or {}), int(n_episodes),
                         seed=seed, score_split=score_split, deterministic=deterministic, record=())
    sr = result.sr_symmetric
    summary = _metrics.sr_summary(sr)
    cross = result.agent_i != result.agent_j if n_agents > 1 else np.ones(len(result.log), dtype=bool)
    return {
        "sr": sr,
        "sr_ordered": result.sr,
        "self_sr": summary["self_sr"],
        "cross_sr": summary["cross_sr"],
        "ic": summary["ic"],
        "mean_return": float(result.log.returns[cross].mean()),
        "outcome_shares": _metrics.outcome_shares(result.log.outcome[cross], split=False),
        "n_episodes": int(n_episodes),
    }


def item_attributes(semantics: dict, seat, game: str) -> dict:
    """Attributes of the item seat ``seat`` (int or ``(E,)``) sees: name -> ``(E,)`` int64.

    ScoreG / ScoreRG: ``score_bin`` (:func:`~sb3_foraging.analysis.decoding.score_bins`: 1-25, ..., 226-250), ``row``, ``col``; TemporalG:
    ``spawn_time``, ``row``, ``col``. Raises for games without a seen item (IndividualG).
    """
    if game not in ATTRIBUTES:
        raise ValueError(f"game: no item attributes for {game!r}; games with attributes: {sorted(ATTRIBUTES)}")
    seen = np.asarray(semantics["seen_item"])
    e = np.arange(seen.shape[0])
    seat = np.broadcast_to(np.asarray(seat, dtype=np.int64), (seen.shape[0],))
    item = seen[e, seat]
    if (item < 0).any():
        raise ValueError(f"semantics: seat sees no item in {int((item < 0).sum())} episodes")
    cells = np.asarray(semantics["item_cells"])[e, item]
    out = {}
    if "score_bin" in ATTRIBUTES[game]:
        score = np.asarray(semantics["scores"])[e, item]
        out["score_bin"] = _decoding.score_bins(score)
    if "spawn_time" in ATTRIBUTES[game]:
        out["spawn_time"] = np.asarray(semantics["spawn_times"])[e, item].astype(np.int64)
    out["row"] = cells[:, 0].astype(np.int64)
    out["col"] = cells[:, 1].astype(np.int64)
    return {name: out[name] for name in ATTRIBUTES[game]}


# ----------------------------------------------------------------------------- LS
def _references(result: PairMatrixResult, references) -> np.ndarray:
    refs = np.arange(result.n_agents) if references is None else np.asarray(references, dtype=np.int64)
    if refs.ndim != 1 or refs.size == 0 or refs.min() < 0 or refs.max() >= result.n_agents:
        raise ValueError(f"references: expected agent ids in [0, {result.n_agents}), got {refs}")
    return refs


def messages_with_reference(result: PairMatrixResult, reference: int) -> tuple[np.ndarray, np.ndarray]:
    """``(tokens (N, E, T), lengths (N, E))``: what each agent sends with partner ``reference``."""
    if result.log.sent is None:
        raise ValueError("result: the pair matrix was run without record=('messages',)")
    rows = np.stack([result.pair_rows(i, reference) for i in range(result.n_agents)])  # (N, E)
    window = result.game in TALK_FROM_RENDEZVOUS
    chains = [result.log.select(r).tokens_sent_by(result.seat_i[r], window=window) for r in rows]
    return np.stack([c[0] for c in chains]), np.stack([c[1] for c in chains])


def ls_report(result: PairMatrixResult, references=None) -> dict:
    """LS matrix via reference partners (module docstring); population LS = mean over the pairs
    i != j with a finite LS (NaN if none).

    Returns ``{"ls": (N, N), "population_ls", "ls_per_reference": (R, N, N), "references",
    "silent_share"}``; ``silent_share`` is the share of the compared episodes (pairs i != j, the
    references each pair uses) left out because both chains were empty.
    """
    refs = _references(result, references)
    n = result.n_agents
    per_ref, silent = [], []
    for r in refs:
        tokens, lengths = messages_with_reference(result, int(r))
        per_ref.append(_language.ls_matrix(tokens, lengths))
        empty = lengths == 0  # (N, E)
        silent.append((empty[:, None, :] & empty[None, :, :]).mean(axis=2))
    per_ref, silent = np.stack(per_ref), np.stack(silent)
    use = np.ones((refs.size, n, n), dtype=bool)
    if n >= 3:
        idx = np.arange(n)
        use &= refs[:, None, None] != idx[None, :, None]
        use &= refs[:, None, None] != idx[None, None, :]
    pairs = use & ~np.eye(n, dtype=bool)[None]
    silent_share = float(silent[pairs].mean()) if pairs.any() else float("nan")
    use &= np.isfinite(per_ref)
    counts = use.sum(axis=0)
    ls = np.divide(np.where(use, per_ref, 0.0).sum(axis=0), counts, out=np.full((n, n), np.nan), where=counts > 0)
    np.fill_diagonal(ls, 1.0)
    out = {"ls": ls, "ls_per_reference": per_ref, "references": refs.tolist(), "silent_share": silent_share}
    out["population_ls"] = _language.population_ls(ls) if n >= 2 else float("nan")
    return out


# ----------------------------------------------------------------------------- topsim
def topsim_report(result: PairMatrixResult, n_topsim: int = 1000, references=None) -> dict:
    """Per speaker: topsim (EGG), PosDis, BosDis of its messages against its item's attributes.

    Episodes whose chain is empty (TemporalG: never within range) are left out: nothing was said
    there. Returns ``{"per_agent": {i: {"topsim", "posdis", "bosdis", "n", "n_episodes"}},
    "mean": {...}}`` with ``n`` the episodes kept of the ``n_episodes`` looked at; NaN where a
    metric is undefined (a constant language, fewer than 3 messages for topsim, none for PosDis /
    BosDis).
    """
    if result.game not in ATTRIBUTES:
        return {}
    if result.log.sent is None:
        raise ValueError("result: the pair matrix was run without record=('messages',)")
    refs = _references(result, references)
    n_ep = min(int(n_topsim), result.n_episodes)
    vocab = result.log.vocab_size
    per_agent = {}
    for i in range(result.n_agents):
        partners = refs[refs != i] if (refs != i).any() else refs
        e = np.arange(n_ep)
        pidx = result.pair_index[i, partners[(e // 2) % partners.size]]  # not tied to the seat (e % 2)
        if (pidx < 0).any():
            raise ValueError(f"result: pairs of agent {i} with its references were not all played")
        rows = pidx * result.n_episodes + e
        seat = result.seat_i[rows]
        sub = result.log.select(rows)
        tokens, lengths = sub.tokens_sent_by(seat, window=result.game in TALK_FROM_RENDEZVOUS)
        attrs = item_attributes(sub.semantics, seat, result.game)
        said = lengths > 0
        meanings = np.stack(list(attrs.values()), axis=1)[said]
        tokens, lengths = tokens[said], lengths[said]
        kept = int(said.sum())
        entry = {"n": kept, "n_episodes": int(n_ep)}
        entry["topsim"] = _language.topsim(meanings, tokens, lengths=lengths) if kept >= 3 else float("nan")
        entry["posdis"] = (_language.posdis(meanings, tokens, vocab_size=vocab, lengths=lengths) if kept
                           else float("nan"))
        entry["bosdis"] = (_language.bosdis(meanings, tokens, vocab_size=vocab, lengths=lengths) if kept
                           else float("nan"))
        per_agent[i] = entry
    mean = {k: float(np.nanmean([v[k] for v in per_agent.values()]))
            if not all(np.isnan(v[k]) for v in per_agent.values()) else float("nan")
            for k in ("topsim", "posdis", "bosdis")}
    return {"per_agent": per_agent, "mean": mean, "attributes": list(ATTRIBUTES[result.game])}


# ----------------------------------------------------------------------------- decoding
def decoding_datasets(
    bank,
    n_agents: int,
    game: str = "ScoreG",
    game_kwargs: dict | None = None,
    n_episodes: int = 5000,
    seed: int = 0,
    speakers=None,
    partners=None,
    deterministic: bool = True,
    episode_offset: int = 0,
    max_batch: int = DEFAULT_MAX_BATCH,
    progress: Callable[[int], None] | None = None,
    memory_at=None,
) -> dict:
    """Per speaker: its token chains, the same chains embedded by the receiver, its item's attributes.

    ``game_kwargs`` are used as given (build them with :func:`condition_kwargs`). ``speakers``
    (default all) and ``partners`` (default: every agent but the speaker; the speaker itself
    when ``n_agents == 1``). Returns ``{speaker: {"tokens" (E, T), "lengths" (E,),
    "embeddings" (E, T, D), "attributes": {name: (E,)}, "partner" (E,), "seat" (E,)}}``:
    ``tokens`` is the speaker's chain (TemporalG: the window of :data:`TALK_FROM_RENDEZVOUS`) and
    ``embeddings[e, t] = bank.embed_messages(tokens[e, t], partner[e])`` for ``t < lengths[e]``
    (zeros after), so both decoding sources hold the very same tokens. ``bank`` needs
    ``embed_messages(tokens, policy_ids)`` beside ``act`` (:class:`~sb3_foraging.agents.PolicyBank`,
    :mod:`.scripted`).
    ``memory_at`` (a step index or ``"rendezvous"``, :meth:`EpisodeLog.memory_of`) adds
    ``"memory" (E, H)``: the speaker's own LSTM state then, so a decoder can tell what the
    speaker knows from what it says (TemporalG: does it still know its item's spawn time when it
    meets its partner?).
    """
    if game not in ATTRIBUTES:
        raise ValueError(f"game: no item attributes to decode for {game!r}")
    if not callable(getattr(bank, "embed_messages", None)):
        raise ValueError(f"bank: decoding needs embed_messages(tokens, policy_ids) (the receivers' lookup "
                         f"tables), which {type(bank).__name__} does not have")
    n_agents = int(n_agents)
    speakers = np.arange(n_agents) if speakers is None else np.asarray(speakers, dtype=np.int64).reshape(-1)
    if speakers.size == 0 or speakers.min() < 0 or speakers.max() >= n_agents:
        raise ValueError(f"speakers: expected ids in [0, {n_agents}), got {speakers}")
    n = int(n_episodes)
    if n < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    e = np.arange(n)
    seat = e % 2
    per_chunk = max(1, int(max_batch) // n)
    out = {}
    for lo in range(0, speakers.size, per_chunk):
        chunk = speakers[lo:lo + per_chunk]
        seat0, seat1, partner_of = [], [], []
        for s in chunk:
            if partners is None:
                cand = np.array([k for k in range(n_agents) if k != s] or [int(s)])
            else:
                cand = np.asarray(partners, dtype=np.int64).reshape(-1)
            partner = cand[(e // 2) % cand.size]
            seat0.append(np.where(seat == 0, s, partner))
            seat1.append(np.where(seat == 0, partner, s))
            partner_of.append(partner)
        record = ("messages",) + (("memory",) if memory_at is not None else ())
        log = run_episodes(bank, game, game_kwargs, np.concatenate(seat0), np.concatenate(seat1),
                           np.tile(e + int(episode_offset), chunk.size), seed=seed,
                           deterministic=deterministic, record=record,
                           max_batch=max_batch, progress=progress)
        subs = [log.select(k * n + e) for k in range(chunk.size)]
        chains = [sub.tokens_sent_by(seat, window=game in TALK_FROM_RENDEZVOUS) for sub in subs]
        valid = [np.arange(t.shape[1])[None, :] < ln[:, None] for t, ln in chains]
        # the receiver of the speaker's tokens in episode e is its partner there; one call for the chunk
        flat = bank.embed_messages(np.concatenate([t[v] for (t, _), v in zip(chains, valid)]),
                                   np.concatenate([np.broadcast_to(p[:, None], v.shape)[v]
                                                   for p, v in zip(partner_of, valid)]))
        offsets = np.cumsum([0] + [int(v.sum()) for v in valid])
        for k, s in enumerate(chunk):
            sub, (tokens, lengths) = subs[k], chains[k]
            embeddings = np.zeros(tokens.shape + (flat.shape[1],), dtype=np.float32)
            embeddings[valid[k]] = flat[offsets[k]:offsets[k + 1]]
            out[int(s)] = {
                "tokens": tokens, "lengths": lengths, "embeddings": embeddings,
                "attributes": item_attributes(sub.semantics, seat, game),
                "partner": partner_of[k], "seat": seat.copy(),
                "vocab_size": log.vocab_size, "max_steps": log.max_steps,
            }
            if memory_at is not None:
                out[int(s)]["memory"] = sub.memory_of(seat, memory_at)
    return out


def _decode_speaker(data: dict, n_train: int, n_test: int, seeds: Sequence[int]) -> dict:
    feats = {
        "integer": _decoding.token_features(data["tokens"], data["vocab_size"], lengths=data["lengths"],
                                            max_len=data["max_steps"]),
        "embedding": _decoding.embedding_features(data["embeddings"], lengths=data["lengths"]),
    }
    if "memory" in data:
        feats["memory"] = np.asarray(data["memory"], dtype=np.float64)
    n = feats["integer"].shape[0]
    tr, te = (n_train, n_test) if n_train + n_test <= n else (None, None)
    return {attr: {src: _decoding.decode_attribute(x, labels, n_train=tr, n_test=te, seeds=seeds).to_dict()
                   for src, x in feats.items()}
            for attr, labels in data["attributes"].items()}


def decoding_report(datasets: dict, n_train: int = 3500, n_test: int = 1500,
                    seeds: Sequence[int] = (0, 1, 2), n_jobs: int = 1,
                    progress: Callable[[int], None] | None = None) -> dict:
    """Logistic-regression decoding per speaker, attribute and feature source.

    Sources: ``"integer"`` (one-hot tokens the speaker sent), ``"embedding"`` (the same tokens
    through the receiver's lookup table) and, where the datasets hold it, ``"memory"`` (the speaker's
    own LSTM state: what it knows, against what it says). ``n_jobs > 1`` decodes speakers in parallel processes
    (joblib). Returns ``{"per_agent": {i: {attr: {source: result}}}, "mean": {attr: {source:
    {"accuracy_mean", "accuracy_std", "chance_majority", "chance_uniform", "n_classes"}}}}``
    (results as dicts; the mean and std are over speakers).
    """
    if int(n_jobs) < 1:
        raise ValueError(f"n_jobs must be >= 1, got {n_jobs}")
    speakers = list(datasets)
    if int(n_jobs) > 1 and len(speakers) > 1:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=int(n_jobs))(
            delayed(_decode_speaker)(datasets[s], n_train, n_test, tuple(seeds)) for s in speakers)
        if progress is not None:
            progress(len(speakers))
    else:
        results = []
        for s in speakers:
            results.append(_decode_speaker(datasets[s], n_train, n_test, tuple(seeds)))
            if progress is not None:
                progress(1)
    per_agent = {int(s): r for s, r in zip(speakers, results)}
    mean = {}
    if per_agent:
        first = next(iter(per_agent.values()))
        for attr in first:
            mean[attr] = {}
            for src in first[attr]:
                rs = [per_agent[s][attr][src] for s in per_agent]
                mean[attr][src] = {
                    "accuracy_mean": float(np.mean([r["accuracy_mean"] for r in rs])),
                    "accuracy_std": float(np.std([r["accuracy_mean"] for r in rs])),
                    "chance_majority": float(np.mean([r["chance_majority"] for r in rs])),
                    "chance_uniform": float(np.mean([r["chance_uniform"] for r in rs])),
                    "n_classes": int(max(r["n_classes"] for r in rs)),
                }
    return {"per_agent": per_agent, "mean": mean, "speakers": [int(s) for s in speakers]}


def tsne_inputs(datasets: dict, per_agent: int = 200, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(chains (n, T, D), lengths (n,), speaker ids (n,))``: a seeded sample per speaker."""
    rng = np.random.default_rng(seed)
    chains, lengths, ids = [], [], []
    for s, data in datasets.items():
        k = min(int(per_agent), data["embeddings"].shape[0])
        pick = np.sort(rng.choice(data["embeddings"].shape[0], size=k, replace=False))
        chains.append(data["embeddings"][pick])
        lengths.append(data["lengths"][pick])
        ids.append(np.full(k, int(s)))
    if not chains:
        raise ValueError("datasets: expected at least one speaker")
    return np.concatenate(chains), np.concatenate(lengths), np.concatenate(ids)


def rendezvous_cells(log: EpisodeLog, rows: Optional[np.ndarray] = None) -> np.ndarray:
    """``(n, 2)`` cells of both agents at their first meeting (episodes that met), for the map."""
    sub = log if rows is None else log.select(rows)
    met = sub.rendezvous_step >= 0
    return sub.rendezvous_cells[met].reshape(-1, 2)


def language_report(
    bank,
    n_agents: int,
    game: str = "ScoreG",
    game_kwargs: dict | None = None,
    pair_result: Optional[PairMatrixResult] = None,
    n_episodes: int = 1000,
    seed: int = 0,
    references=None,
    n_topsim: int = 1000,
    decoding: bool = True,
    n_train: int = 3500,
    n_test: int = 1500,
    decoding_seeds: Sequence[int] = (0, 1, 2),
    decode_speakers=None,
    n_jobs: int = 1,
    tsne_per_agent: int = 200,
    deterministic: bool = True,
    max_batch: int = DEFAULT_MAX_BATCH,
    progress: Callable[[int], None] | None = None,
) -> dict:
    """LS matrix, topsim / PosDis / BosDis, decoding and t-SNE inputs of a population.

    ``game_kwargs`` are the condition's kwargs (see :func:`condition_kwargs`). Reuses
    ``pair_result`` (a :func:`pair_matrix` run with messages) when given, else plays the pair
    matrix (``n_episodes`` per pair). Decoding plays ``n_train + n_test`` new episodes per
    speaker of ``decode_speakers`` (default all; ids from ``10**7``, disjoint from the pair
    matrix's), fitting ``n_jobs`` speakers in parallel. Returns ``{"ls": ls_report,
    "topsim": topsim_report, "decoding": decoding_report, "datasets", "tsne": (chains,
    lengths, speaker ids)}`` (the last three only with ``decoding`` and a game with attributes).
    """
    if pair_result is None:
        pair_result = pair_matrix(bank, n_agents, game, game_kwargs, n_episodes=n_episodes, seed=seed,
                                  score_split=None, deterministic=deterministic, record=("messages",),
                                  max_batch=max_batch, progress=progress)
    out = {"ls": ls_report(pair_result, references=references),
           "topsim": topsim_report(pair_result, n_topsim=n_topsim, references=references)}
    if decoding and game in ATTRIBUTES:
        datasets = decoding_datasets(bank, n_agents, game, game_kwargs, n_episodes=n_train + n_test, seed=seed,
                                     speakers=decode_speakers, deterministic=deterministic,
                                     episode_offset=10 ** 7, max_batch=max_batch, progress=progress)
        out["datasets"] = datasets
        out["decoding"] = decoding_report(datasets, n_train=n_train, n_test=n_test, seeds=decoding_seeds,
                                          n_jobs=n_jobs)
        out["tsne"] = tsne_inputs(datasets, per_agent=tsne_per_agent, seed=seed)
    return out
