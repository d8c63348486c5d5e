"""Studies in one process: report files, pruning, replay, factories' error messages, CLI glue."""

import argparse
import importlib.util
import json
import math
import os
import shlex

import optuna
import pandas as pd
import pytest
import yaml

from sb3_foraging.tuning import (
    TrialReporter,
    add_optimize_args,
    evaluation_steps,
    make_objective,
    make_pruner,
    make_sampler,
    make_storage,
    optimize_from_args,
    replay_from_args,
    replay_trial,
    run_study,
    write_report,
)
from sb3_foraging.tuning.space import parse_policy_kwargs
from sb3_foraging.tuning.study import AllTrialsFailedError, storage_file
from sb3_foraging.utils.hyperparams import parse_key_values

optuna.logging.set_verbosity(optuna.logging.WARNING)

_spec = importlib.util.spec_from_file_location(
    "tuning_fake_train", os.path.join(os.path.dirname(__file__), "tuning_fake_train.py"))
fake = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fake)

BASE = {"n_timesteps": 1000, "n_envs": 8, "policy": "ForagingLstmPolicy",
        "policy_kwargs": "dict(value_grad_to_lstm=True, optimizer_kwargs=dict(eps=1e-5))"}


def parse(argv):
    parser = argparse.ArgumentParser()
    parser.add_argument("--algo", default="rppo")
    parser.add_argument("--env", default="ScoreG-v0")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("-f", "--log-folder", dest="log_folder", default="logs")
    add_optimize_args(parser)
    return parser.parse_args(argv)


def test_evaluation_steps_evenly_spaced():
    assert evaluation_steps(1000, 4) == [250, 500, 750, 1000]
    assert evaluation_steps(10, 3) == [3, 6, 10]
    assert evaluation_steps(2, 5) == [1, 1, 1, 1, 2]
    with pytest.raises(ValueError, match="n_evaluations"):
        evaluation_steps(100, 0)


def test_three_trial_study_writes_report(tmp_path):
    objective = make_objective(BASE, fake.train, n_evaluations=3)
    study = run_study(objective, n_trials=3, sampler="tpe", pruner="median", n_startup_trials=2,
                      seed=0, n_evaluations=3)
    states = [t.state for t in study.trials]
    assert len(states) == 3 and all(s == optuna.trial.TrialState.COMPLETE for s in states)
    for t in study.trials:  # the objective is the fake's known function of the hyperparameters
        assert t.value == pytest.approx(fake.final_value(json.loads(t.user_attrs["hyperparams_json"])))
        assert sorted(t.intermediate_values) == [0, 1, 2]

    out = write_report(study, str(tmp_path), "ScoreG-v0", BASE)
    frame = pd.read_csv(out["trials_csv"])
    assert len(frame) == 3 and {"number", "value", "state", "params_learning_rate",
                                "user_attrs_batch_size"} <= set(frame.columns)
    block = yaml.safe_load(open(out["best_hyperparams"]))
    entry = block["ScoreG-v0"]
    best = study.best_trial
    assert entry == json.loads(best.user_attrs["hyperparams_json"])  # exactly what was trained
    assert entry["n_timesteps"] == 1000 and entry["policy"] == "ForagingLstmPolicy"
    kw = parse_policy_kwargs(entry["policy_kwargs"])
    assert kw["value_grad_to_lstm"] == "True" and kw["optimizer_kwargs"] == "dict(eps=1e-5)"
    text = open(out["best_hyperparams"]).read()
    assert text.startswith(f"# Best trial {best.number}")
    # the -params line of the header gives back the sampled values, as the command line parses them
    line = next(x for x in text.splitlines() if "-params " in x).split("-params ", 1)[1]
    given = parse_key_values(shlex.split(line), "-params")
    assert {"learning_rate", "n_steps", "batch_size", "turn_timesteps", "policy_kwargs"} <= set(given)
    as_yaml = parse_key_values([f"{key}:{entry[key]}" for key in given], "-params")  # the YAML's strings, parsed
    assert given == as_yaml and given["n_steps"] == entry["n_steps"]
    for name in ("optimization_history", "intermediate_values", "param_importances"):
        assert out[name] and os.path.getsize(out[name]) > 1000, name


