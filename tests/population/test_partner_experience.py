"""Partner experience: frozen snapshots' steps recorded as fragments and trained on by their owners."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib import RecurrentPPO

from sb3_foraging.agents.buffer import balanced_batch_size, experience_buffer, fragment_gae
from sb3_foraging.agents.precision import bf16_supported
from sb3_foraging.population.experience import PartnerExperienceRecorder, gather_partner_experience
from sb3_foraging.population.experiment import ExperimentConfig, build_driver, load_entry
from sb3_foraging.population.vec_env import PartnerVecEnv

TINY = dict(n_envs=8, n_steps=16, batch_size=64, n_epochs=2, partner_experience=True)


def _marks(t, n):
    return np.array([10.0 * t + b for b in range(n)], dtype=np.float32)


def _step(rec, t, starts, pids, versions, dones, cut=False):
    """One recorded step of the copies; every field encodes (t, copy) so rows can be traced.

    ``cut=True`` also passes the next observations / state (marked ``t + 1``), what the env gives.
    """
    n = len(starts)
    marks = _marks(t, n)
    state = th.as_tensor(np.repeat(marks[None, :, None], 3, axis=2))  # (1 layer, n, hidden 3)
    extra = {}
    if cut:
        nxt = _marks(t + 1, n)
        extra = dict(next_obs={"grid": nxt[:, None], "message": np.arange(n)},
                     next_state=(th.as_tensor(np.repeat(nxt[None, :, None], 3, axis=2)),) * 2)
    rec.record({"grid": marks[:, None], "message": np.arange(n)}, np.stack([marks, marks], 1).astype(int),
               marks, marks + 0.5, (state, state), np.array(starts), np.array(pids), np.array(versions),
               marks - 0.5, np.array(dones), **extra)


def test_recorder_keeps_every_fragment_its_owner_can_still_use():
    rec = PartnerExperienceRecorder(2)
    v = [0, 7, 9]  # versions of partner ids 0, 1, 2
    # copy 0: episode already running when recording began: a fragment from its stored state, ends t=1
    # copy 1: partner 1 from t=0, ends t=2
    _step(rec, 0, [False, True], [1, 1], v, [False, False])
    _step(rec, 1, [False, False], [1, 1], v, [True, False])
    _step(rec, 2, [True, False], [2, 1], v, [False, True])
    # copy 0: partner 2 from t=2; its weights change at t=3 before anyone gathered t=2 (stale: dropped),
    # the rest of the episode (new weights) is a fragment of its own. copy 1: partner 1 from t=3
    v2 = [0, 7, 10]
    _step(rec, 3, [False, True], [2, 1], v2, [False, False])
    _step(rec, 4, [False, False], [2, 1], v2, [True, True])
    assert [f[:6] for f in rec.fragments] == [(0, 0, 1, 1, 7, True), (1, 0, 2, 1, 7, True),
                                              (0, 3, 4, 2, 10, True), (1, 3, 4, 1, 7, True)]
    assert rec.rows_recorded == 10 and rec.rows_dropped == 1
    (tail,) = rec.pop(2, 10)
    np.testing.assert_array_equal(tail["log_probs"], [30, 40])
    np.testing.assert_array_equal(tail["episode_starts"], [0, 0])  # no reset: the carried state is used
    np.testing.assert_array_equal(tail["sequence_starts"], [1, 0])
    assert tail["hidden"][0, 0, 0] == 30 and "cut_obs" not in tail
    (data,) = rec.pop(1, 7)
    np.testing.assert_array_equal(data["log_probs"], [0, 10, 1, 11, 21, 31, 41])
    np.testing.assert_array_equal(data["values"], np.array([0, 10, 1, 11, 21, 31, 41]) + 0.5)
    np.testing.assert_array_equal(data["rewards"], np.array([0, 10, 1, 11, 21, 31, 41]) - 0.5)
    np.testing.assert_array_equal(data["episode_starts"], [0, 0, 1, 0, 0, 1, 0])
    np.testing.assert_array_equal(data["sequence_starts"], [1, 0, 1, 0, 0, 1, 0])
    np.testing.assert_array_equal(data["fragment_lengths"], [2, 3, 2])
    assert data["fragment_done"].all()
    np.testing.assert_array_equal(data["origin"][:, 1:], [[0, 0], [0, 1], [1, 0], [1, 1], [1, 2], [1, 3], [1, 4]])
    assert data["hidden"].shape == (7, 1, 3) and data["hidden"][5, 0, 0] == 31
    np.testing.assert_array_equal(data["obs"]["grid"][:, 0], [0, 10, 1, 11, 21, 31, 41])
    assert rec.fragments == [] and rec.n_steps_held == 0  # nothing open or pending: all steps forgotten
    assert rec.rows_kept == 9 and rec.rows_kept + rec.rows_dropped == rec.rows_recorded


def test_gathering_cuts_open_fragments_with_their_bootstrap_state():
    rec = PartnerExperienceRecorder(2)
    _step(rec, 0, [True, True], [1, 2], [0, 3, 5], [False, False], cut=True)
    _step(rec, 1, [False, False], [1, 2], [0, 3, 5], [False, False], cut=True)
    # owner 1 gathers before its update: copy 0's open episode is cut after t=1
    (head,) = rec.pop(1, 3)
    np.testing.assert_array_equal(head["log_probs"], [0, 10])
    assert head["fragment_done"].tolist() == [False]
    np.testing.assert_array_equal(head["cut_obs"]["grid"][:, 0], [20])  # the next observation, t=2's
    np.testing.assert_array_equal(head["cut_hidden"][:, 0, 0], [20])  # the state after t=1
    # owner 1 updated (version 4): the episode goes on from the carried state; it ends at t=3
    _step(rec, 2, [False, False], [1, 2], [0, 4, 5], [False, False], cut=True)
    _step(rec, 3, [False, False], [1, 2], [0, 4, 5], [True, False], cut=True)
    (tail,) = rec.pop(1, 4)
    np.testing.assert_array_equal(tail["log_probs"], [20, 30])
    np.testing.assert_array_equal(tail["episode_starts"], [0, 0])
    np.testing.assert_array_equal(tail["sequence_starts"], [1, 0])
    assert tail["hidden"][0, 0, 0] == 20 and tail["fragment_done"].tolist() == [True] and "cut_obs" not in tail
    # copy 1 (partner 2) is still open and pending: nothing was lost or handed out twice
    (other,) = rec.pop(2, 5)
    np.testing.assert_array_equal(other["log_probs"], [1, 11, 21, 31])
    assert other["fragment_done"].tolist() == [False] and other["cut_hidden"][0, 0, 0] == 41
    assert rec.rows_kept == rec.rows_recorded == 8 and rec.rows_dropped == 0


def test_stale_fragments_are_dropped_and_several_recorders_concatenate():
    a, b = PartnerExperienceRecorder(2), PartnerExperienceRecorder(2)
    for rec in (a, b):
        _step(rec, 0, [True, True], [0, 1], [3, 4], [False, False])
        _step(rec, 1, [False, False], [0, 1], [3, 4], [True, True])
    assert gather_partner_experience([a, b], 0, version=2) is None  # played with weights 3: stale
    assert all(f.partner_id != 0 for f in a.fragments + b.fragments) and a.rows_dropped == 2
    data = gather_partner_experience([a, b], 1, version=4)
    np.testing.assert_array_equal(data["log_probs"], [1, 11, 1, 11])
    np.testing.assert_array_equal(data["fragment_lengths"], [2, 2])
    np.testing.assert_array_equal(data["origin"], [[0, 1, 0], [0, 1, 1], [1, 1, 0], [1, 1, 1]])


def _gae_by_hand(rewards, values, done, cut_value, gamma, lam):
    """One fragment, step by step (the textbook recursion)."""
    n, adv, out = len(rewards), 0.0, np.zeros(len(rewards))
    for k in reversed(range(n)):
        if k < n - 1:
            next_value, carry = values[k + 1], 1.0
        else:
            next_value, carry = (0.0 if done else cut_value), 0.0
        adv = rewards[k] + gamma * next_value - values[k] + gamma * lam * carry * adv
        out[k] = adv
    return out


def _rows(rows, episode_starts, sequence_starts=None, lengths=None, done=None, values=None, rewards=None):
    data = {"obs": {"grid": np.zeros((rows, 1)), "message": np.zeros(rows)}, "actions": np.zeros((rows, 2)),
            "log_probs": np.zeros(rows, np.float32),
            "values": np.zeros(rows, np.float32) if values is None else np.asarray(values, np.float32),
            "rewards": np.asarray(rewards, np.float32), "episode_starts": np.asarray(episode_starts, np.float32),
            "hidden": np.arange(rows * 4, dtype=np.float32).reshape(rows, 1, 4),
            "cell": np.zeros((rows, 1, 4), np.float32)}
    if lengths is not None:
        data.update(sequence_starts=np.asarray(sequence_starts, np.float32), fragment_lengths=np.asarray(lengths),
                    fragment_done=np.asarray(done, bool))
    return data


OBS_SPACE = spaces.Dict({"grid": spaces.Box(0, 1, (1,)), "message": spaces.Discrete(5)})
ACT_SPACE = spaces.MultiDiscrete([5, 4])


def test_experience_buffer_returns_are_fragment_local_and_cuts_bootstrap():
    # complete episodes only (no fragment entries): discounted rewards within each episode
    data = _rows(5, [1, 0, 0, 1, 0], rewards=[0, 0, 1, 0, -1])
    buf = experience_buffer(data, OBS_SPACE, ACT_SPACE, 1, 4, "cpu", gamma=0.5, gae_lambda=1.0)
    np.testing.assert_allclose(buf.returns[:, 0], [0.25, 0.5, 1.0, -0.5, -1.0])
    # an episode's head cut after 2 rows (bootstrap 4.0), a tail from a cut (no episode start), one more episode
    rewards, values = [1, 0, 2, 0, -1, 1], [0.5, 1.0, 0.2, -0.3, 0.1, 0.7]
    data = _rows(6, [1, 0, 0, 0, 1, 0], [1, 0, 1, 0, 1, 0], lengths=[2, 2, 2], done=[False, True, True],
                 values=values, rewards=rewards)
    gamma, lam = 0.9, 0.8
    with pytest.raises(ValueError, match="1 truncated fragments but 0 cut values"):
        experience_buffer(data, OBS_SPACE, ACT_SPACE, 1, 4, "cpu", gamma=gamma, gae_lambda=lam)
    buf = experience_buffer(data, OBS_SPACE, ACT_SPACE, 1, 4, "cpu", gamma=gamma, gae_lambda=lam,
                            cut_values=np.array([4.0]))
    expected = np.concatenate([_gae_by_hand(rewards[0:2], values[0:2], False, 4.0, gamma, lam),
                               _gae_by_hand(rewards[2:4], values[2:4], True, None, gamma, lam),
                               _gae_by_hand(rewards[4:6], values[4:6], True, None, gamma, lam)])
    np.testing.assert_allclose(buf.advantages[:, 0], expected, rtol=1e-6)
    np.testing.assert_allclose(buf.returns[:, 0], expected + np.array(values), rtol=1e-6)
    # the tail is its own LSTM sequence, from its stored state and without a reset
    buf.compact = True
    batch = next(buf.get(None, shuffle=False))
    layout = batch.episode_starts.sequence_layout
    assert layout.heads.tolist() == [0, 2, 4]
    assert batch.episode_starts[layout.heads].tolist() == [1, 0, 1]
    np.testing.assert_array_equal(batch.lstm_states.pi[0][0, 1].numpy(), data["hidden"][2, 0])


def test_fragment_gae_matches_the_recursion_on_random_fragments():
    rng = np.random.default_rng(0)
    lengths = rng.integers(1, 12, size=40)
    done = rng.random(40) < 0.6
    rows = int(lengths.sum())
    rewards, values = rng.normal(size=rows), rng.normal(size=rows)
    cut_values = rng.normal(size=int((~done).sum()))
    adv, ret = fragment_gae(rewards, values, lengths, done, cut_values, 0.99, 0.95)
    expected, bounds, cuts = [], np.concatenate([[0], np.cumsum(lengths)]), iter(cut_values)
    for f in range(40):
        sl = slice(bounds[f], bounds[f + 1])
        expected.append(_gae_by_hand(rewards[sl], values[sl], done[f], None if done[f] else next(cuts), 0.99, 0.95))
    np.testing.assert_allclose(adv, np.concatenate(expected), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, np.concatenate(expected) + values, rtol=1e-5, atol=1e-5)


def _config(precision="fp32", **kwargs):
    entry, where = load_entry("ScoreG-v0")
    entry.update(TINY, precision=precision)
    return ExperimentConfig(env_id="ScoreG-v0", hyperparams=entry, hyperparams_source=where, population_size=3,
                            seed=5, n_timesteps=3 * 128, device="cpu", verbose=0, **kwargs)


@pytest.mark.parametrize("precision, atol", [("fp32", 2e-5), ("bf16", 2e-5)])
def test_partners_record_on_policy_data_that_their_owners_train_on(tmp_path, precision, atol):
    """The snapshots' numbers are the owner's own to float rounding, for bf16-trained agents too:
    rollouts and the bank run in fp32 (the update recomputes old log-probs in its own precision).
    Tails of straddling episodes included: they start from the carried LSTM state."""
    if precision == "bf16" and not bf16_supported():
        pytest.skip("this CPU has no native bf16")
    driver, _ = build_driver(_config(precision))
    assert len(driver.partner_recorders) == 3
    seen = {}
    for i, model in enumerate(driver.models):
        handed = model.set_partner_experience

        def spy(data, _i=i, _handed=handed, _model=model):
            if data is not None:
                seen.setdefault(_i, []).append((data, {k: v.clone() for k, v in _model.policy.state_dict().items()}))
            return _handed(data)

        model.set_partner_experience = spy
    driver.learn(max_turns=2)
    for model in driver.models:
        del model.set_partner_experience  # the spies are not part of the model (nor of its zip)
    # agent 0 is nobody's partner before its first update; 1 and 2 were partners in agent 0's turn
    assert set(seen) == {0, 1, 2}
    tails = 0
    for i, records in seen.items():
        model = driver.models[i]
        for data, weights in records:
            saved = {k: v.clone() for k, v in model.policy.state_dict().items()}
            model.policy.load_state_dict(weights)  # the weights it had when the data was popped
            cuts = np.zeros(int((~data["fragment_done"]).sum()), np.float32)
            buf = experience_buffer(data, model.observation_space, model.action_space, 1, 128, "cpu", 0.99, 0.95,
                                    cut_values=cuts)
            buf.compact = True
            batch = next(buf.get(None))
            with th.no_grad():
                values, log_prob, _ = model.policy.evaluate_actions(
                    batch.observations, batch.actions, batch.lstm_states, batch.episode_starts)
            model.policy.load_state_dict(saved)
            # the snapshot's log-probabilities and values are the owner's own: on-policy data
            np.testing.assert_allclose(log_prob.numpy(), batch.old_log_prob.numpy(), atol=atol)
            np.testing.assert_allclose(values.flatten().numpy(), batch.old_values.numpy(), atol=atol)
            assert data["sequence_starts"][0] == 1 and data["fragment_lengths"].sum() == len(data["rewards"])
            tails += int(((data["sequence_starts"] == 1) & (data["episode_starts"] == 0)).sum())
    assert tails > 0  # fragments that start mid-episode were checked too
    rows = driver.models[1].logger.name_to_value.get("train/partner_experience_rows")
    assert rows is not None
    # the source is not pickled into the zip; the zip loads with plain RecurrentPPO
    path = tmp_path / "agent.zip"
    driver.models[1].save(path)
    loaded = RecurrentPPO.load(path)
    assert loaded.partner_experience is True and getattr(loaded, "_partner_experience_data", None) is None


def test_more_minibatches_with_partner_experience():
    driver, _ = build_driver(_config())
    model = driver.models[1]
    counts = []
    original = model._minibatches

    def counting_minibatches(buffers):
        n = 0
        for sample in original(buffers):
            n += 1
            yield sample
        counts.append(n)

    model._minibatches = counting_minibatches
    driver.learn(max_turns=1)
    # own rollout 128 rows / 64 = 2 minibatches per epoch; partner rows from agent 0's turn add more
    assert counts and all(c > 2 for c in counts)


def test_deterministic_partners_cannot_be_recorded():
    env = PartnerVecEnv("ScoreG", num_envs=2, partner_deterministic=True)
    with pytest.raises(ValueError, match="partner_deterministic=True"):
        env.record_partner_experience()


def test_partner_minibatches_have_no_short_tail():
    for rows, batch in [(1025, 1024), (1500, 1024), (1600, 1024), (3073, 1024), (10, 1024), (2049, 1024)]:
        size = balanced_batch_size(rows, batch)
        parts = [min(size, rows - start) for start in range(0, rows, size)]
        assert sum(parts) == rows and min(parts) >= min(rows, batch // 2), (rows, parts)


def test_bank_versions_follow_model_updates_and_bare_policies_never_repeat():
    driver, _ = build_driver(_config())
    bank, models = driver.bank, driver.models
    models[1]._n_updates = 12
    bank.refresh(models)
    assert bank.versions.tolist() == [m._n_updates for m in models]
    bank.refresh([m.policy for m in models])
    first = bank.versions.copy()
    bank.refresh([m.policy for m in models])
    assert (first < 0).all() and (bank.versions < 0).all() and not set(first) & set(bank.versions)
