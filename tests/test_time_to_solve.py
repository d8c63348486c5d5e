"""benchmarks/time_to_solve.py: checkpoints as it goes, SIGTERM saves, the same command goes on."""

import csv
import importlib.util
import json
import os
import signal
import subprocess
import sys
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "benchmarks", "time_to_solve.py")
SMALL = ["--threads", "1", "--eval-every", "1024", "--eval-episodes", "4",
         "-params", "n_envs:8", "n_steps:16", "batch_size:64", "--env-kwargs", "max_steps:6"]
TINY = ["--population-size", "2", *SMALL]


def time_to_solve_main():
    spec = importlib.util.spec_from_file_location("_time_to_solve", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def _steps(path):
    with open(path, newline="") as f:
        return [int(r["total_env_steps"]) for r in csv.DictReader(f)]


def test_the_same_command_goes_on_and_the_curve_counts_from_the_start(tmp_path):
    main, out, run = time_to_solve_main(), str(tmp_path / "curve.csv"), str(tmp_path / "run")
    first = main(["--budget", "4096", "--log-path", run, "--out", out, *TINY])
    assert [r["total_env_steps"] for r in first] == [0, 2048, 4096]
    assert os.path.isfile(os.path.join(run, "population", "agent_1.zip"))
    second = main(["--budget", "8192", "--log-path", run, "--out", out, *TINY])
    assert [r["total_env_steps"] for r in second] == [0, 2048, 4096, 6144, 8192]  # no second evaluation at 4096
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    walls = [float(r["wall_s"]) for r in rows]
    assert walls == sorted(walls) and walls[3] > walls[2]  # training seconds go on from the saved run's
    assert [int(r["turn"]) for r in rows] == sorted(int(r["turn"]) for r in rows)
    assert "cores" in rows[-1]["machine"] and "bf16" in rows[-1]["machine"]  # what the wall times ran on
    assert {r["rounds"] for r in rows} == {"sequential"}  # and how
    assert {r["close_scores"] for r in rows} == {"0.0"}  # the training game's share of close score pairs
    status = json.load(open(os.path.join(run, "status.json")))
    assert status["legs"] == 2 and status["resumed_from_steps_per_agent"] == 2048


def test_clashing_flags_are_errors_and_unsaved_rows_are_dropped(tmp_path, capsys):
    from sb3_foraging.utils.run_folder import PopulationManifest

    main, out, run = time_to_solve_main(), str(tmp_path / "curve.csv"), str(tmp_path / "run")
    main(["--budget", "4096", "--seed", "3", "--log-path", run, "--out", out, *TINY])
    for flags, words in ((["--population-size", "3", "--seed", "3"], "name='ScoreG-P2-FC-XP', not name='ScoreG-P3-FC-XP'"),
                         (["--population-size", "2", "--seed", "0"], "seed=3, not seed=0"),
                         (["--population-size", "2", "--seed", "3", "--regime", "xpsp"], "name='ScoreG-P2-FC-XP', not name='ScoreG-P2-FC-XP+SP'")):
        with pytest.raises(SystemExit) as info:
            main(["--budget", "8192", "--log-path", run, "--out", out, *flags, *SMALL])
        assert info.value.code == 2 and words in capsys.readouterr().err
    with open(out, newline="") as f:  # a row written after the last checkpoint (a kill in between)
        rows = list(csv.DictReader(f))
    with open(out, "a", newline="") as f:
        csv.DictWriter(f, fieldnames=list(rows[0])).writerow({**rows[-1], "total_env_steps": 6144})
    # the budget is spent: nothing trains, and the unsaved row is gone
    kept = main(["--budget", "4096", "--seed", "3", "--log-path", run, "--out", out, *TINY])
    assert [r["total_env_steps"] for r in kept] == [0, 2048, 4096] and _steps(out) == [0, 2048, 4096]
    assert PopulationManifest.load(os.path.join(run, "population")).steps_per_agent == [2048, 2048]
    # -i: another folder goes on from a saved population (of train.py or an older run)
    more = main(["-i", os.path.join(run, "population"), "--budget", "8192", "--seed", "3",
                 "--log-path", str(tmp_path / "b"), "--out", str(tmp_path / "b.csv"), *TINY])
    assert [r["total_env_steps"] for r in more] == [4096, 6144, 8192]  # a new curve starts where it took over
    assert "This curve took over at 4096 env steps" in capsys.readouterr().out  # and says what is its own
    assert PopulationManifest.load(str(tmp_path / "b" / "population")).steps_per_agent == [4096, 4096]
    # a new run never writes over the curve of another (a committed result, say)
    before = open(out, encoding="utf-8").read()
    with pytest.raises(SystemExit) as info:
        main(["--budget", "4096", "--seed", "3", "--log-path", str(tmp_path / "new"), "--out", out, *TINY])
    assert info.value.code == 2 and "holds the curve of another run" in capsys.readouterr().err
    assert open(out, encoding="utf-8").read() == before


def test_sigterm_saves_the_population_and_exits_143(tmp_path, start_process):
    run, out = str(tmp_path / "run"), str(tmp_path / "curve.csv")
    cmd = [sys.executable, SCRIPT, "--budget", "1e7", "--log-path", run, "--out", out, *TINY]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = start_process(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    manifest = os.path.join(run, "population", "population.yml")
    start = time.time()
    while not os.path.isfile(manifest) and proc.poll() is None and time.time() - start < 120:
        time.sleep(0.2)  # the first checkpoint (at 1024 steps per agent)
    assert proc.poll() is None, proc.communicate()[0]
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    output = proc.communicate(timeout=120)[0]
    assert proc.returncode == 143, output
    assert "the same command goes on" in output
    status = json.load(open(os.path.join(run, "status.json")))
    assert status["status"] == "stopped"
    from sb3_foraging.utils.run_folder import PopulationManifest

    saved = PopulationManifest.load(os.path.join(run, "population"))
    assert min(saved.steps_per_agent) >= 1024  # at least the checkpoint; the stop saved what came after


def test_parallel_rounds_train_the_run_on_ray_actors_and_record_it(tmp_path, monkeypatch):
    pytest.importorskip("ray")
    import yaml

    from sb3_foraging.distributed import rounds

    built, original = [], rounds.ParallelRoundsDriver.from_plan.__func__

    def recording(cls, plan, *args, **kwargs):
        built.append(plan.config.rounds)
        return original(cls, plan, *args, **kwargs)

    monkeypatch.setattr(rounds.ParallelRoundsDriver, "from_plan", classmethod(recording))
    main, out, run = time_to_solve_main(), str(tmp_path / "curve.csv"), str(tmp_path / "run")
    rows = main(["--budget", "4096", "--rounds", "parallel", "--log-path", run, "--out", out, *TINY])
    assert built == ["parallel"]  # the run went through the parallel driver, not only its record
    assert [r["total_env_steps"] for r in rows] == [0, 2048, 4096]
    assert {r["rounds"] for r in rows} == {"parallel"}  # every curve row says how its wall time ran
    with open(os.path.join(run, "setting.yml")) as f:
        assert yaml.safe_load(f)["rounds"] == "parallel"  # what the wall times ran with
    from sb3_foraging.utils.run_folder import PopulationManifest

    assert PopulationManifest.load(os.path.join(run, "population")).steps_per_agent == [2048, 2048]


def test_a_negative_confirmation_or_margin_is_an_error_naming_it(tmp_path, capsys):
    with pytest.raises(SystemExit):
        time_to_solve_main()(["--budget", "4096", "--confirm-episodes", "-1", "--log-path", str(tmp_path / "run"),
                              "--out", str(tmp_path / "curve.csv"), *TINY])
    assert "--confirm-episodes -1 must be >= 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        time_to_solve_main()(["--budget", "4096", "--confirm-margin", "-0.1", "--log-path", str(tmp_path / "run"),
                              "--out", str(tmp_path / "curve.csv"), *TINY])
    assert "--confirm-margin -0.1 must be in [0, 1)" in capsys.readouterr().err