def test_report_skips_importances_with_one_complete_trial(tmp_path):
    study = run_study(make_objective(BASE, fake.train, 2), n_trials=1, sampler="random",
                      pruner="none", seed=1)
    out = write_report(study, str(tmp_path), "ScoreG-v0", BASE)
    assert out["param_importances"] is None and not (tmp_path / "param_importances.png").exists()
    assert os.path.exists(out["optimization_history"]) and os.path.exists(out["best_hyperparams"])


def test_bad_trial_is_pruned_by_the_median_pruner():
    """Two good trials (lr 1e-3 -> 1.0), then lr 1e-5 (-> 1/3 at every step): pruned at warm-up end."""
    n_eval = 6  # median pruner warm-up = 6 // 3 = 2: earliest prune at evaluation index 2
    study = optuna.create_study(direction="maximize", sampler=make_sampler("random", seed=0),
                                pruner=make_pruner("median", n_startup_trials=2, n_evaluations=n_eval))
    for lr in (1e-3, 1e-3, 1e-5, 1e-3):
        study.enqueue_trial({"learning_rate": lr, "lr_schedule": "constant"})
    run_study(make_objective(BASE, fake.train, n_eval), n_trials=4, study=study, n_evaluations=n_eval)
    s = [t.state for t in study.trials]
    TS = optuna.trial.TrialState
    assert s == [TS.COMPLETE, TS.COMPLETE, TS.PRUNED, TS.COMPLETE]
    assert sorted(study.trials[2].intermediate_values) == [0, 1, 2]
    assert study.best_value == pytest.approx(1.0)


def test_reporter_prunes_non_finite_and_indexes_by_budget_fraction():
    study = optuna.create_study(direction="maximize", pruner=optuna.pruners.NopPruner())
    trial = study.ask()
    reporter = TrialReporter(trial, n_evaluations=4)
    assert not reporter.due(100, 1000) and reporter.due(250, 1000)
    reporter.report(0.2, 260, 1000)
    reporter.report(0.5, 800, 1000)  # one long turn crossed 500 and 750: index of 750
    assert [h[0] for h in reporter.history] == [0, 2] and reporter.due(1000, 1000)
    with pytest.raises(optuna.TrialPruned):
        reporter.report(math.nan, 1000, 1000)
    with pytest.raises(ValueError, match="objective"):
        TrialReporter(trial, 2, objective="return")

    def diverges(hp, rep):
        return float("nan")

    study2 = run_study(make_objective(BASE, diverges, 2), n_trials=1, pruner="none", sampler="random")
    assert study2.trials[0].state == optuna.trial.TrialState.PRUNED


def test_failing_trials_are_recorded_and_all_failed_is_loud():
    calls = []

    def sometimes(hp, rep):
        calls.append(1)
        if len(calls) == 1:
            raise ValueError("Expected parameter logits to satisfy the constraint (NaN)")
        return fake.train(hp, rep)

    study = run_study(make_objective(BASE, sometimes, 2), n_trials=2, sampler="random", pruner="none")
    assert [t.state.name for t in study.trials] == ["FAIL", "COMPLETE"]
    assert "ValueError" in study.trials[0].user_attrs["fail_reason"]

    def broken(hp, rep):
        raise ValueError("wiring bug")

    with pytest.raises(RuntimeError, match="wiring bug"):
        run_study(make_objective(BASE, broken, 2), n_trials=2, sampler="random", pruner="none")


HAS_PG_DRIVER = any(importlib.util.find_spec(m) is not None for m in ("psycopg", "psycopg2"))


