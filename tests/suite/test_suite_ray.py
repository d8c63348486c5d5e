"""The suite on Ray, end to end through scripts/reproduce.py: the local default, a two-node
cluster on this machine, a failed run that does not stop the others, and a stopped suite (SIGTERM
to the driver, a killed worker) that goes on from its checkpoints when the same command runs again."""

import csv
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

import pytest
import yaml

from sb3_foraging.suite.table import BELOW_BUDGET

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(ROOT, "scripts", "reproduce.py")
TINY = {"n_envs": 8, "n_steps": 8, "batch_size": 32, "n_epochs": 1}
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "RAY_USAGE_STATS_ENABLED": "0", "PYTHONUNBUFFERED": "1"}

pytestmark = pytest.mark.slow


def _suite(tmp_path, settings, budget=256):
    data = {
        "defaults": {"seeds": [0], "budget": budget, "eval_every": 64, "eval_episodes": 8, "checkpoint_every": 64,
                     "hyperparams": TINY, "evaluation": {"n_episodes": 16, "decoding": False, "plots": False}},
        "settings": settings,
        "groups": {"table1": list(settings)},
    }
    path = tmp_path / "suite.yml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return str(path)


def _reproduce(*args, timeout=240):
    return subprocess.run([sys.executable, SCRIPT, *args], cwd=ROOT, env=ENV, capture_output=True, text=True,
                          timeout=timeout)


def _rows(out):
    with open(os.path.join(out, "runs.csv"), newline="", encoding="utf-8") as handle:
        return {(r["setting"], int(r["seed"])): r for r in csv.DictReader(handle)}


def _json(path):
    try:
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)
    except (OSError, json.JSONDecodeError):
        return None


def _saved_steps(run):
    """Steps per agent of the run's saved population (0 while there is none)."""
    try:
        with open(os.path.join(run, "population", "population.yml"), encoding="utf-8") as handle:
            return int(max(yaml.safe_load(handle)["steps_per_agent"]))
    except (OSError, TypeError, KeyError, yaml.YAMLError):
        return 0


def _wait_for(predicate, proc, timeout=180):
    start = time.time()
    while time.time() - start < timeout:
        if predicate():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.2)
    return False


def test_local_suite_runs_reports_and_keeps_finished_runs(tmp_path):
    suite = _suite(tmp_path, {
        "ScoreG-P2-FC-XP": {},
        "ScoreG-P3-FC-XP": {"conditions": [{"message_ablation": "zero"}],
                            "paper": {"source": "Table 1", "cross_sr": [0.977, 0.007]}},
        "ScoreG-P2-FC-XP+SP": {"hyperparams": {"n_stepz": 8}},  # fails in its worker: reported, others go on
        "ScoreG-P6-FC-XP": {},  # planned, never run here: missing
    })
    out = str(tmp_path / "out")
    only = ["--only", "ScoreG-P2-FC-XP", "ScoreG-P3-FC-XP", "ScoreG-P2-FC-XP+SP"]
    first = _reproduce("--suite", suite, "--out", out, "--num-cpus", "2", *only)
    assert first.returncode == 1, first.stdout + first.stderr  # one run failed
    assert "FAILED ScoreG-P2-FC-XP+SP seed 0" in first.stdout and "n_stepz" in first.stdout
    assert "to run: ScoreG-P2-FC-XP:0, ScoreG-P2-FC-XP+SP:0, ScoreG-P3-FC-XP:0" in first.stdout  # file order (sorted by safe_dump)
    rows = _rows(out)
    assert rows[("ScoreG-P2-FC-XP", 0)]["status"] == "done" and rows[("ScoreG-P3-FC-XP", 0)]["status"] == "done"
    p3 = rows[("ScoreG-P3-FC-XP", 0)]
    assert int(p3["env_steps"]) == 3 * 256 and int(p3["n_agents"]) == 3
    for column in ("cross_sr", "self_sr", "ls", "topsim", "cross_sr@ablation-zero"):
        assert 0.0 <= float(p3[column]) <= 1.0, column
    assert re.match(r".+:[0-9a-f]{8}$", p3["node"])
    failed = rows[("ScoreG-P2-FC-XP+SP", 0)]
    assert failed["status"] == "failed" and "n_stepz" in failed["error"]
    assert rows[("ScoreG-P6-FC-XP", 0)]["status"] == "missing" and rows[("ScoreG-P6-FC-XP", 0)]["cross_sr"] == ""
    run = os.path.join(out, "runs", "ScoreG-P3-FC-XP", "seed0")
    for name in ("report.json", "report_ablation-zero.json", "curve.csv", "result.json", "setting.yml",
                 "population/agent_2.zip"):
        assert os.path.isfile(os.path.join(run, name)), name
    readme = open(os.path.join(out, "README.md"), encoding="utf-8").read()
    assert "| `ScoreG-P3-FC-XP` |" in readme and "0.977 +- 0.007" in readme
    assert "`ScoreG-P6-FC-XP`" not in readme.split("## All runs")[1]  # a missing run is not a row of zeros
    assert "### Failed runs" in readme and os.path.isfile(os.path.join(out, "figures", "curves.png"))
    # the same command again: the finished runs are not redone, the failed one is tried again
    stamp = os.path.getmtime(os.path.join(run, "result.json"))
    again = _reproduce("--suite", suite, "--out", out, "--num-cpus", "2", "--only", "ScoreG-P2-FC-XP",
                       "ScoreG-P3-FC-XP")
    assert again.returncode == 0, again.stdout + again.stderr
    assert "2 already done, 0 to run" in again.stdout
    assert os.path.getmtime(os.path.join(run, "result.json")) == stamp
    # a raised budget: the finished run goes on from its population and is evaluated again; its
    # earlier result stays beside it
    longer = _reproduce("--suite", suite, "--out", out, "--num-cpus", "1", "--only", "ScoreG-P3-FC-XP",
                        "--budget", "320")
    assert longer.returncode == 0, longer.stdout + longer.stderr
    assert "to run: ScoreG-P3-FC-XP:0" in longer.stdout and "budget raised past the 256" in longer.stdout
    assert int(_rows(out)[("ScoreG-P3-FC-XP", 0)]["env_steps"]) == 3 * 320
    assert _json(os.path.join(run, "result_256.json"))["env_steps"] == 3 * 256


