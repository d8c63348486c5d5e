"""scripts/train.py end to end on tiny budgets: layout, resume, Ctrl-C, clear errors."""

import csv
import os
import re
import signal
import subprocess
import sys
import time

import pytest
import yaml
from sb3_contrib import RecurrentPPO

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "train.py")
TINY = ["-params", "n_envs:8", "n_steps:8", "batch_size:32", "n_epochs:1", "--num-threads", "1"]


def train(args, cwd, **kwargs):
    return subprocess.run([sys.executable, SCRIPT, *args], cwd=cwd, capture_output=True, text=True, timeout=300, **kwargs)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    folder = tmp_path_factory.mktemp("train")
    proc = train(["--algo", "ppo_lstm", "--env", "ScoreG-v0", "--population-size", "2", "-n", "128", "--seed", "5",
                  "-f", "logs", "--eval-freq", "64", "--eval-episodes", "4", "--env-kwargs", "max_steps:8", "--monitor", *TINY],
                 cwd=folder)
    assert proc.returncode == 0, proc.stderr
    return folder, proc


def test_layout_of_a_run(trained):
    folder, proc = trained
    run = folder / "logs" / "ppo_lstm" / "ScoreG-v0_1"
    names = set(os.listdir(run))
    expected = {"agent_0.zip", "agent_1.zip", "population.yml", "args.yml", "config.yml", "agent_0.monitor.csv",
                "agent_1.monitor.csv", "agent_0.progress.csv", "agent_1.progress.csv", "evaluations.csv",
                "population.progress.csv",
                "final_evaluation.yml", "best"}
    assert expected <= names, names
    manifest = yaml.safe_load(open(run / "population.yml"))
    assert manifest["n_agents"] == 2 and manifest["regime"] == "xp" and manifest["network"] == "fc"
    assert manifest["network_edges"] == [[0, 1]] and manifest["seed"] == 5
    assert manifest["steps_per_agent"] == [128, 128] and manifest["env_kwargs"] == {"max_steps": 8, "own_message": True}
    assert yaml.safe_load(open(run / "args.yml"))["population_size"] == 2
    config = yaml.safe_load(open(run / "config.yml"))["ScoreG-v0"]
    assert config["n_envs"] == 8 and config["learning_rate"] == 5.125e-4 and config["n_timesteps"] == 128
    assert len(list(csv.DictReader(open(run / "evaluations.csv")))) == 2
    assert "Cross-SR" in proc.stdout and "Self-SR" in proc.stdout
    model = RecurrentPPO.load(str(run / "agent_0.zip"), device="cpu")
    assert model.num_timesteps == 128


def test_continue_a_population_into_the_next_folder(trained):
    folder, _ = trained
    proc = train(["--algo", "ppo_lstm", "--env", "ScoreG-v0", "-n", "64", "-f", "logs", "--eval-freq", "-1",
                  "--eval-episodes", "2", "-i", "logs/ppo_lstm/ScoreG-v0_1", *TINY], cwd=folder)
    assert proc.returncode == 0, proc.stderr
    manifest = yaml.safe_load(open(folder / "logs" / "ppo_lstm" / "ScoreG-v0_2" / "population.yml"))
    assert manifest["steps_per_agent"] == [192, 192] and manifest["turns"] == 3
    assert manifest["env_kwargs"] == {"max_steps": 8, "own_message": True} and manifest["seed"] == 5


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def test_ctrl_c_saves_the_population(tmp_path, start_process):
    """SIGINT saves the population, also for a run that inherited SIGINT ignored (as a
    background job of a shell script does). The fixture kills the run if the test fails."""
    proc = start_process([sys.executable, SCRIPT, "--env", "ScoreG-v0", "--population-size", "2", "-n", "10000000",
                          "-f", "logs", "--seed", "1", "--eval-freq", "-1", *TINY], cwd=tmp_path,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_ignore_sigint)
    run = tmp_path / "logs" / "rppo" / "ScoreG-v0_1"
    progress = run / "agent_1.progress.csv"
    deadline = time.time() + 120
    while time.time() < deadline and not (progress.exists() and len(progress.read_text().splitlines()) > 2):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)  # saving two agents takes seconds
    assert proc.returncode == 130, err  # the shell's status of a process stopped by SIGINT
    assert "interrupted" in out.lower()
    manifest = yaml.safe_load(open(run / "population.yml"))
    steps = manifest["steps_per_agent"]
    assert steps[0] >= 128 and manifest["total_timesteps_per_agent"] == 10000000
    for i in range(2):
        assert RecurrentPPO.load(str(run / f"agent_{i}.zip"), device="cpu").num_timesteps == steps[i]


