"""Nothing is lost, and what is written can be read by others: SIGTERM saves like Ctrl-C (train.py
and Optuna sweeps, tested with real signals to child processes) and atomic writes follow the umask."""

import csv
import io
import os
import signal
import stat
import subprocess
import sys
import time

import pytest
import yaml
from sb3_contrib import RecurrentPPO

from sb3_foraging.utils.io import atomic_save_model, atomic_write_text, atomic_write_yaml, file_mode
from sb3_foraging.utils.machine import machine_description
from sb3_foraging.utils.run_folder import PopulationManifest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "train.py")
TINY = ["-params", "n_envs:4", "n_steps:8", "batch_size:32", "n_epochs:1", "--env-kwargs", "max_steps:8"]


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


class _Model:
    def save(self, handle):
        handle.write(b"zip bytes")


@pytest.mark.parametrize("umask", [0o027, 0o002, 0o077])
def test_atomic_writes_get_the_mode_open_would_give(tmp_path, umask):
    previous = os.umask(umask)
    try:
        with open(tmp_path / "plain.csv", "w") as handle:  # what open() gives, as the CSV loggers
            handle.write("a,b\n")
        atomic_write_text(tmp_path / "a.txt", "x")
        atomic_write_yaml(tmp_path / "args.yml", {"seed": 1})
        atomic_save_model(_Model(), tmp_path / "agent_0.zip")
        PopulationManifest(n_agents=2, regime="xp", network="fc", network_edges=[[0, 1]],
                           env_id="ScoreG-v0").save(str(tmp_path))
        assert file_mode() == 0o666 & ~umask
        for name in ("a.txt", "args.yml", "agent_0.zip", "population.yml"):
            assert _mode(tmp_path / name) == _mode(tmp_path / "plain.csv") == 0o666 & ~umask, name
    finally:
        os.umask(previous)
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]  # no temporary file left


class _ModelStoppedMidSave:
    """Its save receives a stop signal half-way (what tore a zip when a suite was stopped)."""

    def __init__(self, signum):
        self.signum = signum

    def save(self, handle):
        handle.write(b"first half ")
        signal.raise_signal(self.signum)
        handle.write(b"second half")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_stop_during_a_save_waits_for_the_whole_zip(tmp_path, signum):
    from sb3_foraging.utils.signals import Terminated, install_stop_handlers

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        install_stop_handlers()
        with pytest.raises(KeyboardInterrupt) as stopped:
            atomic_save_model(_ModelStoppedMidSave(signum), tmp_path / "agent_0.zip")
        assert isinstance(stopped.value, Terminated) == (signum == signal.SIGTERM)
        assert (tmp_path / "agent_0.zip").read_bytes() == b"first half second half"
        assert signal.getsignal(signal.SIGINT) is not None and signal.getsignal(signal.SIGINT).__name__ == "_raise_stop"
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)


def test_a_save_without_a_stop_raises_nothing_and_restores_the_handlers(tmp_path):
    before = signal.getsignal(signal.SIGINT)
    atomic_save_model(_Model(), tmp_path / "agent_0.zip")
    assert signal.getsignal(signal.SIGINT) is before
    assert (tmp_path / "agent_0.zip").read_bytes() == b"zip bytes"


