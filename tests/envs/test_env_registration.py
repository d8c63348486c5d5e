"""Registration of the ids, kwargs through ``gymnasium.make``, and clear errors."""

import gymnasium as gym
import pytest

from sb3_foraging.envs import ENV_IDS as PACKAGE_IDS
from sb3_foraging.envs import ForagingSeatEnv, make_env

ENV_IDS = ("ScoreG-v0", "TemporalG-v0", "IndividualG-v0", "ScoreRG-v0")


def test_ids_registered_on_import():
    assert set(PACKAGE_IDS) == set(ENV_IDS)
    for env_id in ENV_IDS:
        spec = gym.spec(env_id)
        assert spec.entry_point == "sb3_foraging.envs.seat_env:ForagingSeatEnv"
        assert spec.max_episode_steps is None  # the game terminates at T_max itself


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_builds_the_right_game(env_id):
    env = gym.make(env_id)
    assert isinstance(env.unwrapped, ForagingSeatEnv)
    assert env.unwrapped.game_name == env_id[:-3]
    assert env.observation_space == env.unwrapped.game.observation_space
    assert env.action_space == env.unwrapped.game.action_space


def test_make_passes_kwargs():
    assert gym.make("ScoreG-v0", vocab_size=8).observation_space["message"].n == 9
    assert gym.make("ScoreG-v0", vocab_size=8).action_space.nvec.tolist()[1] == 8
    env = make_env("TemporalG-v0", vocab_size=16)
    assert env.observation_space["message"].n == 17
    assert env.unwrapped.game.vocab_size == 16


def test_make_env_unknown_id_lists_valid_ids():
    with pytest.raises(ValueError, match="Nope-v0") as err:
        make_env("Nope-v0")
    for env_id in ENV_IDS:
        assert env_id in str(err.value)


def test_gymnasium_make_unknown_id_is_gymnasiums_own_error():
    with pytest.raises(gym.error.Error):
        gym.make("Nope-v0")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_kwargs_raise_value_error_naming_argument(env_id):
    with pytest.raises(ValueError, match="vocab_size"):
        gym.make(env_id, vocab_size=0)


def test_unknown_kwarg_raises_value_error_naming_it():
    with pytest.raises(ValueError, match="bogus"):
        gym.make("ScoreG-v0", bogus=1)
    with pytest.raises(ValueError, match="score_split"):
        gym.make("ScoreG-v0", score_split="nope")


def test_unknown_game_lists_valid_names():
    with pytest.raises(ValueError, match="'Nope'") as err:
        ForagingSeatEnv(game="Nope")
    for name in ("ScoreG", "TemporalG", "IndividualG", "ScoreRG"):
        assert name in str(err.value)


def test_bad_render_mode_and_num_envs_rejected():
    with pytest.raises(ValueError, match="render_mode"):
        ForagingSeatEnv(render_mode="human_please")
    with pytest.raises(ValueError, match="num_envs"):
        ForagingSeatEnv(num_envs=4)



def test_game_name_is_the_one_env_id_lookup():
    from sb3_foraging.envs.registration import game_name

    assert [game_name(env_id) for env_id in ENV_IDS] == ["ScoreG", "TemporalG", "IndividualG", "ScoreRG"]
    assert game_name("TemporalG", game_names=True) == "TemporalG"
    for bad in ("ScoreG", "Pong-v5"):
        with pytest.raises(ValueError, match=f"unknown env id '{bad}'; valid env ids") as err:
            game_name(bad)
        assert all(env_id in str(err.value) for env_id in ENV_IDS)
