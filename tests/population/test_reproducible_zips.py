"""A seeded run writes the same zips every time: final agents, checkpoints and the best population
(weights, optimizer state, step counters), and the same evaluations, through every part of a
turn (partner snapshots, XP+SP self-play, partner experience, evaluation, checkpoint callbacks)."""

import csv
import glob
import json
import os
import zipfile

import torch as th
from stable_baselines3.common.save_util import load_from_zip_file

from sb3_foraging.population.experiment import ExperimentConfig, load_entry, run_experiment

ROLLOUT = 4 * 8  # n_envs x n_steps


def seeded_run(folder, seed=7):
    """A 3-agent XP+SP run of two rollouts per agent, evaluated and checkpointed after each."""
    entry, where = load_entry("ScoreG-v0")  # partner_experience: True, the message mixture on
    entry.update(n_envs=4, n_steps=8, batch_size=16, n_epochs=2)
    run_experiment(ExperimentConfig(
        env_id="ScoreG-v0", hyperparams=entry, hyperparams_source=where, population_size=3, regime="xpsp", seed=seed,
        n_timesteps=2 * ROLLOUT, device="cpu", verbose=0, eval_freq=ROLLOUT, eval_episodes=4, save_freq=ROLLOUT,
        final_eval=False, log_path=str(folder)))
    return folder


def zips(folder):
    return sorted(os.path.relpath(p, folder) for p in glob.glob(os.path.join(folder, "**", "agent_*.zip"), recursive=True))


def assert_same(a, b, where):
    if isinstance(a, th.Tensor):
        assert a.dtype == b.dtype and th.equal(a, b), where
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            assert_same(a[key], b[key], f"{where}/{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    else:
        assert a == b, where


def counters(path):
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    return {key: data[key] for key in ("num_timesteps", "_n_updates")}


def evaluations(folder):
    with open(os.path.join(folder, "evaluations.csv"), encoding="utf-8") as handle:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(handle)]


def test_same_seed_same_zips_everywhere_in_the_run_folder(tmp_path):
    first, second = seeded_run(tmp_path / "a"), seeded_run(tmp_path / "b")
    names = zips(first)
    assert names == zips(second)
    assert {"agent_0.zip", os.path.join("best", "agent_2.zip")} <= set(names)
    assert any(name.startswith("checkpoints") for name in names)
    for name in names:
        _, params_a, _ = load_from_zip_file(os.path.join(first, name), device="cpu")
        _, params_b, _ = load_from_zip_file(os.path.join(second, name), device="cpu")
        assert {"policy", "policy.optimizer"} <= params_a.keys()
        assert_same(params_a, params_b, name)
        assert counters(os.path.join(first, name)) == counters(os.path.join(second, name))
    assert counters(os.path.join(first, "agent_0.zip")) == {"num_timesteps": 2 * ROLLOUT, "_n_updates": 4}
    assert len(evaluations(first)) == 2 and evaluations(first) == evaluations(second)
