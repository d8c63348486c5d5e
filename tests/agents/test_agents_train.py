"""ForagingRPPO.train written here: per-head clipping, bf16 precision, logging, zips.

(The joint-clipping update equal to stock RecurrentPPO's is tested in test_agents_fast_path.py.)
"""

import io
import math

import numpy as np
import pytest
import torch as th
from foraging_dummy import CueEnv
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.env_util import make_vec_env

from sb3_foraging.agents import ForagingRPPO
from sb3_foraging.agents.bank import PolicyBank
from sb3_foraging.agents.precision import bf16_supported

needs_bf16 = pytest.mark.skipif(not bf16_supported(), reason="this CPU has no native bf16")


def make_model(**kwargs):
    params = dict(n_steps=16, batch_size=32, n_epochs=2, learning_rate=1e-3, seed=0)
    params.update(kwargs)
    return ForagingRPPO("ForagingLstmPolicy", make_vec_env(CueEnv, n_envs=4, seed=0), **params)


def fill(model):
    _, callback = model._setup_learn(10**6, None)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)


def one_minibatch(model, message_ratio):
    """A minibatch with exact old per-head log-probs, the message head's shifted so r_m = message_ratio."""
    fill(model)
    model._store_old_head_log_probs(model.rollout_buffer)
    data = next(model.rollout_buffer.get(model.batch_size, shuffle=False))
    old = data.old_head_log_prob.clone()
    old[:, 1] -= math.log(message_ratio)
    return data._replace(old_head_log_prob=old, advantages=th.ones_like(data.advantages))


def test_old_head_log_probs_sum_to_the_stored_joint_ones():
    model = make_model()
    fill(model)
    model._store_old_head_log_probs(model.rollout_buffer)
    for data in model.rollout_buffer.get(32):
        th.testing.assert_close(data.old_head_log_prob.sum(dim=1), data.old_log_prob, atol=2e-5, rtol=0)


@pytest.mark.parametrize("per_head", [True, False])
def test_only_the_head_outside_the_clip_range_is_clipped(per_head):
    """r_a = 1, r_m = 1.5, advantage 1, clip 0.1: per head J = 1 + 1.1; joint J = min(1.5, 1.1)."""
    model = make_model(clip_per_head=per_head, normalize_advantage=False, clip_range=0.1,
                       policy_kwargs=dict(action_ent_coef=0.0, message_ent_coef=0.0))
    data = one_minibatch(model, message_ratio=1.5)
    loss, policy_loss, *_, clip_fraction, _ = model._minibatch_loss(data, 0.1, None)
    if per_head:
        assert policy_loss.item() == pytest.approx(-(1.0 + 1.1), abs=1e-4)
        assert clip_fraction.tolist() == pytest.approx([0.0, 1.0])
    else:
        assert policy_loss.item() == pytest.approx(-1.1, abs=1e-4)
        assert clip_fraction.tolist() == pytest.approx([1.0])
    model.policy.optimizer.zero_grad()
    policy_loss.backward()
    grad = model.policy.action_net.weight.grad
    n_actions = model.policy.head_sizes[0]
    action_rows, message_rows = grad[:n_actions].abs().sum().item(), grad[n_actions:].abs().sum().item()
    if per_head:  # the clipped message term has no gradient, the action term keeps its own
        assert message_rows == 0.0 and action_rows > 0.0
    else:  # the joint ratio is clipped: neither head moves
        assert message_rows == 0.0 and action_rows == 0.0


def test_per_head_training_runs_logs_and_saves_as_a_plain_zip():
    model = make_model(clip_per_head=True)
    model.learn(128)
    logged = model.logger.name_to_value
    for key in ("train/clip_fraction_action", "train/clip_fraction_message", "train/action_entropy", "train/loss"):
        assert np.isfinite(logged[key]), key
    stream = io.BytesIO()
    model.save(stream)
    stream.seek(0)
    loaded = RecurrentPPO.load(stream)
    assert loaded.clip_per_head is True
    reloaded = ForagingRPPO.load(io.BytesIO(stream.getvalue()), env=model.env)
    reloaded.learn(64)


def test_bad_settings_name_the_value():
    with pytest.raises(ValueError, match="precision"):
        make_model(precision="fp16")
    with pytest.raises(ValueError, match="clip_per_head"):
        make_model(clip_per_head="yes")


