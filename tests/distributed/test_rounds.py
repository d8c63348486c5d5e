"""Parallel rounds on Ray actors: round-start snapshots, partner rows, the driver interface, seeds."""

import json
import os
import threading
import warnings
import zipfile

import numpy as np
import pytest
import torch as th

ray = pytest.importorskip("ray")

from ray.util.placement_group import remove_placement_group  # noqa: E402
from sb3_contrib import RecurrentPPO  # noqa: E402

from sb3_foraging.distributed.rounds import ActorsLostError, merge_partner_rows, reserve_cpus  # noqa: E402
from sb3_foraging.population.curriculum import training_success  # noqa: E402
from sb3_foraging.population.driver import TurnDriver  # noqa: E402
from sb3_foraging.population.experience import PartnerExperienceRecorder, gather_partner_experience  # noqa: E402
from sb3_foraging.population.experiment import ExperimentConfig, build_driver, load_entry, make_plan, run_experiment  # noqa: E402
from sb3_foraging.population.turn_callbacks import PopulationView, TurnCallback  # noqa: E402
from sb3_foraging.utils.cli import device_arg  # noqa: E402
from sb3_foraging.utils.run_folder import PopulationManifest  # noqa: E402

ROLLOUT = 4 * 8  # n_envs x n_steps: one round per agent


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def tiny_config(tmp_path=None, **kwargs):
    entry, where = load_entry("ScoreG-v0")  # partner_experience: True
    entry.update(n_envs=4, n_steps=8, batch_size=16, n_epochs=2)
    defaults = dict(env_id="ScoreG-v0", hyperparams=entry, hyperparams_source=where, population_size=2, seed=5,
                    n_timesteps=2 * ROLLOUT, device="cpu", verbose=0, eval_episodes=4, rounds="parallel",
                    log_path=str(tmp_path) if tmp_path is not None else None)
    defaults.update(kwargs)
    return ExperimentConfig(**defaults)


def _recorders():
    """Two envs' recorders of 2 copies: partner 1 ends an episode in both, and is mid-episode in env 0
    when its owner gathers (a cut fragment, with its bootstrap state)."""
    recorders = [PartnerExperienceRecorder(2), PartnerExperienceRecorder(2)]
    for env, rec in enumerate(recorders):
        for t, (starts, dones) in enumerate([([1, 1], [0, 0]), ([0, 0], [1, env]), ([1, 0], [0, 0])][: 2 + (env == 0)]):
            marks = np.array([100.0 * env + 10 * t + b for b in range(2)], dtype=np.float32)
            state = th.as_tensor(np.repeat(marks[None, :, None], 3, axis=2))
            rec.record({"grid": marks[:, None]}, np.stack([marks, marks], 1).astype(int), marks, marks + 0.5,
                       (state, state), np.array(starts, bool), np.array([1, 1]), np.array([0, 7]), marks - 0.5,
                       np.array(dones, bool), next_obs={"grid": marks[:, None] + 1}, next_state=(state + 1, state + 1))
    return recorders


def test_merging_each_envs_rows_equals_gathering_over_all_envs():
    whole = gather_partner_experience(_recorders(), 1, 7)  # what one process gathers over all envs
    merged = merge_partner_rows([gather_partner_experience([rec], 1, 7) for rec in _recorders()] + [None])
    assert "cut_obs" in whole and whole["fragment_done"].tolist().count(False) >= 1

    def flat(data, prefix=""):
        for key, value in data.items():
            yield from flat(value, f"{prefix}{key}/") if isinstance(value, dict) else [(prefix + key, value)]

    assert dict(flat(whole)).keys() == dict(flat(merged)).keys()
    for key, value in flat(whole):
        np.testing.assert_array_equal(dict(flat(merged))[key], value, err_msg=key)
    assert merge_partner_rows([None, None]) is None


def _weights(model):
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def _equal(a, b):
    return a.keys() == b.keys() and all(th.equal(a[k], b[k]) for k in a)


