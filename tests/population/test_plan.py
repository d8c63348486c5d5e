"""The experiment plan: resolved once from the config, which it never changes; named seed streams."""

import dataclasses

import numpy as np
import pytest

from sb3_foraging.population import experiment
from sb3_foraging.population.experiment import ExperimentPlan, build_driver, load_entry, make_plan, run_experiment
from sb3_foraging.utils.seeding import SEED_STREAMS, derived_seed, seed_sequence

TINY = dict(n_envs=8, n_steps=8, batch_size=32, n_epochs=1)
ROLLOUT = 64


def tiny_config(tmp_path=None, **kwargs):
    entry, where = load_entry("ScoreG-v0")
    entry.update(TINY)
    entry.update(kwargs.pop("hyperparams", {}))
    defaults = dict(env_id="ScoreG-v0", hyperparams=entry, hyperparams_source=where, population_size=2,
                    n_timesteps=ROLLOUT, device="cpu", verbose=0, eval_episodes=2, diagnostics=False,
                    log_path=str(tmp_path) if tmp_path is not None else None)
    defaults.update(kwargs)
    return experiment.ExperimentConfig(**defaults)


def test_the_plan_resolves_the_schedule_seeds_and_budget_without_touching_the_config():
    cfg = tiny_config(hyperparams={"max_steps_schedule": "20->10@0.5"})
    before = dataclasses.replace(cfg, hyperparams=dict(cfg.hyperparams))
    plan = make_plan(cfg)
    assert isinstance(plan, ExperimentPlan) and cfg == before  # seed, eval_seed, hyperparams untouched
    assert cfg.seed is None and 0 <= plan.seed < 2**31 - 1  # drawn once, in the plan
    assert plan.eval_seed == derived_seed(plan.seed, "eval")
    assert plan.env_kwargs["max_steps"] == 10 and str(plan.schedules["max_steps"]) == "20->10@0.5"
    assert plan.hyperparams.saved["max_steps_schedule"] == "20->10@0.5"
    assert "max_steps_schedule" not in plan.hyperparams.algo_kwargs
    assert plan.total_timesteps_per_agent == ROLLOUT and plan.resume is None and plan.turns_done == 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.seed = 1


def test_a_run_is_planned_once(tmp_path, monkeypatch):
    calls = []
    original = experiment.make_plan
    monkeypatch.setattr(experiment, "make_plan", lambda cfg: calls.append(cfg) or original(cfg))
    run_experiment(tiny_config(tmp_path, seed=1, final_eval=False))
    assert len(calls) == 1
    calls.clear()

    class Reporter:
        log_dir, last_value, objective = None, None, "cross_sr"

        def due(self, step, total):
            return False

    experiment.make_train_fn(tiny_config(seed=1))(dict(tiny_config().hyperparams), Reporter())
    assert len(calls) == 1  # one Optuna trial: one plan


def test_seed_streams_are_one_named_table():
    assert SEED_STREAMS == {"env": 1, "sampler": 2, "bank": 3, "eval": 4, "resume": 5, "diagnostics": 6,
                            "confirm": 7}
    assert derived_seed(3, "env", 1) == int(np.random.SeedSequence([3, 1, 1]).generate_state(1)[0])
    assert seed_sequence(2**33 + 3, "sampler", 0, 4).entropy == [3, 2, 0, 4]
    with pytest.raises(ValueError, match="unknown seed stream"):
        derived_seed(0, "nope")


def test_bad_configs_fail_in_the_plan_before_anything_is_built(tmp_path):
    with pytest.raises(ValueError, match="save_freq needs a log_path"):
        make_plan(tiny_config(save_freq=ROLLOUT))
    with pytest.raises(ValueError, match="unknown env id 'Nope-v0'"):
        make_plan(tiny_config(env_id="Nope-v0"))
    driver, plan = build_driver(make_plan(tiny_config(seed=2)))  # a plan builds as its config does
    assert plan.seed == 2 and driver.manifest.seed == 2
    driver.close()


def test_a_resumed_agent_plays_its_first_round_with_the_exploration_it_trains_with(tmp_path):
    # saved after one rollout of a 1000-step anneal (the zip holds the policy's mixture then)
    run_experiment(tiny_config(tmp_path / "a", seed=3, final_eval=False,
                               hyperparams={"message_explore": 1.0, "message_explore_steps": 1000}))
    with pytest.warns(UserWarning, match="message_explore_steps=128"):
        plan = make_plan(tiny_config(tmp_path / "b", trained_agent=str(tmp_path / "a"),
                                     hyperparams={"message_explore": 1.0, "message_explore_steps": 128}))
        model = experiment.resumed_model(plan, experiment.make_env(plan, 0), 0)
    # the snapshot partners play before the first update holds the new anneal's weight: 1 - 64/128
    assert model.num_timesteps == ROLLOUT and model.message_mix_now() == 0.5
    assert float(model.policy.message_mix) == 0.5
