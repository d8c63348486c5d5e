"""The floors of docs/architecture.md: each subpackage imports only the floors below it."""

import ast
import os

ROOT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "sb3_foraging")

#: subpackage -> the subpackages it may import (besides itself)
ALLOWED = {
    "utils": set(),
    "games": {"utils"},
    "envs": {"games", "utils"},
    "agents": {"games", "envs", "utils"},
    "analysis": {"games", "envs", "agents", "utils"},
    "population": {"games", "envs", "agents", "analysis", "utils"},
    "tuning": {"utils"},
    # the floor that brings Ray (parallel rounds, the suite's tasks) above one-process training
    "distributed": {"games", "envs", "agents", "analysis", "population", "utils"},
    # the paper's experiments as a suite: settings, recorded runs, runs.csv, report; hands its runs to distributed
    "suite": {"games", "envs", "agents", "analysis", "population", "distributed", "utils"},
}

#: the only subpackage that may import Ray: everything else runs without it
RAY_FLOOR = "distributed"


def _imports(path):
    tree = ast.parse(open(path, encoding="utf-8").read())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("sb3_foraging."):
            yield node.module.split(".")[1]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("sb3_foraging."):
                    yield alias.name.split(".")[1]


def test_no_import_runs_up_the_floors():
    wrong = []
    for package, allowed in ALLOWED.items():
        folder = os.path.join(ROOT, package)
        for name in sorted(os.listdir(folder)):
            if name.endswith(".py"):
                for target in _imports(os.path.join(folder, name)):
                    if target != package and target in ALLOWED and target not in allowed:
                        wrong.append(f"{package}/{name} imports {target}")
    assert not wrong, wrong


def _imports_ray(path):
    tree = ast.parse(open(path, encoding="utf-8").read())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        if any(name == "ray" or name.startswith("ray.") for name in names):
            return True
    return False


def test_only_the_distributed_floor_imports_ray():
    wrong = []
    for folder, _, files in os.walk(ROOT):
        package = os.path.relpath(folder, ROOT).split(os.sep)[0]
        for name in sorted(files):
            if name.endswith(".py") and package != RAY_FLOOR and _imports_ray(os.path.join(folder, name)):
                wrong.append(os.path.relpath(os.path.join(folder, name), ROOT))
    assert not wrong, f"only sb3_foraging/{RAY_FLOOR}/ may import ray: {wrong}"


def test_training_and_analysis_run_without_importing_ray():
    import subprocess
    import sys

    code = ("import sys; import sb3_foraging, sb3_foraging.population.experiment, sb3_foraging.analysis.report, "
            "sb3_foraging.tuning.study, sb3_foraging.suite.runner, sb3_foraging.suite.report; "
            "assert 'ray' not in sys.modules, 'ray was imported'")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