def test_the_run_stops_at_a_confirmed_reading_and_the_curve_and_lines_say_so(tmp_path, capsys):
    main, out = time_to_solve_main(), str(tmp_path / "curve.csv")
    # target 0: every reading reaches it, so each is confirmed and the first periodic one stops the run
    rows = main(["--budget", "8192", "--target", "0", "--confirm-episodes", "3", "--log-path", str(tmp_path / "run"),
                 "--out", out, *TINY])
    assert [r["total_env_steps"] for r in rows] == [0, 2048]
    assert all(0.0 <= r["confirm_cross_sr"] <= 1.0 for r in rows)
    printed = capsys.readouterr().out
    assert "confirmation" in printed and "on 3 more episodes per pair (confirmed)" in printed
    assert "(confirmed: " in printed and "on 3 episodes per pair) at 0 env steps" in printed  # the first row reaching it
    # without confirmation the curve has no such column
    plain = main(["--budget", "4096", "--target", "0", "--confirm-episodes", "0", "--log-path", str(tmp_path / "plain"),
                  "--out", str(tmp_path / "plain.csv"), *TINY])
    assert [r["total_env_steps"] for r in plain] == [0, 2048] and "confirm_cross_sr" not in plain[0]


def test_a_confirmation_just_under_the_target_is_said_to_be_under_it():
    """0.9498 would print as 0.950 at three digits; the log gives four and the verdict."""
    from types import SimpleNamespace

    from sb3_foraging.suite.runner import _CurveRecorder

    stub = SimpleNamespace(curve=SimpleNamespace(stop_cross_sr=0.95, confirm_episodes=1000))
    assert _CurveRecorder._confirmation(stub, {"cross_sr": 0.956, "confirm_cross_sr": 0.94983}) == \
        ", confirmation 0.9498 on 1000 more episodes per pair (below 0.95: going on)"
    assert _CurveRecorder._confirmation(stub, {"cross_sr": 0.96, "confirm_cross_sr": 0.95}) == \
        ", confirmation 0.9500 on 1000 more episodes per pair (confirmed)"


