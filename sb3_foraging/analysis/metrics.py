"""Success-rate summaries of a population's pair matrix, and per-episode outcome statistics.

``sr[i, j]`` is the success rate of agent ``i`` playing with agent ``j`` over the same seeded
initial states, both seats (spec "Metrics"). Self-SR is the mean of the diagonal, Cross-SR the
mean over ``i != j``, and the paper's interchangeability

    IC = (N - 1) * sum_i SR(i, i) / sum_{i != j} SR(i, j)  ==  Self-SR / Cross-SR.

Outcome codes are the game core's (``OUTCOME_NONE=0`` .. ``OUTCOME_TIMEOUT=4``, names
``OUTCOMES``). Every function takes final, completed episodes only; :func:`outcome_shares` and
:func:`outcome_shares_of_counts` are the one definition of outcome shares (evaluation, training
diagnostics, reports).
"""

from __future__ import annotations

import numpy as np

from sb3_foraging.games.core import (
    OUTCOME_NONE,
    OUTCOME_SUCCESS,
    OUTCOME_TIMEOUT,
    OUTCOME_WRONG_ITEM,
    OUTCOME_WRONG_ORDER,
    OUTCOMES,
)


def _square(sr, name: str = "sr_matrix") -> np.ndarray:
    sr = np.asarray(sr, dtype=np.float64)
    if sr.ndim != 2 or sr.shape[0] != sr.shape[1] or sr.shape[0] < 1:
        raise ValueError(f"{name}: expected a square (N, N) matrix, got shape {sr.shape}")
    if np.isnan(sr).any():
        raise ValueError(f"{name}: contains NaN")
    return sr


def self_sr(sr_matrix) -> float:
    """Mean of ``SR(i, i)``: each agent paired with a copy of itself."""
    return float(np.diag(_square(sr_matrix)).mean())


def cross_sr(sr_matrix) -> float:
    """Mean of ``SR(i, j)`` over ordered pairs ``i != j`` (needs N >= 2)."""
    sr = _square(sr_matrix)
    if sr.shape[0] < 2:
        raise ValueError(f"sr_matrix: Cross-SR needs N >= 2 agents, got N={sr.shape[0]}")
    return float(sr[~np.eye(sr.shape[0], dtype=bool)].mean())


def ic(sr_matrix) -> float:
    """Interchangeability ``(N-1) * sum_i SR(i,i) / sum_{i!=j} SR(i,j)``.

    ``inf`` when every cross pair fails but some self pair succeeds, NaN when all pairs fail.
    """
    sr = _square(sr_matrix)
    n = sr.shape[0]
    if n < 2:
        raise ValueError(f"sr_matrix: IC needs N >= 2 agents, got N={n}")
    diag = float(np.trace(sr))
    off = float(sr.sum() - diag)
    if off == 0.0:
        return float("nan") if diag == 0.0 else float("inf")
    return (n - 1) * diag / off


def sr_summary(sr_matrix) -> dict:
    """``{"n_agents", "self_sr", "cross_sr", "ic", "mean_sr", "min_sr", "max_sr"}`` as floats."""
    sr = _square(sr_matrix)
    out = {
        "n_agents": int(sr.shape[0]),
        "self_sr": self_sr(sr),
        "mean_sr": float(sr.mean()),
        "min_sr": float(sr.min()),
        "max_sr": float(sr.max()),
    }
    if sr.shape[0] >= 2:
        out["cross_sr"] = cross_sr(sr)
        out["ic"] = ic(sr)
    else:
        out["cross_sr"] = float("nan")
        out["ic"] = float("nan")
    return out


def sr_matrix_from_episodes(agent_i, agent_j, success, n_agents: int) -> np.ndarray:
    """Success-rate matrix from per-episode records ``(agent_i[e], agent_j[e], success[e])``.

    Raises if a pair has no episode (every ordered pair, self-pairs included, must be played).
    """
    ai = np.asarray(agent_i, dtype=np.int64).reshape(-1)
    aj = np.asarray(agent_j, dtype=np.int64).reshape(-1)
    ok = np.asarray(success, dtype=np.float64).reshape(-1)
    if not ai.size == aj.size == ok.size:
        raise ValueError(f"success: agent_i, agent_j and success need equal lengths, got "
                         f"{ai.size}, {aj.size}, {ok.size}")
    if n_agents < 1:
        raise ValueError(f"n_agents: expected >= 1, got {n_agents}")
    for name, arr in (("agent_i", ai), ("agent_j", aj)):
        if arr.size and (arr.min() < 0 or arr.max() >= n_agents):
            raise ValueError(f"{name}: ids must lie in [0, {n_agents}), got {arr.min()}..{arr.max()}")
    cell = ai * n_agents + aj
    count = np.bincount(cell, minlength=n_agents * n_agents)
    wins = np.bincount(cell, weights=ok, minlength=n_agents * n_agents)
    if (count == 0).any():
        missing = np.argwhere(count.reshape(n_agents, n_agents) == 0)[:5].tolist()
        raise ValueError(f"agent_i/agent_j: pairs without episodes, e.g. {missing}")
    return (wins / count).reshape(n_agents, n_agents)


