"""The PettingZoo parallel view: API tests, seeding, per-agent observations, errors."""

import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from sb3_foraging.envs.parallel_env import AGENTS, ForagingParallelEnv, env, parallel_env

GAMES = ("ScoreG", "TemporalG", "IndividualG", "ScoreRG")


@pytest.mark.parametrize("game", GAMES)
def test_parallel_api(game):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(parallel_env(game=game), num_cycles=200)
    assert not [str(w.message) for w in caught]


@pytest.mark.parametrize("kwargs", [{"vocab_size": 8}, {"partner_visible": True}, {"unseen_positions": "train"},
                                    {"own_message": True}])
def test_parallel_api_variants(kwargs):
    parallel_api_test(parallel_env(game="ScoreG", **kwargs), num_cycles=100)


@pytest.mark.parametrize("game", GAMES)
def test_parallel_seed(game):
    parallel_seed_test(lambda: parallel_env(game=game), num_cycles=100)


def test_aec_conversion_passes_api_test():
    with warnings.catch_warnings():
        # Dict observations / MultiDiscrete actions are by design, not Box / Discrete.
        warnings.filterwarnings("ignore", message=".*(NumPy array|probably should be).*")
        api_test(env(game="ScoreG"), num_cycles=100)


@pytest.mark.parametrize("game", GAMES)
def test_episode_obs_rewards_and_agents(game):
    penv = ForagingParallelEnv(game)
    assert penv.possible_agents == list(AGENTS) == ["agent_0", "agent_1"]
    assert penv.metadata["name"] == f"{game.lower()}_v0"
    assert penv.metadata["render_modes"] == ["ansi", "rgb_array"]
    assert penv.observation_space("agent_0") is not penv.observation_space("agent_1")
    size = penv.game.grid_size
    obs, infos = penv.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(200):
        for i, agent in enumerate(AGENTS):
            assert penv.observation_space(agent).contains(obs[agent])
            cells = np.asarray(infos[agent]["semantics"]["agent_cells"])
            np.testing.assert_allclose(obs[agent]["position"], cells[i] / size, atol=1e-6)
            assert infos[agent]["seat"] == i
        actions = {a: rng.integers(penv.action_space(a).nvec) for a in penv.agents}
        obs, rewards, terms, truncs, infos = penv.step(actions)
        assert not any(truncs.values())
        assert terms["agent_0"] == terms["agent_1"]
        if game != "IndividualG":  # cooperative: shared reward
            assert rewards["agent_0"] == rewards["agent_1"]
        if terms["agent_0"]:
            assert penv.agents == []
            assert infos["agent_0"]["outcome_code"] != 0
            obs, infos = penv.reset()
        else:
            assert penv.agents == list(AGENTS)


def test_messages_cross_between_agents():
    penv = ForagingParallelEnv("ScoreG")
    obs, _ = penv.reset(seed=0)
    assert obs["agent_0"]["message"] == obs["agent_1"]["message"] == penv.game.vocab_size  # nothing yet
    obs, *_ = penv.step({"agent_0": np.array([0, 1]), "agent_1": np.array([0, 2])})
    assert obs["agent_0"]["message"] == 2 and obs["agent_1"]["message"] == 1


def test_step_errors():
    penv = ForagingParallelEnv("ScoreG")
    with pytest.raises(RuntimeError, match="reset"):
        penv.step({"agent_0": [0, 0], "agent_1": [0, 0]})
    penv.reset(seed=0)
    with pytest.raises(ValueError, match="agent_1"):
        penv.step({"agent_0": np.array([0, 0])})
    with pytest.raises(ValueError, match="agent_0"):
        penv.step({"agent_0": np.array([0, 9]), "agent_1": np.array([0, 0])})
    with pytest.raises(ValueError, match="agent_7"):
        penv.observation_space("agent_7")
    with pytest.raises(ValueError, match="vocab_size"):
        ForagingParallelEnv("ScoreG", vocab_size=0)
    with pytest.raises(ValueError, match="'Nope'"):
        ForagingParallelEnv("Nope")


@pytest.mark.parametrize("mode", ["ansi", "rgb_array"])
def test_render(mode):
    penv = ForagingParallelEnv("TemporalG", render_mode=mode)
    penv.reset(seed=0)
    frame = penv.render()
    if mode == "ansi":
        assert isinstance(frame, str) and frame
    else:
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