@needs_bf16
def test_bf16_first_epoch_ratio_is_one_and_weights_stay_fp32():
    model = make_model(precision="bf16", learning_rate=3e-3)
    model.learn(256)  # leave the initial near-uniform policy
    fill(model)
    model._store_old_head_log_probs(model.rollout_buffer)
    with th.no_grad():
        for data in model.rollout_buffer.get(32):
            loss, *_ = model._minibatch_loss(data, 0.1, None)
            with model._autocast():
                out = model.policy.evaluate_heads(data.observations, data.actions, data.lstm_states, data.episode_starts)
            assert out.log_probs.dtype == th.float32 and out.values.dtype == th.float32 and loss.dtype == th.float32
            ratio = th.exp(out.log_probs.sum(1) - data.old_head_log_prob.sum(1))
            assert (ratio - 1).abs().max().item() < 1e-3
    assert all(p.dtype == th.float32 for p in model.policy.parameters())
    stream = io.BytesIO()
    model.save(stream)
    stream.seek(0)
    loaded = RecurrentPPO.load(stream)
    assert all(v.dtype == th.float32 for v in loaded.policy.state_dict().values())


@needs_bf16
def test_bank_runs_fp32_unless_asked_and_bf16_stays_close_to_it():
    models = [make_model(precision="bf16", seed=s) for s in (0, 1)]
    bank, bank32 = PolicyBank(models, seed=0, precision="bf16"), PolicyBank(models, seed=0)
    assert bank.precision == "bf16" and bank32.precision == "fp32"  # bf16 models, fp32 partners by default
    env = CueEnv()
    obs = [env.reset(seed=i)[0] for i in range(6)]
    batch = {k: np.stack([o[k] for o in obs]) for k in obs[0]}
    ids = np.array([0, 1, 0, 1, 0, 1])
    out16 = bank.act(batch, ids, bank.initial_state(6), np.ones(6, bool), return_extras=True)
    out32 = bank32.act(batch, ids, bank32.initial_state(6), np.ones(6, bool), return_extras=True)
    assert out16[2].dtype == np.float32
    np.testing.assert_allclose(out16[3], out32[3], atol=2e-2)


def test_no_bf16_falls_back_with_one_plain_line_per_process(monkeypatch, capsys):
    import sb3_foraging.agents.precision as precision

    monkeypatch.setattr(precision, "bf16_supported", lambda: False)
    monkeypatch.setattr(precision, "_fallback_reported", False)
    for _ in range(3):  # every agent asks; the process says it once
        assert precision.resolve_precision("bf16") == "fp32"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no native bf16" in err and "fp32" in err and "Warning" not in err


def test_message_mixture_is_the_uniform_mix_of_the_policy():
    model = make_model()
    policy = model.policy
    latent = th.randn(7, policy.lstm_output_dim)
    n_actions, vocab = policy.head_sizes
    plain = th.softmax(policy.action_net(latent)[:, n_actions:], dim=1)
    for w in (0.0, 0.3, 1.0):
        policy.message_mix.fill_(w)
        probs = th.softmax(policy.actor_logits(latent)[:, n_actions:], dim=1)
        th.testing.assert_close(probs, (1 - w) * plain + w / vocab, atol=1e-6, rtol=0)
        th.testing.assert_close(policy.actor_logits(latent)[:, :n_actions], policy.action_net(latent)[:, :n_actions])


def test_message_explore_anneals_over_its_steps_and_reaches_the_bank():
    model = make_model(message_explore=1.0, message_explore_steps=256)
    assert model.message_mix_now() == 1.0
    model.learn(128)
    assert model.message_mix_now() == pytest.approx(0.5) and float(model.policy.message_mix) == pytest.approx(0.5)
    assert model.logger.name_to_value["train/message_mix"] == pytest.approx(1.0 - 64 / 256)  # set before the 2nd update
    bank = PolicyBank([model], seed=0)
    assert float(bank.policies[0].message_mix) == pytest.approx(0.5)
    model.learn(256, reset_num_timesteps=False)
    assert model.message_mix_now() == 0.0
    with pytest.raises(ValueError, match="message_explore"):
        make_model(message_explore=1.5)


def test_the_learning_rate_switches_at_its_env_step_and_keeps_the_switch_in_the_zip(tmp_path):
    model = make_model(learning_rate=1e-3, learning_rate_after=2.5e-4, learning_rate_after_steps=128)
    model.learn(64)  # one rollout of 4 envs x 16 steps: updated at 64 env steps, before the switch
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)
    assert model.logger.name_to_value["train/learning_rate"] == pytest.approx(1e-3)
    model.learn(64, reset_num_timesteps=False)  # updated at 128: the switch
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(2.5e-4)
    assert model.logger.name_to_value["train/learning_rate"] == pytest.approx(2.5e-4)
    model.save(tmp_path / "agent.zip")
    loaded = ForagingRPPO.load(tmp_path / "agent.zip", env=make_vec_env(CueEnv, n_envs=4, seed=0))
    assert (loaded.learning_rate_after, loaded.learning_rate_after_steps) == (2.5e-4, 128)
    loaded.learn(64, reset_num_timesteps=False)
    assert loaded.policy.optimizer.param_groups[0]["lr"] == pytest.approx(2.5e-4)
    RecurrentPPO.load(tmp_path / "agent.zip")  # still a plain RecurrentPPO zip
    with pytest.raises(ValueError, match="learning_rate_after_steps"):
        make_model(learning_rate_after=2.5e-4)
    with pytest.raises(ValueError, match="learning_rate_after must be a number > 0, got 0"):
        make_model(learning_rate_after=0, learning_rate_after_steps=10)


