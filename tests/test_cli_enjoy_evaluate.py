"""evaluate.py and enjoy.py as a newcomer meets them: one-line errors for agents that cannot be
loaded or do not fit the game, rl-zoo's enjoy conventions, and an evaluation that says what it does."""

import os
import shutil
import sys

import gymnasium as gym
import pytest
import torch
import yaml

import sb3_foraging  # noqa: F401  (registers the env ids)
from sb3_foraging.cli import enjoy, evaluate

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "evaluation"))
from eval_helpers import make_run_folder  # noqa: E402


@pytest.fixture(scope="module")
def own_run(tmp_path_factory):
    """A 2-agent run of untrained agents with the own-token input (the ScoreG-v0 default), plus two
    checkpoints and a best population (copies of it with other step counts)."""
    torch.set_num_threads(1)
    logs = tmp_path_factory.mktemp("logs")
    run = make_run_folder(logs, n=2, env_kwargs={"own_message": True}, network="fc")
    for sub, steps in (("checkpoints/population_64_steps", 64), ("checkpoints/population_128_steps", 128),
                       ("best", 96)):
        target = os.path.join(run, sub)
        os.makedirs(target)
        for name in ("agent_0.zip", "agent_1.zip", "population.yml"):
            shutil.copy(os.path.join(run, name), target)
        manifest = yaml.safe_load(open(os.path.join(target, "population.yml")))
        manifest["steps_per_agent"] = [steps, steps]
        with open(os.path.join(target, "population.yml"), "w") as handle:
            yaml.safe_dump(manifest, handle)
    return str(logs), run


