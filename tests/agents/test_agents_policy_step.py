"""PolicyBank.act is each partner's own one-step forward (ForagingLstmPolicy.step) over its rows:
logits, states, embeddings and values equal the policy's own, exactly, whatever the mix of
partners in the batch; and step is forward's trunk and heads, one time step at a time."""

import numpy as np
import pytest
import torch as th
from foraging_dummy import CueEnv
from sb3_contrib.common.recurrent.type_aliases import RNNStates

from sb3_foraging.agents import ForagingLstmPolicy, PolicyBank

M = 9


def policies(k=3, **kwargs):
    env = CueEnv()
    out = []
    for i in range(k):
        th.manual_seed(20 + i)
        policy = ForagingLstmPolicy(env.observation_space, env.action_space, lambda _: 1e-3, **kwargs)
        with th.no_grad():
            policy.action_net.weight.normal_(0, 0.5)
            if policy.autoregressive:
                policy.token_to_action.weight.normal_(0, 1.0)
        out.append(policy)
    out[k // 2].message_mix.fill_(0.3)  # the mixture is the policy's own, so the bank's too
    return out


def random_obs(m=M, seed=0):
    rng = np.random.default_rng(seed)
    return {"grid": rng.random((m, 2, 3, 3)).astype(np.float32), "position": rng.random((m, 2)).astype(np.float32),
            "message": rng.integers(0, 5, m).astype(np.int64)}


def own_steps(bank, pols, obs, ids, state, starts):
    """Each row through its own policy's step alone (one row at a time)."""
    tensors = bank._preprocess(obs)
    keep = th.as_tensor(1.0 - starts.astype(np.float32)).reshape(1, -1, 1)
    h, c = state[0] * keep, state[1] * keep
    rows = []
    with th.no_grad():
        for i, slot in enumerate(ids):
            row = {k: v[i : i + 1] for k, v in tensors.items()}
            rows.append(pols[slot].step(row, (h[:, i : i + 1], c[:, i : i + 1]), with_value=True))
    return rows


@pytest.mark.parametrize("kwargs", [{}, {"autoregressive": True}, {"features_extractor_kwargs": {"encoder": "none"}}])
def test_bank_rows_are_each_partners_own_step(kwargs):
    pols = policies(**kwargs)
    bank = PolicyBank(pols, seed=0)
    rng = np.random.default_rng(3)
    state = bank.initial_state(M)
    for t in range(4):
        obs = random_obs(seed=t)
        ids = rng.integers(0, 3, M) if t != 2 else np.full(M, 2)  # mixed partners, then one for every row
        starts = rng.random(M) < 0.3 if t else np.ones(M, bool)
        expected = own_steps(bank, pols, obs, ids, state, starts)
        actions, state, emb, log_prob, values = bank.act(obs, ids, state, starts, deterministic=True,
                                                         return_embeddings=True, return_extras=True)
        for i, own in enumerate(expected):
            th.testing.assert_close(state[0][:, i : i + 1], own.state[0], rtol=0, atol=1e-6)
            th.testing.assert_close(state[1][:, i : i + 1], own.state[1], rtol=0, atol=1e-6)
            np.testing.assert_allclose(emb[i], own.embedding[0].numpy(), rtol=0, atol=1e-6)
            np.testing.assert_allclose(values[i], own.value[0].item(), rtol=0, atol=1e-5)
            n_actions = pols[0].head_sizes[0]
            token = int(own.logits[0, n_actions:].argmax())
            action_logits = own.logits[0, :n_actions]
            if pols[0].autoregressive:
                action_logits = action_logits + pols[ids[i]].token_shift(th.tensor([token]))[0]
            assert actions[i].tolist() == [int(action_logits.argmax()), token]
            joint = (th.log_softmax(action_logits, 0)[actions[i, 0]] + th.log_softmax(own.logits[0, n_actions:], 0)[token])
            np.testing.assert_allclose(log_prob[i], joint.item(), rtol=0, atol=1e-5)


def test_step_is_forward_one_time_step_at_a_time():
    """The stock forward (nn.LSTM over the sequence, SB3 preprocessing) and step (one fused cell per
    step, message ids) give the same values and action log-probabilities along an episode."""
    policy = policies(1)[0]
    bank = PolicyBank([policy])
    obs_seq = [random_obs(4, seed=t) for t in range(3)]
    state = policy.initial_state(4)
    rnn = RNNStates(state, state)
    starts = th.ones(4)
    with th.no_grad():
        for obs in obs_seq:
            torch_obs = {k: th.as_tensor(v) for k, v in obs.items()}
            actions, values, log_prob, rnn = policy.forward(torch_obs, rnn, starts, deterministic=True)
            step = policy.step(bank._preprocess(obs), state, with_value=True)
            state = step.state
            th.testing.assert_close(step.state[0], rnn.pi[0], rtol=0, atol=1e-6)
            th.testing.assert_close(step.value, values.flatten(), rtol=0, atol=1e-5)
            n_actions = policy.head_sizes[0]
            chosen = [step.logits[:, :n_actions].argmax(1), step.logits[:, n_actions:].argmax(1)]
            assert th.equal(th.stack(chosen, 1), actions.long())
            own = (th.log_softmax(step.logits[:, :n_actions], 1).gather(1, chosen[0][:, None])
                   + th.log_softmax(step.logits[:, n_actions:], 1).gather(1, chosen[1][:, None])).flatten()
            th.testing.assert_close(own, log_prob, rtol=0, atol=1e-5)
            starts = th.zeros(4)
