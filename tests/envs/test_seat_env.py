"""The Gymnasium seat view: checkers, random seat, own-seat observations, partners, seeding."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_foraging  # noqa: F401  (registers the ids)
from sb3_foraging.envs import ForagingSeatEnv

GAMES = ("ScoreG", "TemporalG", "IndividualG", "ScoreRG")
ENV_IDS = tuple(f"{g}-v0" for g in GAMES)
VARIANTS = [
    ("ScoreG-v0", {"vocab_size": 8}),
    ("ScoreG-v0", {"partner_visible": True}),
    ("ScoreG-v0", {"unseen_positions": "train"}),
    ("ScoreG-v0", {"direction": "one_way", "score_split": "hard", "time_bonus": False}),
    ("ScoreG-v0", {"talk": False, "message_ablation": "noise"}),
    ("TemporalG-v0", {"vocab_size": 8, "partner_visible": True}),
    ("IndividualG-v0", {"vocab_size": 16}),
    ("ScoreG-v0", {"own_message": True}),  # the optional inputs reach the single-seat view too
    ("ScoreG-v0", {"critic_scores": True}),
]
# SB3's checker flags any 3-D Box as a would-be image; the (C, K, K) float crop is by design
# (the features extractor flattens it), so only those warnings are tolerated.
SB3_IMAGE_WARNINGS = ("image", "CnnPolicy", "bounds are not in [0, 255]")


def run_checkers(env_id, kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(gym.make(env_id, **kwargs).unwrapped)
    assert not [str(w.message) for w in caught], "Gymnasium check_env warned"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(gym.make(env_id, **kwargs).unwrapped, warn=True)
    others = [str(w.message) for w in caught if not any(s in str(w.message) for s in SB3_IMAGE_WARNINGS)]
    assert not others, f"SB3 check_env warned: {others}"


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_checkers_pass(env_id):
    run_checkers(env_id, {})


@pytest.mark.parametrize("env_id,kwargs", VARIANTS)
def test_checkers_pass_variants(env_id, kwargs):
    run_checkers(env_id, kwargs)


def rollout(env, seed, n_steps, action_seed=0):
    """(obs, reward, terminated, info) per step over several episodes, actions from a seeded rng."""
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, info)]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(rng.integers(env.action_space.nvec))
        assert truncated is False
        out.append((obs, reward, terminated, info))
        if terminated:
            obs, info = env.reset()
            out.append((obs, 0.0, False, info))
    return out


def data_equal(a, b):
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(data_equal(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(data_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize("game", GAMES)
def test_same_seed_same_trajectory(game):
    a = rollout(ForagingSeatEnv(game), seed=11, n_steps=60)
    b = rollout(ForagingSeatEnv(game), seed=11, n_steps=60)
    assert data_equal(a, b)
    c = rollout(ForagingSeatEnv(game), seed=12, n_steps=60)
    assert not data_equal(a, c)


@pytest.mark.parametrize("game", GAMES)
def test_seat_random_and_balanced(game):
    env = ForagingSeatEnv(game)
    env.reset(seed=3)
    seats = [env.reset()[1]["seat"] for _ in range(400)]
    # Binomial(400, 1/2): sd 10, so [150, 250] fails with probability ~ 6e-7.
    assert 150 <= sum(seats) <= 250
    assert env.reset(options={"seat": 1})[1]["seat"] == 1
    with pytest.raises(ValueError, match="seat"):
        env.reset(options={"seat": 2})


@pytest.mark.parametrize("game", GAMES)
def test_learner_observes_its_own_seat(game):
    env = ForagingSeatEnv(game)
    env.reset(seed=5)
    size = env.game.grid_size
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(40):
        obs, info = env.reset()
        seat = info["seat"]
        seen.add(seat)
        for _ in range(3):
            cells = np.asarray(info["semantics"]["agent_cells"])
            np.testing.assert_allclose(obs["position"], cells[seat] / size, atol=1e-6)
            obs, _, terminated, _, info = env.step(rng.integers(env.action_space.nvec))
            assert info["seat"] == seat
            if terminated:
                break
    assert seen == {0, 1}


class RecordingPartner:
    """Callable partner: always plays ``action`` and records the observations it was given."""

    def __init__(self, action):
        self.action = np.asarray(action)
        self.observations = []

    def __call__(self, obs):
        self.observations.append(obs)
        return self.action


class FakePredictPartner:
    """SB3-style model: records (obs, state, episode_start); its state counts steps in the episode."""

    def __init__(self, action):
        self.action = np.asarray(action)
        self.calls = []

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        self.calls.append((obs, state, np.array(episode_start), deterministic))
        step = 0 if state is None else int(state[0][0, 0, 0]) + 1
        new_state = (np.full((1, 1, 4), step, np.float32), np.full((1, 1, 4), step, np.float32))
        return self.action.copy(), new_state


@pytest.mark.parametrize("game", ["ScoreG", "ScoreRG"])
def test_score_channel_shows_the_seats_own_item(game):
    """Each seat sees exactly its own item's score (score channel = 1), the learner and the partner."""
    partner = RecordingPartner([0, 0])
    env = ForagingSeatEnv(game, partner=partner)
    env.reset(seed=7)
    for _ in range(30):
        obs, info = env.reset()
        seat, sem = info["seat"], info["semantics"]
        own = sem["scores"][sem["seen_item"][seat]] / 255
        other = sem["scores"][sem["seen_item"][1 - seat]] / 255
        values = obs["grid"][1][obs["grid"][1] > 0]
        np.testing.assert_allclose(values, [own], rtol=1e-6)
        assert not np.any(np.isclose(obs["grid"][1], other))
        env.step(env.action_space.sample())
        partner_values = partner.observations[-1]["grid"][1]
        np.testing.assert_allclose(partner_values[partner_values > 0], [other], rtol=1e-6)


