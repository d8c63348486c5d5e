"""runs.csv and the report from hand-made run folders (known numbers), and the dry run's plan."""

import csv
import json
import os

import numpy as np
import pytest
import yaml

from sb3_foraging.suite.cli import main, plan_lines, rates_from_runs
from sb3_foraging.suite.report import build_report, curve_band, format_cell, mean_std
from sb3_foraging.suite.settings import load_suite

TINY = {"n_envs": 8, "n_steps": 8, "batch_size": 32, "n_epochs": 1}


def _suite(tmp_path):
    data = {
        "defaults": {"seeds": [0, 1, 2], "budget": 1000},
        "settings": {
            "ScoreG-P2-FC-XP": {"paper": {"source": "Table 1", "ls": [0.215, 0.002], "cross_sr": [0.987, 0.002]}},
            "ScoreG-P2-FC-XP+SP": {},
            "ScoreG-P3-FC-XP": {"budget": 500, "paper": {"source": "Table 1", "cross_sr": [0.977, 0.007],
                                                          "topsim": [0.311, 0.111]}},
            "ScoreG-P3-FC-XP-InvNoCom": {"paper": {"source": "Fig. ablation_all", "cross_sr@split-hard": 0.40}},
        },
        "groups": {"table1": ["ScoreG-P2-FC-XP", "ScoreG-P2-FC-XP+SP", "ScoreG-P3-FC-XP"],
                   "popsize": ["ScoreG-P2-FC-XP", "ScoreG-P3-FC-XP"]},
    }
    path = tmp_path / "suite.yml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return load_suite(str(path)), str(path)


def _finished(out, setting, seed, **metrics):
    folder = os.path.join(out, "runs", setting, f"seed{seed}")
    os.makedirs(folder, exist_ok=True)
    row = {"setting": setting, "seed": seed, "status": "done", "env_steps": 3000, "wall_s": 10.0, **metrics}
    with open(os.path.join(folder, "result.json"), "w") as handle:
        json.dump(row, handle)
    with open(os.path.join(folder, "curve.csv"), "w") as handle:
        handle.write("turn,steps_per_agent,total_env_steps,wall_s,cross_sr\n0,0,0,0,0.1\n5,500,1000,5,0.6\n")


def test_mean_std_and_cells():
    assert mean_std([0.9, None, 0.8, float("nan")]) == (0.8500000000000001, 0.04999999999999999, 2)
    assert format_cell(mean_std([0.9, 0.8]), 3) == "0.850 +- 0.050 (2/3)"
    assert format_cell(None, 3) == "missing" and format_cell(mean_std([0.5]), 3) == "0.500 (1/3)"


def test_the_curve_band_counts_each_seed_up_to_its_own_end():
    finished = (np.array([0.0, 100.0]), np.array([0.0, 1.0]))
    running = (np.array([0.0, 50.0]), np.array([0.5, 0.5]))
    grid, mean, low, high = curve_band([finished, running], points=5)  # grid 0, 25, 50, 75, 100
    np.testing.assert_allclose(grid, [0, 25, 50, 75, 100])
    np.testing.assert_allclose(mean, [0.25, 0.375, 0.5, 0.75, 1.0])  # past 50 only the finished seed
    np.testing.assert_allclose(low[:3], [0.0, 0.25, 0.5])
    np.testing.assert_allclose(high[:3], [0.5, 0.5, 0.5])
    assert np.isnan(low[3:]).all() and np.isnan(high[3:]).all()  # one seed: no band


def test_an_ic_of_infinity_is_kept_in_the_row_and_the_mean(tmp_path):
    from sb3_foraging.suite.runner import _metrics, with_infinite_ic

    # every cross pair failed, self pairs half succeeded: IC = Self-SR / Cross-SR = inf (null in report.json)
    assert _metrics({"pair_matrix": {"cross_sr": 0.0, "self_sr": 0.5, "ic": None}})["ic"] == float("inf")
    # every pair failed: IC is undefined and stays missing
    assert _metrics({"pair_matrix": {"cross_sr": 0.0, "self_sr": 0.0, "ic": None}})["ic"] is None
    # a result.json written before, with its null, reads the same
    row = with_infinite_ic({"cross_sr": 0.0, "self_sr": 0.4, "ic": None, "cross_sr@zero": 0.0, "self_sr@zero": 0.2,
                            "ic@zero": None})
    assert row["ic"] == row["ic@zero"] == float("inf")
    # result.json is strict JSON (null for inf and NaN) and reads back with its inf
    from sb3_foraging.suite.runner import RESULT_FILE, _write_json, load_result

    _write_json(os.path.join(str(tmp_path), RESULT_FILE), {"cross_sr": 0.0, "self_sr": 0.4, "ic": float("inf"),
                                                            "ls": float("nan"), "curve": [1.0, float("-inf")]})
    text = (tmp_path / RESULT_FILE).read_text(encoding="utf-8")
    json.loads(text, parse_constant=lambda name: pytest.fail(f"{name} in result.json"))
    assert load_result(str(tmp_path)) == {"cross_sr": 0.0, "self_sr": 0.4, "ic": float("inf"), "ls": None,
                                          "curve": [1.0, None]}
    mean, std, n = mean_std([1.0, float("inf"), None])
    assert mean == float("inf") and np.isnan(std) and n == 2
    assert format_cell((mean, std, n), 3) == "inf (2/3)"


