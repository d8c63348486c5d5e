"""Shared core rules on hand-built states: moves, bumps, messages, observations, no-op."""

import numpy as np
import pytest

from games_helpers import PICK, acts, built
from sb3_foraging.games import DOWN, LEFT, OUTCOME_NONE, RIGHT, UP, make_game
from sb3_foraging.games.core import ITEM_VAL, PARTNER_VAL, SELF_VAL, WALL_VAL

# A 5x5 ScoreG layout used by most tests: items at (0,2) and (4,2).
ITEMS = [[0, 2], [4, 2]]


def scoreg(agents, **kw):
    return built("ScoreG", agent_cells=agents, item_cells=ITEMS, scores=[100, 50],
                 goal_item=0, seen_item=[0, 1], **kw)


def cells(game):
    return game.semantics()["agent_cells"][0].tolist()


def test_plain_moves_and_walls():
    g = scoreg([[2, 0], [3, 4]])
    _, r, term, info = g.step(acts([[LEFT, RIGHT]]))  # both into the wall
    assert cells(g) == [[2, 0], [3, 4]] and info["bumps"].tolist() == [[0, 0]]
    g.step(acts([[UP, DOWN]]))
    assert cells(g) == [[1, 0], [4, 4]]
    g.step(acts([[RIGHT, LEFT]]))
    assert cells(g) == [[1, 1], [4, 3]]
    assert r.tolist() == [[0, 0]] and not term.any()


def test_items_block_moves_without_bump():
    g = scoreg([[1, 2], [4, 1]])
    _, _, _, info = g.step(acts([[UP, RIGHT]]))
    assert cells(g) == [[1, 2], [4, 1]] and info["bumps"].tolist() == [[0, 0]]


def test_same_free_cell_blocks_both_and_counts_bumps():
    g = scoreg([[2, 1], [2, 3]])
    _, _, _, info = g.step(acts([[RIGHT, LEFT]]))
    assert cells(g) == [[2, 1], [2, 3]]
    assert info["bumps"].tolist() == [[1, 1]]


def test_swap_blocked_and_following_blocked_by_current_cell():
    g = scoreg([[2, 1], [2, 2]])
    _, _, _, info = g.step(acts([[RIGHT, LEFT]]))  # swap: both blocked
    assert cells(g) == [[2, 1], [2, 2]] and info["bumps"].tolist() == [[1, 1]]
    _, _, _, info = g.step(acts([[RIGHT, RIGHT]]))  # A follows B: blocked by B's current cell
    assert cells(g) == [[2, 1], [2, 3]] and info["bumps"].tolist() == [[1, 0]]


def test_same_cell_contest_is_symmetric_for_both_seats():
    # no seat bias: mirrored situations give mirrored results
    for agents in ([[2, 1], [2, 3]], [[2, 3], [2, 1]]):
        g = scoreg(agents)
        g.step(acts([[RIGHT, LEFT]] if agents[0][1] == 1 else [[LEFT, RIGHT]]))
        assert cells(g) == agents


def test_invisible_partner_reads_empty_yet_blocks_and_bumps():
    g = scoreg([[2, 1], [2, 2]])
    obs = g.observe()
    occ = obs["grid"][0, 0, 0]  # seat A's occupancy crop, centred on (2,1)
    assert occ[1, 1] == SELF_VAL and occ[1, 2] == 0.0  # partner's cell reads empty
    _, _, _, info = g.step(acts([[RIGHT, UP]]))  # B moves away at the same time: A still blocked
    assert cells(g) == [[2, 1], [1, 2]] and info["bumps"].tolist() == [[1, 0]]
    g2 = scoreg([[2, 1], [2, 2]], partner_visible=True)
    assert g2.observe()["grid"][0, 0, 0][1, 2] == PARTNER_VAL
    assert g2.observe()["grid"][0, 1, 0][1, 0] == PARTNER_VAL


