"""ForagingLstmPolicy: architecture/init, weighted entropy, value gradient option, fast LSTM path."""

import math

import numpy as np
import pytest
import torch as th
from foraging_dummy import CueEnv
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from sb3_contrib.common.recurrent.type_aliases import RNNStates

from sb3_foraging.agents import ForagingLstmPolicy


def make_policy(**kwargs):
    env = CueEnv()
    return ForagingLstmPolicy(env.observation_space, env.action_space, lambda _: 1e-3, **kwargs)


def random_obs(policy, n, seed=0):
    rng = np.random.default_rng(seed)
    space = policy.observation_space
    return {
        "grid": th.as_tensor(rng.random((n, *space["grid"].shape), dtype=np.float32)),
        "position": th.as_tensor(rng.random((n, 2), dtype=np.float32)),
        "message": th.as_tensor(rng.integers(0, space["message"].n, (n, 1)).astype(np.float32)),
    }


def zero_states(policy, n):
    h, c = policy.initial_state(n)
    return RNNStates((h, c), (h.clone(), c.clone()))


def test_architecture_and_init():
    th.manual_seed(0)
    policy = make_policy()
    assert policy.lstm_actor.hidden_size == 128 and policy.lstm_actor.input_size == 36
    assert policy.lstm_critic is None and policy.shared_lstm
    assert policy.mlp_extractor.latent_dim_pi == 128 and policy.mlp_extractor.latent_dim_vf == 128
    assert policy.action_net.out_features == 5 + 4
    for name, p in policy.lstm_actor.named_parameters():
        if name.startswith("bias"):
            assert th.count_nonzero(p) == 0
        else:  # (4H, in): orthonormal columns, gain 1
            th.testing.assert_close(p.T @ p, th.eye(p.shape[1]), atol=1e-5, rtol=0)
    w = policy.action_net.weight  # orthogonal rows, gain 0.01
    th.testing.assert_close(w @ w.T, 1e-4 * th.eye(w.shape[0]), atol=1e-8, rtol=0)
    v = policy.value_net.weight
    assert math.isclose(float(v.detach().norm()), 1.0, rel_tol=1e-5)
    first = policy.features_extractor.grid_net[0].weight  # (256, 18): orthonormal columns * sqrt(2)
    th.testing.assert_close(first.T @ first, 2.0 * th.eye(first.shape[1]), atol=1e-4, rtol=0)


def test_shared_lstm_arguments_are_fixed():
    with pytest.raises(ValueError, match="shared"):
        make_policy(shared_lstm=False)
    with pytest.raises(ValueError, match="action_ent_coef"):
        make_policy(action_ent_coef=-1.0)
    env = CueEnv()
    from gymnasium import spaces

    with pytest.raises(ValueError, match="MultiDiscrete"):
        ForagingLstmPolicy(env.observation_space, spaces.Discrete(5), lambda _: 1e-3)


def test_weighted_entropy_hand_case():
    policy = make_policy(action_ent_coef=0.3, message_ent_coef=0.7)
    message_p = np.array([0.5, 0.25, 0.125, 0.125])
    with th.no_grad():
        policy.action_net.weight.zero_()
        policy.action_net.bias.copy_(th.as_tensor(np.concatenate([np.zeros(5), np.log(message_p)]), dtype=th.float32))
    n = 6
    actions = th.zeros((n, 2))
    obs, states = random_obs(policy, n), zero_states(policy, n)
    _, _, entropy = policy.evaluate_actions(obs, actions, states, th.zeros(n))
    h_action, h_message = math.log(5), 1.75 * math.log(2)
    th.testing.assert_close(entropy, th.full((n,), 0.3 * h_action + 0.7 * h_message), atol=1e-6, rtol=0)
    raw = policy.evaluate_heads(obs, actions, states, th.zeros(n)).entropies
    th.testing.assert_close(raw, th.tensor([[h_action, h_message]] * n, dtype=th.float32), atol=1e-6, rtol=0)


@pytest.mark.parametrize("value_grad", [True, False])
def test_value_gradient_reaches_lstm_only_when_asked(value_grad):
    th.manual_seed(1)
    policy = make_policy(value_grad_to_lstm=value_grad)
    n = 8
    values, _, _ = policy.evaluate_actions(random_obs(policy, n), th.zeros((n, 2)), zero_states(policy, n), th.zeros(n))
    policy.optimizer.zero_grad()
    values.sum().backward()  # the value loss alone
    lstm_grad = sum(float(p.grad.abs().sum()) for p in policy.lstm_actor.parameters() if p.grad is not None)
    ext_grad = sum(float(p.grad.abs().sum()) for p in policy.features_extractor.parameters() if p.grad is not None)
    assert float(policy.value_net.weight.grad.abs().sum()) > 0
    if value_grad:
        assert lstm_grad > 0 and ext_grad > 0
    else:
        assert lstm_grad == 0 and ext_grad == 0
    # the actor's loss reaches the LSTM in both modes
    policy.optimizer.zero_grad()
    _, log_prob, _ = policy.evaluate_actions(random_obs(policy, n), th.zeros((n, 2)), zero_states(policy, n), th.zeros(n))
    log_prob.sum().backward()
    assert sum(float(p.grad.abs().sum()) for p in policy.lstm_actor.parameters()) > 0


