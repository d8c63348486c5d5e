"""IndividualG (per-seat rewards) and ScoreRG (no-body referential game) rules."""

import numpy as np
import pytest

from games_helpers import PICK, acts, built
from sb3_foraging.games import (
    IDLE,
    OUTCOME_NONE,
    OUTCOME_SUCCESS,
    OUTCOME_TIMEOUT,
    OUTCOME_WRONG_ITEM,
    OUTCOME_WRONG_ORDER,
    SELECT_MINE,
    SELECT_OTHER,
    UP,
    make_game,
)

IND_ITEMS = [[0, 0], [0, 5], [5, 0], [5, 5]]


def ind(agents, **kw):
    return built("IndividualG", agent_cells=agents, item_cells=IND_ITEMS, **kw)


def test_individual_rewards_are_per_seat():
    g = ind([[1, 1], [3, 3]])
    _, r, term, info = g.step(acts([[PICK, PICK]]))  # A next to item 0; B next to nothing
    assert r.tolist() == [[1, 0]] and not term[0] and info["picked"][0].tolist() == [0, -1]
    assert g.semantics()["collected_by"][0].tolist() == [0, -1, -1, -1]
    _, r, *_ = g.step(acts([[PICK, PICK]]))  # item 0 gone: nothing left near A
    assert r.tolist() == [[0, 0]]
    g = ind([[1, 1], [4, 4]])
    _, r, _, info = g.step(acts([[UP, PICK]]))  # one agent alone collects
    assert r.tolist() == [[0, 1]] and info["picked"][0].tolist() == [-1, 3]


def test_individual_shared_pick_random_winner():
    n = 300
    g = built("IndividualG", num_envs=n, seed=1, agent_cells=[[1, 0], [1, 1]],
              item_cells=IND_ITEMS)
    _, r, _, info = g.step(acts(np.full((n, 2), PICK)))
    assert (r.sum(1) == 1).all()  # exactly one seat gets item 0
    assert 0.35 < r[:, 0].mean() < 0.65
    assert (g.semantics()["item_alive"][:, 0] == False).all()  # noqa: E712


def test_individual_end_when_all_collected_and_timeout_without_penalty():
    g = built("IndividualG", agent_cells=[[1, 1], [4, 4]], item_cells=IND_ITEMS,
              item_alive=[True, False, False, True])
    _, r, term, info = g.step(acts([[PICK, PICK]]))
    assert term[0] and info["outcome"][0] == OUTCOME_SUCCESS and r.tolist() == [[1, 1]]
    g = ind([[2, 2], [3, 3]], t=19)
    _, r, term, info = g.step(acts([[UP, UP]]))
    assert term[0] and info["outcome"][0] == OUTCOME_TIMEOUT and r.tolist() == [[0, 0]]


def test_individual_placement():
    g = make_game("IndividualG", num_envs=200, seed=0)
    g.reset()
    sem = g.semantics()
    allc = np.concatenate([sem["item_cells"], sem["agent_cells"]], 1)
    flat = allc[..., 0] * 6 + allc[..., 1]
    assert all(len(set(row)) == 6 for row in flat.tolist())
    assert g.view_size == 5 and g.observation_space["grid"].shape == (2, 5, 5)
    assert (g.observe()["grid"][:, :, 1] == 0).all()  # score channel stays zero
    assert (sem["seen_item"] == -1).all() and (sem["scores"] == 0).all()


# ----------------------------------------------------------------------------- ScoreRG
def ref(**kw):
    # seat A sees item 0 (score 100, the goal), seat B sees item 1
    return built("ScoreRG", agent_cells=[[1, 2], [3, 2]], item_cells=[[0, 2], [4, 2]],
                 scores=[100, 50], goal_item=0, seen_item=[0, 1], **kw)


def test_ref_fixed_length_success_from_own_viewpoint():
    g = ref()
    assert g.n_actions == 3 and g.max_steps == 6
    for k in range(5):
        _, r, term, info = g.step(acts([[IDLE, IDLE]], [[k % 4, 3]]))
        assert not term[0] and r.tolist() == [[0, 0]]
    _, r, term, info = g.step(acts([[SELECT_MINE, SELECT_OTHER]]))
    assert term[0] and info["outcome"][0] == OUTCOME_SUCCESS and r.tolist() == [[1, 1]]
    assert info["t"][0] == 6 and info["picked"][0].tolist() == [0, 0]
    assert g.semantics()["agent_cells"][0].tolist() == [[1, 2], [3, 2]]  # nobody moved


@pytest.mark.parametrize("last,outcome", [
    ([SELECT_OTHER, SELECT_OTHER], OUTCOME_WRONG_ITEM),
    ([SELECT_MINE, SELECT_MINE], OUTCOME_WRONG_ITEM),
    ([SELECT_MINE, IDLE], OUTCOME_WRONG_ITEM),
    ([IDLE, IDLE], OUTCOME_TIMEOUT),
])
def test_ref_last_step_failures(last, outcome):
    g = ref(t=5)
    _, r, term, info = g.step(acts([last]))
    assert term[0] and info["outcome"][0] == outcome and r.tolist() == [[-1, -1]]


def test_ref_early_selection_fails():
    for k in range(5):
        g = ref(t=k)
        _, r, term, info = g.step(acts([[IDLE, SELECT_MINE]]))
        assert term[0] and info["outcome"][0] == OUTCOME_WRONG_ORDER and r.tolist() == [[-1, -1]]


def test_ref_fresh_messages_every_step():
    g = ref()
    seen = []
    for k in range(6):
        obs, *_ = g.step(acts([[IDLE, IDLE]], [[k % 4, (k + 1) % 4]]))
        seen.append(obs["message"][0].tolist())
    assert seen == [[(k + 1) % 4, k % 4] for k in range(6)]


def test_ref_time_bonus_option_adds_nothing_at_t_max():
    g = ref(time_bonus=True, t=5)
    _, r, *_ = g.step(acts([[SELECT_MINE, SELECT_OTHER]]))
    assert r.tolist() == [[1, 1]]


def test_ref_score_channel_and_placement():
    g = make_game("ScoreRG", num_envs=100, seed=3)
    g.reset()
    sem = g.semantics()
    assert (sem["scores"][:, 0] != sem["scores"][:, 1]).all()
    obs = g.observe()
    # each seat sees one nonzero score value: its own item's, adjacent (Manhattan 1)
    nz = (obs["grid"][:, :, 1] > 0).reshape(100, 2, -1).sum(-1)
    assert (nz == 1).all()
    assert OUTCOME_NONE == 0