def test_parallel_rounds_run_inside_the_suite_on_their_own_actors(tmp_path):
    # a run in parallel rounds reserves one CPU per agent at once (its task asks for none); a
    # sequential run beside it waits for a free CPU; a run the cluster can never hold is named
    # before anything starts
    settings = {"ScoreG-P2-FC-XP": {"rounds": "parallel", "hyperparams": {"n_envs": 8, "n_steps": 16}},
                "ScoreG-P2-FC-XP+SP": {}}
    suite, out = _suite(tmp_path, settings, budget=256), str(tmp_path / "out")
    done = _reproduce("--suite", suite, "--out", out, "--num-cpus", "2")
    assert done.returncode == 0, done.stdout + done.stderr
    rows = _rows(out)
    assert rows[("ScoreG-P2-FC-XP", 0)]["status"] == rows[("ScoreG-P2-FC-XP+SP", 0)]["status"] == "done"
    assert int(rows[("ScoreG-P2-FC-XP", 0)]["env_steps"]) == 2 * 256
    too_big = _suite(tmp_path, {"ScoreG-P3-FC-XP": {"rounds": "parallel"}})
    refused = _reproduce("--suite", too_big, "--out", str(tmp_path / "out3"), "--num-cpus", "2")
    assert refused.returncode == 2 and "ScoreG-P3-FC-XP seed 0 needs 3 CPUs at once" in refused.stderr, refused.stderr
    assert "--num-cpus" in refused.stderr and not os.path.exists(tmp_path / "out3" / "runs")


