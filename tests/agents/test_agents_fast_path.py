"""The fast training path equals the stock one: minibatches, gradients, one train() call."""

import copy
import io

import numpy as np
import pytest
import torch as th
from foraging_dummy import CueEnv
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.buffers import RecurrentDictRolloutBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from sb3_foraging.agents import FastRecurrentDictRolloutBuffer, ForagingRPPO
from sb3_foraging.agents.buffer import padded_layout

N_ENVS, N_STEPS = 8, 16


def fill(model):
    """Collect one rollout into the model's buffer (no training)."""
    if model._last_obs is None:
        model._setup_learn(10**6, None)
    _, callback = model._setup_learn(10**6, None, reset_num_timesteps=False)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    model._update_current_progress_remaining(model.num_timesteps, 10**6)


def make_model(seed=0, **kwargs):
    env = make_vec_env(CueEnv, n_envs=N_ENVS, seed=seed)
    params = dict(n_steps=N_STEPS, batch_size=32, n_epochs=2, learning_rate=1e-3, clip_range_vf=0.1, seed=seed)
    params.update(kwargs)
    return ForagingRPPO("ForagingLstmPolicy", env, **params)


def as_stock(buffer):
    stock = copy.deepcopy(buffer)
    stock.__class__ = RecurrentDictRolloutBuffer
    return stock


def test_padded_layout_known_answer():
    seq_start = np.array([1, 0, 0, 1, 1, 0], dtype=bool)
    heads, dest, n_seq, max_len = padded_layout(seq_start)
    assert heads.tolist() == [0, 3, 4] and (n_seq, max_len) == (3, 3)
    assert dest.tolist() == [0, 1, 2, 3, 6, 7]


def test_model_uses_fast_buffer():
    model = make_model()
    assert type(model.rollout_buffer) is FastRecurrentDictRolloutBuffer
    assert model.ent_coef == 1.0


@pytest.mark.parametrize("batch_size", [32, 50, None])
def test_minibatches_equal_stock(batch_size):
    model = make_model(compact_minibatches=False)
    fill(model)
    fast, stock = model.rollout_buffer, as_stock(model.rollout_buffer)
    assert not fast.compact
    assert fast.episode_starts.sum() > N_ENVS  # episode starts inside the rollout
    for seed in (0, 1):
        np.random.seed(seed)
        fast_batches = list(fast.get(batch_size))
        np.random.seed(seed)
        stock_batches = list(stock.get(batch_size))
        assert len(fast_batches) == len(stock_batches)
        for a, b in zip(fast_batches, stock_batches, strict=True):
            for key in b.observations:
                assert a.observations[key].dtype == b.observations[key].dtype
                assert th.equal(a.observations[key], b.observations[key]), key
            for name in ("actions", "old_values", "old_log_prob", "advantages", "returns", "episode_starts", "mask"):
                x, y = getattr(a, name), getattr(b, name)
                assert x.dtype == y.dtype and th.equal(x, y), name
            for x, y in zip(a.lstm_states.pi + a.lstm_states.vf, b.lstm_states.pi + b.lstm_states.vf, strict=True):
                assert th.equal(x, y)
    # the stock _get_samples signature gives the stock answer too
    env_change = np.zeros((N_STEPS, N_ENVS))
    env_change[0] = 1.0
    env_change = stock.swap_and_flatten(env_change)
    inds = np.arange(20, 70)
    a, b = fast._get_samples(inds, env_change), stock._get_samples(inds, env_change)
    assert th.equal(a.observations["grid"], b.observations["grid"]) and th.equal(a.mask, b.mask)


