"""PolicyBank: batched actions equal per-row policy calls, resets, refresh in place, embeddings."""

import numpy as np
import pytest
import torch as th
from foraging_dummy import CueEnv

from sb3_foraging.agents import ForagingLstmPolicy, PolicyBank

K, M = 3, 12


def policies(k=K, seed=0, **kwargs):
    env = CueEnv()
    out = []
    for i in range(k):
        th.manual_seed(seed + i)
        policy = ForagingLstmPolicy(env.observation_space, env.action_space, lambda _: 1e-3, **kwargs)
        with th.no_grad():  # heads far from uniform so argmax differs between policies
            policy.action_net.weight.normal_(0, 0.5)
        out.append(policy)
    return out


def random_obs(m=M, seed=0):
    space = CueEnv().observation_space
    rng = np.random.default_rng(seed)
    return {
        "grid": rng.random((m, *space["grid"].shape)).astype(np.float32),
        "position": rng.random((m, 2)).astype(np.float32),
        "message": rng.integers(0, space["message"].n, m).astype(np.int64),
    }


def per_row(pols, obs, ids, state, starts):
    actions, hs, cs = [], [], []
    for i, slot in enumerate(ids):
        row = {k: v[i : i + 1] for k, v in obs.items()}
        row_state = (state[0][:, i : i + 1].numpy(), state[1][:, i : i + 1].numpy())
        a, (h, c) = pols[slot].predict(row, state=row_state, episode_start=starts[i : i + 1], deterministic=True)
        actions.append(a[0])
        hs.append(h)
        cs.append(c)
    return np.array(actions), (np.concatenate(hs, axis=1), np.concatenate(cs, axis=1))


@pytest.mark.parametrize("encoder", ["paper", "none"])
def test_batched_equals_per_row_over_steps(encoder):
    pols = policies(features_extractor_kwargs=dict(encoder=encoder))
    bank = PolicyBank(pols)
    rng = np.random.default_rng(1)
    ids = rng.integers(0, K, M)
    state = bank.initial_state(M)
    starts = np.ones(M, bool)
    for step in range(5):
        obs = random_obs(seed=step)
        expected, (h_ref, c_ref) = per_row(pols, obs, ids, state, starts)
        actions, state = bank.act(obs, ids, state, starts, deterministic=True)
        assert actions.dtype == np.int64 and actions.shape == (M, 2)
        assert np.array_equal(actions, expected)
        np.testing.assert_allclose(state[0].numpy(), h_ref, atol=1e-6)
        np.testing.assert_allclose(state[1].numpy(), c_ref, atol=1e-6)
        starts = rng.random(M) < 0.3
    assert len(set(map(tuple, actions))) > 1


def test_episode_start_resets_state():
    bank = PolicyBank(policies(1))
    obs = random_obs(4)
    ids = np.zeros(4, int)
    noisy = (th.randn(1, 4, 128), th.randn(1, 4, 128))
    starts = np.array([True, False, True, False])
    _, (h, c) = bank.act(obs, ids, noisy, starts, deterministic=True)
    _, (h0, c0) = bank.act(obs, ids, bank.initial_state(4), np.zeros(4, bool), deterministic=True)
    th.testing.assert_close(h[:, starts], h0[:, starts], atol=0, rtol=0)
    assert not th.allclose(h[:, ~starts], h0[:, ~starts])


def test_one_forward_per_distinct_policy():
    bank = PolicyBank(policies())
    calls = {i: 0 for i in range(K)}
    for i, p in enumerate(bank.policies):
        p.features_extractor.grid_net.register_forward_hook(lambda *a, i=i: calls.__setitem__(i, calls[i] + 1))
    ids = np.array([0, 2, 2, 0, 0, 2] * 2)
    bank.act(random_obs(), ids, bank.initial_state(M), np.ones(M, bool))
    assert calls == {0: 1, 1: 0, 2: 1}


def test_refresh_copies_in_place():
    pols = policies()
    bank = PolicyBank(pols)
    assert all(not p.requires_grad for q in bank.policies for p in q.parameters())
    pointers = [p.data_ptr() for p in bank.policies[1].parameters()]
    obs, ids, starts = random_obs(), np.full(M, 1), np.ones(M, bool)
    before, _ = bank.act(obs, ids, bank.initial_state(M), starts, deterministic=True)
    with th.no_grad():
        pols[1].action_net.bias[:5] = th.tensor([0.0, 0.0, 0.0, 50.0, 0.0])
    stale, _ = bank.act(obs, ids, bank.initial_state(M), starts, deterministic=True)
    assert np.array_equal(before, stale)  # frozen copy: unchanged until refresh
    bank.refresh(pols)
    after, _ = bank.act(obs, ids, bank.initial_state(M), starts, deterministic=True)
    assert (after[:, 0] == 3).all()
    assert pointers == [p.data_ptr() for p in bank.policies[1].parameters()]
    bank.refresh({1: pols[0]})
    assert th.equal(bank.policies[1].action_net.bias, pols[0].action_net.bias)
    with pytest.raises(ValueError, match="bank of 3"):
        bank.refresh(pols[:2])