@pytest.mark.parametrize("storage, match", [
    ("foo://nowhere", "unknown database dialect"),
    ("not a url", "neither a journal file"),
    ("study.db", "neither a journal file"),
    ("sqlite://", "in-memory SQLite"),
    ("postgresql://u:secret@host:bad_port/db", "not a valid database URL"),
    ("mysql://u@localhost/db", "driver"),
    pytest.param("postgresql://sb3f:secret@127.0.0.1:1/optuna", "could not open storage",
                 marks=pytest.mark.skipif(not HAS_PG_DRIVER, reason="no PostgreSQL driver (pip install -e '.[test]')")),
])
def test_bad_storage_fails_with_clear_value_error(storage, match):
    with pytest.raises(ValueError, match=match) as info:
        make_storage(storage)
    assert "secret" not in str(info.value)  # passwords never printed


def test_postgresql_without_a_driver_says_which_to_install(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name in ("psycopg", "psycopg2") else real(name, *a))
    with pytest.raises(ValueError, match="needs a PostgreSQL driver: pip install psycopg2-binary") as info:
        make_storage("postgresql://sb3f:secret@127.0.0.1:1/optuna")
    assert "secret" not in str(info.value)


@pytest.mark.parametrize("kind, maker", [("sampler", make_sampler), ("pruner", make_pruner)])
def test_bad_sampler_or_pruner_name(kind, maker):
    with pytest.raises(ValueError, match=f"unknown {kind} 'bogus'"):
        maker("bogus")


def test_bad_flags_fail_before_any_storage_is_opened(tmp_path):
    journal = tmp_path / "never.log"
    for argv, match in ((["--sampler", "bogus"], "sampler"), (["--pruner", "bogus"], "pruner")):
        args = parse(["-optimize", "--storage", str(journal)])
        setattr(args, argv[0][2:], argv[1])  # as if argparse had no choices
        with pytest.raises(ValueError, match=match):
            optimize_from_args(args, fake.train, BASE, log_dir=str(tmp_path / "r"))
    assert not journal.exists()


def test_cmaes_sampler_or_clear_import_error(monkeypatch):
    if importlib.util.find_spec("cmaes") is None:
        with pytest.raises(ImportError, match="pip install cmaes"):
            make_sampler("cmaes")
    else:
        assert isinstance(make_sampler("cmaes", seed=0), optuna.samplers.CmaEsSampler)


def test_file_storages_open(tmp_path):
    journal = make_storage(str(tmp_path / "sub" / "study.log"))
    assert isinstance(journal, optuna.storages.JournalStorage)
    sqlite = make_storage(f"sqlite:///{tmp_path}/db/study.db")
    assert isinstance(sqlite, optuna.storages.RDBStorage)
    assert make_storage(None) is None and make_storage("") is None


def test_optimize_from_args_then_replay_trial(tmp_path):
    storage = f"sqlite:///{tmp_path}/study.db"
    args = parse(["-optimize", "--n-trials", "3", "--sampler", "random", "--pruner", "none",
                  "--n-evaluations", "2", "--storage", storage, "-f", str(tmp_path / "logs"),
                  "--optimization-log-path", str(tmp_path / "trials"), "--no-optim-plots"])
    result = optimize_from_args(args, fake.train, BASE, verbose=0)
    assert result.study.study_name == "rppo_ScoreG-v0"
    assert result.log_dir == os.path.join(str(tmp_path / "logs"), "rppo", "ScoreG-v0_optuna_rppo_ScoreG-v0")
    assert os.path.exists(os.path.join(result.log_dir, "trials.csv"))
    assert sorted(os.listdir(tmp_path / "trials")) == ["trial_0", "trial_1", "trial_2"]
    assert result.best_hyperparams == json.loads(result.study.best_trial.user_attrs["hyperparams_json"])

    # --trial-id from a fresh "process": same stored parameters, same hyperparameters
    replay_args = parse(["--trial-id", "1", "--storage", storage])
    replayed = replay_from_args(replay_args, BASE)
    assert replayed == json.loads(result.study.trials[1].user_attrs["hyperparams_json"])
    assert replay_trial(result.study, BASE, trial_id=1) == replayed
    with pytest.raises(ValueError, match="trial_id 7"):
        replay_from_args(parse(["--trial-id", "7", "--storage", storage]), BASE)
    with pytest.raises(ValueError, match="not found"):
        replay_from_args(parse(["--trial-id", "0", "--storage", storage, "--study-name", "x"]), BASE)
    with pytest.raises(ValueError, match="needs --storage"):
        replay_from_args(parse(["--trial-id", "0"]), BASE)
    for missing in (str(tmp_path / "typo.log"), f"sqlite:///{tmp_path / 'typo.db'}"):  # a mistyped path
        with pytest.raises(ValueError, match="no such file"):
            replay_from_args(parse(["--trial-id", "0", "--storage", missing]), BASE)
    assert not (tmp_path / "typo.log").exists() and not (tmp_path / "typo.db").exists()  # nothing left behind

    # rerunning the same command resumes the same study
    again = optimize_from_args(args, fake.train, BASE, verbose=0)
    assert len(again.study.trials) == 6


