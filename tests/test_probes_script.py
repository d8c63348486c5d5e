"""benchmarks/probes.py as a newcomer meets it: bad input is one argument error naming the value."""

import csv
import importlib.util
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHIPPED = os.path.join(ROOT, "pretrained", "ScoreG-P3-FC-XP", "agent_0.zip")  # trained with own_message=True


def _probes():
    spec = importlib.util.spec_from_file_location("_probes", os.path.join(ROOT, "benchmarks", "probes.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("argv, words", [
    (["--probe", "follower", "--steps", "-5"], "--steps must be >= 1 env step, got -5"),
    (["--probe", "follower", "--steps", "1e-3"], "--steps must be >= 1 env step, got 0.001"),
    (["--summary", "--out", "/nonexistent/probes"], "--out '/nonexistent/probes': no such folder"),
    (["--breakdown", "/nonexistent/learner.zip"], "no such agent zip"),
    (["--breakdown", SHIPPED], "the agent expects own_message=True"),
])
def test_bad_input_is_one_argument_error_naming_the_value(capsys, argv, words):
    with pytest.raises(SystemExit) as exc:
        _probes().main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and words in err and "Traceback" not in err, err


def test_a_probe_sweep_holds_the_params_it_is_given_and_refuses_a_batch_size_alone(tmp_path, capsys):
    common = ["--probe", "follower", "-optimize", "--conf-entry", "ScoreG-v0", "--out", str(tmp_path),
              "--n-trials", "1", "--n-evaluations", "1", "--eval-episodes", "16", "--verbose", "0",
              "--study-name", "held", "--seed", "0", "--no-optim-plots"]
    with pytest.raises(SystemExit) as exc:
        _probes().main([*common, "--steps", "256", "-params", "batch_size:64"])
    assert exc.value.code == 2 and "batch_size=64" in capsys.readouterr().err
    result = _probes().main([*common, "--steps", "512", "-params", "learning_rate:0.000777", "n_epochs:1",
                             "n_envs:8", "n_steps:32"])
    assert result["exit_status"] == 0
    with open(os.path.join(result["log_dir"], "trials.csv")) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1 and float(rows[0]["user_attrs_learning_rate"]) == 0.000777
    assert int(rows[0]["params_n_epochs"]) == 1 and int(rows[0]["params_n_steps"]) == 32