def count_lstm_calls(lstm):
    calls = []
    handle = lstm.register_forward_hook(lambda *args: calls.append(1))
    return calls, handle


def sequence_case(n_seq=6, length=7, starts_mid=False, seed=0):
    gen = th.Generator().manual_seed(seed)
    features = th.randn((n_seq * length, 36), generator=gen, requires_grad=True)
    states = (th.randn((1, n_seq, 128), generator=gen), th.randn((1, n_seq, 128), generator=gen))
    starts = th.zeros((n_seq, length))
    starts[::2, 0] = 1.0  # some sequences start an episode, others continue one
    if starts_mid:
        starts[1, 3] = 1.0
    return features, states, starts.flatten()


@pytest.mark.parametrize("starts_mid", [False, True])
def test_fast_process_sequence_equals_stock_loop(starts_mid):
    th.manual_seed(2)
    policy = make_policy()
    lstm = policy.lstm_actor
    features, states, starts = sequence_case(starts_mid=starts_mid)
    calls, handle = count_lstm_calls(lstm)
    out_fast, (h_fast, c_fast) = policy._process_sequence(features, states, starts, lstm)
    n_fast = len(calls)
    calls.clear()
    out_stock, (h_stock, c_stock) = RecurrentActorCriticPolicy._process_sequence(features, states, starts, lstm)
    n_stock = len(calls)
    handle.remove()
    assert out_fast.shape == out_stock.shape == (6 * 7, 128)
    th.testing.assert_close(out_fast, out_stock, atol=1e-6, rtol=0)
    th.testing.assert_close(h_fast, h_stock, atol=1e-6, rtol=0)
    th.testing.assert_close(c_fast, c_stock, atol=1e-6, rtol=0)
    assert n_stock == 7
    assert n_fast == (7 if starts_mid else 1)  # mid-sequence start -> stock loop fallback
    # gradients through both paths agree
    g_fast = th.autograd.grad(out_fast.square().sum(), features, retain_graph=True)[0]
    g_stock = th.autograd.grad(out_stock.square().sum(), features)[0]
    th.testing.assert_close(g_fast, g_stock, atol=1e-5, rtol=1e-5)


def test_fast_lstm_off_uses_stock_loop():
    policy = make_policy(fast_lstm=False)
    features, states, starts = sequence_case()
    calls, handle = count_lstm_calls(policy.lstm_actor)
    policy._process_sequence(features, states, starts, policy.lstm_actor)
    handle.remove()
    assert len(calls) == 7


def test_collection_step_resets_started_envs():
    """Length-1 sequences (rollout collection): rows with episode_start use a zero state."""
    th.manual_seed(3)
    policy = make_policy()
    n = 5
    features = th.randn((n, 36))
    states = (th.randn((1, n, 128)), th.randn((1, n, 128)))
    starts = th.tensor([1.0, 0.0, 1.0, 0.0, 0.0])
    out, _ = policy._process_sequence(features, states, starts, policy.lstm_actor)
    zero = (th.zeros((1, 1, 128)), th.zeros((1, 1, 128)))
    ref0, _ = policy.lstm_actor(features[:1].unsqueeze(0), zero)
    ref1, _ = policy.lstm_actor(features[1:2].unsqueeze(0), (states[0][:, 1:2], states[1][:, 1:2]))
    th.testing.assert_close(out[0], ref0[0, 0], atol=1e-6, rtol=0)
    th.testing.assert_close(out[1], ref1[0, 0], atol=1e-6, rtol=0)


def test_no_value_grad_equals_sb3_shared_lstm():
    """value_grad_to_lstm=False is exactly SB3's shared_lstm=True (same weights, same outputs/grads)."""
    from sb3_foraging.agents import ForagingExtractor

    th.manual_seed(4)
    ours = make_policy(value_grad_to_lstm=False)
    env = CueEnv()
    stock = RecurrentActorCriticPolicy(
        env.observation_space, env.action_space, lambda _: 1e-3, net_arch=[], features_extractor_class=ForagingExtractor,
        lstm_hidden_size=128, shared_lstm=True, enable_critic_lstm=False,
    )
    stock.load_state_dict({k: v for k, v in ours.state_dict().items() if k != "message_mix"})  # our one buffer
    n = 10
    obs, actions = random_obs(ours, n), th.tensor([[1.0, 2.0]] * n)
    starts = th.zeros(n)
    starts[0] = 1.0  # two sequences of 5; the first starts an episode
    results = []
    for policy in (ours, stock):
        th.manual_seed(5)
        states = RNNStates((th.randn(1, 2, 128), th.randn(1, 2, 128)), (th.randn(1, 2, 128), th.randn(1, 2, 128)))
        values, log_prob, _ = policy.evaluate_actions(obs, actions, states, starts)
        policy.optimizer.zero_grad()
        (values.square().sum() + log_prob.sum()).backward()
        results.append((values, log_prob, [p.grad.clone() for p in policy.parameters()]))
    th.testing.assert_close(results[0][0], results[1][0], atol=1e-6, rtol=0)
    th.testing.assert_close(results[0][1], results[1][1], atol=1e-6, rtol=0)
    for g_ours, g_stock in zip(results[0][2], results[1][2], strict=True):
        th.testing.assert_close(g_ours, g_stock, atol=1e-5, rtol=1e-5)
