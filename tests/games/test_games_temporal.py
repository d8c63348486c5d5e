"""TemporalG rules (spec "TemporalG"): freeze, spawn visibility, comm range, order, lifts."""

import numpy as np
import pytest

from games_helpers import PICK, acts, built
from sb3_foraging.games import (
    DOWN,
    LEFT,
    OUTCOME_NONE,
    OUTCOME_SUCCESS,
    OUTCOME_TIMEOUT,
    OUTCOME_WRONG_ORDER,
    RIGHT,
    UP,
    make_game,
)
from sb3_foraging.games.core import ITEM_VAL

# agents near the centre so that both are next to both items after the freeze
ITEMS = [[1, 2], [3, 2]]


def game(agents, spawn=(2, 5), t=0, **kw):
    return built("TemporalG", agent_cells=agents, item_cells=ITEMS, spawn_times=list(spawn),
                 goal_item=int(np.argmin(spawn)), seen_item=[0, 1], t=t, **kw)


def cells(g):
    return g.semantics()["agent_cells"][0].tolist()


def test_freeze_ignores_moves_and_pick_ups():
    g = game([[2, 1], [2, 3]])
    for k in range(6):
        _, r, term, info = g.step(acts([[PICK, PICK]] if k % 2 else [[UP, DOWN]]))
        assert cells(g) == [[2, 1], [2, 3]] and r.tolist() == [[0, 0]] and not term[0]
        assert info["t"][0] == k + 1
    g.step(acts([[UP, DOWN]]))  # step 7 is the first that moves
    assert cells(g) == [[1, 1], [3, 3]]
    g = make_game("TemporalG", seed=0, freeze_steps=12, max_steps=30)
    g.reset()
    start = cells(g)
    for _ in range(12):
        g.step(acts([[DOWN, UP]]))
    assert cells(g) == start


def test_items_invisible_until_spawn_step():
    # item 0 spawns at step 3: visible in the observation the agents act on at step 3
    g = game([[0, 2], [4, 2]], spawn=(3, 1))
    obs = g.observe()
    assert obs["grid"][0, 0, 0][2, 1] == 0.0  # (1,2) seen from (0,2): row +1
    assert obs["grid"][0, 1, 0][0, 1] == ITEM_VAL  # item 1 (spawn 1) visible at reset
    obs, *_ = g.step(acts([[UP, UP]]))  # obs for step 2
    assert obs["grid"][0, 0, 0][2, 1] == 0.0
    obs, *_ = g.step(acts([[UP, UP]]))  # obs for step 3
    assert obs["grid"][0, 0, 0][2, 1] == ITEM_VAL
    assert g.observation_space["grid"].shape == (1, 3, 3)  # no score channel


def test_unspawned_item_blocks_but_cannot_be_picked():
    # hand-built: after the freeze, item 0 still unspawned (spawn 15)
    g = game([[0, 2], [1, 1]], spawn=(15, 16), t=6)
    obs = g.observe()
    assert obs["grid"][0, 0, 0][2, 1] == 0.0
    _, _, _, info = g.step(acts([[DOWN, RIGHT]]))  # both try to enter the unspawned item's cell
    assert cells(g) == [[0, 2], [1, 1]] and info["bumps"].tolist() == [[0, 0]]
    _, r, term, _ = g.step(acts([[PICK, PICK]]))
    assert not term[0] and r.tolist() == [[0, 0]] and g.semantics()["item_alive"][0].all()


def test_comm_range_after_the_move():
    g = game([[2, 0], [2, 3]], t=6)
    obs, *_ = g.step(acts([[RIGHT, UP]], [[1, 2]]))  # now (2,1)-(1,3): distance 2
    assert obs["message"].tolist() == [[4, 4]]
    obs, *_ = g.step(acts([[RIGHT, DOWN]], [[3, 0]]))  # (2,2)-(2,3): adjacent
    assert obs["message"].tolist() == [[0, 3]]
    obs, *_ = g.step(acts([[LEFT, RIGHT]], [[1, 1]]))  # move apart -> distance 3
    assert obs["message"].tolist() == [[4, 4]]
    g = game([[2, 0], [2, 4]], comm_range=None)
    obs, *_ = g.step(acts([[UP, UP]], [[1, 2]]))
    assert obs["message"].tolist() == [[2, 1]]
    g = game([[2, 0], [2, 2]], comm_range=2)
    obs, *_ = g.step(acts([[UP, UP]], [[1, 2]]))
    assert obs["message"].tolist() == [[2, 1]]