def test_embeddings_and_sampling():
    pols = policies()
    bank = PolicyBank(pols, seed=5)
    obs, ids = random_obs(), np.arange(M) % K
    _, _, emb = bank.act(obs, ids, bank.initial_state(M), np.ones(M, bool), return_embeddings=True)
    assert emb.shape == (M, 16)
    for i in range(M):
        ref = pols[ids[i]].features_extractor.message_embedding.weight[obs["message"][i]]
        np.testing.assert_allclose(emb[i], ref.detach().numpy(), atol=1e-6)
    bank.seed(9)
    a1, _ = bank.act(obs, ids, bank.initial_state(M), np.ones(M, bool))
    bank.seed(9)
    a2, _ = bank.act(obs, ids, bank.initial_state(M), np.ones(M, bool))
    assert np.array_equal(a1, a2)
    assert ((a1[:, 0] >= 0) & (a1[:, 0] < 5) & (a1[:, 1] >= 0) & (a1[:, 1] < 4)).all()


def test_bad_inputs():
    bank = PolicyBank(policies(2))
    with pytest.raises(ValueError, match="policy_ids"):
        bank.act(random_obs(), np.full(M, 2), bank.initial_state(M), np.ones(M, bool))
    with pytest.raises(ValueError, match="state"):
        bank.act(random_obs(), np.zeros(M, int), bank.initial_state(M - 1), np.ones(M, bool))
    with pytest.raises(ValueError, match="policies"):
        PolicyBank([])


def test_sampling_follows_the_policy_distribution():
    pols = policies(2)
    probs = [np.array([0.1, 0.2, 0.3, 0.4, 0.0]), np.array([0.7, 0.1, 0.1, 0.1])]
    with th.no_grad():
        for p in pols:
            p.action_net.weight.zero_()
        pols[1].action_net.bias.copy_(th.as_tensor(np.log(np.concatenate(probs) + 1e-12), dtype=th.float32))
        pols[0].action_net.bias.zero_()  # uniform heads
    bank = PolicyBank(pols, seed=0)
    m = 4000
    ids = np.arange(m) % 2
    actions, _ = bank.act(random_obs(m), ids, bank.initial_state(m), np.ones(m, bool))
    for head, p in enumerate(probs):
        freq = np.bincount(actions[ids == 1, head], minlength=len(p)) / (m // 2)
        np.testing.assert_allclose(freq, p, atol=0.045)
        uniform = np.bincount(actions[ids == 0, head], minlength=len(p)) / (m // 2)
        np.testing.assert_allclose(uniform, np.full(len(p), 1 / len(p)), atol=0.045)


@pytest.mark.parametrize("encoder", ["paper", "none"])
def test_embed_messages_maps_tokens_through_each_policy_table_one_call_per_policy(encoder):
    pols = policies(features_extractor_kwargs=dict(encoder=encoder))
    bank = PolicyBank(pols)
    rng = np.random.default_rng(3)
    n = 50
    tokens, ids = rng.integers(0, bank.n_messages, n), rng.integers(0, K, n)
    obs = random_obs()
    obs["message"] = tokens[:M]
    _, _, read = bank.act(obs, ids[:M], bank.initial_state(M), np.ones(M, bool), return_embeddings=True)
    calls = []
    for slot, policy in enumerate(bank.policies):
        extractor = policy.features_extractor
        lookup = extractor.message_embedding_of
        extractor.message_embedding_of = lambda m, lookup=lookup, slot=slot: (calls.append((slot, m.shape[0])),
                                                                             lookup(m))[1]
    emb = bank.embed_messages(tokens, ids)
    assert emb.dtype == np.float32 and emb.shape == (n, bank.embed_dim)
    assert sorted(c[0] for c in calls) == sorted(set(ids.tolist())) and sum(c[1] for c in calls) == n
    for i in range(n):
        if encoder == "paper":
            ref = pols[ids[i]].features_extractor.message_embedding.weight[tokens[i]].detach().numpy()
        else:
            ref = np.eye(bank.n_messages, dtype=np.float32)[tokens[i]]
        np.testing.assert_allclose(emb[i], ref, atol=1e-6)
    np.testing.assert_allclose(emb[:M], read, atol=1e-6)  # what each policy computes when it reads the token
    assert bank.embed_messages(np.zeros(0, np.int64), np.zeros(0, np.int64)).shape == (0, bank.embed_dim)
    with pytest.raises(ValueError, match="tokens must lie"):
        bank.embed_messages([bank.n_messages], [0])
    with pytest.raises(ValueError, match="policy_ids must lie"):
        bank.embed_messages([0], [K])
    with pytest.raises(ValueError, match="rows"):
        bank.embed_messages([0, 1], [0])
