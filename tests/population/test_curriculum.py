"""T_max curriculum: syntax, validation, application at turn boundaries, evaluation at the final T_max."""

import dataclasses
import re

import numpy as np
import pytest
import yaml

from sb3_foraging.games import make_game
from sb3_foraging.population.curriculum import MaxStepsCurriculumCallback, MaxStepsSchedule, parse_max_steps_schedule
from sb3_foraging.population.experiment import ExperimentConfig, build_driver, load_entry, make_plan, run_experiment
from sb3_foraging.population.turn_callbacks import PopulationEvalCallback

ROLLOUT = 64


def tiny_config(tmp_path=None, **kwargs):
    entry, where = load_entry("ScoreG-v0")
    entry.update(dict(n_envs=8, n_steps=8, batch_size=32, n_epochs=1), **kwargs.pop("hyperparams", {}))
    defaults = dict(env_id="ScoreG-v0", hyperparams=entry, hyperparams_source=where, population_size=2, seed=3,
                    n_timesteps=4 * ROLLOUT, device="cpu", verbose=0, eval_episodes=4, final_eval=False,
                    diagnostics=False, log_path=str(tmp_path) if tmp_path is not None else None)
    defaults.update(kwargs)
    return ExperimentConfig(**defaults)


@pytest.mark.parametrize("spec, final, values", [
    ("10", 10, [10, 10, 10, 10]),
    ("30->10@0.5", 10, [30, 30, 10, 10]),
    ("30->20@0.3->10@0.6", 10, [30, 20, 20, 10]),
    ("30->10@0.2:0.8", 10, [30, 23, 20, 10]),  # ramp: 30 - 20 * (0.4 - 0.2) / 0.6 = 23.3
    ([[0, 30], [0.5, 10]], 10, [30, 30, 10, 10]),
    (12, 12, [12, 12, 12, 12]),
])
def test_schedule_values(spec, final, values):
    schedule = parse_max_steps_schedule(spec)
    assert schedule.final == final
    assert [schedule.value(p) for p in (0.0, 0.4, 0.5, 1.0)] == values
    assert parse_max_steps_schedule(str(schedule)) == schedule  # canonical text round-trips


@pytest.mark.parametrize("spec, match", [
    ("abc", "must start with an integer"),
    ("30->10", "cannot read"),
    ("30->10@1.5", "fractions must lie in"),
    ("30->10@0.6->20@0.3", "increase"),
    ("30->0@0.5", "integers >= 1"),
    ("30->10@0.8:0.2", "ends before it starts"),
    ([[0.2, 30]], "fraction 0"),
    ([[0, 30, 1]], "pairs"),
    (2.5, "must be a string"),
])
def test_schedule_errors_name_the_option(spec, match):
    with pytest.raises(ValueError, match="max_steps_schedule") as info:
        parse_max_steps_schedule(spec)
    assert match in str(info.value)


def test_configure_max_steps_applies_to_episodes_in_progress():
    game = make_game("ScoreG", num_envs=3, seed=0, max_steps=30)
    game.reset()
    idle = np.zeros((3, 2, 2), np.int64)  # everyone moves up: no pick-up
    for _ in range(12):
        _, _, terminated, _ = game.step(idle)
        assert not terminated.any()
    game.configure(max_steps=10)
    _, rewards, terminated, info = game.step(idle)
    assert terminated.all() and (info["outcome"] == 4).all() and (rewards == -1).all()
    with pytest.raises(ValueError, match="max_steps"):
        game.configure(max_steps=0)
    with pytest.raises(ValueError, match="cannot be changed"):
        game.configure(grid_size=6)


class _KnobProbe:
    """A turn callback that appends every training game's ``knob`` to ``seen`` after each turn."""

    def __init__(self, knob, seen):
        self.knob, self.seen = knob, seen

    def init_callback(self, drv):
        pass

    def on_turn_end(self, drv):
        self.seen.append([getattr(vec.game, self.knob) for vec in drv.vec_envs])

    def on_training_end(self, drv):
        pass