def test_callable_partner_sees_its_seat_and_acts():
    partner = RecordingPartner([0, 3])  # move up, say token 3
    env = ForagingSeatEnv("ScoreG", partner=partner)
    obs, info = env.reset(seed=1)
    size = env.game.grid_size
    for _ in range(30):
        seat = info["seat"]
        cells = np.asarray(info["semantics"]["agent_cells"])
        n_before = len(partner.observations)
        obs, _, terminated, _, info = env.step([0, 1])
        assert len(partner.observations) == n_before + 1
        seen = partner.observations[-1]
        np.testing.assert_allclose(seen["position"], cells[1 - seat] / size, atol=1e-6)
        # The partner reads the learner's token 1 from the second step of an episode on.
        assert seen["message"] == (env.game.vocab_size if info["t"] == 1 else 1)
        np.testing.assert_array_equal(info["partner_action"], [0, 3])
        assert obs["message"] == 3  # the partner's token reaches the learner next step
        if terminated:
            obs, info = env.reset()


def test_predict_partner_state_and_episode_start():
    partner = FakePredictPartner([1, 2])
    env = ForagingSeatEnv("ScoreG", partner=partner, partner_deterministic=True)
    env.reset(seed=2)
    episode_lengths = []
    for _ in range(3):
        t = 0
        terminated = False
        while not terminated:
            obs, _, terminated, _, info = env.step(env.action_space.sample())
            assert obs["message"] == 2
            np.testing.assert_array_equal(info["partner_action"], [1, 2])
            t += 1
        episode_lengths.append(t)
        env.reset()
    # A fresh reset restarts the recurrent state even mid-episode.
    env.step(env.action_space.sample())
    env.reset()
    env.step(env.action_space.sample())
    episode_lengths += [1, 1]
    starts = [bool(c[2][0]) for c in partner.calls]
    states = [c[1] for c in partner.calls]
    i = 0
    for length in episode_lengths:
        assert starts[i] and states[i] is None
        for k in range(1, length):
            assert not starts[i + k]
            assert int(states[i + k][0][0, 0, 0]) == k - 1  # the state returned at the last step
        i += length
    assert i == len(partner.calls)
    assert all(c[3] is True for c in partner.calls)
    assert all(c[2].shape == (1,) for c in partner.calls)


def test_recurrent_ppo_partner_runs():
    import torch
    from sb3_contrib import RecurrentPPO

    torch.set_num_threads(1)
    env = ForagingSeatEnv("ScoreG")
    model = RecurrentPPO("MultiInputLstmPolicy", env, n_steps=8, batch_size=8, seed=0, device="cpu")
    env.set_partner(model)
    obs, _ = env.reset(seed=0)
    for _ in range(25):
        obs, _, terminated, _, info = env.step(env.action_space.sample())
        assert info["partner_action"].shape == (2,)
        assert env.action_space.contains(info["partner_action"])
        if terminated:
            obs, _ = env.reset()
    assert env._partner_state is not None and env._partner_state[0].shape[1] == 1


