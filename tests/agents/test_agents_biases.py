"""Opt-in communication biases (Eccles et al. 2019): off = bit for bit the old loss; on = right direction."""

import math

import numpy as np
import pytest
import torch as th
from foraging_dummy import CueEnv
from gymnasium import spaces
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.type_aliases import RNNStates
from stable_baselines3.common.env_util import make_vec_env

from sb3_foraging.agents import ForagingLstmPolicy, ForagingRPPO
from sb3_foraging.agents.biases import BiasConfig, pop_bias_stats, positive_signalling_loss, total_variation

VOCAB, N_ACTIONS = 4, 5


def make_policy(**kwargs):
    obs_space = spaces.Dict({"grid": spaces.Box(0, 1, (2, 3, 3), np.float32),
                             "position": spaces.Box(0, 1, (2,), np.float32), "message": spaces.Discrete(VOCAB + 1)})
    th.manual_seed(0)
    return ForagingLstmPolicy(obs_space, spaces.MultiDiscrete([N_ACTIONS, VOCAB]), lambda _: 1e-3, **kwargs)


def minibatch(n_seq=4, length=6, seed=0):
    """A buffer-style minibatch: float message ids, sequences of ``length`` rows, starts at heads."""
    rng = np.random.default_rng(seed)
    rows = n_seq * length
    obs = {
        "grid": th.as_tensor(rng.random((rows, 2, 3, 3)), dtype=th.float32),
        "position": th.as_tensor(rng.random((rows, 2)), dtype=th.float32),
        "message": th.as_tensor(rng.integers(0, VOCAB + 1, (rows, 1)), dtype=th.float32),
    }
    actions = th.as_tensor(np.stack([rng.integers(0, N_ACTIONS, rows), rng.integers(0, VOCAB, rows)], 1),
                           dtype=th.float32)
    h = th.as_tensor(rng.standard_normal((1, n_seq, 128)) * 0.1, dtype=th.float32)
    starts = th.zeros(rows)
    starts[::length] = 1.0
    return obs, actions, RNNStates((h, h.clone()), (h, h.clone())), starts


def test_bias_config_validation_and_defaults():
    assert not BiasConfig().active and BiasConfig(positive_listening_coef=0.1).active
    assert BiasConfig().target_entropy(4) == pytest.approx(0.5 * math.log(4))  # paper: half the maximum
    assert BiasConfig(positive_signalling_target_entropy=0.3).target_entropy(4) == 0.3
    for bad in (-0.1, float("nan"), "x", True):
        with pytest.raises(ValueError, match="positive_signalling_coef"):
            make_policy(positive_signalling_coef=bad)
    with pytest.raises(ValueError, match="positive_listening_coef"):
        BiasConfig(positive_listening_coef=-1)


def test_zero_coefficients_leave_the_loss_unchanged_bit_for_bit():
    obs, actions, states, starts = minibatch()
    plain = make_policy()
    values, log_prob, returned = plain.evaluate_actions(obs, actions, states, starts)
    reference = plain.weighted_entropy(plain.evaluate_heads(obs, actions, states, starts).entropies)
    assert th.equal(returned.detach(), reference)
    # explicit zeros = no kwargs, in the policy and through whole training runs
    assert make_policy(positive_signalling_coef=0.0, positive_listening_coef=0.0).biases == plain.biases
    weights = []
    for kwargs in ({}, dict(positive_signalling_coef=0.0, positive_listening_coef=0.0)):
        env = make_vec_env(CueEnv, n_envs=2, seed=0)
        model = ForagingRPPO("ForagingLstmPolicy", env, n_steps=16, batch_size=16, n_epochs=2, seed=0,
                             policy_kwargs=kwargs)
        model.learn(64)
        weights.append(model.policy.state_dict())
    assert all(th.equal(weights[0][k], weights[1][k]) for k in weights[0])


def test_biased_path_keeps_values_and_log_probs_and_subtracts_the_bias():
    obs, actions, states, starts = minibatch()
    plain = make_policy()
    biased = make_policy(positive_signalling_coef=0.2, positive_listening_coef=0.3)
    biased.load_state_dict(plain.state_dict())
    v0, lp0, e0 = plain.evaluate_actions(obs, actions, states, starts)
    v1, lp1, e1 = biased.evaluate_actions(obs, actions, states, starts)
    assert th.equal(v0, v1) and th.equal(lp0, lp1)
    assert not th.allclose(e0, e1)
    stats = pop_bias_stats(biased)
    assert set(stats) == {"positive_signalling_loss", "average_message_entropy", "positive_listening_tv"}
    assert pop_bias_stats(biased) == {}  # reset after reading