def test_the_curve_records_the_training_share_and_the_log_names_its_change(tmp_path, capsys):
    main, out = time_to_solve_main(), str(tmp_path / "curve.csv")
    rows = main(["--budget", "2048", "--log-path", str(tmp_path / "run"), "--out", out, "--population-size", "2",
                 "--threads", "1", "--eval-every", "512", "--eval-episodes", "4", "-params", "n_envs:8", "n_steps:16",
                 "batch_size:64", "close_scores_schedule:0->0.6@0.5", "--env-kwargs", "max_steps:6"])
    assert [(r["steps_per_agent"], r["close_scores"]) for r in rows] == [(0, 0.0), (512, 0.0), (1024, 0.6)]
    lines = [line for line in capsys.readouterr().out.splitlines() if ", Cross-SR " in line]
    assert [line.endswith("; training close_scores 0.6") for line in lines] == [False, False, True]


def test_the_suite_counts_a_run_solved_where_the_stop_rule_does():
    """A reading at 0.95 whose confirmation is under it is not solved; a reading within the
    margin whose confirmation reaches it is; rows of a curve without confirmations go by the reading."""
    from sb3_foraging.suite.runner import steps_to_solve

    curve = [{"total_env_steps": 10, "cross_sr": 0.96, "confirm_cross_sr": 0.944},
             {"total_env_steps": 20, "cross_sr": 0.90, "confirm_cross_sr": None},
             {"total_env_steps": 30, "cross_sr": 0.93, "confirm_cross_sr": 0.953},
             {"total_env_steps": 40, "cross_sr": 0.97, "confirm_cross_sr": 0.96}]
    assert steps_to_solve(curve) == 30
    assert steps_to_solve(curve[:2]) is None
    assert steps_to_solve([{"total_env_steps": 5, "cross_sr": 0.94}, {"total_env_steps": 7, "cross_sr": 0.951}]) == 7