def test_enqueued_parameters_are_a_new_studys_first_trial_only(tmp_path):
    storage = f"sqlite:///{tmp_path}/study.db"
    args = parse(["-optimize", "--n-trials", "2", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1",
                  "--storage", storage, "-f", str(tmp_path / "logs"), "--no-optim-plots"])
    baseline = {"learning_rate": 5e-4, "lr_schedule": "constant", "n_steps": 32, "n_minibatches": 4,
                "n_epochs": 4, "clip_range": 0.1, "gamma": 0.99, "gae_lambda": 0.95, "action_ent_coef": 0.01,
                "message_ent_coef": 0.002, "lstm_hidden_size": 128, "turn_rollouts": 1}
    first = optimize_from_args(args, fake.train, BASE, verbose=0, enqueue=[baseline])
    assert first.study.trials[0].params == baseline and first.study.trials[1].params != baseline
    again = optimize_from_args(args, fake.train, BASE, verbose=0, enqueue=[baseline])  # resumed: not again
    assert [t.params == baseline for t in again.study.trials] == [True, False, False, False]


def test_run_study_argument_checks():
    obj = make_objective(BASE, fake.train, 2)
    with pytest.raises(ValueError, match="never stops"):
        run_study(obj)
    with pytest.raises(ValueError, match="n_jobs"):
        run_study(obj, n_trials=1, n_jobs=0)
    with pytest.raises(ValueError, match="objective"):
        make_objective(BASE, fake.train, 2, objective="sr")


def test_threads_share_an_in_memory_study():
    study = run_study(make_objective(BASE, fake.train, 2), n_trials=4, n_jobs=2, sampler="tpe",
                      pruner="none", n_startup_trials=2, seed=0)
    assert len(study.trials) == 4 and all(t.state.name == "COMPLETE" for t in study.trials)


def test_resumed_shared_study_does_not_replay_start_up_trials(tmp_path):
    storage = str(tmp_path / "resume.log")
    kwargs = dict(n_trials=2, sampler="random", pruner="none", storage=storage, study_name="r", seed=0)
    run_study(make_objective(BASE, fake.train, 1), **kwargs)
    study = run_study(make_objective(BASE, fake.train, 1), **kwargs)  # same command again
    params = [t.params["learning_rate"] for t in study.trials]
    assert len(params) == 4 and len(set(params)) == 4
    # an in-memory study stays reproducible from its seed
    a = run_study(make_objective(BASE, fake.train, 1), n_trials=2, sampler="random", pruner="none", seed=5)
    b = run_study(make_objective(BASE, fake.train, 1), n_trials=2, sampler="random", pruner="none", seed=5)
    assert [t.params for t in a.trials] == [t.params for t in b.trials]