def test_curriculum_switches_at_turn_boundaries_and_evaluates_at_the_final_value(tmp_path):
    cfg = tiny_config(tmp_path, max_steps_schedule="30->10@0.5", eval_freq=ROLLOUT)
    driver, _ = build_driver(cfg)
    curriculum = [cb for cb in driver.turn_callbacks if isinstance(cb, MaxStepsCurriculumCallback)]
    evaluation = [cb for cb in driver.turn_callbacks if isinstance(cb, PopulationEvalCallback)]
    assert len(curriculum) == 1 and evaluation[0].env_kwargs["max_steps"] == 10
    assert driver.manifest.env_kwargs["max_steps"] == 10
    seen = []
    driver.turn_callbacks.append(_KnobProbe("max_steps", seen))  # after the curriculum: the next turn's T_max
    assert all(vec.game.max_steps == 10 for vec in driver.vec_envs)  # before learn: the built value
    driver.learn(max_turns=1)
    assert seen == [[30, 30]]  # progress 1/4 < 0.5
    driver.learn(max_turns=3)
    assert seen == [[30, 30], [10, 10], [10, 10], [10, 10]]  # switched once progress reached 0.5
    driver.close()


def test_schedule_from_the_yaml_entry_is_saved_and_conflicts_are_errors(tmp_path):
    result = run_experiment(tiny_config(tmp_path, n_timesteps=ROLLOUT, hyperparams={"max_steps_schedule": "20->10@0.5"}))
    saved = yaml.safe_load(open(tmp_path / "config.yml"))["ScoreG-v0"]
    assert saved["max_steps_schedule"] == "20->10@0.5"
    assert yaml.safe_load(open(tmp_path / "population.yml"))["env_kwargs"]["max_steps"] == 10
    assert result.driver.steps_per_agent == [ROLLOUT, ROLLOUT]
    with pytest.raises(ValueError, match="conflicts with max_steps_schedule"):
        make_plan(tiny_config(max_steps_schedule="30->10@0.5", env_kwargs={"max_steps": 20}))
    with pytest.raises(ValueError, match="max_steps_schedule"):
        make_plan(tiny_config(max_steps_schedule="30->"))
    with pytest.raises(ValueError, match="max_steps must be > freeze_steps"):  # every knot is checked on the game
        make_plan(dataclasses.replace(tiny_config(max_steps_schedule="5->20@0.5"), env_id="TemporalG-v0",
                                      hyperparams=load_entry("TemporalG-v0")[0]))
    assert MaxStepsSchedule(10).final == 10


def test_comm_range_curriculum_lets_tokens_pass_far_then_only_near(tmp_path):
    """TemporalG ``comm_range_schedule: 4->1@0.5``: the training games' range is 4 for the first
    half of the budget, then 1; evaluations and the manifest use 1; the saved config keeps the schedule."""
    entry = load_entry("TemporalG-v0")[0]
    entry.update(dict(n_envs=8, n_steps=8, batch_size=32, n_epochs=1, comm_range_schedule="4->1@0.5"))
    cfg = dataclasses.replace(tiny_config(tmp_path, eval_freq=ROLLOUT), env_id="TemporalG-v0", hyperparams=entry)
    driver, _ = build_driver(cfg)
    ranges = [cb for cb in driver.turn_callbacks if getattr(cb, "knob", None) == "comm_range"]
    evaluation = [cb for cb in driver.turn_callbacks if isinstance(cb, PopulationEvalCallback)]
    assert len(ranges) == 1 and evaluation[0].env_kwargs["comm_range"] == 1
    assert driver.manifest.env_kwargs["comm_range"] == 1
    seen = []
    driver.turn_callbacks.append(_KnobProbe("comm_range", seen))  # after the curriculum: the next turn's range
    driver.learn(max_turns=4)
    assert seen == [[4, 4], [1, 1], [1, 1], [1, 1]]
    driver.close()
    assert make_plan(cfg).hyperparams.saved["comm_range_schedule"] == "4->1@0.5"  # what config.yml keeps
    with pytest.raises(ValueError, match="comm_range_schedule"):
        make_plan(dataclasses.replace(cfg, log_path=None, hyperparams={**entry, "comm_range_schedule": "4->"}))
    with pytest.raises(ValueError, match="conflicts with comm_range_schedule"):
        make_plan(dataclasses.replace(cfg, log_path=None, env_kwargs={"comm_range": 2}))
    with pytest.raises(ValueError, match="comm_range"):  # ScoreG has no range to schedule
        make_plan(tiny_config(hyperparams={"comm_range_schedule": "4->1@0.5"}))