def _wait_for(path, lines=2, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline and not (path.exists() and len(path.read_text().splitlines()) > lines):
        time.sleep(0.2)
    assert path.exists(), f"{path} never appeared"


def test_sigterm_saves_the_population_and_exits_143(tmp_path, start_process):
    """`timeout`, SLURM and docker stop send SIGTERM: the default --save-freq -1 run must still
    leave the agent zips and population.yml (readable by the group under umask 027)."""
    proc = start_process([sys.executable, SCRIPT, "--population-size", "2", "-n", "10000000", "-f", "logs",
                          "--seed", "4", "--eval-freq", "-1", *TINY], cwd=tmp_path, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, preexec_fn=lambda: os.umask(0o027))
    run = tmp_path / "logs" / "rppo" / "ScoreG-v0_1"
    _wait_for(run / "agent_1.progress.csv")
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err[-3000:]
    assert "SIGTERM" in out and "saved the population" in out
    manifest = yaml.safe_load((run / "population.yml").read_text())
    assert manifest["steps_per_agent"][0] >= 32 and manifest["total_timesteps_per_agent"] == 10000000
    for i in range(2):
        path = run / f"agent_{i}.zip"
        assert _mode(path) == 0o640
        assert RecurrentPPO.load(str(path), device="cpu").num_timesteps == manifest["steps_per_agent"][i]
    assert "Traceback" not in err


def test_sigterm_stops_an_optuna_sweep_saving_the_running_trial(tmp_path, start_process):
    """A sweep stopped by SIGTERM: the running trial saves its population into its trial folder
    and is marked FAIL with the stop as its reason, the report is written, the exit status is 143,
    and no traceback is printed."""
    trials = tmp_path / "trials"
    proc = start_process([sys.executable, SCRIPT, "--population-size", "2", "-n", "10000000", "-f", "logs",
                          "--seed", "2", "--eval-episodes", "2", "-optimize", "--n-trials", "3",
                          "--n-evaluations", "2", "--sampler", "random", "--pruner", "none", "--study-name", "stop",
                          "--optimization-log-path", str(trials), "--no-optim-plots", *TINY],
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(trials / "trial_0" / "agent_1.progress.csv")
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    assert (trials / "trial_0" / "agent_0.zip").exists() and (trials / "trial_0" / "population.yml").exists()
    report = tmp_path / "logs" / "rppo" / "ScoreG-v0_optuna_stop" / "trials.csv"
    rows = list(csv.DictReader(io.StringIO(report.read_text())))
    assert [row["state"] for row in rows] == ["FAIL"]
    assert "stopped by SIGTERM" in ",".join(rows[0].values())


def test_a_sweep_stopped_by_sigterm_goes_on_with_the_stopped_trial_when_run_again(tmp_path, start_process):
    """Nothing a stopped sweep trained is lost: the same command again trains the stopped trial's
    saved population on to its budget, in a new trial with the same parameters."""
    trials = tmp_path / "trials"
    command = [sys.executable, SCRIPT, "--population-size", "2", "-n", "4096", "-f", "logs", "--seed", "2",
               "--eval-episodes", "2", "-optimize", "--n-trials", "1", "--n-evaluations", "2", "--sampler", "random",
               "--pruner", "none", "--storage", str(tmp_path / "study.log"), "--study-name", "stop",
               "--optimization-log-path", str(trials), "--no-optim-plots", *TINY]
    proc = start_process(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(trials / "trial_0" / "agent_1.progress.csv")
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err[-3000:]
    saved = yaml.safe_load((trials / "trial_0" / "population.yml").read_text())
    assert 0 < max(saved["steps_per_agent"]) < 4096
    again = subprocess.run(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert f"Trial 0 was stopped: a new trial goes on from its saved population ({trials / 'trial_0'})" in again.stdout
    done = yaml.safe_load((trials / "trial_1" / "population.yml").read_text())
    # every agent reaches the budget, by less than one rollout more (n_envs 4 x n_steps 8) when it
    # was stopped inside one
    assert all(4096 <= steps < 4096 + 32 for steps in done["steps_per_agent"]) and done["seed"] == saved["seed"]
    first_turn = int(next(csv.DictReader(open(trials / "trial_1" / "agent_0.progress.csv")))["time/total_timesteps"])
    assert first_turn > saved["steps_per_agent"][0]  # trained on from the saved steps, not from 0
    rows = list(csv.DictReader(open(tmp_path / "logs" / "rppo" / "ScoreG-v0_optuna_stop" / "trials.csv")))
    assert [row["state"] for row in rows] == ["FAIL", "COMPLETE"]
    assert float(rows[1]["user_attrs_resumes"]) == 0 and rows[1]["params_learning_rate"] == rows[0]["params_learning_rate"]
    assert rows[0]["user_attrs_machine"] == rows[1]["user_attrs_machine"] == machine_description()
