"""Turn callbacks read a driver through PopulationView: any object with its counters works,
and the sequential driver is one."""

import os

import numpy as np
import pytest

from sb3_foraging.population.driver import TurnDriver
from sb3_foraging.population.experiment import ExperimentConfig, build_driver, load_entry
from sb3_foraging.population.turn_callbacks import (
    EveryNSteps,
    PopulationCheckpointCallback,
    PopulationProgressBarCallback,
    PopulationView,
)


class CountingView:
    """A population of ``n_agents`` whose agents all have ``steps`` env steps; not a driver."""

    def __init__(self, n_agents=3, budget=100):
        self.models, self.turn, self.total_timesteps_per_agent, self.logger = [None] * n_agents, 0, budget, None
        self.steps, self.saved = 0, []

    n_agents = property(lambda self: len(self.models))
    min_steps = property(lambda self: self.steps)
    total_steps = property(lambda self: self.steps * self.n_agents)
    wall_time = property(lambda self: 0.0)
    bank_device = property(lambda self: "cpu")

    def save(self, folder=None):
        self.saved.append(folder)
        return folder

    def advance(self, steps):
        self.steps += steps
        self.turn += 1


def test_a_counting_view_is_a_population_view_and_a_bare_object_is_not():
    assert isinstance(CountingView(), PopulationView)
    assert not isinstance(object(), PopulationView)


def test_checkpoints_fire_when_the_smallest_step_count_crosses_a_multiple(tmp_path):
    view = CountingView()
    callback = PopulationCheckpointCallback(save_freq=25, save_path=str(tmp_path))
    callback.init_callback(view)
    for _ in range(6):
        view.advance(10)
        assert callback.on_turn_end(view) is True
    # 10, 20 | 30 | 40 | 50 | 60: multiples of 25 crossed after 30 and 50 steps
    assert view.saved == [os.path.join(str(tmp_path), f"population_{s}_steps") for s in (30, 50)]


def test_every_n_steps_starts_counting_from_where_the_population_is():
    view = CountingView()
    view.advance(60)  # a resumed population: no catch-up firing
    due = EveryNSteps(25)
    due.init_callback(view)
    assert not due._due(view)
    view.advance(15)
    assert due._due(view) and not due._due(view)


def test_progress_bar_follows_the_population_steps(tmp_path):
    view = CountingView(n_agents=2, budget=50)
    with open(tmp_path / "bar.txt", "w", encoding="utf-8") as handle:
        bar = PopulationProgressBarCallback(file=handle)
        bar.init_callback(view)
        assert bar.bar.total == 100
        view.advance(20)
        bar.on_agent_end(view, 0)
        assert bar.bar.n == 40
        view.advance(40)  # past the budget: the bar stops at its total
        bar.on_turn_end(view)
        assert bar.bar.n == 100
        bar.on_training_end(view)
        assert bar.bar is None


def test_turn_driver_is_a_population_view():
    entry, where = load_entry("ScoreG-v0")
    entry.update(n_envs=2, n_steps=4, batch_size=8, n_epochs=1)
    driver, _ = build_driver(ExperimentConfig(env_id="ScoreG-v0", hyperparams=entry, hyperparams_source=where,
                                              population_size=2, seed=1, n_timesteps=8, device="cpu", verbose=0))
    try:
        assert isinstance(driver, TurnDriver) and isinstance(driver, PopulationView)
        assert (driver.n_agents, driver.min_steps, driver.total_steps, driver.turn) == (2, 0, 0, 0)
        assert np.isfinite(driver.wall_time)
    finally:
        driver.close()


def test_a_view_missing_a_counter_is_refused():
    class NoCounters:
        models, turn, total_timesteps_per_agent, logger = [], 0, None, None

        def save(self, folder=None):
            return folder

    assert not isinstance(NoCounters(), PopulationView)
    with pytest.raises(AttributeError, match="min_steps"):
        EveryNSteps(5).init_callback(NoCounters())


