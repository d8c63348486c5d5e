"""ScoreG rules (spec "ScoreG") on hand-built states, and its placement."""

import numpy as np
import pytest

from games_helpers import PICK, acts, built
from sb3_foraging.games import (
    HARD_SCORES,
    OUTCOME_NONE,
    OUTCOME_SUCCESS,
    OUTCOME_TIMEOUT,
    OUTCOME_WRONG_ITEM,
    TEST_SCORES,
    TRAIN_SCORES,
    UP,
    make_game,
)
from sb3_foraging.games.scores import UNSEEN_TEST_CELLS, UNSEEN_TRAIN_CELLS

ITEMS = [[0, 2], [4, 2]]


def game(agents, goal=0, **kw):
    scores = [100, 50] if goal == 0 else [50, 100]
    return built("ScoreG", agent_cells=agents, item_cells=ITEMS, scores=scores,
                 goal_item=goal, seen_item=[0, 1], **kw)


def test_one_sided_pick_up_does_nothing():
    for env in ([PICK, UP], [UP, PICK]):
        g = game([[1, 2], [1, 1]])
        _, r, term, info = g.step(acts([env]))
        assert r.tolist() == [[0, 0]] and not term[0] and info["outcome"][0] == OUTCOME_NONE
        assert g.semantics()["item_alive"][0].all()


def test_both_within_chebyshev_one_collects_goal():
    # A directly below item 0, B diagonal to it: both within Chebyshev 1
    g = game([[1, 2], [1, 3]])
    _, r, term, info = g.step(acts([[PICK, PICK]]))
    assert term[0] and info["success"][0] and info["outcome"][0] == OUTCOME_SUCCESS
    assert r[0] == pytest.approx([1 + 9 / 10] * 2)
    assert info["picked"][0].tolist() == [0, 0]
    assert not g.semantics()["item_alive"][0, 0]


def test_pick_up_needs_same_item_and_distance_one():
    g = game([[1, 2], [3, 2]])  # each next to a different item
    _, r, term, _ = g.step(acts([[PICK, PICK]]))
    assert not term[0] and r.tolist() == [[0, 0]]
    g = game([[1, 2], [2, 3]])  # B at Chebyshev 2 from item 0
    _, r, term, _ = g.step(acts([[PICK, PICK]]))
    assert not term[0] and r.tolist() == [[0, 0]]


def test_wrong_item_fails_and_ends():
    g = game([[3, 2], [3, 1]], goal=0)
    _, r, term, info = g.step(acts([[PICK, PICK]]))
    assert term[0] and not info["success"][0] and info["outcome"][0] == OUTCOME_WRONG_ITEM
    assert r.tolist() == [[-1, -1]]


@pytest.mark.parametrize("t0,expected", [(0, 1.9), (4, 1.5), (9, 1.0)])
def test_success_reward_time_bonus_also_at_t_max(t0, expected):
    g = game([[1, 2], [1, 3]], t=t0)
    _, r, term, info = g.step(acts([[PICK, PICK]]))
    assert info["t"][0] == t0 + 1 and info["outcome"][0] == OUTCOME_SUCCESS and term[0]
    assert r[0] == pytest.approx([expected, expected])


def test_no_time_bonus_and_other_t_max():
    g = game([[1, 2], [1, 3]], time_bonus=False, t=2)
    _, r, *_ = g.step(acts([[PICK, PICK]]))
    assert r[0].tolist() == [1.0, 1.0]
    g = game([[1, 2], [1, 3]], max_steps=20, t=4)
    _, r, *_ = g.step(acts([[PICK, PICK]]))
    assert r[0] == pytest.approx([1 + 15 / 20] * 2)


def test_timeout_is_terminated_failure():
    g = game([[2, 0], [2, 4]], t=9)
    _, r, term, info = g.step(acts([[UP, UP]]))
    assert term[0] and info["outcome"][0] == OUTCOME_TIMEOUT and r.tolist() == [[-1, -1]]
    g = game([[2, 0], [2, 4]])
    lengths = 0
    while not g.done[0]:
        g.step(acts([[UP, UP]]))
        lengths += 1
    assert lengths == 10