def test_share_schedules_of_training_mixtures():
    """``close_scores_schedule`` / ``far_talk_schedule``: float values in [0, 1], the same syntax;
    the training games take the share at turn boundaries; evaluations play without it."""
    from sb3_foraging.analysis.evaluation import condition_kwargs
    from sb3_foraging.population.curriculum import parse_schedule

    close = parse_schedule("0->0.6@0.5", "close_scores_schedule")
    assert [close.value(p) for p in (0.0, 0.4, 0.5, 1.0)] == [0.0, 0.0, 0.6, 0.6] and close.final == 0.6
    ramp = parse_schedule("0.5->0@0.2:0.6", "far_talk_schedule")
    assert ramp.value(0.4) == pytest.approx(0.25) and str(ramp) == "0.5->0@0.2:0.6"
    assert parse_schedule(str(ramp), "far_talk_schedule") == ramp
    assert parse_schedule(0.3, "close_scores_schedule").final == 0.3
    for spec, match in (("0->1.5@0.5", "shares in"), ("x->0.5@0.5", "must start with a share"), (-0.1, "shares in")):
        with pytest.raises(ValueError, match="close_scores_schedule") as info:
            parse_schedule(spec, "close_scores_schedule")
        assert match in str(info.value)
    with pytest.raises(ValueError, match="integers >= 1"):  # the integer knobs stay integers
        parse_max_steps_schedule("30->10.5@0.5")

    cfg = tiny_config(tmp_path=None, eval_freq=ROLLOUT, hyperparams={"close_scores_schedule": "0->0.6@0.5"})
    driver, _ = build_driver(cfg)
    evaluation = [cb for cb in driver.turn_callbacks if isinstance(cb, PopulationEvalCallback)]
    assert evaluation[0].env_kwargs["close_scores"] == 0.6  # the final value, which a test condition zeroes
    assert condition_kwargs("ScoreG", evaluation[0].env_kwargs, score_split="test")["close_scores"] == 0.0
    seen = []
    driver.turn_callbacks.append(_KnobProbe("close_scores", seen))
    driver.learn(max_turns=4)
    assert seen == [[0.0, 0.0], [0.6, 0.6], [0.6, 0.6], [0.6, 0.6]]
    driver.close()
    assert make_plan(cfg).hyperparams.saved["close_scores_schedule"] == "0->0.6@0.5"
    with pytest.raises(ValueError, match="far_talk"):  # ScoreG has no far talk to schedule
        make_plan(tiny_config(hyperparams={"far_talk_schedule": "0.5->0@0.5"}))


def test_success_trigger_syntax_and_placement():
    """``->value@success=share``: the last change waits for the training success share; until it
    fires the schedule reads as without it, and evaluations use its value."""
    from sb3_foraging.population.curriculum import parse_schedule

    close = parse_schedule("0->0.6@success=0.6", "close_scores_schedule")
    assert close.trigger == (0.6, 0.6) and close.final == 0.6 and close.values == (0.0, 0.6)
    assert [close.value(p) for p in (0.0, 0.5, 1.0)] == [0.0, 0.0, 0.0]  # not fired
    fired = close.fired_at(0.3)
    assert [fired.value(p) for p in (0.2, 0.3, 1.0)] == [0.0, 0.6, 0.6] and fired.trigger is None
    assert str(close) == "0->0.6@success=0.6" and parse_schedule(str(close), "close_scores_schedule") == close
    late = parse_schedule("30->20@0.4->10@success=0.55")
    assert [late.fired_at(0.7).value(p) for p in (0.3, 0.5, 0.7)] == [30, 20, 10]
    assert [late.fired_at(0.1).value(p) for p in (0.3, 0.4)] == [30, 10]  # never before the last change
    assert parse_schedule("30->10@0.5").fired_at(0.1) == parse_schedule("30->10@0.5")
    for spec, match in (("0->0.6@success=0.6->0@0.9", "must be the last change"),
                        ("0->0.6@success=0", r"share in \(0, 1\]"), ("0->0.6@success=1.5", r"share in \(0, 1\]"),
                        ("0->1.6@success=0.5", "shares in"), ("0->0.6@sucess=0.5", "success=share")):
        with pytest.raises(ValueError, match="close_scores_schedule") as info:
            parse_schedule(spec, "close_scores_schedule")
        assert re.search(match, str(info.value)), str(info.value)


