"""benchmarks/time_to_solve.py: a saved population continues with -i and its curve goes on."""

import csv
import importlib.util
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = ["--threads", "1", "--population-size", "2", "--eval-every", "1024", "--eval-episodes", "4",
        "-params", "n_envs:8", "n_steps:16", "batch_size:64", "--env-kwargs", "max_steps:6"]


def time_to_solve_main():
    spec = importlib.util.spec_from_file_location("_time_to_solve", os.path.join(ROOT, "benchmarks", "time_to_solve.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def test_continue_appends_to_the_curve_and_counts_from_the_start(tmp_path):
    main, out = time_to_solve_main(), str(tmp_path / "curve.csv")
    first = main(["--budget", "4096", "--log-path", str(tmp_path / "a"), "--out", out, *TINY])
    assert [r["total_env_steps"] for r in first] == [0, 2048, 4096]
    second = main(["-i", str(tmp_path / "a"), "--budget", "8192", "--log-path", str(tmp_path / "b"), "--out", out, *TINY])
    assert [r["total_env_steps"] for r in second] == [6144, 8192]  # no second evaluation at the start
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["total_env_steps"]) for r in rows] == [0, 2048, 4096, 6144, 8192]
    walls = [float(r["wall_s"]) for r in rows]
    assert walls == sorted(walls) and walls[3] > walls[2]  # training seconds go on from the saved run's
    assert [int(r["turn"]) for r in rows] == sorted(int(r["turn"]) for r in rows)
