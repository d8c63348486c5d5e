"""benchmarks/time_to_solve.py: a saved population continues with -i and its curve goes on."""

import csv
import importlib.util
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = ["--threads", "1", "--eval-every", "1024", "--eval-episodes", "4",
         "-params", "n_envs:8", "n_steps:16", "batch_size:64", "--env-kwargs", "max_steps:6"]
TINY = ["--population-size", "2", *SMALL]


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


def test_continue_takes_the_saved_run_and_drops_rows_it_did_not_save(tmp_path):
    from sb3_foraging.utils.run_folder import PopulationManifest

    main, out, saved = time_to_solve_main(), str(tmp_path / "curve.csv"), str(tmp_path / "a")
    main(["--budget", "4096", "--seed", "3", "--log-path", saved, "--out", out, *TINY])
    with pytest.raises(SystemExit, match=r"--population-size 3 does not match the saved run .* \(2\)"):
        main(["-i", saved, "--population-size", "3", "--out", out, *SMALL])
    with pytest.raises(SystemExit, match=r"--seed 0 does not match the saved run .* \(3\)"):
        main(["-i", saved, "--seed", "0", "--out", out, *SMALL])
    with open(out, newline="") as f:  # a row written by a continuation killed before it saved
        rows = list(csv.DictReader(f))
    with open(out, "a", newline="") as f:
        csv.DictWriter(f, fieldnames=list(rows[0])).writerow({**rows[-1], "total_env_steps": 6144})
    # the budget is spent: nothing trains, and the unsaved row is gone from what is kept
    kept = main(["-i", saved, "--budget", "4096", "--out", out, *SMALL])
    assert [int(r["total_env_steps"]) for r in kept] == [0, 2048, 4096]
    with pytest.raises(ValueError, match="is the trained_agent folder"):  # its logs would be overwritten
        main(["-i", saved, "--budget", "8192", "--log-path", saved, "--out", out, *SMALL])
    # neither size, seed nor --log-path given: the saved pair goes on and is saved to a new folder
    more = main(["-i", saved, "--budget", "8192", "--out", out, *SMALL])
    assert [r["total_env_steps"] for r in more] == [6144, 8192]
    with open(out, newline="") as f:
        assert [int(r["total_env_steps"]) for r in csv.DictReader(f)] == [0, 2048, 4096, 6144, 8192]
    assert PopulationManifest.load(saved).steps_per_agent == [2048, 2048]  # the saved run is left as it was
    manifest = PopulationManifest.load(saved + "_1")
    assert manifest.n_agents == 2 and manifest.seed == 3 and manifest.steps_per_agent == [4096, 4096]
    assert "cores" in manifest.versions["machine"] and "bf16" in manifest.versions["machine"]  # what the wall times ran on