def test_report_puts_our_numbers_beside_the_papers_and_missing_runs_as_missing(tmp_path):
    suite, _ = _suite(tmp_path)
    out = str(tmp_path / "out")
    _finished(out, "ScoreG-P2-FC-XP", 0, cross_sr=0.9, self_sr=0.1, ls=0.2, ic=0.11, topsim=0.3)
    _finished(out, "ScoreG-P2-FC-XP", 1, cross_sr=0.8, self_sr=0.3, ls=0.4, ic=0.37, topsim=0.1)
    _finished(out, "ScoreG-P3-FC-XP", 2, cross_sr=0.95, self_sr=0.9, ls=0.5, ic=0.95, topsim=0.2)
    stopped = os.path.join(out, "runs", "ScoreG-P2-FC-XP+SP", "seed0")
    os.makedirs(stopped)
    with open(os.path.join(stopped, "status.json"), "w") as handle:
        json.dump({"status": "stopped", "legs": 1, "node": "h:1"}, handle)
    readme = open(build_report(suite, out), encoding="utf-8").read()
    table1 = readme.split("## Table 1")[1].split("##")[0]
    assert "| `ScoreG-P2-FC-XP` | 0.300 +- 0.100 (2/3) | 0.215 +- 0.002 | 0.850 +- 0.050 (2/3) | 0.987 +- 0.002 |" in table1
    assert "| `ScoreG-P2-FC-XP+SP` | missing | — | missing | — | missing | — | — |" in table1
    assert "| `ScoreG-P3-FC-XP` | 0.500 (1/3) |" in table1
    assert "| `ScoreG-P3-FC-XP-InvNoCom` | cross_sr@split-hard | missing | 0.400 | Fig. ablation_all |" in readme
    others = readme.split("## Other numbers of the paper")[1].split("##")[0]
    assert "| `ScoreG-P3-FC-XP` | topsim | 0.200 (1/3) | 0.311 +- 0.111 | Table 1 |" in others  # not in Table 1
    assert "| `ScoreG-P3-FC-XP` | cross_sr |" not in others and "`ScoreG-P2-FC-XP`" not in others
    assert "![popsize](figures/popsize.png)" in readme and "![curves](figures/curves.png)" in readme
    assert "No finished run yet: missing." in readme.split("## Social networks")[1].split("##")[0]
    for figure in ("popsize.png", "curves.png"):
        assert os.path.getsize(os.path.join(out, "figures", figure)) > 1000
    with open(os.path.join(out, "runs.csv"), newline="") as handle:
        rows = {(r["setting"], r["seed"]): r for r in csv.DictReader(handle)}
    assert len(rows) == 12  # every planned run: 4 settings x 3 seeds
    assert rows[("ScoreG-P2-FC-XP", "1")]["cross_sr"] == "0.8"
    assert rows[("ScoreG-P2-FC-XP+SP", "0")]["status"] == "stopped"
    missing = rows[("ScoreG-P3-FC-XP", "0")]
    assert missing["status"] == "missing" and missing["cross_sr"] == "" and missing["env_steps"] == ""
    assert list(rows[("ScoreG-P2-FC-XP", "0")])[:11] == ["setting", "seed", "status", "env_steps", "wall_s",
                                                         "cross_sr", "self_sr", "ic", "ls", "topsim", "node"]