def test_random_partner_is_seeded_by_reset():
    def partner_actions(seed):
        env = ForagingSeatEnv("ScoreG")
        env.reset(seed=seed)
        acts = []
        for _ in range(20):
            _, _, terminated, _, info = env.step([0, 0])
            acts.append(info["partner_action"].tolist())
            if terminated:
                env.reset()
        return acts

    a = partner_actions(4)
    assert a == partner_actions(4)
    assert a != partner_actions(5)
    assert len({tuple(x) for x in a}) > 3  # not constant


def test_set_partner_swaps_and_validates():
    env = ForagingSeatEnv("ScoreG", partner=RecordingPartner([0, 1]))
    env.reset(seed=0)
    assert env.step([0, 0])[4]["partner_action"].tolist() == [0, 1]
    env.set_partner(RecordingPartner([2, 3]))
    assert env.step([0, 0])[4]["partner_action"].tolist() == [2, 3]
    with pytest.raises(ValueError, match="partner"):
        env.set_partner(42)
    env.set_partner(RecordingPartner([9, 0]))
    with pytest.raises(ValueError, match="partner action"):
        env.step([0, 0])


def test_bad_action_and_step_after_end():
    env = ForagingSeatEnv("ScoreG")
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0, 0])
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step([0, 99])
    with pytest.raises(ValueError, match="action"):
        env.step([0])
    terminated = False
    while not terminated:
        _, _, terminated, _, _ = env.step([0, 0])
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0, 0])


@pytest.mark.parametrize("game", GAMES)
def test_info_contents(game):
    from sb3_foraging.games import OUTCOMES

    env = ForagingSeatEnv(game)
    _, info = env.reset(seed=0)
    assert set(info) >= {"seat", "semantics"}
    terminated = False
    while not terminated:
        _, reward, terminated, _, info = env.step(env.action_space.sample())
        assert isinstance(reward, float)
        assert isinstance(info["success"], bool)
        assert info["outcome"] == OUTCOMES[info["outcome_code"]]
        assert info["bumps"].shape == (2,)
        assert info["seat"] in (0, 1)
        sem = info["semantics"]
        assert {"scores", "item_cells", "seen_item", "goal_item", "agent_cells", "start_cells", "sender"} <= set(sem)
        assert isinstance(sem["goal_item"], (int, float)) and np.asarray(sem["agent_cells"]).shape == (2, 2)
    assert info["outcome"] != OUTCOMES[0]
    assert info["success"] == (info["outcome"] == OUTCOMES[1])


@pytest.mark.parametrize("mode", ["ansi", "rgb_array"])
def test_render_modes(mode):
    env = gym.make("ScoreG-v0", render_mode=mode)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    if mode == "ansi":
        assert isinstance(frame, str) and frame
    else:
        assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
        assert frame.ndim == 3 and frame.shape[2] == 3
    assert ForagingSeatEnv.metadata["render_modes"] == ["ansi", "rgb_array"]


def test_stock_sb3_trains_on_the_registered_id():
    """The id works with SB3's own VecEnv helpers and a partner passed through gymnasium.make."""
    import torch
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    partner = RecordingPartner([4, 0])
    venv = make_vec_env("ScoreG-v0", n_envs=2, seed=0, env_kwargs={"partner": partner, "vocab_size": 8})
    model = RecurrentPPO("MultiInputLstmPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu")
    model.learn(32)
    assert model.num_timesteps == 32
    assert len(partner.observations) >= 32


@pytest.mark.parametrize("game", GAMES)
def test_pinned_seats_share_initial_state(game):
    """Evaluating both seats on one seeded initial state: same layout, each seat's own view."""
    runs = {}
    for seat in (0, 1):
        env = ForagingSeatEnv(game)
        obs, info = env.reset(seed=21, options={"seat": seat})
        assert info["seat"] == seat
        runs[seat] = (obs, info["semantics"])
    (obs0, sem0), (obs1, sem1) = runs[0], runs[1]
    assert data_equal(sem0, sem1)
    size = ForagingSeatEnv(game).game.grid_size
    np.testing.assert_allclose(obs0["position"], np.asarray(sem0["agent_cells"])[0] / size, atol=1e-6)
    np.testing.assert_allclose(obs1["position"], np.asarray(sem0["agent_cells"])[1] / size, atol=1e-6)