def test_zip_without_message_mix_loads():
    model = make_model()
    state = {k: v for k, v in model.policy.state_dict().items() if k != "message_mix"}
    other = make_model(seed=1)
    other.policy.message_mix.fill_(0.7)
    other.policy.load_state_dict(state)
    assert float(other.policy.message_mix) == 0.0


def test_autoregressive_head_starts_as_the_paper_head_and_conditions_the_action_on_the_token():
    plain = make_model()
    ar = make_model(policy_kwargs=dict(autoregressive=True))
    state = {k: v for k, v in plain.policy.state_dict().items()}
    missing = ar.policy.load_state_dict(state, strict=False).missing_keys
    assert missing == ["token_to_action.weight"]
    fill(plain)
    data = next(plain.rollout_buffer.get(32, shuffle=False))
    args = (data.observations, data.actions, data.lstm_states, data.episode_starts)
    th.testing.assert_close(ar.policy.evaluate_heads(*args).log_probs, plain.policy.evaluate_heads(*args).log_probs)
    # a table that says "token k -> action k": log pi(a, m) = log phi(m) + log softmax(base + E[m])[a]
    with th.no_grad():
        ar.policy.token_to_action.weight.copy_(5.0 * th.eye(4, 5))
    out = ar.policy.evaluate_heads(*args)
    latent = ar.policy._latents(data.observations, data.lstm_states.pi, data.episode_starts)[0]
    logits = ar.policy.action_net(latent)
    tokens, acts = data.actions[:, 1].long(), data.actions[:, 0].long()
    expected_a = th.log_softmax(logits[:, :5] + 5.0 * th.eye(4, 5)[tokens], 1).gather(1, acts[:, None])[:, 0]
    expected_m = th.log_softmax(logits[:, 5:], 1).gather(1, tokens[:, None])[:, 0]
    th.testing.assert_close(out.log_probs, th.stack([expected_a, expected_m], 1), atol=1e-5, rtol=0)
    # sampled actions follow the sampled token; the bank samples the same way
    with th.no_grad():
        ar.policy.token_to_action.weight.copy_(50.0 * th.eye(4, 5))
    env = CueEnv()
    obs = [env.reset(seed=i)[0] for i in range(64)]
    batch = {k: np.stack([o[k] for o in obs]) for k in obs[0]}
    actions, _ = ar.predict(batch, state=None, episode_start=np.ones(64, bool))
    assert (actions[:, 0] == actions[:, 1]).all()
    bank = PolicyBank([ar], seed=0)
    acts, _, log_probs, _ = bank.act(batch, np.zeros(64, dtype=np.int64), bank.initial_state(64), np.ones(64, bool),
                                     return_extras=True)
    assert (acts[:, 0] == acts[:, 1]).all() and bank.autoregressive
    with th.no_grad():
        obs_t, _ = ar.policy.obs_to_tensor(batch)
        states = (th.zeros(1, 64, 128), th.zeros(1, 64, 128))
        from sb3_contrib.common.recurrent.type_aliases import RNNStates

        joint = ar.policy.evaluate_heads(obs_t, th.as_tensor(acts), RNNStates(states, states), th.ones(64)).log_probs.sum(1)
    np.testing.assert_allclose(log_probs, joint.numpy(), atol=1e-4)
    with pytest.raises(ValueError, match="autoregressive"):
        PolicyBank([ar, plain])


def test_autoregressive_zip_loads_with_plain_recurrent_ppo():
    model = make_model(policy_kwargs=dict(autoregressive=True))
    model.learn(128)
    stream = io.BytesIO()
    model.save(stream)
    stream.seek(0)
    loaded = RecurrentPPO.load(stream)
    assert loaded.policy.autoregressive
    th.testing.assert_close(loaded.policy.token_to_action.weight, model.policy.token_to_action.weight)
    obs, _ = CueEnv().reset(seed=0)
    action, _ = loaded.predict(obs)
    assert action.shape == (2,)
