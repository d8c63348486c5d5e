"""Partner experience: frozen snapshots' episodes recorded and trained on by their owners."""

import numpy as np
import pytest
import torch as th
from sb3_contrib import RecurrentPPO

from sb3_foraging.agents.buffer import experience_buffer
from sb3_foraging.agents.precision import bf16_supported
from sb3_foraging.population.experience import PartnerExperienceRecorder, gather_partner_experience
from sb3_foraging.population.experiment import ExperimentConfig, build_driver, load_entry
from sb3_foraging.population.vec_env import PartnerVecEnv

TINY = dict(n_envs=8, n_steps=16, batch_size=64, n_epochs=2, partner_experience=True)


def _step(rec, t, starts, pids, versions, dones):
    """One recorded step of 2 copies; every field encodes (t, copy) so rows can be traced."""
    n = len(starts)
    marks = np.array([10.0 * t + b for b in range(n)], dtype=np.float32)
    state = th.as_tensor(np.repeat(marks[None, :, None], 3, axis=2))  # (1 layer, n, hidden 3)
    rec.record({"grid": marks[:, None], "message": np.arange(n)}, np.stack([marks, marks], 1).astype(int),
               marks, marks + 0.5, (state, state), np.array(starts), np.array(pids), np.array(versions),
               marks - 0.5, np.array(dones))


def test_recorder_keeps_only_complete_episodes_with_unchanged_weights():
    rec = PartnerExperienceRecorder(2)
    v = [0, 7, 9]  # versions of partner ids 0, 1, 2
    # copy 0: episode already running when recording began (no start seen) -> ignored; ends at t=1
    # copy 1: partner 1 from t=0, ends t=2 -> kept
    _step(rec, 0, [False, True], [1, 1], v, [False, False])
    _step(rec, 1, [False, False], [1, 1], v, [True, False])
    _step(rec, 2, [True, False], [2, 1], v, [False, True])
    # copy 0: partner 2 from t=2; its weights change at t=3 -> spoiled. copy 1: partner 1 from t=3
    v2 = [0, 7, 10]
    _step(rec, 3, [False, True], [2, 1], v2, [False, False])
    _step(rec, 4, [False, False], [2, 1], v2, [True, True])
    assert [(e[0], e[1], e[2], e[3], e[4]) for e in rec.episodes] == [(1, 0, 2, 1, 7), (1, 3, 4, 1, 7)]
    assert rec.pop(2, 10) == []
    (data,) = rec.pop(1, 7)
    np.testing.assert_array_equal(data["log_probs"], [1, 11, 21, 31, 41])  # copy 1 at t=0,1,2 then t=3,4
    np.testing.assert_array_equal(data["values"], np.array([1, 11, 21, 31, 41]) + 0.5)
    np.testing.assert_array_equal(data["rewards"], np.array([1, 11, 21, 31, 41]) - 0.5)
    np.testing.assert_array_equal(data["episode_starts"], [1, 0, 0, 1, 0])
    np.testing.assert_array_equal(data["episode_lengths"], [3, 2])
    assert data["hidden"].shape == (5, 1, 3) and data["hidden"][3, 0, 0] == 31
    np.testing.assert_array_equal(data["obs"]["grid"][:, 0], [1, 11, 21, 31, 41])
    assert rec.episodes == [] and rec.n_steps_held == 0  # nothing open or pending: all steps forgotten


def test_stale_episodes_are_dropped_and_several_recorders_concatenate():
    a, b = PartnerExperienceRecorder(2), PartnerExperienceRecorder(2)
    for rec in (a, b):
        _step(rec, 0, [True, True], [0, 1], [3, 4], [False, False])
        _step(rec, 1, [False, False], [0, 1], [3, 4], [True, True])
    assert gather_partner_experience([a, b], 0, version=2) is None  # played with weights 3: stale
    assert all(e[3] != 0 for e in a.episodes + b.episodes)
    data = gather_partner_experience([a, b], 1, version=4)
    np.testing.assert_array_equal(data["log_probs"], [1, 11, 1, 11])
    np.testing.assert_array_equal(data["episode_lengths"], [2, 2])


def test_experience_buffer_returns_are_episode_local():
    rows = 5
    data = {"obs": {"grid": np.zeros((rows, 1)), "message": np.zeros(rows)}, "actions": np.zeros((rows, 2)),
            "log_probs": np.zeros(rows, np.float32), "values": np.zeros(rows, np.float32),
            "rewards": np.array([0, 0, 1, 0, -1], np.float32), "episode_starts": np.array([1, 0, 0, 1, 0], np.float32),
            "hidden": np.zeros((rows, 1, 4), np.float32), "cell": np.zeros((rows, 1, 4), np.float32)}
    from gymnasium import spaces

    obs_space = spaces.Dict({"grid": spaces.Box(0, 1, (1,)), "message": spaces.Discrete(5)})
    buf = experience_buffer(data, obs_space, spaces.MultiDiscrete([5, 4]), 1, 4, "cpu", gamma=0.5, gae_lambda=1.0)
    # values are 0, so returns are discounted rewards within each episode, nothing crosses the boundary
    np.testing.assert_allclose(buf.returns[:, 0], [0.25, 0.5, 1.0, -0.5, -1.0])


def _config(precision="fp32", **kwargs):
    entry, where = load_entry("ScoreG-v0")
    entry.update(TINY, precision=precision)
    return ExperimentConfig(env_id="ScoreG-v0", hyperparams=entry, hyperparams_source=where, population_size=3,
                            seed=5, n_timesteps=3 * 128, device="cpu", verbose=0, **kwargs)


@pytest.mark.parametrize("precision, atol", [("fp32", 2e-5), ("bf16", 2e-5)])
def test_partners_record_on_policy_data_that_their_owners_train_on(tmp_path, precision, atol):
    """The snapshots' numbers are the owner's own to float rounding, for bf16-trained agents too:
    rollouts and the bank run in fp32 (the update recomputes old log-probs in its own precision)."""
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
    for i, records in seen.items():
        model = driver.models[i]
        for data, weights in records:
            saved = {k: v.clone() for k, v in model.policy.state_dict().items()}
            model.policy.load_state_dict(weights)  # the weights it had when the data was popped
            buf = experience_buffer(data, model.observation_space, model.action_space, 1, 128, "cpu", 0.99, 0.95)
            buf.compact = True
            batch = next(buf.get(None))
            with th.no_grad():
                values, log_prob, _ = model.policy.evaluate_actions(
                    batch.observations, batch.actions, batch.lstm_states, batch.episode_starts)
            model.policy.load_state_dict(saved)
            # the snapshot's log-probabilities and values are the owner's own: on-policy data
            np.testing.assert_allclose(log_prob.numpy(), batch.old_log_prob.numpy(), atol=atol)
            np.testing.assert_allclose(values.flatten().numpy(), batch.old_values.numpy(), atol=atol)
            assert data["episode_starts"][0] == 1 and data["episode_lengths"].sum() == len(data["rewards"])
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
    from sb3_foraging.agents.buffer import balanced_batch_size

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
