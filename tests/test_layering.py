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
}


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
