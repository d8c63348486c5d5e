"""Two worker processes share one storage and finish one study together, losing no trial.

Each worker is ``python -m sb3_foraging.tuning.cli`` (the bare sweep worker) running the fake
train function; a barrier in the fake makes both workers be inside a trial at the same time, so
the test really exercises concurrent access. Storages: journal file, SQLite, and PostgreSQL
when ``SB3F_POSTGRES_URL`` is set (``.ci/run`` starts a loopback server and sets it).
"""

import os
import subprocess
import sys
import uuid

import optuna
import pytest
import yaml

from sb3_foraging.tuning import make_storage

FAKE = os.path.join(os.path.dirname(__file__), "tuning_fake_train.py")
MAX_TOTAL = 6
N_WORKERS = 2


def _run_workers(tmp_path, storage, study_name):
    barrier = tmp_path / "barrier"
    barrier.mkdir()
    env = dict(os.environ, SB3F_FAKE_SLEEP="0.05", SB3F_FAKE_BARRIER=f"{barrier}:{N_WORKERS}",
               OMP_NUM_THREADS="1")
    procs = []
    for worker in range(N_WORKERS):
        cmd = [sys.executable, "-m", "sb3_foraging.tuning.worker", "--train-fn", f"{FAKE}:train",
               "--storage", storage, "--study-name", study_name, "--n-trials", str(MAX_TOTAL),
               "--max-total-trials", str(MAX_TOTAL), "--sampler", "random", "--pruner", "none",
               "--n-evaluations", "2", "--seed", str(worker),
               "--log-dir", str(tmp_path / f"report_{worker}"), "--no-optim-plots"]
        procs.append(subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      text=True))
    try:
        outputs = [p.communicate(timeout=90)[0] for p in procs]
    finally:
        for p in procs:  # never leave a worker behind on failure
            if p.poll() is None:
                p.kill()
                p.wait()
    for p, out in zip(procs, outputs):
        assert p.returncode == 0, out

    study = optuna.load_study(study_name=study_name, storage=make_storage(storage, heartbeat_interval=None))
    trials = study.get_trials()
    # the cap counts running trials, so at most (workers - 1) trials beyond it
    assert MAX_TOTAL <= len(trials) <= MAX_TOTAL + N_WORKERS - 1
    assert sorted(t.number for t in trials) == list(range(len(trials)))  # no gap, no duplicate
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials), [t.state for t in trials]
    assert all(len(t.intermediate_values) == 2 for t in trials)
    pids = {t.user_attrs["pid"] for t in trials}
    assert len(pids) == N_WORKERS  # both workers ran trials of the same study
    # every worker wrote a report; the last one to finish holds every trial
    for worker in range(N_WORKERS):
        assert (tmp_path / f"report_{worker}" / "trials.csv").exists()
        block = yaml.safe_load(open(tmp_path / f"report_{worker}" / "best_hyperparams.yml"))
        assert list(block) == ["ScoreG-v0"]
    return study


def test_two_workers_share_a_journal_file(tmp_path):
    _run_workers(tmp_path, str(tmp_path / "study.log"), "journal_study")


def test_two_workers_share_sqlite(tmp_path):
    _run_workers(tmp_path, f"sqlite:///{tmp_path}/study.db", "sqlite_study")


@pytest.mark.postgres
@pytest.mark.skipif(not os.environ.get("SB3F_POSTGRES_URL"), reason="SB3F_POSTGRES_URL not set")
def test_two_workers_share_postgresql(tmp_path):
    url = os.environ["SB3F_POSTGRES_URL"]
    name = f"sb3f_test_{uuid.uuid4().hex[:12]}"
    try:
        _run_workers(tmp_path, url, name)
    finally:
        try:
            optuna.delete_study(study_name=name, storage=make_storage(url, heartbeat_interval=None))
        except KeyError:
            pass


def test_worker_replays_a_trial(tmp_path):
    storage = str(tmp_path / "replay.log")
    base = tmp_path / "rppo.yml"
    base.write_text("ScoreG-v0:\n  n_envs: 4\n  policy_kwargs: \"dict(value_grad_to_lstm=False)\"\n")
    common = [sys.executable, "-m", "sb3_foraging.tuning.worker", "--storage", storage,
              "--study-name", "s", "-params", str(base)]
    subprocess.run(common + ["--train-fn", f"{FAKE}:train", "--n-trials", "2", "--pruner", "none",
                             "--n-evaluations", "1", "--log-dir", str(tmp_path / "r"), "--no-optim-plots"],
                   check=True, capture_output=True, timeout=300)
    out = subprocess.run(common + ["--trial-id", "1"], check=True, capture_output=True, text=True, timeout=300).stdout
    entry = yaml.safe_load(out)["ScoreG-v0"]
    study = optuna.load_study(study_name="s", storage=make_storage(storage))
    assert entry["batch_size"] == study.trials[1].user_attrs["batch_size"]
    assert entry["n_envs"] == 4 and "value_grad_to_lstm=False" in entry["policy_kwargs"]


HANG = '''
import sys, time
from sb3_foraging.tuning import make_objective, make_storage, run_study

def hang(hyperparams, reporter):
    open(sys.argv[2], "w").close()
    time.sleep(120)

storage = make_storage(sys.argv[1], heartbeat_interval=1, grace_period=2)
run_study(make_objective({"n_envs": 4}, hang, 1), n_trials=1, storage=storage, study_name="hb",
          sampler="random", pruner="none")
'''


def _heartbeats(db):
    import sqlite3

    try:
        with sqlite3.connect(db, timeout=5) as con:
            return con.execute("SELECT COUNT(*) FROM trial_heartbeats").fetchone()[0]
    except sqlite3.Error:
        return 0


def test_dead_workers_trial_is_retried_not_lost(tmp_path):
    """A worker killed mid-trial: its trial goes stale, is failed and re-run with its parameters."""
    import importlib.util
    import signal
    import time

    from sb3_foraging.tuning import make_objective, run_study

    url, started = f"sqlite:///{tmp_path}/hb.db", tmp_path / "started"
    proc = subprocess.Popen([sys.executable, "-c", HANG, url, str(started)])
    try:
        deadline = time.time() + 60
        while not (started.exists() and _heartbeats(tmp_path / "hb.db")) and time.time() < deadline:
            time.sleep(0.05)
        assert started.exists() and _heartbeats(tmp_path / "hb.db"), "the worker never got going"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    time.sleep(4.0)  # the heartbeat is now well past the 2 s grace period (whole-second stamps)

    spec = importlib.util.spec_from_file_location("tuning_fake_train_hb", FAKE)
    fake = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fake)
    storage = make_storage(url, heartbeat_interval=1, grace_period=2)
    study = run_study(make_objective({"n_envs": 4}, fake.train, 1), n_trials=5, max_total_trials=2,
                      storage=storage, study_name="hb", sampler="random", pruner="none")
    states = [t.state.name for t in study.trials]
    assert states == ["FAIL", "COMPLETE", "COMPLETE"], states
    assert study.trials[1].params == study.trials[0].params  # the dead trial, re-run
    assert study.trials[1].system_attrs.get("failed_trial") == 0
