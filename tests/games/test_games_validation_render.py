"""Bad keyword arguments raise ValueError naming the argument; spaces; rendering; registry."""

import numpy as np
import pytest

from games_helpers import acts
from sb3_foraging.games import GAMES, make_game

BAD = [
    ("ScoreG", {"grid_size": 2}, "grid_size"),
    ("ScoreG", {"grid_size": 6, "unseen_positions": "test"}, "grid_size"),
    ("ScoreG", {"vocab_size": 0}, "vocab_size"),
    ("ScoreG", {"vocab_size": 2.5}, "vocab_size"),
    ("ScoreG", {"score_split": "valid"}, "score_split"),
    ("ScoreG", {"view_size": 4}, "view_size"),
    ("ScoreG", {"view_size": 1}, "view_size"),
    ("ScoreG", {"direction": "sideways"}, "direction"),
    ("ScoreG", {"message_ablation": "mute"}, "message_ablation"),
    ("ScoreG", {"unseen_positions": "val"}, "unseen_positions"),
    ("ScoreG", {"max_steps": 0}, "max_steps"),
    ("ScoreG", {"partner_visible": 1}, "partner_visible"),
    ("ScoreG", {"talk": "yes"}, "talk"),
    ("ScoreG", {"time_bonus": None}, "time_bonus"),
    ("ScoreG", {"freeze_steps": 3}, "freeze_steps"),
    ("TemporalG", {"grid_size": 3}, "grid_size"),
    ("TemporalG", {"freeze_steps": 1}, "freeze_steps"),
    ("TemporalG", {"freeze_steps": -1}, "freeze_steps"),
    ("TemporalG", {"spawn_steps": 8}, "spawn_steps"),
    ("TemporalG", {"spawn_steps": 1}, "spawn_steps"),
    ("TemporalG", {"freeze_steps": 20}, "max_steps"),
    ("TemporalG", {"comm_range": -1}, "comm_range"),
    ("TemporalG", {"lift_reward": float("nan")}, "lift_reward"),
    ("TemporalG", {"score_split": "train"}, "score_split"),
    ("IndividualG", {"grid_size": 3, "n_items": 8}, "grid_size"),
    ("IndividualG", {"n_items": 0}, "n_items"),
    ("IndividualG", {"time_bonus": True}, "time_bonus"),
    ("ScoreRG", {"view_size": 6}, "view_size"),
]


@pytest.mark.parametrize("name,kw,arg", BAD, ids=[f"{n}-{a}-{kw}" for n, kw, a in BAD])
def test_bad_kwargs_raise_naming_the_argument(name, kw, arg):
    with pytest.raises(ValueError, match=arg):
        make_game(name, **kw)


def test_bad_game_name_and_constructor_args():
    with pytest.raises(ValueError, match="ScoreG"):
        make_game("PongG")
    with pytest.raises(ValueError, match="num_envs"):
        make_game("ScoreG", num_envs=0)
    with pytest.raises(ValueError, match="seed"):
        make_game("ScoreG", seed=-3)
    with pytest.raises(ValueError, match="copy_offset"):
        GAMES["ScoreG"](copy_offset=-1)


@pytest.mark.parametrize("name", list(GAMES))
def test_spaces_and_attributes(name):
    g = make_game(name, num_envs=3, seed=0)
    assert g.n_agents == 2 and g.num_envs == 3
    assert g.action_space.nvec.tolist() == [g.n_actions, g.vocab_size]
    assert g.observation_space["message"].n == g.vocab_size + 1
    C = {"TemporalG": 1}.get(name, 2)
    assert g.observation_space["grid"].shape == (C, g.view_size, g.view_size)
    obs = g.reset()
    assert obs["grid"].shape == (3, 2, C, g.view_size, g.view_size)
    assert obs["grid"].dtype == np.float32 and obs["position"].dtype == np.float32
    assert obs["message"].dtype == np.int64 and (obs["message"] == g.vocab_size).all()
    for key in ("grid_size", "view_size", "vocab_size", "max_steps"):
        assert g.kwargs[key] == getattr(g, key)
    sem = g.semantics()
    for key in ("scores", "item_cells", "seen_item", "goal_item", "spawn_times", "agent_cells",
                "start_cells", "sender"):
        assert key in sem and sem[key].shape[0] == 3
    np.testing.assert_array_equal(sem["agent_cells"], sem["start_cells"])
    _, rewards, terminated, info = g.step(acts(np.zeros((3, 2))))
    assert info["outcome"].dtype == np.int8 and info["bumps"].shape == (3, 2)
    assert info["delivered"].dtype == np.int64 and info["t"].tolist() == [1, 1, 1]


@pytest.mark.parametrize("name", list(GAMES))
def test_render_modes(name):
    extra = {"comm_range": None} if name == "TemporalG" else {}
    g = make_game(name, num_envs=2, seed=1, vocab_size=8, **extra)
    g.reset()
    g.step(acts(np.zeros((2, 2)), [[3, 5], [1, 2]]))
    text = g.render("ansi", index=1)
    assert name in text and "A" in text and "B" in text and "t=1/" in text
    assert "sent 1" in text and "sent 2" in text and "reads 2" in text and "reads 1" in text
    if name in ("ScoreG", "ScoreRG"):
        assert f"score {g.semantics()['scores'][1, 0]}" in text
    if name == "TemporalG":
        assert "spawns at step" in text
    img = g.render("rgb_array", index=0)
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 5
    # different tokens draw different glyphs
    g.step(acts(np.zeros((2, 2)), [[0, 7], [0, 0]]))
    assert not np.array_equal(img, g.render("rgb_array", index=0))
    with pytest.raises(ValueError, match="mode"):
        g.render("human")
    with pytest.raises(ValueError, match="index"):
        g.render("ansi", index=5)


def test_rgb_item_brightness_follows_score():
    from games_helpers import built

    g = built("ScoreG", agent_cells=[[2, 0], [2, 4]], item_cells=[[0, 0], [4, 4]],
              scores=[250, 10], goal_item=0, seen_item=[0, 1])
    img = g.render("rgb_array").astype(int)
    # centre pixel of each item cell: bar 6 px + pad 8 px + 16 px per cell
    hi = img[6 + 8 + 8, 8 + 8]
    lo = img[6 + 8 + 4 * 16 + 8, 8 + 4 * 16 + 8]
    assert hi[1] > lo[1]
