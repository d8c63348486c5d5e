"""Property-based tests over random action sequences, batch equivalence and determinism."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sb3_foraging.games import OUTCOME_NONE, OUTCOME_SUCCESS, OUTCOME_WRONG_ORDER, PICK_UP, make_game

CONFIGS = [
    ("ScoreG", {}),
    ("ScoreG", {"partner_visible": True, "direction": "one_way", "time_bonus": False}),
    ("ScoreG", {"unseen_positions": "test", "score_split": "hard", "vocab_size": 8}),
    ("ScoreG", {"grid_size": 3, "max_steps": 5, "message_ablation": "noise"}),
    ("ScoreG", {"grid_size": 7, "view_size": 7, "talk": False}),
    ("TemporalG", {}),
    ("TemporalG", {"grid_size": 8, "max_steps": 40, "comm_range": None, "partner_visible": True}),
    ("TemporalG", {"freeze_steps": 12, "max_steps": 24, "spawn_steps": 4, "vocab_size": 1}),
    ("IndividualG", {}),
    ("IndividualG", {"grid_size": 3, "n_items": 7, "view_size": 3, "message_ablation": "zero"}),
    ("ScoreRG", {}),
    ("ScoreRG", {"unseen_positions": "train", "direction": "one_way", "max_steps": 3}),
]
IDS = [f"{n}-{'-'.join(f'{k}={v}' for k, v in kw.items()) or 'default'}" for n, kw in CONFIGS]


def random_actions(game, rng, n_steps, pick_prob):
    B, A, V = game.num_envs, game.n_actions, game.vocab_size
    env = rng.integers(0, A, (n_steps, B, 2))
    if A == 5:
        env = np.where(rng.random((n_steps, B, 2)) < pick_prob, PICK_UP, env)
    else:  # ScoreRG: mostly idle so that some episodes reach the last step
        env = np.where(rng.random((n_steps, B, 2)) < 0.9, 0, env)
    tok = rng.integers(0, V, (n_steps, B, 2))
    return np.stack([env, tok], -1)


def allowed_rewards(game, t, outcome=None):
    """Set of per-seat reward values the rule set can give at episode step t (and outcome)."""
    T = game.max_steps
    if game.name == "IndividualG":
        return {0.0, 1.0}
    succ = 1.0 + (T - t) / T if game.kwargs.get("time_bonus") else 1.0
    if game.name == "TemporalG":
        lift = game.lift_reward
        if outcome == OUTCOME_WRONG_ORDER:
            return {-1.0}  # exactly -1: the failing lift earns no lift_reward
        # a lift in order on the last step, then the timeout: lift - 1
        return {0.0, -1.0, lift, lift - 1.0, lift + succ}
    return {0.0, -1.0, succ}


def reference_grid(game):
    """Observation grids built cell by cell from the semantics (slow, obviously right)."""
    sem = game.semantics()
    B, K, C, G = game.num_envs, game.view_size, game.n_channels, game.grid_size
    h = K // 2
    out = np.zeros((B, 2, C, K, K), dtype=np.float32)
    for b in range(B):
        for s in range(2):
            r0, c0 = sem["agent_cells"][b, s]
            for i in range(K):
                for j in range(K):
                    r, c = r0 + i - h, c0 + j - h
                    if not (0 <= r < G and 0 <= c < G):
                        out[b, s, 0, i, j] = 0.5
                        continue
                    for n, cell in enumerate(sem["item_cells"][b]):
                        if (r, c) == tuple(cell) and sem["item_alive"][b, n] and (
                            sem["spawn_times"][b, n] <= game.t[b] + 1
                        ):
                            out[b, s, 0, i, j] = 0.25
                            if game.name in ("ScoreG", "ScoreRG") and sem["seen_item"][b, s] == n:
                                out[b, s, 1, i, j] = sem["scores"][b, n] / 255
                    if game.partner_visible and (r, c) == tuple(sem["agent_cells"][b, 1 - s]):
                        out[b, s, 0, i, j] = 1.0
            out[b, s, 0, h, h] = 0.75
    return out


def check_obs(game, obs):
    np.testing.assert_allclose(obs["grid"], reference_grid(game), atol=1e-6)
    np.testing.assert_allclose(obs["position"], game.semantics()["agent_cells"] / game.grid_size)
    np.testing.assert_array_equal(obs["message"], game.delivered)


def check_invariants(game, obs, rewards, terminated, info):
    G = game.grid_size
    sem = game.semantics()
    ag, items, alive = sem["agent_cells"], sem["item_cells"], sem["item_alive"]
    assert ((ag >= 0) & (ag < G)).all()
    for b in range(game.num_envs):
        occupied = [tuple(c) for c in ag[b]] + [tuple(c) for c in items[b][alive[b]]]
        assert len(set(occupied)) == len(occupied), (b, occupied)
    assert (info["t"] <= game.max_steps).all()
    assert ((info["t"] == game.max_steps) <= game.done).all()
    np.testing.assert_array_equal(terminated, info["outcome"] != OUTCOME_NONE)
    np.testing.assert_array_equal(info["success"], info["outcome"] == OUTCOME_SUCCESS)
    assert set(np.unique(info["bumps"])) <= {0, 1}
    if game.cooperative:
        np.testing.assert_array_equal(rewards[:, 0], rewards[:, 1])
    for b in range(game.num_envs):
        ok = allowed_rewards(game, int(info["t"][b]), int(info["outcome"][b]))
        for r in rewards[b]:
            assert any(abs(r - v) < 1e-5 for v in ok), (game.name, r, ok)
    assert rewards.dtype == np.float32 and terminated.dtype == bool
    for b in range(game.num_envs):
        for s in range(2):
            seat = {"grid": obs["grid"][b, s], "position": obs["position"][b, s],
                    "message": obs["message"][b, s]}
            assert game.observation_space.contains(seat), (b, s)
    np.testing.assert_array_equal(obs["message"], info["delivered"])


@pytest.mark.parametrize("name,kw", CONFIGS, ids=IDS)
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32), act_seed=st.integers(0, 2**16),
       pick_prob=st.sampled_from([0.2, 0.6, 0.9]))
def test_random_play_respects_rules(name, kw, seed, act_seed, pick_prob):
    game = make_game(name, num_envs=5, seed=seed, **kw)
    obs = game.reset()
    check_obs(game, obs)
    rng = np.random.default_rng(act_seed)
    lengths = np.zeros(5, dtype=int)
    for a in random_actions(game, rng, 30, pick_prob):
        obs, rewards, terminated, info = game.step(a)
        lengths += 1
        check_invariants(game, obs, rewards, terminated, info)
        assert (lengths <= game.max_steps).all()
        np.testing.assert_array_equal(info["t"], lengths)
        check_obs(game, obs)
        lengths[terminated] = 0
        if terminated.any():
            obs = game.reset(terminated)
            check_obs(game, obs)


@pytest.mark.parametrize("name,kw", [CONFIGS[i] for i in (1, 3, 6, 9, 11)],
                         ids=[IDS[i] for i in (1, 3, 6, 9, 11)])
def test_batched_equals_independent_single_copies(name, kw):
    B, seed = 5, 123
    batch = make_game(name, num_envs=B, seed=seed, **kw)
    singles = [make_game(name, num_envs=1, seed=seed, copy_offset=b, **kw) for b in range(B)]
    rng = np.random.default_rng(0)
    actions = random_actions(batch, rng, 80, 0.7)
    ob = batch.reset()
    os_ = [s.reset() for s in singles]
    for a in actions:
        ob, rb, tb, ib = batch.step(a)
        for b, s in enumerate(singles):
            o, r, t, i = s.step(a[b : b + 1])
            for key in ob:
                np.testing.assert_array_equal(ob[key][b], o[key][0])
            np.testing.assert_array_equal(rb[b], r[0])
            assert tb[b] == t[0]
            for key in ib:
                np.testing.assert_array_equal(ib[key][b], i[key][0])
            sem_b, sem_s = batch.semantics(), s.semantics()
            for key in sem_b:
                np.testing.assert_array_equal(sem_b[key][b], sem_s[key][0])
            if t[0]:
                s.reset()
        if tb.any():
            batch.reset(tb)


@pytest.mark.parametrize("name", ["ScoreG", "TemporalG", "IndividualG", "ScoreRG"])
def test_same_seed_same_trajectory(name):
    def run(seed):
        g = make_game(name, num_envs=4, seed=seed, message_ablation="noise")
        out = [g.reset()["grid"].copy()]
        rng = np.random.default_rng(1)
        for a in random_actions(g, rng, 40, 0.5):
            obs, r, t, info = g.step(a)
            out += [obs["grid"].copy(), obs["message"].copy(), r.copy(), info["outcome"].copy()]
            g.reset(t)
        return out, g.semantics()

    (a, sa), (b, sb), (c, _) = run(7), run(7), run(8)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, y) for x, y in zip(a, c))
    g = make_game(name, num_envs=2, seed=None)
    assert isinstance(g.base_seed, int)
    g.seed(7)
    g2 = make_game(name, num_envs=2, seed=7)
    np.testing.assert_array_equal(g.reset()["grid"], g2.reset()["grid"])


def test_layouts_do_not_depend_on_play():
    """Episode e of copy b has the same initial state whatever the agents did."""
    starts = []
    for act_seed in (0, 1):
        g = make_game("IndividualG", num_envs=4, seed=3)
        g.reset()
        rng = np.random.default_rng(act_seed)
        firsts = []
        for a in random_actions(g, rng, 200, 0.8):
            _, _, t, _ = g.step(a)
            if t[0]:
                g.reset(t)
                firsts.append(g.semantics()["item_cells"][0].copy())
            else:
                g.reset(t)
        starts.append(firsts)
    n = min(len(starts[0]), len(starts[1]))
    assert n >= 3
    for x, y in zip(starts[0][:n], starts[1][:n]):
        np.testing.assert_array_equal(x, y)


def test_seed_with_copy_ids_keys_each_copy_by_id():
    ids = np.array([7, 2, 9])
    g = make_game("TemporalG", num_envs=3, seed=0, message_ablation="noise", comm_range=None)
    g.seed(11, copy_ids=ids)
    singles = [make_game("TemporalG", seed=11, copy_offset=int(i), message_ablation="noise",
                         comm_range=None) for i in ids]
    ob = g.reset()
    os_ = [s.reset() for s in singles]
    rng = np.random.default_rng(0)
    for a in random_actions(g, rng, 25, 0.5):
        ob, rb, tb, _ = g.step(a)
        for m, s in enumerate(singles):
            o, r, t, _ = s.step(a[m : m + 1])
            np.testing.assert_array_equal(ob["grid"][m], o["grid"][0])
            np.testing.assert_array_equal(ob["message"][m], o["message"][0])
    with pytest.raises(ValueError, match="copy_ids"):
        g.seed(1, copy_ids=[1, 2])