def test_both_items_qualify_random_choice():
    # 3x3 grid: items at (0,1) and (2,1); agents at (1,0), (1,2) are next to both
    n = 400
    g = built("ScoreG", num_envs=n, seed=3, grid_size=3, agent_cells=[[1, 0], [1, 2]],
              item_cells=[[0, 1], [2, 1]], scores=[100, 50], goal_item=0, seen_item=[0, 1])
    _, r, term, info = g.step(acts(np.full((n, 2), PICK)))
    assert term.all()
    share = info["success"].mean()
    assert 0.4 < share < 0.6
    assert set(info["outcome"].tolist()) == {OUTCOME_SUCCESS, OUTCOME_WRONG_ITEM}


def test_score_sets():
    train, test, hard = set(TRAIN_SCORES), set(TEST_SCORES), set(HARD_SCORES)
    assert train == set(range(5, 251, 5)) and len(train) == 50
    assert not train & test
    assert test == {s for s in range(2, 249, 2) if s % 10} and len(test) == 100
    assert {2, 4, 6, 8, 12, 248} <= test and 10 not in test
    assert hard == {s for s in range(160, 241, 2) if s % 10} and hard <= test
    assert min(hard) == 162 and max(hard) == 238 and not hard & train


@pytest.mark.parametrize("split,values", [("train", TRAIN_SCORES), ("test", TEST_SCORES),
                                          ("hard", HARD_SCORES)])
def test_placement(split, values):
    n = 300
    g = make_game("ScoreG", num_envs=n, seed=7, score_split=split)
    g.reset()
    sem = g.semantics()
    items, agents, scores = sem["item_cells"], sem["agent_cells"], sem["scores"]
    assert (items[:, 0, 0] == 0).all() and (items[:, 1, 0] == 4).all()
    assert len(np.unique(items[:, 0, 1])) == 5 and len(np.unique(items[:, 1, 1])) == 5
    assert np.isin(scores, values).all() and (scores[:, 0] != scores[:, 1]).all()
    np.testing.assert_array_equal(sem["goal_item"], scores.argmax(1))
    seen = sem["seen_item"]
    assert (seen[:, 0] != seen[:, 1]).all() and 0.35 < (seen[:, 0] == 0).mean() < 0.65
    for s in range(2):
        item_cell = items[np.arange(n), seen[:, s]]
        assert (np.abs(agents[:, s] - item_cell).sum(1) == 1).all()
    assert 0.35 < (sem["goal_item"] == 0).mean() < 0.65


@pytest.mark.parametrize(
    "which,cells", [("train", UNSEEN_TRAIN_CELLS), ("test", UNSEEN_TEST_CELLS)]
)
def test_unseen_positions(which, cells):
    assert len(UNSEEN_TRAIN_CELLS) == 17 and len(UNSEEN_TEST_CELLS) == 8
    assert not set(UNSEEN_TRAIN_CELLS) & set(UNSEEN_TEST_CELLS)
    n = 300
    g = make_game("ScoreG", num_envs=n, seed=1, unseen_positions=which)
    assert g.view_size == 5 and g.observation_space["grid"].shape == (2, 5, 5)
    g.reset()
    sem = g.semantics()
    items = sem["item_cells"]
    allowed = {tuple(c) for c in cells}
    assert all(tuple(c) in allowed for c in items.reshape(-1, 2))
    assert (np.abs(items[:, 0] - items[:, 1]).max(1) > 1).all()
    ag = sem["agent_cells"]
    assert (ag[:, 0] != ag[:, 1]).any(1).all()
    for s in range(2):
        for k in range(2):
            assert (ag[:, s] != items[:, k]).any(1).all()
    assert len({tuple(c) for c in items.reshape(-1, 2)}) == len(cells)


def test_layout_table_matches_the_sequential_definition():
    from sb3_foraging.games.layouts import scoreg_table

    G, h = 5, 1
    P = G + 2 * h
    table = scoreg_table(G, h)
    rows, probs = table.rows, table.probs
    assert probs.sum() == pytest.approx(1.0)
    col0 = rows[:, 0] % P - h
    col1 = rows[:, 1] % P - h
    for c in range(G):  # item columns uniform and independent
        assert probs[col0 == c].sum() == pytest.approx(1 / G)
        assert probs[(col0 == c) & (col1 == 0)].sum() == pytest.approx(1 / G**2)
    assert probs[rows[:, 2] == 0].sum() == pytest.approx(0.5)
    # given items and seen0 = 0, seat 0's start is uniform over the free neighbours of item 0
    sel = (col0 == 0) & (col1 == 0) & (rows[:, 2] == 0)
    starts = {a: probs[sel & (rows[:, 3] == a)].sum() for a in set(rows[sel, 3])}
    assert len(starts) == 2 and all(v == pytest.approx(1 / 50 / 2) for v in starts.values())


