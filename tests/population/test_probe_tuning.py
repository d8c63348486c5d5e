"""Probe trials for Optuna: reports at the reporter's points, a pruned trial stops its training."""

import csv

import numpy as np
import optuna
import pytest

from sb3_foraging.population.probe_tuning import make_probe_train_fn
from sb3_foraging.tuning import TrialReporter, make_objective

optuna.logging.set_verbosity(optuna.logging.WARNING)

PARAMS = dict(n_envs=8, n_steps=16, batch_size=64, n_epochs=1, policy="ForagingLstmPolicy",
              n_timesteps=1e7, turn_timesteps=128)


def test_a_trial_reports_its_argmax_sr_at_each_point_and_scores_their_mean(tmp_path):
    study = optuna.create_study(direction="maximize")
    trial = study.ask()
    reporter = TrialReporter(trial, n_evaluations=3, log_dir=str(tmp_path))
    value = make_probe_train_fn("follower", steps=384, eval_episodes=32, log_every=128)(dict(PARAMS), reporter)
    indices, steps, values = zip(*reporter.history)
    assert indices == (0, 1, 2)
    assert steps == (128, 256, 384)  # 8 envs: the counter passes each point exactly
    assert all(0.0 <= v <= 1.0 for v in values) and value == pytest.approx(np.mean(values))
    assert trial.storage.get_trial(trial._trial_id).intermediate_values == dict(enumerate(values))
    with open(tmp_path / "curve.csv") as f:
        assert int(list(csv.DictReader(f))[-1]["env_steps"]) == 384


class _PruneAtFirst(TrialReporter):
    def report(self, value, step=None, total_timesteps=None):
        self.history.append((0, step, float(value)))
        raise optuna.TrialPruned("pruned at the first point")


def test_a_pruned_trial_stops_training_at_that_point():
    train_fn = make_probe_train_fn("follower", steps=10_000, eval_episodes=16, log_every=10_000)
    reporter = _PruneAtFirst(optuna.create_study().ask(), n_evaluations=50)
    with pytest.raises(optuna.TrialPruned):
        train_fn(dict(PARAMS), reporter)
    assert [step for _, step, _ in reporter.history] == [200]  # the first of 50 points; nothing after it


def test_the_objective_runs_a_probe_trial_and_bad_probes_are_named():
    objective = make_objective(dict(PARAMS), make_probe_train_fn("leader", steps=256, eval_episodes=16,
                                                                 log_every=128), n_evaluations=2)
    value = objective(optuna.trial.FixedTrial(dict(
        learning_rate=1e-3, lr_schedule="constant", n_steps=16, n_minibatches=2, n_epochs=1, clip_range=0.2,
        gamma=0.99, gae_lambda=0.95, action_ent_coef=0.01, message_ent_coef=0.002, lstm_hidden_size=64,
        turn_rollouts=1)))
    assert 0.0 <= value <= 1.0
    with pytest.raises(ValueError, match="talker"):
        make_probe_train_fn("talker")
    with pytest.raises(ValueError, match="steps"):
        make_probe_train_fn("follower", steps=0)


def test_a_population_entry_becomes_a_probe_entry():
    from sb3_foraging.population.probes import make_probe, probe_hyperparams

    entry = {**PARAMS, "partner_experience": True}
    with pytest.raises(ValueError, match="partner_experience"):
        make_probe("follower", entry, seed=0, steps=64)
    probe_entry = probe_hyperparams(entry)
    assert probe_entry["partner_experience"] is False and not {"n_timesteps", "turn_timesteps"} & set(probe_entry)
    assert entry["partner_experience"] is True  # the caller's entry is left as it was
    make_probe("follower", probe_entry, seed=0, steps=64)


def test_a_trial_is_scored_on_the_training_scores_not_the_held_out_test_scores(monkeypatch):
    import sb3_foraging.population.probe_tuning as probe_tuning

    splits = []
    real = probe_tuning.evaluate_probe

    def recording(*args, **kwargs):
        splits.append(kwargs.get("score_split"))
        return real(*args, **kwargs)

    monkeypatch.setattr(probe_tuning, "evaluate_probe", recording)
    reporter = TrialReporter(optuna.create_study(direction="maximize").ask(), n_evaluations=2)
    make_probe_train_fn("follower", steps=256, eval_episodes=16, log_every=128)(dict(PARAMS), reporter)
    assert splits == ["train", "train"]  # the test scores stay for the numbers a study reports
