"""A run goes on with the hyperparameter entry it started with: a default changed in the YAML file
between two legs does not change a run in progress (it would no longer be one run)."""

import csv

import yaml

from sb3_foraging.suite.runner import run_setting
from sb3_foraging.suite.settings import load_suite

TINY = {"n_envs": 8, "n_steps": 8, "batch_size": 32, "n_epochs": 1}


def _spec(tmp_path, budget):
    path = tmp_path / f"suite_{budget}.yml"
    path.write_text(yaml.safe_dump({
        "defaults": {"seeds": [0], "budget": budget, "eval_every": 64, "eval_episodes": 4, "checkpoint_every": 64,
                     "evaluation": {"n_episodes": 8, "decoding": False, "plots": False}},
        "settings": {"ScoreG-P2-FC-XP": {"hyperparams": {"n_epochs": 1}}}}), encoding="utf-8")
    return load_suite(str(path)).select()[0]


def _write_entry(path, learning_rate):
    path.write_text(yaml.safe_dump({"ScoreG-v0": {"n_timesteps": 1000, "policy": "ForagingLstmPolicy",
                                                  "n_envs": 8, "n_steps": 8, "batch_size": 32,
                                                  "learning_rate": learning_rate}}), encoding="utf-8")


def _learning_rates(folder, leg):
    """The learning rates agent 0's updates of leg ``leg`` ran with (SB3's ``train/learning_rate``)."""
    with open(f"{folder}/leg{leg}/agent_0.progress.csv", encoding="utf-8") as handle:
        return {float(row["train/learning_rate"]) for row in csv.DictReader(handle) if row.get("train/learning_rate")}


def test_a_later_leg_keeps_the_entry_the_run_started_with(tmp_path):
    conf = tmp_path / "rppo.yml"
    _write_entry(conf, 1e-3)
    folder = str(tmp_path / "run")
    run_setting(_spec(tmp_path, 192), folder, hyperparams_file=str(conf), evaluate=False)
    with open(f"{folder}/setting.yml", encoding="utf-8") as handle:
        assert yaml.safe_load(handle)["entry"]["learning_rate"] == 1e-3
    _write_entry(conf, 5e-3)  # the file's default changes while the run is stopped
    lines = []
    row = run_setting(_spec(tmp_path, 384), folder, hyperparams_file=str(conf), evaluate=False, log=lines.append)
    assert row["env_steps"] == 2 * 384
    assert _learning_rates(folder, 1) == _learning_rates(folder, 2) == {1e-3}
    said = [line for line in lines if "has changed since this run started" in line]
    assert len(said) == 1 and "learning_rate: 0.001 -> 0.005" in said[0]
    fresh = str(tmp_path / "fresh")  # a new run takes the file as it is now
    run_setting(_spec(tmp_path, 192), fresh, hyperparams_file=str(conf), evaluate=False, log=lines.append)
    assert _learning_rates(fresh, 1) == {5e-3}
