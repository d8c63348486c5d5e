"""The population stack with the real game core, ForagingRPPO and PolicyBank (tiny budgets)."""

import os

import numpy as np
import pytest
import torch as th
from sb3_contrib import RecurrentPPO

from sb3_foraging.analysis.evaluation import evaluate_population
from sb3_foraging.population.experiment import ExperimentConfig, build_driver, load_entry, run_experiment
from sb3_foraging.utils.run_folder import PopulationManifest
from sb3_foraging.population.vec_env import PartnerVecEnv

from population_fakes import FakeBank

TINY = dict(n_envs=8, n_steps=8, batch_size=32, n_epochs=2)
ROLLOUT = 8 * 8


def tiny_config(tmp_path=None, **kwargs):
    entry, where = load_entry("ScoreG-v0")
    entry.update(TINY)
    entry.update(kwargs.pop("hyperparams", {}))
    defaults = dict(env_id="ScoreG-v0", hyperparams=entry, hyperparams_source=where, population_size=2, seed=3,
                    n_timesteps=4 * ROLLOUT, device="cpu", verbose=0, eval_episodes=8,
                    log_path=str(tmp_path) if tmp_path is not None else None)
    defaults.update(kwargs)
    return ExperimentConfig(**defaults)


def test_partner_inference_is_one_forward_per_distinct_partner():
    driver, _ = build_driver(tiny_config(population_size=3, hyperparams={"n_envs": 12}))
    bank, vec = driver.bank, driver.vec_envs[0]
    calls = []
    for k, policy in enumerate(bank.policies):
        original = policy.features_extractor.forward_with_embedding

        def counting(obs, _k=k, _original=original):
            calls.append((_k, obs["grid"].shape[0]))
            return _original(obs)

        policy.features_extractor.forward_with_embedding = counting
    vec.reset()
    vec.assign_partners(np.arange(12), np.array([1, 2] * 6))
    for _ in range(5):
        calls.clear()
        vec.step(np.stack([np.zeros(12, np.int64), np.zeros(12, np.int64)], axis=1))
        assert sorted(calls) == [(1, 6), (2, 6)]  # 2 distinct partners -> 2 forwards over 6 rows each
    assert vec.partner_calls == 5


def test_same_seed_same_weights_and_zips_load_with_recurrent_ppo(tmp_path):
    weights = []
    for run in range(2):
        cfg = tiny_config(tmp_path / f"run{run}", n_timesteps=2 * ROLLOUT)
        result = run_experiment(cfg)
        weights.append([{k: v.clone() for k, v in m.policy.state_dict().items()} for m in result.driver.models])
    for a, b in zip(*weights):
        assert a.keys() == b.keys()
        for key in a:
            assert th.equal(a[key], b[key]), key
    model = RecurrentPPO.load(str(tmp_path / "run0" / "agent_1.zip"), device="cpu")
    # the game the population was trained on (the ScoreG-v0 defaults add the own-token input)
    env = PartnerVecEnv("ScoreG-v0", num_envs=3, seed=0, **PopulationManifest.load(str(tmp_path / "run0")).env_kwargs)
    actions, state = model.predict(env.reset(), episode_start=np.ones(3, bool))
    assert actions.shape == (3, 2) and (actions[:, 0] < 5).all() and (actions[:, 1] < 4).all()
    other = tiny_config(tmp_path / "run2", n_timesteps=2 * ROLLOUT, seed=4)
    different = run_experiment(other).driver.models[0].policy.state_dict()
    assert any(not th.equal(different[k], weights[0][0][k]) for k in different)


def test_resume_keeps_step_counts_turns_and_schedule(tmp_path):
    linear = {"learning_rate": "lin_2.5e-4"}  # the schedule must follow the population's budget
    first = run_experiment(tiny_config(tmp_path / "a", n_timesteps=2 * ROLLOUT, final_eval=False, hyperparams=linear))
    manifest = PopulationManifest.load(str(tmp_path / "a"))
    assert manifest.steps_per_agent == [2 * ROLLOUT] * 2 and manifest.turns == 2
    assert manifest.network_edges == [[0, 1]] and manifest.n_agents == 2 and manifest.regime == "xp"
    # no -n: finish the saved budget (nothing left); -n: that many more steps per agent
    cfg = tiny_config(tmp_path / "b", n_timesteps=3 * ROLLOUT, trained_agent=str(tmp_path / "a"), final_eval=False,
                      hyperparams={"learning_rate": "lin_2.5e-4"})
    driver, _ = build_driver(cfg)
    assert driver.steps_per_agent == [2 * ROLLOUT] * 2 and driver.turn == 2
    assert driver.total_timesteps_per_agent == 5 * ROLLOUT
    driver.learn(max_turns=1)
    model = driver.models[0]
    assert driver.steps_per_agent == [3 * ROLLOUT] * 2 and driver.turn == 3
    assert model._current_progress_remaining == pytest.approx(1 - 3 / 5)
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(2.5e-4 * (1 - 3 / 5))
    driver.save(str(tmp_path / "b"))
    assert PopulationManifest.load(str(tmp_path / "b")).steps_per_agent == [3 * ROLLOUT] * 2
    del first