def test_a_stored_study_goes_on_only_with_the_flags_it_started_with(tmp_path):
    storage = f"sqlite:///{tmp_path}/study.db"
    common = ["-optimize", "--n-trials", "1", "--sampler", "random", "--pruner", "none", "--storage", storage,
              "-f", str(tmp_path / "logs"), "--no-optim-plots"]
    first = optimize_from_args(parse([*common, "--n-evaluations", "2"]), fake.train, BASE, verbose=0)
    assert first.study.user_attrs["sweep"]["n_evaluations"] == 2
    with pytest.raises(ValueError, match=r"--n-evaluations 3 \(the study has 2\)"):
        optimize_from_args(parse([*common, "--n-evaluations", "3"]), fake.train, BASE, verbose=0)
    with pytest.raises(ValueError, match="--objective 'mean_return'"):
        optimize_from_args(parse([*common, "--n-evaluations", "2", "--objective", "mean_return"]), fake.train, BASE,
                           verbose=0)
    again = optimize_from_args(parse([*common, "--n-evaluations", "2"]), fake.train, BASE, verbose=0)
    assert len(again.study.trials) == 2


def test_a_stored_study_goes_on_only_in_the_space_its_trials_were_drawn_from(tmp_path):
    from sb3_foraging.tuning.space import DEFAULT_RPPO_SPACE, LANGUAGE_SPACE

    storage = str(tmp_path / "study.log")
    args = parse(["-optimize", "--n-trials", "1", "--sampler", "random", "--pruner", "none", "--storage", storage,
                  "-f", str(tmp_path / "logs"), "--no-optim-plots", "--n-evaluations", "1"])
    base = {**BASE, "n_steps": 32, "batch_size": 64, "message_explore": 1.0, "message_explore_steps": 3_000_000}
    first = optimize_from_args(args, fake.train, base, space=LANGUAGE_SPACE, verbose=0)
    assert first.study.trials[0].params["message_explore_steps"] in (750_000, 1_500_000, 3_000_000)
    with pytest.raises(ValueError, match=r"another search space \(it differs in action_ent_coef, .*"
                                         r"message_explore_steps.*\); go on with the same --search-space"):
        optimize_from_args(args, fake.train, base, space=DEFAULT_RPPO_SPACE, verbose=0)
    again = optimize_from_args(args, fake.train, base, space=LANGUAGE_SPACE, verbose=0)
    assert len(again.study.trials) == 2


def test_a_study_stopped_before_its_first_trial_takes_the_next_commands_flags(tmp_path):
    storage = f"sqlite:///{tmp_path}/study.db"
    opened = optuna.create_study(storage=storage, study_name="rppo_ScoreG-v0", direction="maximize")
    opened.set_user_attr("sweep", {"n_evaluations": 3})  # a first command stopped before any trial started
    opened.enqueue_trial({"n_epochs": 4})  # its baseline still waits
    args = parse(["-optimize", "--n-trials", "1", "--sampler", "random", "--pruner", "none", "--storage", storage,
                  "-f", str(tmp_path / "logs"), "--no-optim-plots", "--n-evaluations", "2"])
    result = optimize_from_args(args, fake.train, BASE, verbose=0)
    assert result.study.user_attrs["sweep"]["n_evaluations"] == 2
    assert [t.state.name for t in result.study.trials] == ["COMPLETE"]  # the waiting baseline ran, under the new flags


def test_another_sweeps_trial_folders_are_never_overwritten(tmp_path):
    argv = ["-optimize", "--n-trials", "1", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1",
            "-f", str(tmp_path / "logs"), "--optimization-log-path", str(tmp_path / "trials"), "--no-optim-plots"]
    optimize_from_args(parse(argv), fake.train, BASE, log_dir=str(tmp_path / "a"), verbose=0)
    (tmp_path / "trials" / "trial_0" / "agent_0.zip").write_bytes(b"the first sweep's agent")
    with pytest.raises(ValueError, match="holds the trials of another sweep .trial_0"):  # a new in-memory study
        optimize_from_args(parse(argv), fake.train, BASE, log_dir=str(tmp_path / "b"), verbose=0)
    assert (tmp_path / "trials" / "trial_0" / "agent_0.zip").read_bytes() == b"the first sweep's agent"
    # a trial whose own folder is taken (another study's trial 1 there) fails with that as its reason
    (tmp_path / "trials" / "trial_1").mkdir()
    (tmp_path / "trials" / "trial_1" / "population.yml").write_text("another study's run")
    study = _study_at_trial_1()
    with pytest.raises(AllTrialsFailedError, match="already holds a run"):
        run_study(make_objective(BASE, fake.train, 1, optimization_log_path=str(tmp_path / "trials")),
                  n_trials=1, study=study)
    assert study.trials[1].state.name == "FAIL" and "already holds a run" in study.trials[1].user_attrs["fail_reason"]
    assert (tmp_path / "trials" / "trial_1" / "population.yml").read_text() == "another study's run"


