"""What keeps a suite's runs whole: one process per run, checks before anything moves, the budget
judged on every agent, a report that cannot stop training and reads the same whoever writes it."""

import json
import os
import shutil
import socket

import pytest
import yaml

from sb3_foraging.suite import cli
from sb3_foraging.suite.report import build_report
from sb3_foraging.suite.runner import RunBusyError, run_is_held, run_lock, run_setting, trained_steps, write_status
from sb3_foraging.suite.settings import load_suite
from sb3_foraging.suite.table import BELOW_BUDGET, collect_row, read_runs
from sb3_foraging.utils.run_folder import PopulationManifest


def _suite(tmp_path, budget=128, name="suite.yml", **setting):
    path = tmp_path / name
    path.write_text(yaml.safe_dump({
        "defaults": {"seeds": [0, 1], "budget": budget, "eval_every": 64, "eval_episodes": 4, "checkpoint_every": 64,
                     "evaluation": {"n_episodes": 8, "decoding": False, "plots": False, "language": False}},
        "settings": {"ScoreG-P2-FC-XP": {"hyperparams": {"n_envs": 8, "n_steps": 8, "batch_size": 32, "n_epochs": 1},
                                         **setting}},
        "groups": {"table1": ["ScoreG-P2-FC-XP"]}}), encoding="utf-8")
    return load_suite(str(path))


def _status(folder):
    with open(os.path.join(folder, "status.json"), encoding="utf-8") as handle:
        return json.load(handle)


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """One finished 2-agent run at 128 env steps per agent (trained once for the module)."""
    tmp_path = tmp_path_factory.mktemp("finished")
    spec = _suite(tmp_path).select()[0]
    folder = str(tmp_path / "run")
    row = run_setting(spec, folder)
    assert row["status"] == "done"
    return folder


def _copy(finished_run, tmp_path):
    folder = str(tmp_path / "run")
    shutil.copytree(finished_run, folder)
    return folder


def test_a_run_another_process_holds_is_refused_and_nothing_is_written(finished_run, tmp_path):
    folder = _copy(finished_run, tmp_path)
    os.remove(os.path.join(folder, "result.json"))  # a run under way, as far as the folder says
    before = _status(folder)
    spec = _suite(tmp_path, budget=256).select()[0]
    with run_lock(folder):  # another process trains it (flock: a second open file is another holder)
        with pytest.raises(RunBusyError, match=f"pid {os.getpid()}"):
            run_setting(spec, folder)
    assert _status(folder) == before and trained_steps(folder) == 128


def test_a_finished_run_refused_for_changed_settings_keeps_its_result(finished_run, tmp_path):
    folder = _copy(finished_run, tmp_path)
    changed = _suite(tmp_path, budget=256, env_kwargs={"grid_size": 6}).select()[0]  # budget raised AND a key changed
    with pytest.raises(ValueError, match="env_kwargs"):
        run_setting(changed, folder)
    assert os.path.isfile(os.path.join(folder, "result.json"))  # not set aside: Table 1 still has it
    assert not any(name.startswith("result_") for name in os.listdir(folder))


def test_the_budget_is_spent_when_every_agent_has_spent_it(finished_run, tmp_path):
    folder = _copy(finished_run, tmp_path)
    os.remove(os.path.join(folder, "result.json"))
    population = os.path.join(folder, "population")
    manifest = PopulationManifest.load(population)
    assert manifest.steps_per_agent == [128, 128]
    # a stop after agent 0's turn: agent 0 at the budget, agent 1 a turn behind
    with open(os.path.join(population, "population.yml"), encoding="utf-8") as handle:
        data = yaml.safe_load(handle)
    data["steps_per_agent"] = [128, 64]
    with open(os.path.join(population, "population.yml"), "w", encoding="utf-8") as handle:
        yaml.safe_dump(data, handle)
    import zipfile  # the agent's own counter, which the driver resumes from

    from sb3_contrib import RecurrentPPO

    model = RecurrentPPO.load(os.path.join(population, "agent_1.zip"), device="cpu")
    model.num_timesteps = 64
    model.save(os.path.join(population, "agent_1.zip"))
    assert zipfile.is_zipfile(os.path.join(population, "agent_1.zip"))
    assert trained_steps(folder) == 64
    spec = _suite(tmp_path).select()[0]
    row = run_setting(spec, folder)  # trains agent 1 up to agent 0, then evaluates
    assert row["status"] == "done" and row["env_steps"] == 2 * 128
    assert PopulationManifest.load(population).steps_per_agent == [128, 128]