def one_error_line(capsys):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_a_truncated_agent_zip_is_one_line_in_evaluate_and_enjoy(own_run, tmp_path, capsys):
    _, run = own_run
    copy = tmp_path / "logs" / "rppo" / "ScoreG-v0_1"
    shutil.copytree(run, copy)
    data = (copy / "agent_0.zip").read_bytes()
    for cut in (len(data) // 2, len(data) - 100):
        (copy / "agent_0.zip").write_bytes(data[:cut])
        assert evaluate.main([str(copy), "--no-progress"]) == 2
        err = one_error_line(capsys)
        assert f"agent_0.zip in {copy} is not a readable SB3 zip (truncated?)" in err
        assert enjoy.main(["-f", str(tmp_path / "logs")]) == 2
        assert "agent_0.zip" in one_error_line(capsys) and "truncated?" in err


def test_an_agent_of_another_observation_is_one_line_naming_the_kwarg(own_run, capsys):
    logs, run = own_run
    assert enjoy.main(["-f", logs, "--env-kwargs", "own_message:False"]) == 2
    err = one_error_line(capsys)
    assert "the agent expects own_message=True" in err and "pass own_message=True" in err
    assert enjoy.main(["-f", logs, "--env-kwargs", "vocab_size:8"]) == 2
    assert "the agent has vocab_size=4, the game vocab_size=8" in one_error_line(capsys)


def test_gym_make_with_such_an_agent_as_partner_says_what_to_pass(own_run):
    from sb3_contrib import RecurrentPPO

    _, run = own_run
    model = RecurrentPPO.load(os.path.join(run, "agent_0.zip"), device="cpu")
    with pytest.raises(ValueError, match="partner: the agent expects own_message=True .* pass own_message=True"):
        gym.make("ScoreG-v0", partner=model)
    env = gym.make("ScoreG-v0", partner=model, own_message=True)  # the fix the message names
    obs, _ = env.reset(seed=0)
    env.step(env.action_space.sample())


def test_enjoy_is_deterministic_and_counts_timesteps_as_the_zoo(own_run, capsys):
    logs, _ = own_run
    args = enjoy.build_parser().parse_args([])
    assert args.n_timesteps is None and not args.stochastic  # -n defaults to 100 timesteps, argmax actions
    assert enjoy.main(["-f", logs, "-n", "7", "--env-kwargs", "max_steps:3"]) == 0
    out = capsys.readouterr().out
    assert "deterministic actions" in out
    assert sum(line.startswith("step ") for line in out.splitlines()) == 7  # 3 + 3 + 1 steps
    assert out.count("=== episode") == 3 and "stopped at the step limit (7 steps)" in out
    assert "success 0/2" in out  # the finished episodes
    assert enjoy.main(["-f", logs, "-n", "7", "--env-kwargs", "max_steps:3"]) == 0
    assert capsys.readouterr().out == out  # argmax: the same play again
    assert enjoy.main(["-f", logs, "-n", "3", "--stochastic", "--env-kwargs", "max_steps:3"]) == 0
    assert "stochastic actions" in capsys.readouterr().out
    assert enjoy.main(["-f", logs, "--n-episodes", "2", "--env-kwargs", "max_steps:3"]) == 0
    assert capsys.readouterr().out.count("=== episode") == 2


@pytest.mark.parametrize("flags, sub, steps", [
    ([], "", 0),
    (["--load-best"], "best", 96),
    (["--load-checkpoint", "64"], os.path.join("checkpoints", "population_64_steps"), 64),
    (["--load-last-checkpoint"], os.path.join("checkpoints", "population_128_steps"), 128),
])
def test_enjoy_loads_the_best_population_or_a_checkpoint(own_run, capsys, flags, sub, steps):
    logs, run = own_run
    assert enjoy.main(["-f", logs, "-n", "1", *flags]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith(f"{os.path.join(run, sub) if sub else run} ([{steps}, {steps}] steps per agent)")


def test_enjoy_names_what_is_missing(own_run, tmp_path, capsys):
    logs, run = own_run
    assert enjoy.main(["-f", logs, "--load-checkpoint", "5"]) == 2
    assert "no checkpoint at 5 steps per agent; its checkpoints: [64, 128]" in one_error_line(capsys)
    bare = tmp_path / "rppo" / "ScoreG-v0_1"
    shutil.copytree(run, bare, ignore=shutil.ignore_patterns("best", "checkpoints"))
    assert enjoy.main(["-f", str(tmp_path), "--load-best"]) == 2
    assert "has no best population" in one_error_line(capsys)
    assert enjoy.main(["-f", str(tmp_path), "--load-last-checkpoint"]) == 2
    assert "has no checkpoints" in one_error_line(capsys)
    with pytest.raises(SystemExit):
        enjoy.main(["-f", logs, "-n", "x"])
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 2 and "usage:" not in err


def test_evaluate_says_its_time_up_front_and_every_phase(own_run, tmp_path, capsys):
    _, run = own_run
    assert evaluate.main([run, "--n-episodes", "4", "--decode-episodes", "30", "20", "--decode-seeds", "1",
                          "--output", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("evaluate: ")]
    assert "about" in lines[0] and "in all" in lines[0] and "decoding fits" in lines[0]
    for phase in ("pair matrix", "language (LS, topsim)", "decoding episodes", "decoding fits", "t-SNE", "plots"):
        assert any(line.startswith(f"evaluate: {phase}") and line.endswith("...") for line in lines), phase
        assert any(line.startswith(f"evaluate: {phase} done in") for line in lines), phase
    assert evaluate.main([run, "--n-episodes", "2", "--no-decoding", "--no-plots", "--no-progress",
                          "--output", str(tmp_path), "--overwrite"]) == 0  # replaces the larger report above
    assert "evaluate:" not in capsys.readouterr().err


def test_evaluate_uses_one_torch_thread_by_default(own_run, tmp_path):
    _, run = own_run
    torch.set_num_threads(2)
    assert evaluate.main([run, "--n-episodes", "2", "--no-decoding", "--no-plots", "--no-progress",
                          "--output", str(tmp_path)]) == 0
    assert torch.get_num_threads() == 1
    assert evaluate.build_parser().parse_args(["x", "--threads", "2"]).num_threads == 2  # the older spelling


def test_evaluate_decodes_from_memory_on_request_and_names_a_bad_step(own_run, tmp_path, capsys):
    _, run = own_run
    assert evaluate.main([run, "--n-episodes", "2", "--decode-episodes", "30", "20", "--decode-seeds", "1",
                          "--decode-memory", "3", "--no-plots", "--no-progress", "--output", str(tmp_path)]) == 0
    report = yaml.safe_load(open(os.path.join(tmp_path, "report.json")))
    assert report["decoding"]["memory_at"] == 3
    assert set(report["decoding"]["mean"]["score_bin"]) == {"integer", "embedding", "memory"}
    capsys.readouterr()
    with pytest.raises(SystemExit):
        evaluate.main([run, "--decode-memory", "later"])
    err = capsys.readouterr().err
    assert "--decode-memory" in err and "'later'" in err and "rendezvous" in err


def test_evaluate_overrides_game_kwargs_into_its_own_report(own_run, tmp_path, capsys):
    _, run = own_run
    assert evaluate.main([run, "--n-episodes", "4", "--env-kwargs", "max_steps:3", "--no-decoding", "--no-plots",
                          "--no-language", "--no-progress", "--output", str(tmp_path)]) == 0
    assert not os.path.exists(os.path.join(tmp_path, "report.json"))  # the default condition's file is untouched
    report = yaml.safe_load(open(os.path.join(tmp_path, "report_max_steps-3.json")))
    assert report["game_kwargs"]["max_steps"] == 3 and report["game_kwargs"]["own_message"] is True
    assert report["condition"]["env_kwargs"] == {"max_steps": 3}
    lengths = report["pair_matrix"]["episodes"]["all"]
    assert lengths["mean_length"] <= 3
    capsys.readouterr()
    assert evaluate.main([run, "--env-kwargs", "max_stepz:3", "--no-progress", "--output", str(tmp_path)]) == 2
    assert "max_stepz" in one_error_line(capsys)
    assert evaluate.main([run, "--env-kwargs", "vocab_size:8", "--no-progress", "--output", str(tmp_path)]) == 2
    assert "vocab" in one_error_line(capsys)
    # a condition of its own goes through its flag (one condition, one file name); the batch's
    # construction is the evaluation's
    for given, words in (("score_split:hard", "--score-split"), ("message_ablation:zero", "--ablation"),
                         ("partner_visible:True", "--partner-visible"), ("seed:1", "set by the evaluation"),
                         ("num_envs:4", "set by the evaluation")):
        assert evaluate.main([run, "--env-kwargs", given, "--no-progress", "--output", str(tmp_path)]) == 2
        err = one_error_line(capsys)
        assert words in err and given.split(":")[0] in err, err


@pytest.mark.parametrize("command", ["enjoy", "evaluate"])
def test_a_bad_device_is_an_argument_error_and_cuda_without_cuda_is_the_cpu(own_run, tmp_path, capsys, command):
    logs, run = own_run
    main, where = (enjoy.main, ["-f", logs]) if command == "enjoy" else (evaluate.main, [run])
    with pytest.raises(SystemExit) as exc:
        main([*where, "--device", "foo"])
    assert exc.value.code == 2 and "'foo' is not a torch device" in capsys.readouterr().err
    if not torch.cuda.is_available():  # as SB3's get_device and train.py: the CPU, not an AssertionError
        extra = ["-n", "2"] if command == "enjoy" else ["--n-episodes", "2", "--no-decoding", "--no-plots",
                                                        "--no-progress", "--output", str(tmp_path)]
        assert main([*where, "--device", "cuda", *extra]) == 0
        assert main([*where, "--device", "auto", *extra]) == 0  # kept as "auto" and resolved where loaded


def test_a_recording_checks_its_fps_first_and_makes_its_folder(own_run, tmp_path, capsys):
    logs, _ = own_run
    with pytest.raises(SystemExit) as exc:
        enjoy.main(["-f", logs, "-n", "2", "--gif", str(tmp_path / "x.gif"), "--fps", "0"])
    assert exc.value.code == 2 and "--fps" in capsys.readouterr().err
    gif = tmp_path / "new" / "sub" / "x.gif"
    assert enjoy.main(["-f", logs, "-n", "2", "--gif", str(gif)]) == 0
    assert gif.stat().st_size > 0


@pytest.mark.parametrize("command", ["enjoy", "evaluate"])
def test_a_zip_from_another_vocabulary_in_a_population_is_named(own_run, tmp_path, capsys, command):
    from eval_helpers import make_models

    _, run = own_run
    mixed = str(tmp_path / "mixed")
    shutil.copytree(run, mixed)
    make_models(1, "ScoreG-v0", own_message=True, vocab_size=7)[0].save(os.path.join(mixed, "agent_1.zip"))
    main, argv = ((enjoy.main, ["-f", mixed, "-n", "2"]) if command == "enjoy"
                  else (evaluate.main, [mixed, "--n-episodes", "2", "--no-progress", "--output", str(tmp_path / "e")]))
    code = main(argv)
    err = one_error_line(capsys)
    assert code == 2 and "agent_1.zip has vocab_size=7, and agent_0.zip has vocab_size=4" in err, err


def test_an_interrupted_evaluation_says_nothing_was_written(own_run, tmp_path, capsys, monkeypatch):
    import sb3_foraging.analysis.report as report

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "evaluate_run", interrupted)
    _, run = own_run
    assert evaluate.main([run, "--no-progress", "--output", str(tmp_path / "e")]) == 130
    assert "interrupted; nothing was written" in capsys.readouterr().err and not (tmp_path / "e").exists()
