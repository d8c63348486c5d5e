"""ForagingRPPO: zips load with plain RecurrentPPO, vocab mismatch error, progress, learning."""

import numpy as np
import pytest
import torch as th
from foraging_dummy import CueEnv
from gymnasium import spaces
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

import sb3_foraging  # noqa: F401  (registers ids, makes the policy importable)
from sb3_foraging.agents import ForagingLstmPolicy, ForagingRPPO, check_agent_spaces


def small_model(env=None, **kwargs):
    env = env if env is not None else make_vec_env(CueEnv, n_envs=2, seed=0)
    params = dict(n_steps=8, batch_size=16, n_epochs=1, seed=0)
    params.update(kwargs)
    return ForagingRPPO("ForagingLstmPolicy", env, **params)


def test_zip_loads_with_plain_recurrent_ppo(tmp_path):
    model = small_model(policy_kwargs=dict(message_ent_coef=0.005, value_grad_to_lstm=False))
    model.learn(16)
    path = tmp_path / "agent_0.zip"
    model.save(path)
    loaded = RecurrentPPO.load(path)
    assert type(loaded) is RecurrentPPO and isinstance(loaded.policy, ForagingLstmPolicy)
    assert loaded.policy.message_ent_coef == 0.005 and loaded.policy.value_grad_to_lstm is False
    assert loaded.ent_coef == 1.0  # stock train() keeps the paper's entropy term with this policy
    env = CueEnv()
    obs, _ = env.reset(seed=1)
    action, state = loaded.predict(obs, deterministic=True)
    assert action.shape == (2,) and env.action_space.contains(action.astype(np.int64))
    batch = {k: np.stack([v, v, v]) for k, v in obs.items()}
    actions, state = loaded.predict(batch, state=None, episode_start=np.ones(3, bool), deterministic=True)
    assert actions.shape == (3, 2) and state[0].shape == (1, 3, 128)
    # same weights -> same deterministic actions as the saved model
    expected, _ = model.predict(batch, state=None, episode_start=np.ones(3, bool), deterministic=True)
    assert np.array_equal(actions, expected)
    for a, b in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True):
        assert th.equal(a.cpu(), b.cpu())
    # a plain RecurrentPPO keeps training it (stock buffer, weighted entropy through the policy)
    loaded.set_env(make_vec_env(CueEnv, n_envs=2, seed=1))
    loaded.learn(16)
    assert "train/entropy_loss" in loaded.logger.name_to_value


def test_zip_from_another_vocabulary_fails_clearly(tmp_path):
    path = tmp_path / "agent.zip"
    small_model().save(path)
    other = CueEnv(vocab=8)
    with pytest.raises(ValueError, match=r"agent vocab_size=4, env vocab_size=8"):
        check_agent_spaces(path, other.observation_space, other.action_space)
    wide = CueEnv(view=5)
    with pytest.raises(ValueError, match="space mismatch"):
        check_agent_spaces(path, wide.observation_space, wide.action_space)
    env = make_vec_env(CueEnv, n_envs=3)
    check_agent_spaces(path, env.observation_space, env.action_space)  # matching spaces: no error
    agent = ForagingRPPO.load(path, env=env)
    assert agent.n_envs == 3 and agent.rollout_buffer.compact


def test_ent_coef_must_be_one():
    with pytest.raises(ValueError, match="ent_coef"):
        small_model(ent_coef=0.01)


def test_other_recurrent_policies_keep_stock_defaults():
    env = make_vec_env(CueEnv, n_envs=2, seed=0)
    model = ForagingRPPO("MultiInputLstmPolicy", env, n_steps=8, batch_size=16, n_epochs=1, policy_kwargs=dict(lstm_hidden_size=16))
    assert model.ent_coef == 0.0 and not model.rollout_buffer.compact
    model.learn(16)


def test_population_progress_drives_schedules():
    lr = lambda progress: 1e-3 * progress  # noqa: E731
    model = small_model(learning_rate=lr, progress_total_timesteps=64)
    model.learn(16)  # one "turn"
    assert model._current_progress_remaining == pytest.approx(1 - 16 / 64)
    model.learn(16, reset_num_timesteps=False)  # next turn continues the schedule
    assert model.num_timesteps == 32
    assert model._current_progress_remaining == pytest.approx(0.5)
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(5e-4)
    model.learn(64, reset_num_timesteps=False)  # past the budget: clipped at 0
    assert model._current_progress_remaining == 0.0
    # stock behaviour without it: progress relative to the learn() call
    plain = small_model(learning_rate=lr)
    plain.learn(16)
    assert plain._current_progress_remaining == pytest.approx(0.0)


def test_entropy_schedules_and_logging():
    model = small_model(action_ent_coef=lambda p: 0.1 * p, message_ent_coef=0.05, progress_total_timesteps=32)
    model.learn(16)
    assert model.policy.action_ent_coef == pytest.approx(0.1 * 0.5)
    assert model.policy.message_ent_coef == 0.05
    logged = model.logger.name_to_value
    assert logged["train/action_ent_coef"] == pytest.approx(0.05)
    assert 0 < logged["train/action_entropy"] <= np.log(5) + 1e-6
    assert 0 < logged["train/message_entropy"] <= np.log(4) + 1e-6


def test_short_learn_raises_return():
    env = make_vec_env(CueEnv, n_envs=16, seed=0)
    model = ForagingRPPO("ForagingLstmPolicy", env, n_steps=16, batch_size=128, n_epochs=4, learning_rate=3e-3, seed=0)
    before, _ = evaluate_policy(model, env, n_eval_episodes=60, deterministic=False)
    model.learn(12_000)
    after, _ = evaluate_policy(model, env, n_eval_episodes=60, deterministic=False)
    # random play ~2.1 per episode, optimum 1.5 x 6.5 steps ~ 9.75
    assert before < 3.0 and after > 6.0, (before, after)


def test_score_game_if_available():
    pytest.importorskip("sb3_foraging.games")
    from sb3_foraging import games

    if not hasattr(games, "make_game"):
        pytest.skip("games not implemented yet")
    import gymnasium as gym

    env = gym.make("ScoreG-v0")
    assert isinstance(env.observation_space, spaces.Dict)
    model = ForagingRPPO("ForagingLstmPolicy", make_vec_env("ScoreG-v0", n_envs=2, seed=0), n_steps=10, batch_size=20, n_epochs=1)
    model.learn(20)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs)
    assert env.action_space.contains(action.astype(np.int64))


def test_num_threads():
    th.set_num_threads(2)
    small_model()
    assert th.get_num_threads() == 2  # default None: the constructor leaves torch's setting alone
    small_model(num_threads=1)
    assert th.get_num_threads() == 1
    with pytest.raises(ValueError, match="num_threads"):
        small_model(num_threads=0)