def _study_at_trial_1():
    study = optuna.create_study(direction="maximize")
    study.add_trial(optuna.trial.create_trial(state=optuna.trial.TrialState.FAIL))
    return study


def test_a_sweep_whose_trials_all_fail_still_writes_its_report(tmp_path):
    def broken(hp, rep):
        raise ValueError("wiring bug")

    argv = ["-optimize", "--n-trials", "2", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1",
            "--no-optim-plots"]
    with pytest.raises(RuntimeError, match=r"wiring bug.*trials.csv"):
        optimize_from_args(parse(argv), broken, BASE, log_dir=str(tmp_path / "report"), verbose=0)
    trials = pd.read_csv(tmp_path / "report" / "trials.csv")
    assert list(trials["state"]) == ["FAIL", "FAIL"] and trials["user_attrs_fail_reason"].str.contains("wiring bug").all()


def test_a_full_study_names_the_running_trials_that_fill_it(tmp_path, caplog):
    storage = make_storage(str(tmp_path / "study.log"))
    optuna.create_study(study_name="s", storage=storage).ask()  # a worker killed mid-trial: RUNNING for good
    with caplog.at_level("WARNING", logger="sb3_foraging.tuning.study"):
        study = run_study(make_objective(BASE, fake.train, 1), n_trials=3, max_total_trials=1, storage=storage,
                          study_name="s", sampler="random", pruner="none")
    assert [t.state.name for t in study.trials] == ["RUNNING"]
    assert "trials [0] are RUNNING" in caplog.text and "raise --max-total-trials" in caplog.text


def test_a_trial_of_a_sweep_with_held_values_replays_in_that_sweeps_space(tmp_path):
    from sb3_foraging.tuning.space import DEFAULT_RPPO_SPACE, space_for_run, space_holding

    storage = f"sqlite:///{tmp_path}/study.db"
    space = space_holding(space_for_run(DEFAULT_RPPO_SPACE, "parallel"), {"learning_rate": 1e-3}, 8)
    argv = ["-optimize", "--n-trials", "1", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1",
            "--storage", storage, "-f", str(tmp_path / "logs"), "--no-optim-plots"]
    result = optimize_from_args(parse(argv), fake.train, BASE, space=space, verbose=0)
    assert "learning_rate" not in result.study.trials[0].params  # held: not a sampled parameter
    replayed = replay_from_args(parse(["--trial-id", "0", "--storage", storage]), BASE)
    assert replayed == json.loads(result.study.trials[0].user_attrs["hyperparams_json"])
    assert replayed["learning_rate"] == 1e-3 and "turn_timesteps" not in replayed


def test_storage_file_names_the_file_a_journal_or_sqlite_storage_would_create():
    assert storage_file(" runs/study.log ") == "runs/study.log"
    assert storage_file("sqlite:///runs/study.db") == "runs/study.db"
    assert storage_file("sqlite:////abs/study.db") == "/abs/study.db"
    for no_file in ("sqlite:///:memory:", "postgresql://user:pw@host/db", "study.db", "not a url://"):
        assert storage_file(no_file) is None  # a server, or a string make_storage refuses itself


