"""The opt-in own_message input: the game shows each seat its previous token; agents read it."""

import numpy as np
import pytest
import torch as th
from sb3_contrib.common.recurrent.type_aliases import RNNStates

from sb3_foraging.agents import ForagingRPPO
from sb3_foraging.agents.bank import PolicyBank
from sb3_foraging.games import make_game
from sb3_foraging.population.vec_env import PartnerVecEnv


def test_game_shows_each_seat_the_token_it_sent():
    game = make_game("ScoreG", num_envs=3, seed=0, own_message=True)
    obs = game.reset()
    assert game.observation_space["own_message"].n == 5
    assert (obs["own_message"] == 4).all()  # nothing sent yet
    actions = np.full((3, 2, 2), 4, dtype=np.int64)
    actions[:, 0, 1], actions[:, 1, 1] = 2, 1
    obs, *_ = game.step(actions)
    assert (obs["own_message"] == [2, 1]).all() and (obs["message"] == [1, 2]).all()
    assert "own_message" not in make_game("ScoreG", num_envs=1, seed=0).reset()
    with pytest.raises(ValueError, match="own_message"):
        make_game("ScoreG", num_envs=1, own_message="yes")


def test_agent_reads_its_own_token_and_the_bank_agrees():
    vec = PartnerVecEnv("ScoreG", num_envs=8, seed=0, own_message=True)
    model = ForagingRPPO("ForagingLstmPolicy", vec, n_steps=8, batch_size=32, n_epochs=1, seed=0)
    extractor = model.policy.features_extractor
    assert extractor.own_message and extractor.features_dim == 36 + 16
    bank = PolicyBank([model], seed=0)
    vec.set_bank(bank)
    vec.assign_partners(np.arange(8), np.zeros(8, dtype=np.int64))
    model.learn(64)  # trains end to end with the extra input
    bank.refresh([model])
    obs = {k: v[:, 0] for k, v in vec.game.observe().items()}
    actions, _, log_probs, _ = bank.act(obs, np.zeros(8, dtype=np.int64), bank.initial_state(8), np.ones(8, bool),
                                        return_extras=True)
    with th.no_grad():
        tensors, _ = model.policy.obs_to_tensor(obs)
        zero = (th.zeros(1, 8, 128), th.zeros(1, 8, 128))
        joint = model.policy.evaluate_heads(tensors, th.as_tensor(actions), RNNStates(zero, zero), th.ones(8))
    np.testing.assert_allclose(log_probs, joint.log_probs.sum(1).numpy(), atol=2e-5)
    # a different own token changes the features
    other = {**obs, "own_message": (obs["own_message"] + 1) % 5}
    with th.no_grad():
        a = extractor(model.policy.obs_to_tensor(obs)[0])
        b = extractor(model.policy.obs_to_tensor(other)[0])
    assert not th.allclose(a[:, -16:], b[:, -16:]) and th.equal(a[:, :36], b[:, :36])


def test_central_critic_reads_both_scores_and_the_actor_does_not():
    game = make_game("ScoreG", num_envs=4, seed=0, critic_scores=True)
    obs = game.reset()
    rows = np.arange(4)
    mine = game.scores[rows, game.seen[:, 0]] / 255.0
    np.testing.assert_allclose(obs["critic_scores"][:, 0, 0], mine, rtol=1e-6)
    np.testing.assert_allclose(obs["critic_scores"][:, 1, 1], mine, rtol=1e-6)
    with pytest.raises(ValueError, match="critic_scores"):
        make_game("TemporalG", num_envs=1, critic_scores=True)
    vec = PartnerVecEnv("ScoreG", num_envs=4, seed=0, critic_scores=True)
    model = ForagingRPPO("ForagingLstmPolicy", vec, n_steps=8, batch_size=32, n_epochs=1, seed=0)
    policy = model.policy
    assert policy.central_critic and policy.features_extractor.features_dim == 36
    seat = {k: v[:, 0] for k, v in obs.items()}
    swapped = {**seat, "critic_scores": seat["critic_scores"][:, ::-1].copy()}
    zero = (th.zeros(1, 4, 128), th.zeros(1, 4, 128))
    with th.no_grad():
        a = policy.evaluate_heads(policy.obs_to_tensor(seat)[0], th.zeros(4, 2), RNNStates(zero, zero), th.ones(4))
        b = policy.evaluate_heads(policy.obs_to_tensor(swapped)[0], th.zeros(4, 2), RNNStates(zero, zero), th.ones(4))
    assert th.equal(a.log_probs, b.log_probs) and not th.allclose(a.values, b.values)
    bank = PolicyBank([model], seed=0)
    _, _, _, values = bank.act(seat, np.zeros(4, dtype=np.int64), bank.initial_state(4), np.ones(4, bool),
                               return_extras=True)
    np.testing.assert_allclose(values, a.values.numpy(), atol=1e-5)


def test_an_agent_played_in_an_env_without_its_own_token_says_which_env_to_make():
    import gymnasium as gym
    from sb3_contrib import RecurrentPPO

    from sb3_foraging.agents.policy import ForagingLstmPolicy

    model = RecurrentPPO(ForagingLstmPolicy, gym.make("ScoreG-v0", own_message=True), n_steps=8, batch_size=8)
    obs, _ = gym.make("ScoreG-v0").reset(seed=0)  # the paper's observation: no own token
    with pytest.raises(ValueError, match=r"trained with own_message=True.*gym.make\('ScoreG-v0', own_message=True\)"):
        model.predict(obs)