def test_a_reading_at_the_target_stops_training_only_when_more_episodes_confirm_it(tmp_path, monkeypatch):
    """Scripted evaluations: 0.96 confirmed at 0.94 goes on, 0.97 confirmed at 0.955 stops; the
    confirmation plays its own episodes (another seed, ``confirm_episodes`` per pair)."""
    import csv

    import sb3_foraging.population.turn_callbacks as tc
    from sb3_foraging.utils.seeding import derived_seed

    readings, calls = iter([0.80, 0.96, 0.94, 0.97, 0.955]), []

    def scripted(models, env_id, env_kwargs, n_episodes, seed, **kwargs):
        calls.append((n_episodes, seed))
        cross = next(readings)
        return {"cross_sr": cross, "self_sr": cross, "ic": 1.0, "mean_return": 0.0, "outcome_shares": {"success": cross}}

    monkeypatch.setattr(tc, "evaluate_population", scripted)
    view = CountingView()
    callback = tc.PopulationEvalCallback(10, "ScoreG-v0", n_episodes=100, seed=7, stop_cross_sr=0.95,
                                         confirm_episodes=1000, verbose=0, log_path=str(tmp_path))
    callback._bank = object()  # no real bank: the evaluations are scripted
    callback.init_callback(view)
    going_on = []
    for _ in range(3):
        view.advance(10)
        going_on.append(callback.on_turn_end(view))
    assert going_on == [True, True, False]
    assert [row["confirm_cross_sr"] for row in callback.history] == [None, 0.94, 0.955]
    assert calls == [(100, 7), (100, 7), (1000, derived_seed(7, "confirm")), (100, 7), (1000, derived_seed(7, "confirm"))]
    with open(tmp_path / "evaluations.csv", newline="") as handle:
        assert [r["confirm_cross_sr"] for r in csv.DictReader(handle)] == ["", "0.94", "0.955"]
    # without confirmation the first reading at the target stops, and rows have no such column
    readings, calls = iter([0.96]), []
    plain = tc.PopulationEvalCallback(10, "ScoreG-v0", seed=7, stop_cross_sr=0.95, verbose=0)
    plain._bank = object()
    plain.init_callback(view)
    view.advance(10)
    assert plain.on_turn_end(view) is False and "confirm_cross_sr" not in plain.history[0] and len(calls) == 1
    with pytest.raises(ValueError, match="confirm_episodes=-5"):
        tc.PopulationEvalCallback(10, "ScoreG-v0", confirm_episodes=-5)


def test_a_reading_within_the_margin_under_the_target_is_confirmed_and_the_confirmation_decides(monkeypatch):
    """Readings 0.91 (under 0.95 - 0.03: no confirmation), 0.93 confirmed at 0.94 (goes on),
    0.925 confirmed at 0.955 (stops): a population the curve's own episodes read low is judged on
    the confirmation's. With no margin the same readings are never confirmed."""
    import sb3_foraging.population.turn_callbacks as tc

    def scripted_with(readings, calls):
        def scripted(models, env_id, env_kwargs, n_episodes, seed, **kwargs):
            calls.append(n_episodes)
            cross = next(readings)
            return {"cross_sr": cross, "self_sr": cross, "ic": 1.0, "mean_return": 0.0,
                    "outcome_shares": {"success": cross}}
        return scripted

    def run(margin, readings, turns):
        calls = []
        monkeypatch.setattr(tc, "evaluate_population", scripted_with(iter(readings), calls))
        view = CountingView()
        callback = tc.PopulationEvalCallback(10, "ScoreG-v0", n_episodes=100, seed=7, stop_cross_sr=0.95,
                                             confirm_episodes=1000, confirm_margin=margin, verbose=0)
        callback._bank = object()
        callback.init_callback(view)
        going_on = []
        for _ in range(turns):
            view.advance(10)
            going_on.append(callback.on_turn_end(view))
        return going_on, [row["confirm_cross_sr"] for row in callback.history], calls

    going_on, confirms, calls = run(0.03, [0.91, 0.93, 0.94, 0.925, 0.955], 3)
    assert going_on == [True, True, False]
    assert confirms == [None, 0.94, 0.955] and calls == [100, 100, 1000, 100, 1000]
    going_on, confirms, calls = run(0.0, [0.91, 0.93, 0.925], 3)
    assert going_on == [True, True, True] and confirms == [None, None, None] and calls == [100, 100, 100]
    for bad in (-0.01, 1.0, True, "0.03"):
        with pytest.raises(ValueError, match="confirm_margin="):
            tc.PopulationEvalCallback(10, "ScoreG-v0", confirm_episodes=1000, confirm_margin=bad)


@pytest.mark.parametrize("row, reached", [
    ({"cross_sr": 0.96}, True),  # an older curve: the reading alone
    ({"cross_sr": 0.96, "confirm_cross_sr": None}, True),
    ({"cross_sr": 0.96, "confirm_cross_sr": float("nan")}, True),
    ({"cross_sr": 0.96, "confirm_cross_sr": 0.949}, False),
    ({"cross_sr": 0.95, "confirm_cross_sr": 0.95}, True),
    ({"cross_sr": 0.93, "confirm_cross_sr": 0.951}, True),  # a reading within the margin, confirmed
    ({"cross_sr": 0.949}, False),
    ({"cross_sr": None}, False),
])
def test_reaches_target_is_the_confirmation_where_there_is_one_else_the_reading(row, reached):
    from sb3_foraging.population.turn_callbacks import reaches_target

    assert reaches_target(row, 0.95) is reached