def test_a_finished_run_below_the_budget_asked_now_is_listed_never_averaged(finished_run, tmp_path):
    out = str(tmp_path / "out")
    suite = _suite(tmp_path, budget=1000)
    folder = suite.select()[0].folder(out)
    shutil.copytree(finished_run, folder)
    shutil.rmtree(os.path.join(folder, "population"))  # nothing to go on from
    assert collect_row(suite.select()[0], out)["status"] == BELOW_BUDGET
    readme = open(build_report(suite, out), encoding="utf-8").read()
    assert "Finished below the budget" in readme and "`ScoreG-P2-FC-XP` seed 0 (128 env steps per agent)" in readme
    table1 = readme.split("## Table 1")[1].split("##")[0]
    assert "| `ScoreG-P2-FC-XP` | missing" in table1


def test_every_writer_writes_the_same_report_extra_seeds_included(finished_run, tmp_path):
    out = str(tmp_path / "out")
    suite = _suite(tmp_path)
    extra = suite.select(only=["ScoreG-P2-FC-XP:7"])[0]  # a seed outside the planned ones, on disk
    shutil.copytree(finished_run, extra.folder(out))
    result = os.path.join(extra.folder(out), "result.json")
    with open(result, encoding="utf-8") as handle:
        row = json.load(handle)
    with open(result, "w", encoding="utf-8") as handle:
        json.dump({**row, "seed": 7}, handle)
    first = open(build_report(suite, out), encoding="utf-8").read()
    assert sorted(int(r["seed"]) for r in read_runs(os.path.join(out, "runs.csv"))) == [0, 1, 7]
    assert cli.main(["--suite", suite.path, "--out", out, "--report"]) == 0
    assert open(os.path.join(out, "README.md"), encoding="utf-8").read() == first
    assert "(1/3)" in first  # finished of listed: the extra seed counts in both