def test_agent_spawn_random_places_agents_anywhere_free_and_near_is_unchanged():
    from sb3_foraging.games import make_game

    near = make_game("ScoreG", num_envs=512, seed=3)
    near.reset()
    sem = near.semantics()
    items, agents, seen = sem["item_cells"], sem["start_cells"], sem["seen_item"]
    own = items[np.arange(512)[:, None], seen]  # (B, 2, 2) the item each seat sees
    assert (np.abs(agents - own).sum(-1) == 1).all()  # default: next to the own item
    spread = make_game("ScoreG", num_envs=512, seed=3, agent_spawn="random")
    spread.reset()
    sem = spread.semantics()
    items, agents = sem["item_cells"], sem["start_cells"]
    assert (agents[:, 0] != agents[:, 1]).any(-1).all()
    assert (agents[:, :, None, :] != items[:, None, :, :]).any(-1).all()  # never on an item
    far = np.abs(agents - items[np.arange(512)[:, None], sem["seen_item"]]).sum(-1) > 1
    assert far.mean() > 0.5  # most agents start away from their item
    with pytest.raises(ValueError, match="agent_spawn"):
        make_game("ScoreG", agent_spawn="far")


def test_close_scores_draws_that_share_of_second_scores_near_the_first_and_nothing_else_moves():
    from sb3_foraging.analysis.evaluation import condition_kwargs
    from sb3_foraging.games import make_game
    from sb3_foraging.games.score import CLOSE_SCORE_STEPS

    def drawn(**kw):
        game = make_game("ScoreG", num_envs=4000, seed=5, **kw)
        game.reset()
        return game.semantics()

    plain, close, half = drawn(), drawn(close_scores=1.0), drawn(close_scores=0.3)
    # same seed: the placement, who sees what and the first score are the default game's
    for sem in (close, half):
        for key in ("item_cells", "start_cells", "seen_item"):
            np.testing.assert_array_equal(sem[key], plain[key])
        np.testing.assert_array_equal(sem["scores"][:, 0], plain["scores"][:, 0])
    step = 5  # the training scores are 5, 10, ..., 250
    gap = np.abs(close["scores"][:, 0] - close["scores"][:, 1])
    assert (gap > 0).all() and (gap <= CLOSE_SCORE_STEPS * step).all()
    assert set(np.unique(gap)) == {5, 10, 15, 20}  # every near value is drawn, at both ends of the set too
    assert ((close["scores"] == 5).any() and (close["scores"] == 250).any())
    # a share of 0.3 on top of the uniform draws' own near pairs (380 of the 50 x 49 ordered pairs)
    near = np.abs(half["scores"][:, 0] - half["scores"][:, 1]) <= 20
    uniform_near = sum(i != j and abs(i - j) <= CLOSE_SCORE_STEPS for i in range(50) for j in range(50)) / (50 * 49)
    assert uniform_near == pytest.approx(380 / 2450)
    assert abs(near.mean() - (0.3 + 0.7 * uniform_near)) < 0.03
    np.testing.assert_array_equal(half["goal_item"], np.argmax(half["scores"], 1))
    # the other spawns draw their keys as before
    spread = drawn(close_scores=1.0, agent_spawn="random")
    np.testing.assert_array_equal(spread["start_cells"], drawn(agent_spawn="random")["start_cells"])
    # bad values are named; a test-time condition plays the split's uniform pairs
    for bad in (-0.1, 1.5, True, "0.3"):
        with pytest.raises(ValueError, match="close_scores must be a share in"):
            make_game("ScoreG", close_scores=bad)
    assert condition_kwargs("ScoreG", {"close_scores": 0.5}, score_split="test")["close_scores"] == 0.0
    assert condition_kwargs("ScoreG", {"close_scores": 0.5}, score_split=None)["close_scores"] == 0.5
    assert "close_scores" not in condition_kwargs("TemporalG", {}, score_split="test")