def test_positive_signalling_formula_on_a_hand_case():
    probs = th.tensor([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])  # deterministic, different tokens
    ent = th.zeros(2)
    loss, mean_entropy = positive_signalling_loss(probs, ent, coef=2.0, target_entropy=0.5, target_coef=3.0)
    assert mean_entropy.item() == pytest.approx(math.log(2))  # average policy: half/half
    assert loss.tolist() == pytest.approx([2.0 * (3.0 * 0.25 - math.log(2))] * 2)


def test_positive_signalling_gradient_raises_the_speakers_information():
    """Descending L_ps: the average message policy spreads out, each state's entropy goes to the target."""
    th.manual_seed(1)
    logits = th.randn(16, VOCAB)
    logits[:, 0] += 2.0  # every state says mostly token 0: little information
    logits.requires_grad_()
    optimizer = th.optim.SGD([logits], lr=0.5)
    target = 0.5 * math.log(VOCAB)

    def quantities():
        probs = th.softmax(logits, 1)
        per_state = -(probs * probs.log()).sum(1)
        average = probs.mean(0)
        return -(average * average.log()).sum(), per_state

    h_bar0, per0 = (q.detach() for q in quantities())
    for _ in range(300):
        probs = th.softmax(logits, 1)
        loss, _ = positive_signalling_loss(probs, -(probs * probs.log()).sum(1), 1.0, target, 3.0)
        optimizer.zero_grad()
        loss.mean().backward()
        optimizer.step()
    h_bar, per = (q.detach() for q in quantities())
    assert h_bar > h_bar0 + 0.25  # 0.90 -> 1.22 nats
    assert (per - target).abs().mean() < (per0 - target).abs().mean()
    # H(average) - mean H(state) is I(message; state) for equally likely states: 0.12 -> 0.46 nats
    assert (h_bar - per.mean()) > (h_bar0 - per0.mean()) + 0.25


def test_positive_listening_gradient_makes_the_action_depend_on_the_message():
    obs, actions, states, starts = minibatch(seed=2)
    policy = make_policy(positive_listening_coef=1.0, action_ent_coef=0.0, message_ent_coef=0.0)  # entropy out = -bias
    silent = dict(obs, message=th.full_like(obs["message"], VOCAB))

    def tv():
        with th.no_grad():  # SB3 reuses one distribution object per policy: take the probs at once
            real = policy.get_distribution(obs, states.pi, starts)[0].distribution[0].probs
            none = policy.get_distribution(silent, states.pi, starts)[0].distribution[0].probs
            return total_variation(real, none).mean().item()

    before = tv()
    optimizer = th.optim.Adam(policy.parameters(), lr=3e-3)
    for _ in range(30):
        _, _, returned = policy.evaluate_actions(obs, actions, states, starts)
        bias_loss = -returned.mean()  # = mean(-coef * TV): SB3's loss term -mean(entropy)
        optimizer.zero_grad()
        bias_loss.backward()
        optimizer.step()
    assert tv() > before + 0.05
    # the gradient is that of -coef * TV(pi(real messages), stop_gradient(pi(no messages)))
    policy.zero_grad()
    _, _, returned = policy.evaluate_actions(obs, actions, states, starts)
    (-returned.mean()).backward()
    got = {k: p.grad.clone() for k, p in policy.named_parameters() if p.grad is not None}
    policy.zero_grad()
    with th.no_grad():
        none = policy.get_distribution(silent, states.pi, starts)[0].distribution[0].probs.clone()
    real = policy.get_distribution(obs, states.pi, starts)[0].distribution[0].probs
    (-total_variation(real, none)).mean().backward()
    for name, param in policy.named_parameters():
        if name in got:
            assert th.allclose(got[name], param.grad, atol=1e-6), name


def test_biased_training_runs_saves_and_reloads_the_coefficients(tmp_path):
    env = make_vec_env(CueEnv, n_envs=2, seed=0)
    kwargs = dict(positive_signalling_coef=0.01, positive_listening_coef=0.02, positive_signalling_target_entropy=0.4)
    model = ForagingRPPO("ForagingLstmPolicy", env, n_steps=16, batch_size=16, n_epochs=1, seed=0, policy_kwargs=kwargs)
    model.learn(32)
    assert pop_bias_stats(model.policy)["positive_listening_tv"] >= 0.0
    model.save(tmp_path / "biased.zip")
    loaded = RecurrentPPO.load(tmp_path / "biased.zip", device="cpu")
    assert loaded.policy.biases == BiasConfig(0.01, 0.02, 0.4, 3.0)