def test_a_report_that_fails_does_not_stop_the_runs(tmp_path, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise FileNotFoundError("population.yml vanished")

    monkeypatch.setattr(cli, "build_report", broken)
    assert cli._rebuild_report(_suite(tmp_path), str(tmp_path)) is None
    assert "the report was not rebuilt (FileNotFoundError: population.yml vanished)" in capsys.readouterr().out


def test_a_checkpoint_swapped_away_while_read_leaves_the_row_without_steps(finished_run, tmp_path, monkeypatch):
    out = str(tmp_path / "out")
    spec = _suite(tmp_path).select()[0]
    shutil.copytree(finished_run, spec.folder(out))
    os.remove(os.path.join(spec.folder(out), "result.json"))

    def vanished(folder):
        raise FileNotFoundError(folder)

    monkeypatch.setattr(PopulationManifest, "load", staticmethod(vanished))
    row = collect_row(spec, out)
    assert row["status"] == "done" and "env_steps" not in row  # read again next time; no crash


def test_a_running_run_whose_process_is_gone_reads_stopped(finished_run, tmp_path):
    out = str(tmp_path / "out")
    spec = _suite(tmp_path).select()[0]
    folder = spec.folder(out)
    shutil.copytree(finished_run, folder)
    os.remove(os.path.join(folder, "result.json"))
    write_status(folder, "running", pid=999999)  # what a run killed with SIGKILL leaves behind
    with run_lock(folder):  # a live process holds it: running is true
        assert run_is_held(folder) and collect_row(spec, out)["status"] == "running"
    row = collect_row(spec, out)
    assert not run_is_held(folder)
    assert row["status"] == "stopped" and "no process holds it" in row["error"] and row["env_steps"] == 256
    assert _status(folder)["status"] == "running"  # the table reads; it never rewrites a run's status
    write_status(folder, "running", host="another-node")  # its lock may not show here: left as it reads
    assert collect_row(spec, out)["status"] == "running"
    write_status(folder, "running", host=socket.gethostname())
    spec_again = _suite(tmp_path, budget=192).select()[0]
    assert run_setting(spec_again, folder)["status"] == "done"  # and the same command goes on from the checkpoint
    assert trained_steps(folder) == 192


def test_a_run_starting_while_a_report_reads_its_lock_still_starts(finished_run, tmp_path):
    import fcntl
    import threading

    folder = _copy(finished_run, tmp_path)
    handle = open(os.path.join(folder, ".lock"), encoding="utf-8")
    fcntl.flock(handle, fcntl.LOCK_SH | fcntl.LOCK_NB)  # what run_is_held takes for a moment
    threading.Timer(0.12, handle.close).start()
    with run_lock(folder):  # waits out the reader instead of calling the run busy
        assert run_is_held(folder)


def test_groups_and_named_seeds_add_up_and_repeated_flags_extend(tmp_path):
    suite = _suite(tmp_path)
    assert [s.seed for s in suite.select(["table1"], ["ScoreG-P2-FC-XP:5"])] == [0, 1, 5]
    assert [s.seed for s in suite.select(only=["ScoreG-P2-FC-XP:0", "ScoreG-P2-FC-XP"])] == [0, 1]
    assert [s.seed for s in suite.select(only=["ScoreG-P2-FC-XP:1"])] == [1]
    args = cli.build_parser().parse_args(["--only", "A:0", "--only", "B:1", "--group", "x", "--group", "y"])
    assert args.only == ["A:0", "B:1"] and args.group == ["x", "y"]


@pytest.mark.parametrize("budget", ["nan", "inf", "1e400"])
def test_a_budget_that_is_not_a_number_names_the_flag(tmp_path, capsys, budget):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--suite", _suite(tmp_path).path, "--out", str(tmp_path), "--budget", budget, "--dry-run"])
    assert exc.value.code == 2 and "--budget" in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [(["--num-cpus", "0"], "--num-cpus: must be >= 1, got 0"),
                                         (["--retries", "-1"], "--retries: must be >= 0, got -1"),
                                         (["--seeds", "-1"], "--seeds: must be >= 0, got -1")])
def test_counts_are_checked_before_ray_starts(tmp_path, capsys, argv, words):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--suite", _suite(tmp_path).path, "--out", str(tmp_path), *argv])
    assert exc.value.code == 2 and words in capsys.readouterr().err


def test_a_budget_change_under_a_budget_relative_schedule_is_said_and_each_legs_budget_kept(tmp_path):
    folder = str(tmp_path / "run")
    lines = []
    first = _suite(tmp_path, budget=64, name="a.yml", hyperparams={"n_envs": 8, "n_steps": 8, "batch_size": 32,
                                                                 "n_epochs": 1, "learning_rate": "lin_0.001"})
    run_setting(first.select()[0], folder, evaluate=False, log=lines.append)
    raised = _suite(tmp_path, budget=128, name="b.yml", hyperparams={"n_envs": 8, "n_steps": 8, "batch_size": 32,
                                                                   "n_epochs": 1, "learning_rate": "lin_0.001"})
    run_setting(raised.select()[0], folder, evaluate=False, log=lines.append)
    said = [line for line in lines if "the budget changed from 64 to 128" in line]
    assert len(said) == 1 and "learning_rate" in said[0]
    assert _status(folder)["budgets"] == [64, 128]
