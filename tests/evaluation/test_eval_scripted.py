"""Known-answer tests with scripted agents: a perfect hand-written pair and a uniformly random pair."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_foraging.analysis.rollouts import run_episodes
from sb3_foraging.analysis.scripted import RandomAgents, SignallingAgents
from sb3_foraging.games import OUTCOME_SUCCESS, OUTCOME_TIMEOUT, OUTCOME_WRONG_ITEM


def _pair(bank, n, seed=0, ids=(0, 1), **kwargs):
    return run_episodes(bank, "ScoreG", kwargs, np.full(n, ids[0]), np.full(n, ids[1]), np.arange(n),
                        seed=seed, record=("messages", "actions"))


@pytest.mark.parametrize("split", ["train", "test", "hard"])
def test_signalling_pair_always_succeeds_with_20_steps(split):
    log = _pair(SignallingAgents(2), 3000, seed=11, max_steps=20, score_split=split)
    assert log.success.all(), np.bincount(log.outcome)
    # worst case of the protocol: decided at step 5, 6 moves, pick-up at step 12
    assert log.length.max() <= 12
    assert (log.bumps == 0).all()


def test_signalling_pair_at_default_t_max_only_times_out():
    """At T_max = 10 the protocol can run out of time (scores sharing their top 4 bits and a long
    walk) but never lifts the wrong item; its rate is high (the report quotes it)."""
    log = _pair(SignallingAgents(2), 4000, seed=3, score_split="test")
    assert set(np.unique(log.outcome)) <= {OUTCOME_SUCCESS, OUTCOME_TIMEOUT}
    assert 0.98 <= log.success.mean() < 1.0
    # every failure is an episode whose two scores agree on the first two base-4 digits
    scores = log.semantics["scores"]
    same_top = (scores[:, 0] >> 4) == (scores[:, 1] >> 4)
    assert same_top[~log.success].all()


def test_signalling_tokens_spell_the_score_in_base_4():
    log = _pair(SignallingAgents(2), 200, seed=5, score_split="test")
    sem = log.semantics
    for seat in (0, 1):
        score = sem["scores"][np.arange(200), sem["seen_item"][:, seat]]
        digits = np.stack([(score >> 6) & 3, (score >> 4) & 3, (score >> 2) & 3, score & 3], axis=1)
        sent = log.sent[:, seat]
        long_enough = log.length >= 5
        assert np.array_equal(sent[long_enough][:, [0, 2, 3, 4]], digits[long_enough])
        assert (sent[:, 0] == digits[:, 0]).all()


def test_dialects_understand_only_their_own_kind():
    bank = SignallingAgents(2, dialects=[0, 1])
    same = _pair(bank, 500, seed=1, ids=(1, 1), max_steps=20)
    mixed = _pair(bank, 500, seed=1, ids=(0, 1), max_steps=20)
    assert same.success.all()
    assert mixed.success.mean() < 0.6


def test_scripted_argument_errors():
    with pytest.raises(ValueError, match="vocab_size"):
        SignallingAgents(1, vocab_size=3)
    with pytest.raises(ValueError, match="grid_size"):
        SignallingAgents(1, grid_size=6)
    with pytest.raises(ValueError, match="dialects"):
        SignallingAgents(2, dialects=[0, 4])
    with pytest.raises(ValueError, match="n_agents"):
        RandomAgents(0)
    bank = RandomAgents(1, seed=0)
    obs = {"grid": np.zeros((2, 2, 3, 3), np.float32), "position": np.zeros((2, 2), np.float32),
           "message": np.full(2, 4)}
    with pytest.raises(ValueError, match="policy_ids"):
        bank.act(obs, np.array([0, 1]), bank.initial_state(2), np.ones(2, bool))
    with pytest.raises(ValueError, match="state"):
        bank.act(obs, np.array([0, 0]), bank.initial_state(3), np.ones(2, bool))


# ----------------------------------------------------------------------------- random pair
_DELTA = {0: (-1, 0), 1: (1, 0), 2: (0, -1), 3: (0, 1), 4: (0, 0)}
_PICK = 4


def _random_pair_exact(grid: int = 5, t_max: int = 10) -> tuple[float, float]:
    """Exact ``(SR, P(any pick-up))`` of a uniformly random pair in ScoreG, by dynamic programming.

    Derivation. A uniformly random pair ignores its observations, so the two agents' cells form
    a Markov chain whose kernel follows from the rules alone: each step both draw one of the 5
    actions (prob. 1/25 per pair); moves are blocked by walls and item cells and by the
    partner's current cell (a bump), and both are blocked when they enter the same free cell;
    a pick-up does not move. When both choose pick_up (1/25) while both stand within Chebyshev
    distance 1 of the same item, that item is collected and the episode ends. On the 5x5 grid no
    cell is within distance 1 of both items (rows 0 and 4), so no tie-break is ever needed.

    The initial state: item A on a uniform column of row 0, item B on a uniform column of row
    4; the two distinct scores are i.i.d. draws, so which item is the goal is a fair coin
    independent of everything the agents do; seat s sees one item (a uniform permutation) and
    starts uniformly on a free cell at Manhattan distance 1 from it. Hence
    ``SR = P(goal collected) = 1/2 * P(some item collected within t_max)``, and the wrong-item
    rate is the same. We propagate the exact distribution over the (cell, cell) pairs for each
    of the 25 item layouts and 2 seat assignments, summing the collection probability of every
    step ``1 .. t_max`` (a pick-up on step ``t_max`` still counts, as in the core).
    """
    rc = np.array([(r, c) for r in range(grid) for c in range(grid)])  # cell k -> (row, col)
    n_cells = rc.shape[0]
    k0, k1 = np.divmod(np.arange(n_cells * n_cells), n_cells)  # state = (cell of seat 0, of seat 1)
    delta = np.array([_DELTA[a] for a in range(5)])
    total_pick, n_layouts = 0.0, 0
    for ca in range(grid):
        for cb in range(grid):
            items = np.array([(0, ca), (grid - 1, cb)])
            is_item = (rc[:, None, :] == items[None]).all(axis=2).any(axis=1)
            near = (np.abs(rc[:, None, :] - items[None]).max(axis=2) <= 1)  # (cells, items)
            both_near = (near[k0] & near[k1]).any(axis=1)
            # next state of every state under each of the 25 action pairs (the core's rules)
            nxt = np.empty((25, k0.size), dtype=np.int64)
            for a0 in range(5):
                for a1 in range(5):
                    pos = [rc[k0], rc[k1]]
                    acts = (a0, a1)
                    mv = [a != _PICK for a in acts]
                    tgt = [pos[s] + delta[acts[s]] for s in range(2)]
                    inside = [((t >= 0) & (t < grid)).all(axis=1) for t in tgt]
                    tk = [np.where(inside[s], np.clip(tgt[s][:, 0], 0, grid - 1) * grid
                                   + np.clip(tgt[s][:, 1], 0, grid - 1), 0) for s in range(2)]
                    blk = [~inside[s] | is_item[tk[s]] for s in range(2)]
                    hit = [mv[s] & (tk[s] == (k1, k0)[s]) & inside[s] for s in range(2)]
                    same = mv[0] & mv[1] & (tk[0] == tk[1]) & ~blk[0]
                    go = [mv[s] & ~blk[s] & ~(hit[s] | same) for s in range(2)]
                    n0 = np.where(go[0], tk[0], k0)
                    n1 = np.where(go[1], tk[1], k1)
                    nxt[a0 * 5 + a1] = n0 * n_cells + n1
            pick_pair = _PICK * 5 + _PICK
            for seen0 in (0, 1):
                seen = (seen0, 1 - seen0)
                # start cells: free cells at Manhattan distance 1 of the seen item, uniformly
                starts = []
                for s in range(2):
                    d = np.abs(rc - items[seen[s]]).sum(axis=1)
                    starts.append(np.flatnonzero((d == 1) & ~is_item))
                prob = np.zeros(k0.size)
                for a in starts[0]:
                    options = starts[1][starts[1] != a]
                    prob[a * n_cells + options] += 1.0 / (starts[0].size * options.size)
                picked = 0.0
                for _ in range(t_max):
                    picked += prob[both_near].sum() / 25.0
                    new = np.zeros_like(prob)
                    for a in range(25):
                        w = prob / 25.0
                        if a == pick_pair:
                            w = np.where(both_near, 0.0, w)  # collected: the episode ends
                        new += np.bincount(nxt[a], weights=w, minlength=prob.size)
                    prob = new
                total_pick += picked
                n_layouts += 1
    p_pick = total_pick / n_layouts
    return 0.5 * p_pick, p_pick


@pytest.mark.parametrize("t_max", [10, 20])
def test_random_pair_matches_exact_rate(t_max):
    """A uniformly random pair's SR equals the exact DP value within a 4-sigma binomial band
    (exact: SR = 0.005185 at T_max = 10, 0.015511 at T_max = 20)."""
    sr_exact, p_pick = _random_pair_exact(t_max=t_max)
    assert 0.003 < sr_exact < 0.03  # sanity: rare but possible
    n = 120_000
    log = _pair(RandomAgents(1, seed=123), n, seed=7, ids=(0, 0), score_split="test", max_steps=t_max)
    sigma = np.sqrt(sr_exact * (1 - sr_exact) / n)
    assert abs(log.success.mean() - sr_exact) < 4 * sigma, (log.success.mean(), sr_exact)
    wrong = np.mean(log.outcome == OUTCOME_WRONG_ITEM)
    assert abs(wrong - sr_exact) < 4 * sigma
    pick_sigma = np.sqrt(p_pick * (1 - p_pick) / n)
    assert abs(np.mean(log.outcome != OUTCOME_TIMEOUT) - p_pick) < 4 * pick_sigma


def test_scripted_embed_messages_is_the_fixed_one_hot_of_embeddings():
    bank = RandomAgents(3, vocab_size=4, embed_dim=8)
    tokens, ids = np.array([0, 3, 4, 1, 2]), np.array([0, 1, 2, 2, 0])
    emb = bank.embed_messages(tokens, ids)
    assert emb.dtype == np.float32 and emb.shape == (5, 8)
    assert np.array_equal(emb, bank.embeddings({"message": tokens}))
    assert np.array_equal(emb, np.eye(8, dtype=np.float32)[tokens])
    with pytest.raises(ValueError, match="policy_ids"):
        bank.embed_messages([0], [3])
    with pytest.raises(ValueError, match="tokens"):
        bank.embed_messages([5], [0])
