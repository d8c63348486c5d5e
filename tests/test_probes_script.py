"""benchmarks/probes.py as a newcomer meets it: bad input is one argument error naming the value."""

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