def test_the_sweep_seed_is_printed_once_the_study_is_open(tmp_path, capsys):
    argv = ["-optimize", "--n-trials", "1", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1",
            "--no-optim-plots", "-f", str(tmp_path / "logs")]
    with pytest.raises(ValueError, match="neither a journal"):
        optimize_from_args(parse([*argv, "--seed", "11", "--storage", "typo.db"]), fake.train, BASE, verbose=1)
    assert "seed" not in capsys.readouterr().out  # a refused storage: no seed to repeat
    optimize_from_args(parse([*argv, "--seed", "11"]), fake.train, BASE, verbose=1)
    assert "seed 11 (pass --seed 11 to repeat this sweep)" in capsys.readouterr().out


class _StopsOnce:
    """A resumable ``TrainFn``: its first trial saves a "population" after one of three
    evaluations and is stopped (as Ctrl-C would); every later call records what it was given."""

    resumable = True

    def __init__(self):
        self.calls = []

    def __call__(self, hyperparams, reporter):
        self.calls.append({"resume_from": reporter.resume_from, "history": list(reporter.history),
                           "lr": hyperparams["learning_rate"]})
        points = reporter.evaluation_steps(300)
        for k, step in enumerate(points):
            if reporter.due(step, 300):
                reporter.report(0.1 * (k + 1), step, 300)
            if len(self.calls) == 1 and k == 0:
                with open(os.path.join(reporter.log_dir, "population.yml"), "w") as f:
                    f.write("steps_per_agent: [100]\n")
                raise KeyboardInterrupt
        return reporter.last_value


def test_a_stopped_trial_goes_on_from_its_saved_population_when_the_sweep_runs_again(tmp_path):
    storage, trials = str(tmp_path / "study.log"), tmp_path / "trials"
    argv = ["-optimize", "--n-trials", "1", "--sampler", "random", "--pruner", "median", "--n-startup-trials", "0",
            "--storage", storage, "-f", str(tmp_path / "logs"), "--no-optim-plots", "--n-evaluations", "3",
            "--optimization-log-path", str(trials)]
    train = _StopsOnce()
    first = optimize_from_args(parse(argv), train, BASE, verbose=0)
    assert first.interrupted and [t.state.name for t in first.study.trials] == ["FAIL"]
    assert first.study.trials[0].intermediate_values == {0: 0.1}
    again = optimize_from_args(parse(argv), train, BASE, verbose=0)
    stopped, resumed = again.study.trials
    assert resumed.state.name == "COMPLETE" and resumed.user_attrs["resumes"] == 0
    assert resumed.params == stopped.params
    assert train.calls[1] == {"resume_from": str(trials / "trial_0"), "history": [(0, 100, 0.1)],
                              "lr": train.calls[0]["lr"]}
    assert resumed.intermediate_values == {0: 0.1, 1: pytest.approx(0.2), 2: pytest.approx(0.3)}
    assert resumed.value == pytest.approx(0.3)
    # going on once is enough: a third run starts a new trial, not a second copy of trial 0
    third = optimize_from_args(parse(argv), train, BASE, verbose=0)
    assert "resumes" not in third.study.trials[2].user_attrs and train.calls[2]["resume_from"] is None


def test_a_stopped_trial_is_not_resumed_without_a_saved_population_or_by_a_plain_train_fn(tmp_path):
    storage, trials = str(tmp_path / "study.log"), tmp_path / "trials"
    argv = ["-optimize", "--n-trials", "1", "--sampler", "random", "--pruner", "none", "--storage", storage,
            "-f", str(tmp_path / "logs"), "--no-optim-plots", "--n-evaluations", "3",
            "--optimization-log-path", str(trials)]
    train = _StopsOnce()
    optimize_from_args(parse(argv), train, BASE, verbose=0)
    plain = lambda hyperparams, reporter: fake.train(hyperparams, reporter)  # noqa: E731 - no resumable flag
    study = optimize_from_args(parse(argv), plain, BASE, verbose=0).study
    assert [t.state.name for t in study.trials] == ["FAIL", "COMPLETE"] and "resumes" not in study.trials[1].user_attrs
    os.remove(trials / "trial_0" / "population.yml")  # stopped before anything was saved
    optimize_from_args(parse(argv), train, BASE, verbose=0)
    assert train.calls[-1]["resume_from"] is None
