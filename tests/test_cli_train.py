"""train.py as a newcomer meets it: clear one-line errors, continued runs that record what ran,
one torch thread, one line per evaluation and a best population."""

import csv
import os
import subprocess
import sys

import pytest
import torch
import yaml

from sb3_foraging.cli import train as cli_train

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "train.py")
PARAMS = ["-params", "n_envs:4", "n_steps:8", "batch_size:32", "n_epochs:1"]
TINY = [*PARAMS, "--env-kwargs", "max_steps:8"]
ROLLOUT = 32  # n_steps * n_envs


def run_script(args, cwd):
    return subprocess.run([sys.executable, SCRIPT, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def error_of(argv, capsys):
    """The stderr of an argument error of ``main(argv)`` (exit status 2)."""
    with pytest.raises(SystemExit) as exc:
        cli_train.main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def assert_one_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 2 and "usage:" not in err, err  # the error, then the pointer to --help
    assert lines[0].split(": error: ", 1)[1] and "--help" in lines[1]


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    """A 2-agent run of 2 rollouts per agent with evaluations (the continued runs start here)."""
    folder = tmp_path_factory.mktemp("cli_train")
    proc = run_script(["--population-size", "2", "-n", str(2 * ROLLOUT), "--seed", "7", "-f", "logs",
                       "--eval-freq", str(ROLLOUT), "--eval-episodes", "4", *TINY], folder)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return folder, folder / "logs" / "rppo" / "ScoreG-v0_1", proc


@pytest.mark.parametrize("n", ["-5", "0"])
def test_a_budget_below_one_step_is_an_error_not_the_full_yaml_budget(tmp_path, capsys, n):
    err = error_of(["-f", str(tmp_path), "-n", n, *TINY], capsys)
    assert_one_line(err)
    assert f"-n/--n-timesteps must be >= 1 env steps per agent, got {n}" in err
    assert not os.listdir(tmp_path)


def test_a_budget_is_written_as_the_docs_write_it_and_must_be_whole(tmp_path, capsys):
    assert cli_train.build_parser().parse_args(["-n", "2e5"]).n_timesteps == 200_000
    assert cli_train.build_parser().parse_args(["-n", "4096"]).n_timesteps == 4096
    err = error_of(["-f", str(tmp_path), "-n", "1.5e0", *TINY], capsys)
    assert_one_line(err)
    assert "'1.5e0' is not a whole number of env steps" in err


def test_no_n_takes_the_yaml_budget():
    args = cli_train.build_parser().parse_args([])
    assert args.n_timesteps is None
    cfg = cli_train.config_from_args(args, log_path=None)
    assert cfg.n_timesteps is None  # make_plan then takes the entry's n_timesteps


def test_bad_policy_kwargs_are_one_line_and_leave_no_run_folder(tmp_path, capsys):
    err = error_of(["-f", str(tmp_path), "-n", "32", "-params", "policy_kwargs:dict(foo=1)", *PARAMS[1:]], capsys)
    assert_one_line(err)
    assert "policy_kwargs={'foo': 1}" in err and "unexpected keyword argument 'foo'" in err
    assert not os.listdir(tmp_path)


@pytest.mark.parametrize("key, value, flag", [("seed", "5", "--seed"), ("device", "cuda", "--device"),
                                             ("verbose", "1", "--verbose"), ("target_kl", "-1", "(0.0, inf]")])
def test_a_hyperparameter_a_flag_owns_or_out_of_range_names_itself(tmp_path, capsys, key, value, flag):
    err = error_of(["-f", str(tmp_path), "-n", "32", *PARAMS, f"{key}:{value}"], capsys)
    assert_one_line(err)
    assert f"{key}=" in err and flag in err
    assert not os.listdir(tmp_path)  # the claimed run folder is given back


def test_every_argument_error_is_one_line(tmp_path, capsys):
    for argv in (["--regime", "nope"], ["--population-size", "x"], ["--bogus"], ["--env", "Pong-v5"],
                 ["--num-threads", "0"]):
        assert_one_line(error_of(["-f", str(tmp_path), *argv], capsys))


@pytest.mark.parametrize("flag, value, saved", [
    ("--population-size", "5", "n_agents=2"),
    ("--regime", "xpsp", "regime=xp"),
    ("--network", "ring", "network=fc"),
    ("--seed", "3", "seed=7"),
    ("--env", "TemporalG-v0", "which is a ScoreG-v0 run: pass --env ScoreG-v0"),
])
def test_a_continued_run_refuses_a_clashing_flag_naming_both_values(saved_run, capsys, flag, value, saved):
    folder, run, _ = saved_run
    err = error_of(["-f", str(folder / "other"), "-i", str(run), flag, value, "-n", "10", *PARAMS], capsys)
    assert_one_line(err)
    assert f"{flag} {value} clashes" in err and saved in err
    assert not (folder / "other").exists()


def test_a_continued_run_records_what_ran(saved_run):
    """-i with -n 10 (less than a rollout) trains one whole rollout and records it: the budget in
    population.yml, config.yml and args.yml is the steps trained; the population is the saved one."""
    folder, run, _ = saved_run
    proc = run_script(["-f", "logs", "-i", str(run), "--population-size", "2", "--seed", "7", "-n", "10",
                       "--eval-freq", "-1", "--eval-episodes", "2", *PARAMS], folder)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"-n 10 rounded up to whole rollouts: {ROLLOUT} env steps per agent" in proc.stdout
    new = folder / "logs" / "rppo" / "ScoreG-v0_2"
    manifest = yaml.safe_load((new / "population.yml").read_text())
    assert manifest["steps_per_agent"] == [3 * ROLLOUT] * 2
    assert manifest["total_timesteps_per_agent"] == 3 * ROLLOUT and manifest["n_agents"] == 2
    args = yaml.safe_load((new / "args.yml").read_text())
    assert args["n_timesteps"] == ROLLOUT and args["population_size"] == 2 and args["seed"] == 7
    assert args["regime"] == "xp" and args["network"] == "fc"
    assert yaml.safe_load((new / "config.yml").read_text())["ScoreG-v0"]["n_timesteps"] == 3 * ROLLOUT


def test_a_new_run_rounds_its_budget_up_to_whole_rollouts(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli_train.main(["--population-size", "2", "-n", "40", "--seed", "1", "--eval-freq", "-1",
                           "--eval-episodes", "2", "--no-diagnostics", "--verbose", "0", *TINY]) == 0
    run = tmp_path / "logs" / "rppo" / "ScoreG-v0_1"
    manifest = yaml.safe_load((run / "population.yml").read_text())
    assert manifest["steps_per_agent"] == [2 * ROLLOUT] * 2 == [manifest["total_timesteps_per_agent"]] * 2
    assert yaml.safe_load((run / "args.yml").read_text())["n_timesteps"] == 2 * ROLLOUT


def test_one_torch_thread_by_default_and_num_threads_asks_for_more(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    base = ["--population-size", "2", "-n", "32", "--eval-freq", "-1", "--eval-episodes", "2", "--no-diagnostics",
            "--verbose", "0", *TINY]
    torch.set_num_threads(2)
    assert cli_train.main(base) == 0 and torch.get_num_threads() == 1
    assert cli_train.main([*base, "--num-threads", "2"]) == 0 and torch.get_num_threads() == 2
    assert cli_train.build_parser().parse_args([]).num_threads == 1


def test_each_evaluation_is_one_line_with_the_language_and_ic_n_a(saved_run):
    _, _, proc = saved_run
    out = proc.stdout
    assert "Language:" not in out and "IC nan" not in out
    lines = [line for line in out.splitlines() if line.startswith("Eval turn")]
    assert len(lines) == 2
    for line in lines:
        assert "Cross-SR" in line and "Self-SR" in line and "IC " in line and "MI(token; score bin)" in line
        assert "listener TV" in line and "success/wrong/timeout" in line and "env steps/s" in line
    assert "IC n/a" in out  # untrained agents: no cross-play success, IC undefined


def test_the_best_population_by_cross_sr_is_kept_in_best(saved_run):
    _, run, _ = saved_run
    best = run / "best"
    assert sorted(os.listdir(best)) == ["agent_0.zip", "agent_1.zip", "population.yml"]
    rows = list(csv.DictReader(open(run / "evaluations.csv", encoding="utf-8")))
    top = max(rows, key=lambda r: float(r["cross_sr"]))  # the first of the best (a tie keeps the earlier)
    manifest = yaml.safe_load((best / "population.yml").read_text())
    assert manifest["steps_per_agent"] == [int(top["steps_per_agent"])] * 2
    assert not [name for name in os.listdir(run) if name.startswith(".best")]  # the swap left nothing behind


def test_the_sweep_worker_runs_one_torch_thread_and_one_line_errors(tmp_path, capsys):
    from sb3_foraging.tuning import worker

    fake = os.path.join(ROOT, "tests", "tuning", "tuning_fake_train.py")
    torch.set_num_threads(2)
    assert worker.main(["--train-fn", f"{fake}:train", "--n-trials", "1", "--sampler", "random", "--pruner", "none",
                        "--n-evaluations", "1", "--log-dir", str(tmp_path / "report"), "--no-optim-plots"]) == 0
    assert torch.get_num_threads() == 1
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        worker.main(["--train-fn", "nowhere.py:train", "--log-dir", str(tmp_path / "r2")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert_one_line(err)
    assert "--train-fn file 'nowhere.py' does not exist" in err


@pytest.mark.parametrize("argv, names", [
    (["-optimize", "-params", "batch_size:64"], "needs n_steps held too"),
    (["-optimize", "-params", "n_envs:4", "n_steps:8", "batch_size:12"], "does not divide the rollout n_envs * n_steps = 32"),
    (["-optimize", "--trial-id", "3"], "--trial-id 3"),
    (["-optimize", "--search-space", "wide"], "--search-space 'wide' is not one of ['default', 'language', 'speaker']"),
    (["-optimize", "--rounds", "parallel", "--n-jobs", "2"], "--n-jobs 2"),
    (["--rounds", "parallel", "--num-threads", "2"], "--num-threads 2"),
    (["--rounds", "parallel", "--turn-steps", "64", *PARAMS], "turn_timesteps=64"),
])
def test_what_a_sweep_or_parallel_rounds_would_ignore_is_refused_in_one_line(tmp_path, capsys, argv, names):
    err = error_of(["-f", str(tmp_path), "-n", "32", *argv], capsys)
    assert_one_line(err)
    assert names in err
    assert not os.listdir(tmp_path)


def test_a_plan_takes_the_algorithms_own_n_steps_when_the_yaml_has_none():
    from sb3_foraging.population.experiment import ExperimentConfig, load_entry, make_plan

    entry, where = load_entry("ScoreG-v0")
    entry.pop("n_steps")
    entry["batch_size"] = 128
    plan = make_plan(ExperimentConfig(env_id="ScoreG-v0", hyperparams=entry, hyperparams_source=where, n_timesteps=1))
    assert plan.total_timesteps_per_agent == 128 * entry["n_envs"]  # RecurrentPPO's n_steps=128, one rollout