def test_observation_codes_position_and_score_channel():
    g = scoreg([[1, 2], [3, 2]])
    obs = g.observe()
    occ_a, score_a = obs["grid"][0, 0]
    # A at (1,2): row above holds item 0 at (0,2); A sees item 0's score
    assert occ_a[0, 1] == ITEM_VAL and occ_a[1, 1] == SELF_VAL
    assert score_a[0, 1] == pytest.approx(100 / 255) and score_a.sum() == pytest.approx(100 / 255)
    occ_b, score_b = obs["grid"][0, 1]
    assert occ_b[2, 1] == ITEM_VAL and score_b[2, 1] == pytest.approx(50 / 255)
    np.testing.assert_allclose(obs["position"][0], [[1 / 5, 2 / 5], [3 / 5, 2 / 5]])
    # a corner agent sees walls outside the grid
    g = scoreg([[0, 0], [3, 2]])
    occ = g.observe()["grid"][0, 0, 0]
    assert (occ[0] == WALL_VAL).all() and (occ[:, 0] == WALL_VAL).all()
    assert occ[1, 2] == 0.0 and occ[2, 2] == 0.0


def test_score_only_on_the_seen_item():
    # A stands next to both items' cells? use a 3x3 grid-free check: A sees item 1 only
    g = built("ScoreG", agent_cells=[[1, 2], [3, 2]], item_cells=ITEMS, scores=[100, 50],
              goal_item=0, seen_item=[1, 0])
    score_a = g.observe()["grid"][0, 0, 1]
    assert score_a.sum() == 0.0  # item 0 is in view but A sees item 1's score only
    assert g.observe()["grid"][0, 0, 0][0, 1] == ITEM_VAL


def test_message_delivery_timing():
    g = scoreg([[2, 0], [2, 4]])
    assert g.observe()["message"].tolist() == [[4, 4]]  # nothing received at reset
    obs, _, _, info = g.step(acts([[UP, UP]], [[1, 3]]))
    assert obs["message"].tolist() == [[3, 1]] and info["delivered"].tolist() == [[3, 1]]
    obs, *_ = g.step(acts([[DOWN, DOWN]], [[0, 2]]))
    assert obs["message"].tolist() == [[2, 0]]


def test_talk_disabled_and_one_way():
    g = scoreg([[2, 0], [2, 4]], talk=False)
    obs, *_ = g.step(acts([[UP, UP]], [[1, 3]]))
    assert obs["message"].tolist() == [[4, 4]]
    for sender in (0, 1):
        g = scoreg([[2, 0], [2, 4]], direction="one_way", sender=sender)
        obs, *_ = g.step(acts([[UP, UP]], [[1, 3]]))
        expected = [[4, 1]] if sender == 0 else [[3, 4]]
        assert obs["message"].tolist() == expected
        assert g.semantics()["sender"].tolist() == [sender]


def test_one_way_sender_is_random_per_episode():
    g = make_game("ScoreG", num_envs=200, seed=1, direction="one_way")
    g.reset()
    share = (g.semantics()["sender"] == 0).mean()
    assert 0.35 < share < 0.65
    assert make_game("ScoreG", num_envs=3, seed=1).reset() is not None
    g2 = make_game("ScoreG", num_envs=3, seed=1)
    g2.reset()
    assert (g2.semantics()["sender"] == -1).all()


@pytest.mark.parametrize("ablation", ["zero", "noise"])
def test_ablations_change_only_the_delivered_token(ablation):
    kw = dict(num_envs=64, seed=5)
    ref, abl = make_game("ScoreG", **kw), make_game("ScoreG", message_ablation=ablation, **kw)
    rng = np.random.default_rng(0)
    ref.reset(), abl.reset()
    changed = 0
    for _ in range(40):
        a = np.stack([rng.integers(0, 5, (64, 2)), rng.integers(0, 4, (64, 2))], -1)
        o1, r1, t1, i1 = ref.step(a)
        o2, r2, t2, i2 = abl.step(a)
        np.testing.assert_array_equal(o1["grid"], o2["grid"])
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(t1, t2)
        sent = o1["message"] < 4
        assert ((o2["message"] < 4) == sent).all()  # "nothing received" stays nothing
        if ablation == "zero":
            assert (o2["message"][sent] == 0).all()
        changed += (o1["message"] != o2["message"]).sum()
        ref.reset(t1), abl.reset(t2)
    np.testing.assert_array_equal(ref.semantics()["item_cells"], abl.semantics()["item_cells"])
    assert changed > 0


def test_noise_ablation_is_roughly_uniform():
    g = make_game("ScoreG", num_envs=500, seed=2, message_ablation="noise")
    g.reset()
    obs, *_ = g.step(acts(np.full((500, 2), UP), np.full((500, 2), 3)))
    counts = np.bincount(obs["message"].ravel(), minlength=5)
    assert counts[4] == 0 and counts[:4].min() > 180


