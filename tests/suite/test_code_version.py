"""A run uses one version of the code from its first step to its final evaluation, and records it."""

import importlib
import json
import pkgutil
import shutil
import sys

import yaml

from sb3_foraging.suite import code_version
from sb3_foraging.suite.code_version import RUN_FLOORS, load_package, source_changed, source_digest
from sb3_foraging.suite.runner import run_setting
from sb3_foraging.suite.settings import load_suite

TINY = {"n_envs": 8, "n_steps": 8, "batch_size": 32, "n_epochs": 1}


def test_source_digest_changes_with_any_source_file_and_ignores_caches(tmp_path):
    package = tmp_path / "pkg"
    (package / "sub" / "__pycache__").mkdir(parents=True)
    (package / "a.py").write_text("x = 1\n")
    (package / "sub" / "b.yml").write_text("k: 1\n")
    (package / "notes.txt").write_text("not code\n")
    before = source_digest(str(package))
    copy = tmp_path / "copy"
    shutil.copytree(package, copy)
    assert source_digest(str(copy)) == before  # same files, same digest, wherever they lie
    (package / "sub" / "__pycache__" / "b.cpython-311.pyc").write_bytes(b"\0")
    (package / "notes.txt").write_text("edited\n")
    assert source_digest(str(package)) == before
    (package / "sub" / "b.yml").write_text("k: 2\n")
    assert source_digest(str(package)) != before
    (package / "sub" / "b.yml").write_text("k: 1\n")
    (package / "sub" / "b.yml").rename(package / "b.yml")  # a moved file is other code
    assert source_digest(str(package)) != before


def test_load_package_imports_every_module_of_the_run_floors():
    code = load_package()
    assert code["source"] == source_digest() and len(code["source"]) == 12
    for floor in RUN_FLOORS:
        package = importlib.import_module(f"sb3_foraging.{floor}")
        names = [m.name for m in pkgutil.walk_packages(package.__path__, prefix=f"sb3_foraging.{floor}.")]
        assert names and all(name in sys.modules for name in names), floor
    assert load_package() is code  # once per process: the record stays the code first loaded


def test_a_run_records_its_code_and_says_when_the_source_moved_on_before_its_evaluation(tmp_path, monkeypatch):
    path = tmp_path / "suite.yml"
    path.write_text(yaml.safe_dump({
        "defaults": {"seeds": [0], "budget": 64, "eval_every": 64, "eval_episodes": 4, "checkpoint_every": 64,
                     "hyperparams": TINY, "evaluation": {"n_episodes": 8, "decoding": False, "plots": False}},
        "settings": {"ScoreG-P2-FC-XP": {}}}), encoding="utf-8")
    spec = load_suite(str(path)).select()[0]
    folder = spec.folder(str(tmp_path / "out"))
    loaded = load_package()
    assert not source_changed()
    # the files on disk move on after the start (as an edit during a long run would)
    monkeypatch.setattr(code_version, "source_digest", lambda *a: "0" * 12)
    assert source_changed()
    lines = []
    row = run_setting(spec, folder, log=lines.append)
    assert row["status"] == "done" and row["code"] == loaded["source"] and row["git"] == loaded["git"]
    with open(f"{folder}/status.json", encoding="utf-8") as handle:
        assert json.load(handle)["code"] == loaded
    moved = [line for line in lines if "source changed during the run" in line]
    assert len(moved) == 1 and loaded["source"] in moved[0]