def test_training_success_pools_the_agents_last_episodes():
    from collections import deque
    from types import SimpleNamespace

    from sb3_foraging.population.curriculum import training_success

    models = [SimpleNamespace(ep_success_buffer=deque([True, False, True], maxlen=100)),
              SimpleNamespace(ep_success_buffer=deque([False], maxlen=100)), SimpleNamespace(ep_success_buffer=None)]
    assert training_success(models) == (0.5, 4)
    share, episodes = training_success(models[2:])
    assert episodes == 0 and np.isnan(share)
    # the drivers' models fill the buffer themselves (SB3's is_success at each episode's end)
    driver, _ = build_driver(tiny_config(n_timesteps=2 * ROLLOUT, env_kwargs={"max_steps": 4}))
    driver.learn(max_turns=2)
    assert [len(m.ep_success_buffer) for m in driver.models] == [32, 32]  # 8 envs x 4 timeouts of 4 steps
    assert training_success(driver.models)[1] == 64
    driver.close()


class _Outcomes:
    """A turn callback, placed before the curriculum, that makes the agents' last training
    episodes read ``successes[turn]`` (one list per turn; 100 episodes each)."""

    def __init__(self, successes):
        self.successes = successes

    def init_callback(self, drv):
        pass

    def on_turn_end(self, drv):
        from collections import deque

        share = self.successes[drv.turn - 1]
        for model in drv.models:
            model.ep_success_buffer = deque([k < 100 * share for k in range(100)], maxlen=100)

    def on_training_end(self, drv):
        pass


def test_success_trigger_fires_once_the_training_success_reaches_it_and_survives_a_resume(tmp_path):
    from sb3_foraging.population.curriculum import GameCurriculumCallback
    from sb3_foraging.utils.run_folder import PopulationManifest

    schedule = {"close_scores_schedule": "0->0.6@success=0.6"}
    driver, _ = build_driver(tiny_config(tmp_path / "a", n_timesteps=8 * ROLLOUT, hyperparams=schedule))
    curriculum = next(cb for cb in driver.turn_callbacks if isinstance(cb, GameCurriculumCallback))
    driver.turn_callbacks.insert(0, _Outcomes([0.5, 0.59, 0.62, 0.3, 0.3, 0.3]))
    seen = []
    driver.turn_callbacks.append(_KnobProbe("close_scores", seen))
    driver.learn(max_turns=4)
    # turns 1 and 2 read 0.5 and 0.59; turn 3 reads 0.62 and fires; it stays on when success falls
    assert seen == [[0.0, 0.0], [0.0, 0.0], [0.6, 0.6], [0.6, 0.6]]
    assert curriculum.fired_steps == 3 * ROLLOUT and driver.manifest.triggers == {"close_scores": 3 * ROLLOUT}
    driver.save()
    driver.close()
    assert PopulationManifest.load(str(tmp_path / "a")).triggers == {"close_scores": 3 * ROLLOUT}

    resumed, _ = build_driver(tiny_config(tmp_path / "b", n_timesteps=8 * ROLLOUT, hyperparams=schedule,
                                          trained_agent=str(tmp_path / "a")))
    resumed.turn_callbacks.insert(0, _Outcomes([0.0] * 8))
    resumed.learn(max_turns=1)  # the manifest's trigger holds: close scores from the first turn on
    assert [vec.game.close_scores for vec in resumed.vec_envs] == [0.6, 0.6]
    assert next(cb for cb in resumed.turn_callbacks if isinstance(cb, GameCurriculumCallback)).fired_steps == 3 * ROLLOUT
    resumed.close()