def run_main(argv, capsys):
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        import train as train_module
    finally:
        sys.path.pop(0)
    with pytest.raises(SystemExit) as exc:
        train_module.main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def test_unknown_env_id_lists_the_ids(capsys):
    err = run_main(["--env", "Pong-v5"], capsys)
    assert "unknown env id 'Pong-v5'" in err and "ScoreG-v0" in err and "TemporalG-v0" in err


def test_bad_hyperparams_are_clear_errors(tmp_path, capsys):
    f = str(tmp_path)
    assert "n_steps=64' must be key:value" in run_main(["-f", f, "-params", "n_steps=64"], capsys)
    assert "unknown hyperparameter 'n_stepz'" in run_main(["-f", f, "-params", "n_stepz:64"], capsys)
    assert "gamma=2" in run_main(["-f", f, "-params", "gamma:2"], capsys)
    bad = tmp_path / "bad.yml"
    bad.write_text("ScoreG-v0: {n_steps: [\n")
    assert "not valid YAML" in run_main(["-f", f, "-conf", str(bad)], capsys)
    bad.write_text("TemporalG-v0: {n_steps: 8}\n")
    assert "no entry 'ScoreG-v0'" in run_main(["-f", f, "-conf", str(bad)], capsys)
    assert "max_steps" in run_main(["-f", f, "--env-kwargs", "max_steps:-1"], capsys)
    assert "unknown keyword argument 'colour'" in run_main(["-f", f, "--env-kwargs", "colour:1"], capsys)
    assert "population_size=1" in run_main(["-f", f, "--population-size", "1"], capsys)
    assert not os.listdir(tmp_path / ".") or os.listdir(tmp_path) == ["bad.yml"]  # no run folder left behind