def test_a_stopped_suite_goes_on_from_its_checkpoints(tmp_path, start_process):
    # a budget no leg can finish while the test stops it (a loaded CI machine included); the last
    # command shortens it with --budget (the budget is not part of what makes a run the same run)
    suite = _suite(tmp_path, {"ScoreG-P2-FC-XP": {}}, budget=65536)
    out = str(tmp_path / "out")
    run = os.path.join(out, "runs", "ScoreG-P2-FC-XP", "seed0")
    cmd = [sys.executable, SCRIPT, "--suite", suite, "--out", out, "--num-cpus", "1", "--retries", "0"]
    # 1. SIGTERM to the driver (what a scheduler sends): the task saves, the driver exits 143
    proc = start_process(cmd, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert _wait_for(lambda: _saved_steps(run) >= 128, proc), proc.communicate()[0] if proc.poll() is not None else ""
    proc.send_signal(signal.SIGTERM)
    output = proc.communicate(timeout=120)[0]
    assert proc.returncode == 143, output
    stopped = _json(os.path.join(run, "status.json"))
    assert stopped["status"] == "stopped", stopped
    first_steps = _saved_steps(run)
    assert 128 <= first_steps < 65536
    # 2. the same command; its worker is killed mid-run (SIGKILL: nothing can be saved then)
    proc = start_process(cmd, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert _wait_for(lambda: (_json(os.path.join(run, "status.json")) or {}).get("legs") == 2
                     and _saved_steps(run) > first_steps, proc), proc.communicate()[0] if proc.poll() is not None else ""
    os.kill(_json(os.path.join(run, "status.json"))["pid"], signal.SIGKILL)
    output = proc.communicate(timeout=120)[0]
    assert proc.returncode == 1 and "FAILED ScoreG-P2-FC-XP seed 0" in output, output
    killed_at = _saved_steps(run)
    assert killed_at > first_steps and _json(os.path.join(run, "status.json"))["status"] == "failed"
    # 3. the same command once more (to a budget just past the checkpoint): resumes there and finishes
    budget = killed_at + 256
    proc = start_process(cmd + ["--budget", str(budget)], cwd=ROOT, env=ENV, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)
    output = proc.communicate(timeout=240)[0]
    assert proc.returncode == 0, output
    status = _json(os.path.join(run, "status.json"))
    assert status["status"] == "done" and status["legs"] == 3
    assert status["resumed_from_steps_per_agent"] == killed_at
    assert f"resumed at {killed_at}" in output
    row = _rows(out)[("ScoreG-P2-FC-XP", 0)]
    # a stop inside a rollout counts the steps collected so far (SB3's num_timesteps), so each stopped
    # leg may leave an agent up to one rollout (8 envs x 8 steps) off the budget
    assert _json(os.path.join(run, "result.json"))["status"] == "done"
    # the report judges a run against the suite file's budget, not the last command's --budget
    assert row["status"] == ("done" if budget >= 65536 else BELOW_BUDGET)
    assert abs(int(row["env_steps"]) - 2 * budget) <= 2 * 2 * 64
    with open(os.path.join(run, "curve.csv"), newline="", encoding="utf-8") as handle:
        steps = [int(r["steps_per_agent"]) for r in csv.DictReader(handle)]
    assert steps == sorted(steps) and len(set(steps)) == len(steps)  # no rows of a lost stretch twice


def _free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _stop_cluster(temp_dir):
    """Kill the processes of the cluster whose session lives under ``temp_dir`` (``ray stop`` would
    stop every Ray on the machine)."""
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as handle:
                cmdline = handle.read().decode(errors="replace")
        except OSError:
            continue
        if temp_dir in cmdline:
            try:
                os.kill(int(pid), signal.SIGKILL)
            except OSError:
                pass


def test_two_node_cluster_runs_land_on_both_nodes(tmp_path):
    ray = os.path.join(os.path.dirname(sys.executable), "ray")
    temp_dir = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # short: Ray's socket paths must fit 107 bytes
    port = _free_port()
    common = ["--num-cpus", "1", "--disable-usage-stats"]
    try:
        head = subprocess.run([ray, "start", "--head", "--port", str(port), "--temp-dir", temp_dir,
                               "--include-dashboard=false", *common], env=ENV, capture_output=True, text=True,
                              timeout=120)
        assert head.returncode == 0, head.stdout + head.stderr
        worker = subprocess.run([ray, "start", "--address", f"127.0.0.1:{port}", *common], env=ENV,
                                capture_output=True, text=True, timeout=120)
        assert worker.returncode == 0, worker.stdout + worker.stderr
        suite = _suite(tmp_path, {"ScoreG-P2-FC-XP": {}, "ScoreG-P3-FC-XP": {}}, budget=512)
        out = str(tmp_path / "out")
        result = _reproduce("--suite", suite, "--out", out, "--address", f"127.0.0.1:{port}")
        assert result.returncode == 0, result.stdout + result.stderr
        rows = _rows(out)
        nodes = {rows[(name, 0)]["node"] for name in ("ScoreG-P2-FC-XP", "ScoreG-P3-FC-XP")}
        assert all(rows[(n, 0)]["status"] == "done" for n in ("ScoreG-P2-FC-XP", "ScoreG-P3-FC-XP"))
        assert len(nodes) == 2, nodes  # one CPU per node: the two runs ran on the two nodes
    finally:
        _stop_cluster(temp_dir)
        shutil.rmtree(temp_dir, ignore_errors=True)