def test_zero_keeps_the_arrival_silence_removes_it():
    # adjacent after the move: "zero" still delivers (token 0), "silence" delivers nothing;
    # out of range both read "nothing received", as without an ablation
    for ablation, adjacent in (("zero", [[0, 0]]), ("silence", [[4, 4]]), (None, [[0, 3]])):
        g = game([[2, 0], [2, 3]], t=6, message_ablation=ablation)
        obs, *_ = g.step(acts([[RIGHT, UP]], [[1, 2]]))  # distance 2
        assert obs["message"].tolist() == [[4, 4]], ablation
        obs, *_ = g.step(acts([[RIGHT, DOWN]], [[3, 0]]))  # adjacent
        assert obs["message"].tolist() == adjacent, ablation
    g = game([[2, 0], [2, 4]], comm_range=None, message_ablation="silence")
    for _ in range(3):
        obs, *_ = g.step(acts([[UP, UP]], [[1, 2]]))
        assert obs["message"].tolist() == [[4, 4]]


def test_order_rule_wrong_order_fails():
    g = game([[2, 1], [2, 3]], spawn=(2, 5), t=6)  # item 0 spawned first
    g.step(acts([[DOWN, DOWN]]))  # next to item 1 at (3,2)
    _, r, term, info = g.step(acts([[PICK, PICK]]))
    assert term[0] and info["outcome"][0] == OUTCOME_WRONG_ORDER
    assert r[0].tolist() == [-1.0, -1.0]  # exactly -1: the failing lift earns no lift_reward


def test_both_items_qualify_random_lift_then_success():
    # from (2,1)/(2,3) both agents are next to both items: a random one is lifted per copy
    n = 200
    g = built("TemporalG", num_envs=n, seed=4, agent_cells=[[2, 1], [2, 3]], item_cells=ITEMS,
              spawn_times=[5, 2], goal_item=1, seen_item=[0, 1], t=6)
    _, r, term, info = g.step(acts(np.full((n, 2), PICK)))
    right = info["picked"][:, 0] == 1
    assert 0.35 < right.mean() < 0.65
    assert (info["outcome"][~right] == OUTCOME_WRONG_ORDER).all() and term[~right].all()
    assert (r[~right] == -1.0).all()
    assert (info["outcome"][right] == OUTCOME_NONE).all() and not term[right].any()
    assert r[right] == pytest.approx(np.full((right.sum(), 2), 0.05))
    _, r, term, info = g.step(acts(np.full((n, 2), PICK)))
    assert (info["outcome"][right] == OUTCOME_SUCCESS).all() and (info["t"][right] == 8).all()
    assert r[right] == pytest.approx(np.full((right.sum(), 2), 0.05 + 1 + 12 / 20))
    assert r[~right].tolist() == [[0, 0]] * (~right).sum()  # finished copies: no-op


def test_deterministic_order_sequence_and_lift_reward_option():
    # agents below item 1 only -> no random choice
    for lift in (0.05, 0.0):
        g = built("TemporalG", agent_cells=[[4, 1], [4, 3]], item_cells=[[0, 2], [3, 2]],
                  spawn_times=[4, 1], goal_item=1, seen_item=[0, 1], t=6, lift_reward=lift)
        _, r, term, info = g.step(acts([[PICK, PICK]]))
        assert not term[0] and r[0] == pytest.approx([lift, lift])
        for _ in range(3):  # (4,1),(4,3) -> (1,1),(1,3): next to item 0 at (0,2)
            g.step(acts([[UP, UP]]))
        _, r, term, info = g.step(acts([[PICK, PICK]]))
        assert term[0] and info["success"][0] and info["t"][0] == 11
        assert r[0] == pytest.approx([lift + 1 + 9 / 20] * 2)