def test_compact_minibatches_are_stock_ones_without_padding():
    model = make_model()
    fill(model)
    fast, stock = model.rollout_buffer, as_stock(model.rollout_buffer)
    assert fast.compact
    np.random.seed(4)
    fast_batches = list(fast.get(50))
    np.random.seed(4)
    stock_batches = list(stock.get(50))
    for a, b in zip(fast_batches, stock_batches, strict=True):
        real = b.mask > 0
        assert a.mask.shape == (int(real.sum()),) and bool((a.mask == 1).all())
        for key in b.observations:
            assert th.equal(a.observations[key], b.observations[key][real])
        for name in ("actions", "old_values", "old_log_prob", "advantages", "returns", "episode_starts"):
            assert th.equal(getattr(a, name), getattr(b, name)[real]), name
        for x, y in zip(a.lstm_states.pi + a.lstm_states.vf, b.lstm_states.pi + b.lstm_states.vf, strict=True):
            assert th.equal(x, y)
        layout = a.episode_starts.sequence_layout
        assert (layout.n_seq, layout.max_len) == b.lstm_states.pi[0].shape[1:2] + (len(b.mask) // layout.n_seq,)
        assert th.equal(th.nonzero(real).flatten(), layout.dest)  # rows land where the stock padding put them


def clone_as_stock(model):
    """Plain RecurrentPPO with the same weights, optimizer state, progress and buffer contents."""
    stream = io.BytesIO()
    model.save(stream)
    stream.seek(0)
    stock = RecurrentPPO.load(stream, device="cpu")
    stock.policy.optimizer.load_state_dict(copy.deepcopy(model.policy.optimizer.state_dict()))
    stock.policy.fast_lstm = False
    stock.rollout_buffer = as_stock(model.rollout_buffer)
    stock._current_progress_remaining = model._current_progress_remaining
    stock.set_logger(configure(None, [""]))
    return stock


def minibatch_loss(policy, data):
    values, log_prob, entropy = policy.evaluate_actions(data.observations, data.actions, data.lstm_states, data.episode_starts)
    mask = data.mask > 1e-8
    return (-(log_prob * data.advantages)[mask].mean() + ((values.flatten() - data.returns) ** 2)[mask].mean() - entropy[mask].mean())


@pytest.mark.parametrize("compact", [False, True])
def test_gradients_equal_stock(compact):
    model = make_model(batch_size=64, compact_minibatches=compact)
    fill(model)
    stock = clone_as_stock(model)
    np.random.seed(3)
    fast_data = next(model.rollout_buffer.get(64))
    np.random.seed(3)
    stock_data = next(stock.rollout_buffer.get(64))
    assert th.any(stock_data.episode_starts.reshape(stock_data.lstm_states.pi[0].shape[1], -1)[:, 0] > 0)
    grads = []
    for m, data in ((model, fast_data), (stock, stock_data)):
        m.policy.optimizer.zero_grad()
        minibatch_loss(m.policy, data).backward()
        grads.append([p.grad.clone() for p in m.policy.parameters()])
    for g_fast, g_stock in zip(*grads, strict=True):
        th.testing.assert_close(g_fast, g_stock, atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize("compact", [False, True])
def test_one_train_call_equals_stock(compact):
    model = make_model(compact_minibatches=compact)
    fill(model)
    model.train()  # non-trivial Adam state first
    fill(model)
    stock = clone_as_stock(model)
    for m in (model, stock):
        np.random.seed(7)
        m.train()
    logged_fast, logged_stock = model.logger.name_to_value, stock.logger.name_to_value
    for key in ("train/policy_gradient_loss", "train/value_loss", "train/entropy_loss", "train/approx_kl", "train/loss"):
        assert np.isclose(logged_fast[key], logged_stock[key], rtol=1e-4, atol=1e-7), key
    assert logged_fast["train/clip_fraction"] == pytest.approx(logged_stock["train/clip_fraction"], abs=1e-3)
    for (name, p_fast), p_stock in zip(model.policy.named_parameters(), stock.policy.parameters(), strict=True):
        th.testing.assert_close(p_fast, p_stock, atol=1e-5, rtol=1e-4, msg=name)
    # per-head entropies are logged over real rows, weighted entropy matches the loss term
    a, m = logged_fast["train/action_entropy"], logged_fast["train/message_entropy"]
    assert 0 < a <= np.log(5) + 1e-6 and 0 < m <= np.log(4) + 1e-6
    assert np.isclose(-(0.01 * a + 0.002 * m), logged_fast["train/entropy_loss"], rtol=2e-2)


@pytest.mark.parametrize("optimizer_kwargs, expected", [
    (None, {"eps": 1e-5, "fused": True}),
    ({"eps": 1e-5}, {"eps": 1e-5, "fused": True}),  # the YAML entries' form
    ({"eps": 1e-8, "foreach": True}, {"eps": 1e-8, "foreach": True}),  # an explicit choice is kept
    ({"fused": False}, {"fused": False}),
])
def test_adam_is_fused_unless_asked_otherwise(optimizer_kwargs, expected):
    model = make_model(policy_kwargs=dict(optimizer_kwargs=optimizer_kwargs))
    group = model.policy.optimizer.param_groups[0]
    assert model.policy.optimizer_kwargs == expected
    assert bool(group["fused"]) == bool(expected.get("fused"))
    assert group["eps"] == expected.get("eps", 1e-8)