def test_a_continued_agent_takes_the_hyperparameters_asked_for_now(tmp_path):
    import warnings

    run_experiment(tiny_config(tmp_path / "a", n_timesteps=ROLLOUT, final_eval=False))
    same = tiny_config(n_timesteps=2 * ROLLOUT, trained_agent=str(tmp_path / "a"), final_eval=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # the same values: loaded as saved, nothing said
        driver, _ = build_driver(same)
    assert driver.models[0].message_explore == 1.0 and driver.models[0].clip_range(1.0) == pytest.approx(0.2)  # ScoreG-v0: clip 0.2
    asked = {"message_explore": 0.25, "clip_range": 0.3, "learning_rate": "lin_1e-3", "n_epochs": 1}
    other = tiny_config(n_timesteps=2 * ROLLOUT, trained_agent=str(tmp_path / "a"), final_eval=False, hyperparams=asked)
    with pytest.warns(UserWarning, match=r"message_explore=0.25 \(saved: 1.0\)"):
        driver, _ = build_driver(other)
    for model in driver.models:  # what -params asks wins over the zip, as in rl-zoo
        assert model.message_explore == 0.25 and model.n_epochs == 1
        assert model.clip_range(0.5) == pytest.approx(0.3) and model.lr_schedule(0.5) == pytest.approx(5e-4)
        assert model.num_timesteps == ROLLOUT  # still the continued agent
    driver.learn(max_turns=1)
    assert driver.models[0].policy.optimizer.param_groups[0]["lr"] < 1e-3


def test_learning_rate_follows_the_population_budget_not_the_turn():
    driver, _ = build_driver(tiny_config(n_timesteps=4 * ROLLOUT, hyperparams={"learning_rate": "lin_2.5e-4"}))
    driver.learn(max_turns=1)
    for model in driver.models:
        assert model.progress_total_timesteps == 4 * ROLLOUT
        assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(2.5e-4 * 0.75)


def test_xpsp_self_partner_uses_the_turn_start_snapshot():
    """Snapshots are taken at each agent's turn start: agent 1 played against agent 0 as agent 0
    was after its own turn, and against itself as it was before its turn."""
    driver, _ = build_driver(tiny_config(regime="xpsp", population_size=2))
    driver.learn(max_turns=1)
    snap = [p.state_dict() for p in driver.bank.policies]
    live = [m.policy.state_dict() for m in driver.models]
    assert all(th.equal(snap[0][k], live[0][k]) for k in live[0])  # agent 0: refreshed before agent 1's turn
    assert any(not th.equal(snap[1][k], live[1][k]) for k in snap[1])  # agent 1 trained since its snapshot
    driver.bank.refresh(driver.models)
    assert all(th.equal(driver.bank.policies[1].state_dict()[k], live[1][k]) for k in live[1])


class _MoveUpBank(FakeBank):
    def act(self, obs, policy_ids, state, episode_starts, deterministic=False, return_embeddings=False):
        actions, state = super().act(obs, policy_ids, state, episode_starts, deterministic)
        actions[:, 0] = 0  # up: never picks anything up
        if return_embeddings:
            return actions, state, np.zeros((len(actions), 16), np.float32)
        return actions, state


def test_evaluate_population_known_answer_and_shapes():
    driver, _ = build_driver(tiny_config(population_size=3))
    kwargs = driver.manifest.env_kwargs
    never = evaluate_population(driver.models, "ScoreG-v0", kwargs, n_episodes=10, seed=0, bank=_MoveUpBank(3))
    assert never["cross_sr"] == 0 and never["self_sr"] == 0 and np.isnan(never["ic"])  # metrics.ic: all pairs fail
    assert never["outcome_shares"]["timeout"] == 1 and never["mean_return"] == pytest.approx(-1)
    real = evaluate_population(driver.models, "ScoreG-v0", kwargs, n_episodes=16, seed=1)
    again = evaluate_population(driver.models, "ScoreG-v0", kwargs, n_episodes=16, seed=1)
    assert real["sr"].shape == (3, 3) and np.allclose(real["sr"], real["sr"].T)
    assert np.array_equal(real["sr"], again["sr"])  # deterministic policies, same seeded states
    assert sum(real["outcome_shares"].values()) == pytest.approx(1)
    with pytest.raises(ValueError, match="n_episodes"):
        evaluate_population(driver.models, "ScoreG-v0", {}, n_episodes=0)


@pytest.mark.slow
def test_short_real_run_shows_learning():
    """ScoreG on a 3x3 grid (joint pick-ups are found quickly): the return rises within ~5e4 steps."""
    cfg = tiny_config(population_size=2, n_timesteps=64 * 32 * 25, env_kwargs=dict(grid_size=3),
                      hyperparams=dict(n_envs=64, n_steps=32, batch_size=512, n_epochs=4, learning_rate=1e-3))
    driver, _ = build_driver(cfg)
    driver.learn(max_turns=1)
    first = np.mean([np.mean([e["r"] for e in m.ep_info_buffer]) for m in driver.models])
    driver.learn()
    last = np.mean([np.mean([e["r"] for e in m.ep_info_buffer]) for m in driver.models])
    assert last > first + 0.3, (first, last)


def test_checkpoints_are_resumable_population_folders(tmp_path):
    result = run_experiment(tiny_config(tmp_path / "run", n_timesteps=4 * ROLLOUT, save_freq=2 * ROLLOUT,
                                        final_eval=False))
    checkpoints = sorted(os.listdir(tmp_path / "run" / "checkpoints"))
    assert checkpoints == [f"population_{2 * ROLLOUT}_steps", f"population_{4 * ROLLOUT}_steps"]
    folder = str(tmp_path / "run" / "checkpoints" / checkpoints[0])
    assert sorted(os.listdir(folder)) == ["agent_0.zip", "agent_1.zip", "population.yml"]
    driver, plan = build_driver(tiny_config(n_timesteps=None, trained_agent=folder, seed=None))
    assert plan.seed == 3 and plan.resume.turns == 2  # the saved run's seed
    assert driver.steps_per_agent == [2 * ROLLOUT] * 2 and driver.turn == 2
    assert driver.total_timesteps_per_agent == 4 * ROLLOUT and driver.samplers[0].regime == "xp"
    driver.learn()
    assert driver.steps_per_agent == [4 * ROLLOUT] * 2 and driver.turn == 4
    del result


def test_the_final_evaluation_at_a_periodic_point_is_that_evaluation_not_a_second_run(tmp_path, monkeypatch):
    import sb3_foraging.population.experiment as experiment
    from sb3_foraging.population import PopulationEvalCallback

    calls = []
    real = experiment.evaluate_population

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(experiment, "evaluate_population", counted)
    # the last periodic evaluation falls on the last step: the final one takes its result
    result = run_experiment(tiny_config(tmp_path / "a", n_timesteps=4 * ROLLOUT, eval_freq=2 * ROLLOUT))
    assert calls == []  # the callback's evaluations go through its own import; the final one ran none
    history = [cb for cb in result.driver.turn_callbacks if isinstance(cb, PopulationEvalCallback)][0].history
    assert [row["steps_per_agent"] for row in history] == [2 * ROLLOUT, 4 * ROLLOUT]
    again = real(result.driver.models, "ScoreG-v0", result.driver.manifest.env_kwargs, 8, result.plan.eval_seed)
    final = result.final_evaluation
    assert final["cross_sr"] == again["cross_sr"] == history[-1]["cross_sr"]
    np.testing.assert_array_equal(final["sr_ordered"], again["sr_ordered"])
    assert final["mean_return"] == again["mean_return"] == history[-1]["mean_return"]
    assert final["outcome_shares"] == again["outcome_shares"]
    callback = [cb for cb in result.driver.turn_callbacks if isinstance(cb, PopulationEvalCallback)][0]
    assert final == callback.last_result and final is not callback.last_result  # its result, as a copy
    # no periodic point at the last step (3 is not a multiple of 2): the final evaluation runs
    run_experiment(tiny_config(tmp_path / "b", n_timesteps=3 * ROLLOUT, eval_freq=2 * ROLLOUT))
    assert calls == [1]