def test_timeout_counts_frozen_steps():
    g = make_game("TemporalG", seed=3)
    g.reset()
    n = 0
    while not g.done[0]:
        _, r, term, info = g.step(acts([[UP, DOWN]]))
        n += 1
    assert n == 20 and info["outcome"][0] == OUTCOME_TIMEOUT and r[0].tolist() == [-1, -1]


@pytest.mark.parametrize("grid,freeze", [(5, 6), (8, 6), (8, 12)])
def test_placement(grid, freeze):
    n = 400
    g = make_game("TemporalG", num_envs=n, seed=2, grid_size=grid, freeze_steps=freeze,
                  max_steps=40 if grid == 8 else 20)
    g.reset()
    sem = g.semantics()
    ag, items, spawn = sem["agent_cells"], sem["item_cells"], sem["spawn_times"]
    assert set(ag[:, :, 0].ravel()) == {0, grid - 1} and (ag[:, 0, 0] != ag[:, 1, 0]).all()
    assert set(ag[:, :, 1].ravel()) == set(range(1, grid - 1))
    for s in range(2):
        assert (np.abs(items[:, s] - ag[:, s]).max(1) == 1).all()
    assert (np.abs(items[:, 0] - items[:, 1]).sum(1) >= 2).all()
    assert (spawn[:, 0] != spawn[:, 1]).all()
    assert set(spawn.ravel()) == set(range(1, freeze + 1))
    np.testing.assert_array_equal(sem["goal_item"], spawn.argmin(1))
    assert (sem["seen_item"] == [0, 1]).all()
    # visibility at reset: exactly the items with spawn time 1
    np.testing.assert_array_equal(g.visible, spawn <= 1)


def test_far_talk_passes_the_tokens_of_that_share_of_episodes_at_any_distance():
    from sb3_foraging.analysis.evaluation import condition_kwargs

    n = 4000
    plain = make_game("TemporalG", num_envs=n, seed=3)
    mixed = make_game("TemporalG", num_envs=n, seed=3, far_talk=0.3)
    for g in (plain, mixed):
        g.reset()
    # same seed: placement and spawn times are the default game's
    for key in ("agent_cells", "item_cells", "spawn_times", "goal_item"):
        np.testing.assert_array_equal(mixed.semantics()[key], plain.semantics()[key])
    assert abs(mixed.far.mean() - 0.3) < 0.03 and not plain.far.any()
    # the agents start on opposite edge rows (distance 4): only far episodes hear the first token
    tokens = np.tile([[1, 2]], (n, 1))
    obs, *_ = mixed.step(acts(np.zeros((n, 2), np.int64), tokens))
    heard = obs["message"] != mixed.vocab_size
    np.testing.assert_array_equal(heard, np.repeat(mixed.far[:, None], 2, 1))
    np.testing.assert_array_equal(obs["message"][mixed.far], np.tile([[2, 1]], (mixed.far.sum(), 1)))
    obs, *_ = plain.step(acts(np.zeros((n, 2), np.int64), tokens))
    assert (obs["message"] == plain.vocab_size).all()
    # a reset draws the share again, per episode
    before = mixed.far.copy()
    mixed.reset()
    assert (mixed.far != before).any() and abs(mixed.far.mean() - 0.3) < 0.03
    # ablations apply to far tokens as to near ones
    g = game([[2, 0], [2, 4]], t=6, far_talk=1.0, message_ablation="zero")
    obs, *_ = g.step(acts([[UP, UP]], [[1, 2]]))
    assert obs["message"].tolist() == [[0, 0]]
    # bad values are named; a test-time condition plays range 1 in every episode
    for bad in (-0.1, 1.5, True, "0.3"):
        with pytest.raises(ValueError, match="far_talk must be a share in"):
            make_game("TemporalG", far_talk=bad)
    with pytest.raises(ValueError, match="far_talk needs a comm_range"):
        make_game("TemporalG", far_talk=0.5, comm_range=None)
    assert condition_kwargs("TemporalG", {"far_talk": 0.5}, score_split="test")["far_talk"] == 0.0
    assert condition_kwargs("TemporalG", {"far_talk": 0.5}, score_split=None)["far_talk"] == 0.5
    assert "far_talk" not in condition_kwargs("ScoreG", {}, score_split="test")