def _final_outcomes(outcomes) -> np.ndarray:
    codes = np.asarray(outcomes).reshape(-1).astype(np.int64)
    if codes.size == 0:
        raise ValueError("outcomes: expected at least one episode")
    bad = (codes < 1) | (codes >= len(OUTCOMES))
    if bad.any():
        raise ValueError(f"outcomes: final outcome codes must lie in 1..{len(OUTCOMES) - 1} "
                         f"(0 = unfinished episode), got {np.unique(codes[bad]).tolist()}")
    return codes


def outcome_shares_of_counts(counts, split: bool = True) -> dict:
    """Fractions of final outcomes from episode counts per outcome code (``counts[k]``, ``k`` as ``OUTCOMES``).

    Each outcome by name (``none`` left out), plus with ``split`` the paper's three-way split:
    ``correct`` = success, ``wrong`` = wrong item + wrong order, ``no_pickup`` = timeout.
    NaN everywhere when there is no episode.
    """
    counts = np.asarray(counts, dtype=np.int64).reshape(-1)
    if counts.size != len(OUTCOMES) or (counts < 0).any():
        raise ValueError(f"counts: expected {len(OUTCOMES)} counts >= 0 (one per outcome code), got {counts.tolist()}")
    total = int(counts.sum())
    frac = counts / total if total else np.full(len(OUTCOMES), np.nan)
    out = {name: float(frac[k]) for k, name in enumerate(OUTCOMES) if k != OUTCOME_NONE}
    if split:
        out["correct"] = float(frac[OUTCOME_SUCCESS])
        out["wrong"] = float(frac[OUTCOME_WRONG_ITEM] + frac[OUTCOME_WRONG_ORDER])
        out["no_pickup"] = float(frac[OUTCOME_TIMEOUT])
    return out


def outcome_shares(outcomes, split: bool = True) -> dict:
    """:func:`outcome_shares_of_counts` of the final outcome codes of the episodes ``outcomes``."""
    codes = _final_outcomes(outcomes)
    return outcome_shares_of_counts(np.bincount(codes, minlength=len(OUTCOMES)), split)


def episode_stats(success, length, bumps=None) -> dict:
    """Mean length of successful episodes and bumps per episode split by success.

    ``success (E,)`` bool, ``length (E,)`` steps, ``bumps (E,)`` bumps per episode (optional,
    summed over both agents by the caller). Means over empty groups are NaN.
    """
    ok = np.asarray(success, dtype=bool).reshape(-1)
    length = np.asarray(length, dtype=np.float64).reshape(-1)
    if length.size != ok.size:
        raise ValueError(f"length: expected {ok.size} episodes like success, got {length.size}")

    def _mean(x):
        return float(x.mean()) if x.size else float("nan")

    out = {"episodes": int(ok.size), "sr": _mean(ok.astype(np.float64)),
           "mean_length": _mean(length), "mean_length_success": _mean(length[ok])}
    if bumps is not None:
        b = np.asarray(bumps, dtype=np.float64).reshape(-1)
        if b.size != ok.size:
            raise ValueError(f"bumps: expected {ok.size} episodes like success, got {b.size}")
        out.update(bumps=_mean(b), bumps_success=_mean(b[ok]), bumps_failure=_mean(b[~ok]))
    return out


def outcomes_by_group(groups, outcomes) -> dict:
    """Outcome shares (:func:`outcome_shares`) and episode count per value of ``groups (E,)``.

    Why: a success rate hides *which* episodes fail. In TemporalG, grouped by the gap between
    the two spawn steps, it shows whether a population resolves close spawn times (what only an
    exchange of the spawn times at the meeting can do) or only far ones (what the timing of the
    agents' moves can carry). Keys are the group values as ints, in increasing order.
    """
    groups = np.asarray(groups).reshape(-1)
    if groups.size and not np.issubdtype(groups.dtype, np.integer):
        if not np.issubdtype(groups.dtype, np.number) or not np.all(groups == np.round(groups)):
            raise ValueError(f"groups: expected integer values, got {groups[:5].tolist()}...")
        groups = groups.astype(np.int64)
    codes = _final_outcomes(outcomes)
    if groups.size != codes.size:
        raise ValueError(f"groups: expected {codes.size} episodes like outcomes, got {groups.size}")
    out = {}
    for value in np.unique(groups):
        mask = groups == value
        out[int(value)] = {"episodes": int(mask.sum()), **outcome_shares(codes[mask])}
    return out