def test_optimize_runs_a_real_three_trial_study_and_writes_its_report(tmp_path):
    """`train.py -optimize` on a tiny budget: 3 real population trainings, report files written."""
    proc = train(["--algo", "rppo", "--env", "ScoreG-v0", "--population-size", "2", "-n", "128", "--seed", "3",
                  "-f", "logs", "--eval-episodes", "4", "--env-kwargs", "max_steps:8",
                  "-optimize", "--n-trials", "3", "--n-evaluations", "2", "--sampler", "random",
                  "--pruner", "none", "--study-name", "tiny", *TINY], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = tmp_path / "logs" / "rppo" / "ScoreG-v0_optuna_tiny"
    with open(out / "trials.csv", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 3 and all(row["state"] == "COMPLETE" for row in rows)
    best = yaml.safe_load((out / "best_hyperparams.yml").read_text(encoding="utf-8"))
    assert "ScoreG-v0" in best and "learning_rate" in best["ScoreG-v0"]
    assert (out / "optimization_history.png").stat().st_size > 0


def test_continuing_with_another_vocabulary_names_both_sizes(trained, capsys):
    folder, _ = trained
    err = run_main(["-f", str(folder / "other"), "-i", str(folder / "logs" / "ppo_lstm" / "ScoreG-v0_1"),
                    "--env-kwargs", "vocab_size:8"], capsys)
    assert "vocabulary mismatch: agent vocab_size=4, env vocab_size=8" in err


def test_optimize_without_a_seed_draws_one_and_runs(tmp_path, monkeypatch, capsys):
    """The README's sweep has no --seed: the -1 default must not reach Optuna's sampler."""
    monkeypatch.chdir(tmp_path)
    code = _main(["--algo", "rppo", "--env", "ScoreG-v0", "-optimize", "--n-trials", "1", "--n-jobs", "1",
                  "--sampler", "tpe", "--pruner", "median", "--n-evaluations", "1", "-n", "64",
                  "--population-size", "2", "--eval-episodes", "2", "--no-optim-plots", "--verbose", "1", *TINY])
    out = capsys.readouterr().out
    assert code == 0
    drawn = re.search(r"seed (\d+) \(pass --seed (\d+) to repeat this sweep\)", out)
    assert drawn and drawn[1] == drawn[2] and 0 <= int(drawn[1]) < 2**31
    assert (tmp_path / "logs" / "rppo").is_dir()


def test_a_refused_storage_prints_no_drawn_seed_first(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit):
        _main(["--env", "ScoreG-v0", "-optimize", "--n-trials", "1", "--storage", "typo.db", "-n", "64",
               "--population-size", "2", "--verbose", "1", *TINY])
    captured = capsys.readouterr()
    assert "neither a journal" in captured.err and "seed" not in captured.out.lower()


def test_the_command_line_is_built_without_torch_sb3_or_ray():
    """``--help`` stays quick: the flags' choices come from light modules."""
    code = ("import sys; import sb3_foraging.cli.train as t; t.build_parser(); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'stable_baselines3', 'sb3_contrib', 'ray'}))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def _main(argv):
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        import train as train_module
    finally:
        sys.path.pop(0)
    return train_module.main(argv)


# --------------------------------------------------------------------------- progress output
def test_each_evaluation_prints_one_progress_line_and_no_bar_into_a_pipe(trained):
    _, proc = trained
    lines = [line for line in proc.stdout.splitlines() if line.startswith("Eval turn")]
    assert len(lines) == 2
    for line in lines:
        assert "/128 steps/agent" in line and "Cross-SR" in line and "Self-SR" in line
        assert "env steps/s" in line and "ETA " in line
    assert "\r" not in proc.stdout and "env steps:" not in proc.stdout  # stdout is a pipe: no bar


class _Stream:
    def __init__(self, tty):
        self.tty = tty

    def isatty(self):
        return self.tty


@pytest.mark.parametrize("argv, tty, expected", [
    ([], True, True),                       # a terminal: on by default
    ([], False, False),                     # a pipe or a file: off
    (["-P"], False, True),                  # forced
    (["--progress"], False, True),
    (["--no-progress"], True, False),
    (["--verbose", "0"], True, False),      # quiet
    (["--verbose", "0", "-P"], False, True),
])
def test_progress_bar_default_follows_the_terminal(argv, tty, expected):
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        import train as train_module
    finally:
        sys.path.pop(0)
    args = train_module.build_parser().parse_args(argv)
    assert train_module.show_progress(args, _Stream(tty)) is expected


TINY_RUN = ["--env", "ScoreG-v0", "--population-size", "2", "-n", "128", "--seed", "2", "-f", "logs",
            "--eval-freq", "64", "--eval-episodes", "2", "--no-diagnostics", *TINY]


def test_a_terminal_gets_the_bar_and_the_lines(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True, raising=False)
    assert _main(TINY_RUN) == 0
    out = capsys.readouterr().out
    assert "env steps:" in out and "100%" in out and "256/256" in out  # 2 agents x 128 steps
    assert out.count("Eval turn") == 2
    assert "env steps/s" in out and "ETA" in out


def test_verbose_0_prints_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True, raising=False)
    assert _main([*TINY_RUN, "--verbose", "0"]) == 0
    assert capsys.readouterr().out == ""
    assert (tmp_path / "logs" / "rppo" / "ScoreG-v0_1" / "evaluations.csv").exists()  # it did evaluate