def test_ablations_table_reads_each_condition_and_leaves_the_unasked_out(tmp_path):
    data = {
        "defaults": {"seeds": [0, 1], "budget": 1000},
        "settings": {
            "ScoreG-P3-FC-XP": {"conditions": [{"message_ablation": "zero"}, {"message_ablation": "noise"}]},
            "TemporalG-P3-FC-XP": {"conditions": [{"message_ablation": "zero"}, {"message_ablation": "silence"}]},
            "ScoreG-P2-FC-XP": {"conditions": [{"score_split": "hard"}, {"message_ablation": "zero", "score_split": "hard"}]},
        },
    }
    path = tmp_path / "suite.yml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    suite, out = load_suite(str(path)), str(tmp_path / "out")
    _finished(out, "TemporalG-P3-FC-XP", 0, cross_sr=0.86, **{"cross_sr@ablation-zero": 0.85,
                                                             "cross_sr@ablation-silence": 0.43})
    _finished(out, "TemporalG-P3-FC-XP", 1, cross_sr=0.84, **{"cross_sr@ablation-zero": 0.83,
                                                             "cross_sr@ablation-silence": 0.45})
    readme = open(build_report(suite, out), encoding="utf-8").read()
    table = readme.split("## Message ablations")[1].split("##")[0]
    assert "| setting | as trained | zero | noise | silence |" in table
    assert "| `TemporalG-P3-FC-XP` | 0.850 +- 0.010 (2/2) | 0.840 +- 0.010 (2/2) | — | 0.440 +- 0.010 (2/2) |" in table
    assert "| `ScoreG-P3-FC-XP` | missing | missing | missing | — |" in table
    assert "ScoreG-P2-FC-XP" not in table  # no ablation alone on the test scores: not in this table


def test_dry_run_plans_core_hours_from_the_measured_rate(tmp_path, capsys):
    suite, path = _suite(tmp_path)
    out = str(tmp_path / "out")
    _finished(out, "ScoreG-P2-FC-XP", 0, cross_sr=0.9)
    lines = plan_lines(suite.select(["table1"]), out, {"ScoreG-v0": 1000.0})
    assert lines[1].split() == ["ScoreG-P2-FC-XP", "0", "done", "0", "0.00"]
    p3 = [line for line in lines if line.startswith("ScoreG-P3-FC-XP ")][0]
    assert p3.split()[2:] == ["new", "500", f"{3 * 500 / 1000 / 3600:.2f}"]
    assert lines[-1].startswith("9 runs, ~")
    # end to end: no run of the game yet, so the rate is measured on this machine with a short run
    data = yaml.safe_load(open(path))
    data["defaults"]["hyperparams"] = TINY
    with open(path, "w") as handle:
        yaml.safe_dump(data, handle)
    fresh = str(tmp_path / "fresh")
    assert main(["--suite", path, "--out", fresh, "--only", "ScoreG-P3-FC-XP", "--seeds", "0", "--budget", "2e6",
                 "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert "ScoreG-P3-FC-XP" in printed and "2e+06" in printed and "env steps/s per core (measured now" in printed
    assert not os.path.exists(os.path.join(fresh, "runs", "ScoreG-P3-FC-XP"))  # a dry run runs nothing


def test_dry_run_takes_the_rate_from_the_suites_own_runs(tmp_path, capsys):
    suite, path = _suite(tmp_path)
    out = str(tmp_path / "out")
    _finished(out, "ScoreG-P2-FC-XP", 0, cross_sr=0.9)  # curve: 1000 env steps in 5 s
    stopped = os.path.join(out, "runs", "ScoreG-P3-FC-XP", "seed1")
    os.makedirs(stopped)
    with open(os.path.join(stopped, "curve.csv"), "w") as handle:  # 3000 env steps in 10 s, across two legs
        handle.write("turn,steps_per_agent,total_env_steps,wall_s,cross_sr\n0,0,0,0,0\n3,600,1800,6,0.4\n"
                     "5,1000,3000,10,0.5\n")
    specs = suite.select()
    assert rates_from_runs(specs, out) == {"ScoreG-v0": (4000 / 15, 2)}
    assert rates_from_runs(specs, str(tmp_path / "empty")) == {}
    assert main(["--suite", path, "--out", out, "--only", "ScoreG-P3-FC-XP", "--seeds", "0", "--dry-run"]) == 0
    printed = capsys.readouterr().out
    # 3 agents x 500 env steps left at 4000/15 env steps/s, and no measurement now
    assert printed.splitlines()[1].split() == ["ScoreG-P3-FC-XP", "0", "new", "500", f"{1500 / (4000 / 15) / 3600:.2f}"]
    assert "ScoreG-v0 267 env steps/s per core (the wall time of 2 run(s) in" in printed
    assert "measured now" not in printed
    # a finished run asked for more env steps than it trained, with no population to go on from:
    # kept as it is, and named (not silently "done", not redone)
    assert main(["--suite", path, "--out", out, "--only", "ScoreG-P2-FC-XP", "--seeds", "0", "--budget", "2000",
                 "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert printed.splitlines()[1].split()[:4] == ["ScoreG-P2-FC-XP", "0", "stale", "0"]
    assert "note: ScoreG-P2-FC-XP seed 0 finished below its budget of 2e+03" in printed
    assert "runs/ScoreG-P2-FC-XP/seed0 away to train it again" in printed