def test_configure_between_episodes():
    g = scoreg([[2, 0], [2, 4]])
    g.configure(message_ablation="zero", talk=True, partner_visible=True, score_split="hard")
    assert g.kwargs["score_split"] == "hard" and g.partner_visible
    obs, *_ = g.step(acts([[UP, UP]], [[1, 3]]))
    assert obs["message"].tolist() == [[0, 0]]
    g.configure(talk=False)
    obs, *_ = g.step(acts([[UP, UP]], [[1, 3]]))
    assert obs["message"].tolist() == [[4, 4]]
    with pytest.raises(ValueError, match="score_split"):
        g.configure(score_split="nope")
    with pytest.raises(ValueError, match="grid_size"):
        g.configure(grid_size=7)
    with pytest.raises(ValueError, match="message_ablation"):
        g.configure(message_ablation="loud")


def test_finished_copy_step_is_noop_and_reset_mask():
    g = built("ScoreG", num_envs=2, agent_cells=[[1, 2], [1, 1]], item_cells=ITEMS,
              scores=[100, 50], goal_item=0, seen_item=[0, 1])
    _, r, term, info = g.step(acts([[PICK, PICK], [UP, UP]]))
    assert term.tolist() == [True, False]
    before = g.get_state()
    _, r, term, info = g.step(acts([[PICK, PICK], [DOWN, DOWN]]))
    assert r[0].tolist() == [0, 0] and not term[0] and info["outcome"][0] == OUTCOME_NONE
    after = g.get_state()
    assert after["t"][0] == before["t"][0]
    np.testing.assert_array_equal(after["agent_cells"][0], before["agent_cells"][0])
    g.reset(np.array([True, False]))
    assert g.t.tolist() == [0, 2] and not g.done.any()
    with pytest.raises(ValueError, match="mask"):
        g.reset(np.array([1, 0]))


def test_action_validation():
    g = make_game("ScoreG", num_envs=2, seed=0)
    g.reset()
    with pytest.raises(ValueError, match="shape"):
        g.step(np.zeros((2, 2), dtype=int))
    with pytest.raises(ValueError, match="range"):
        g.step(acts([[5, 0], [0, 0]]))
    with pytest.raises(ValueError, match="range"):
        g.step(acts([[0, 0], [0, 0]], [[4, 0], [0, 0]]))
    with pytest.raises(ValueError, match="integers"):
        g.step(np.zeros((2, 2, 2), dtype=float))


def test_get_state_roundtrip_and_semantics_are_copies():
    g = make_game("TemporalG", num_envs=3, seed=4)
    g.reset()
    g.step(acts(np.zeros((3, 2)), np.ones((3, 2))))
    state = g.get_state()
    h = make_game("TemporalG", num_envs=3, seed=99)
    h.set_state(state)
    for key, value in h.get_state().items():
        np.testing.assert_array_equal(value, state[key])
    np.testing.assert_array_equal(h.observe()["grid"], g.observe()["grid"])
    sem = g.semantics()
    sem["agent_cells"][:] = 0
    assert (g.semantics()["agent_cells"] != 0).any()
    with pytest.raises(ValueError, match="shape"):
        h.set_state({"t": np.zeros(2)})
    with pytest.raises(ValueError, match="unknown"):
        h.set_state({"bogus": 1})


def test_geometry_without_tables_matches_tables():
    from sb3_foraging.games.geometry import Geometry

    a, b = Geometry(6, 5), Geometry(6, 5, table_limit=0)
    assert a.has_tables and not b.has_tables
    p = a.inner_cells[:, None]
    q = a.inner_cells[None, :]
    np.testing.assert_array_equal(a.cheb(p, q), b.cheb(p, q))
    np.testing.assert_array_equal(a.rel(p, q), b.rel(p, q))


def test_partial_reset_returns_current_observations_and_fresh_arrays():
    g = make_game("ScoreG", num_envs=16, seed=0, partner_visible=True)
    obs = g.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = np.stack([rng.integers(0, 5, (16, 2)), rng.integers(0, 4, (16, 2))], -1)
        obs, _, term, _ = g.step(a)
        obs["grid"][:] = -1.0  # a caller scribbling on returned arrays must not matter
        obs = g.reset(term)
        fresh = g.observe()
        for key in fresh:
            np.testing.assert_array_equal(obs[key], fresh[key])