def _zip_parts(path):
    """The weights and optimizer bytes and the data of a zip, less what records the wall clock
    (``start_time``, the episode times of ``ep_info_buffer``) or memory addresses (``policy_class``)."""
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
        for key in ("start_time", "ep_info_buffer", "policy_class"):
            data.pop(key)
        return {name: archive.read(name) for name in ("policy.pth", "policy.optimizer.pth")}, data


class _Interrupt(TurnCallback):
    def on_turn_end(self, driver):
        raise KeyboardInterrupt


def test_every_agent_collects_against_the_round_start_snapshots_then_all_update(tmp_path):
    schedule = "30->10@0.5"  # the T_max curriculum reaches the actors' games through driver.vec_envs
    driver, _ = build_driver(tiny_config(tmp_path / "a", eval_freq=ROLLOUT, save_freq=2 * ROLLOUT,
                                         max_steps_schedule=schedule))
    try:
        assert driver.turn_timesteps == ROLLOUT
        assert isinstance(driver, PopulationView)  # what the turn callbacks read
        for round_ in range(2):
            start = [_weights(m) for m in driver.models]
            versions = [int(m._n_updates) for m in driver.models]
            driver.learn(max_turns=1)
            assert driver.turn == round_ + 1 and driver.steps_per_agent == [(round_ + 1) * ROLLOUT] * 2
            for actor in driver.actors:  # each actor's partners were everyone's weights at the round start
                held_versions, held = ray.get(actor.snapshots.remote())
                assert held_versions == versions
                assert all(_equal(h, s) for h, s in zip(held, start))
            for model, before in zip(driver.models, start):  # all updated at once; the driver sees it
                assert model._n_updates == versions[0] + 2  # n_epochs
                assert not _equal(_weights(model), before)
        # each owner trained on the rows its snapshot played in the other agent's env
        assert all(m.partner_experience_rows > 0 for m in driver.models)
        # the diagnostics ran in the actors; their turn summaries reach the population callback
        diag = next(cb for cb in driver.turn_callbacks if type(cb).__name__ == "PopulationDiagnosticsCallback")
        assert len(diag.history) == 2 and np.isfinite(diag.history[-1]["mi_bin"])
        curriculum = next(cb for cb in driver.turn_callbacks if type(cb).__name__ == "MaxStepsCurriculumCallback")
        assert curriculum.current == 10
        assert [env.game.max_steps for env in driver.vec_envs] == [10, 10]  # what the curves record
        # the actors' last training outcomes reach the driver's copies (a schedule's success trigger)
        for actor, model in zip(driver.actors, driver.models):
            assert list(model.ep_success_buffer) == ray.get(actor.report.remote())["ep_success"]
        assert training_success(driver.models)[1] > 0  # episodes ended (timeouts at T_max 10)
        driver.save(str(tmp_path / "two_rounds"))
        # Ctrl-C (here from a turn callback) saves the population, counters and zips in step
        driver.turn_callbacks.append(_Interrupt())
        with pytest.raises(KeyboardInterrupt):
            driver.learn(3 * ROLLOUT)  # one more round
        folder = tmp_path / "a"
        assert PopulationManifest.load(str(folder)).turns == 3
        # an interrupt while a round is in flight: the actors finish it, the driver takes it, then saves
        driver.total_timesteps_per_agent = 4 * ROLLOUT
        driver._start_round()
        driver._save_on_interrupt()
    finally:
        driver.close()
    manifest = PopulationManifest.load(str(folder))
    assert manifest.turns == 4 and manifest.steps_per_agent == [4 * ROLLOUT] * 2
    assert RecurrentPPO.load(str(folder / "agent_0.zip"), device="cpu").num_timesteps == 4 * ROLLOUT
    rows = (folder / "evaluations.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 3  # header + one evaluation per round
    checkpoint = folder / "checkpoints" / f"population_{2 * ROLLOUT}_steps"
    assert {"agent_0.zip", "agent_1.zip", "population.yml"} <= set(os.listdir(checkpoint))
    assert (folder / "agent_1.progress.csv").read_text().count("\n") >= 2  # written by the actor

    # the same seed gives the same zips (one learn() of two rounds, through run_experiment)
    result = run_experiment(tiny_config(tmp_path / "b", max_steps_schedule=schedule))
    assert not result.interrupted and 0.0 <= result.final_evaluation["cross_sr"] <= 1.0
    for i in range(2):
        assert _zip_parts(tmp_path / "two_rounds" / f"agent_{i}.zip") == _zip_parts(tmp_path / "b" / f"agent_{i}.zip")
    manifest = PopulationManifest.load(str(tmp_path / "b"))
    assert manifest.steps_per_agent == [2 * ROLLOUT] * 2 and manifest.turns == 2
    model = RecurrentPPO.load(str(tmp_path / "b" / "agent_1.zip"), device="cpu")
    assert model.num_timesteps == 2 * ROLLOUT

    # resuming a parallel run continues its counters
    more = run_experiment(tiny_config(tmp_path / "c", trained_agent=str(tmp_path / "b"), n_timesteps=ROLLOUT,
                                      final_eval=False, max_steps_schedule=schedule))
    assert more.driver.steps_per_agent == [3 * ROLLOUT] * 2
    assert PopulationManifest.load(str(tmp_path / "c")).turns == 3


def test_rounds_option_is_checked_and_sequential_stays_the_default():
    assert ExperimentConfig().rounds == "sequential"
    with pytest.raises(ValueError, match="rounds='async'"):
        make_plan(tiny_config(rounds="async"))
    # what a parallel round cannot do is refused by the plan, before any actor starts
    with pytest.raises(ValueError, match="turn_timesteps=64"):
        make_plan(tiny_config(turn_timesteps=2 * ROLLOUT))
    with pytest.warns(UserWarning, match="device='cuda': parallel rounds train on CPU actors"):
        assert make_plan(tiny_config(device="cuda")).config.device == "cpu"
    with warnings.catch_warnings():  # the default asks for no device: nothing to warn about, on a GPU host too
        warnings.simplefilter("error")
        assert make_plan(tiny_config(device="auto")).config.device == "cpu"  # the actors' device, also the driver's
    assert device_arg("auto") == "auto"  # what train.py hands the plan when --device is left out
    driver, _ = build_driver(tiny_config(rounds="sequential"))
    assert isinstance(driver, TurnDriver)
    driver.close()


def test_a_cluster_short_of_cpus_is_named_and_busy_cpus_are_waited_for(capsys):
    with pytest.raises(RuntimeError, match=r"need 3 x 1 CPUs at once; the Ray cluster has 2"):
        reserve_cpus(3, 1.0)
    held = reserve_cpus(1, 1.0)  # another run holds one of the two CPUs
    waiting = threading.Timer(1.5, remove_placement_group, args=(held,))
    waiting.start()  # ... and gives it back while the next one waits for both
    remove_placement_group(reserve_cpus(2, 1.0, note_every_s=0.5))
    waiting.join()
    assert "waiting for 2 CPUs at once (cluster: 2" in capsys.readouterr().out


def test_actors_lost_under_a_round_save_nothing_and_still_close(tmp_path):
    driver, _ = build_driver(tiny_config(tmp_path / "run"))
    try:
        driver.learn(max_turns=1)
        driver.save()
        saved = (tmp_path / "run" / "agent_0.zip").read_bytes()
        driver._start_round()
        ray.kill(driver.actors[0])  # a worker killed with the round in flight
        driver._save_on_interrupt()
        assert driver.actors_lost
        with pytest.raises(ActorsLostError, match="cannot be saved"):
            driver.save()
        assert (tmp_path / "run" / "agent_0.zip").read_bytes() == saved  # the last save stays as it was
    finally:
        driver.close()  # kills what is left and gives the CPUs back, although one actor is gone
    remove_placement_group(reserve_cpus(2, 1.0))
    # the actors stopped between rounds (no round in flight): the stop path does not turn into a Ray error
    driver, _ = build_driver(tiny_config(tmp_path / "between"))
    try:
        driver.learn(max_turns=1)
        for actor in driver.actors:
            ray.kill(actor)
        driver._save_on_interrupt()
        assert driver.actors_lost and not (tmp_path / "between" / "agent_0.zip").exists()
    finally:
        driver.close()
