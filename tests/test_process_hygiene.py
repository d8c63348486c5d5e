"""No test leaves a child process running: bare ``Popen`` calls are killed in a ``finally``."""

import ast
import os
import subprocess
import sys
import time

import pytest

from process_helpers import Processes

TESTS = os.path.dirname(os.path.abspath(__file__))
HELPERS = {"process_helpers.py"}  # where the one bare Popen lives (Processes.start)


def _test_files():
    for folder, dirs, files in os.walk(TESTS):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        for name in files:
            if name.endswith(".py") and name not in HELPERS:
                yield os.path.join(folder, name)


def _kills(node: ast.AST) -> bool:
    """Whether ``node`` contains ``x.kill()`` or ``x.send_signal(... SIGKILL ...)``."""
    for call in ast.walk(node):
        if isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute):
            if call.func.attr == "kill":
                return True
            if call.func.attr == "send_signal" and "SIGKILL" in ast.unparse(call):
                return True
    return False


def _popen_calls(func: ast.AST):
    for call in ast.walk(func):
        if isinstance(call, ast.Call):
            name = call.func.attr if isinstance(call.func, ast.Attribute) else getattr(call.func, "id", None)
            if name == "Popen":
                yield call


def test_every_started_process_is_killed_in_a_finally():
    offenders = []
    for path in _test_files():
        tree = ast.parse(open(path, encoding="utf-8").read(), filename=path)
        for func in ast.walk(tree):
            if not isinstance(func, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            calls = list(_popen_calls(func))
            if not calls:
                continue
            guarded = any(isinstance(t, ast.Try) and t.finalbody and _kills(ast.Module(t.finalbody, []))
                          for t in ast.walk(func))
            if not guarded:
                offenders += [f"{os.path.relpath(path, TESTS)}:{c.lineno} ({func.name})" for c in calls]
    assert not offenders, ("Popen without a kill in a finally (use the start_process fixture): "
                           f"{offenders}")


def test_every_subprocess_run_has_a_timeout():
    """``subprocess.run`` kills its child on any exception, timeouts included: it needs one."""
    offenders = []
    for path in _test_files():
        tree = ast.parse(open(path, encoding="utf-8").read(), filename=path)
        for call in ast.walk(tree):
            if (isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute) and call.func.attr == "run"
                    and isinstance(call.func.value, ast.Name) and call.func.value.id == "subprocess"
                    and not any(kw.arg == "timeout" for kw in call.keywords)):
                offenders.append(f"{os.path.relpath(path, TESTS)}:{call.lineno}")
    assert not offenders, f"subprocess.run without a timeout: {offenders}"


def test_processes_kills_its_children_when_the_test_fails():
    sleeper = [sys.executable, "-c", "import time; time.sleep(600)"]
    with pytest.raises(RuntimeError, match="test failed"):
        with Processes() as start:
            proc = start(sleeper, stdout=subprocess.PIPE)
            raise RuntimeError("test failed")
    assert proc.poll() is not None and proc.stdout.closed


def test_processes_leaves_finished_children_alone():
    with Processes() as start:
        proc = start([sys.executable, "-c", "print('done')"], stdout=subprocess.PIPE, text=True)
        out, _ = proc.communicate(timeout=60)
    assert out.strip() == "done" and proc.returncode == 0


def test_start_process_fixture_kills_after_the_test(start_process):
    proc = start_process([sys.executable, "-c", "import time; time.sleep(600)"])
    time.sleep(0.1)
    assert proc.poll() is None  # killed by the fixture's finally after this test
    test_start_process_fixture_kills_after_the_test.proc = proc


def test_the_previous_child_is_gone():
    proc = getattr(test_start_process_fixture_kills_after_the_test, "proc", None)
    if proc is None:
        pytest.skip("runs after test_start_process_fixture_kills_after_the_test")
    assert proc.poll() is not None
