"""A finished run shipped as policy weights only: smaller zips with the same weights, loadable
with plain RecurrentPPO.load and evaluable as any run folder."""

import json
import os

import pytest
import torch
import yaml

from sb3_foraging.suite.cli import main
from sb3_foraging.suite.runner import run_setting
from sb3_foraging.suite.settings import load_suite

TINY = {"n_envs": 8, "n_steps": 8, "batch_size": 32, "n_epochs": 1}


def test_export_pretrained_keeps_the_weights_and_drops_the_optimizer_state(tmp_path):
    from sb3_contrib import RecurrentPPO

    from sb3_foraging.analysis.report import evaluate_run

    path = tmp_path / "suite.yml"
    path.write_text(yaml.safe_dump({
        "defaults": {"seeds": [0], "budget": 128, "eval_every": 64, "eval_episodes": 4, "checkpoint_every": 64,
                     "hyperparams": TINY, "evaluation": {"n_episodes": 8, "decoding": False, "plots": False}},
        "settings": {"ScoreG-P2-FC-XP": {}}}), encoding="utf-8")
    suite, out = load_suite(str(path)), str(tmp_path / "out")
    spec = suite.select()[0]
    row = run_setting(spec, spec.folder(out))  # in this process: the runner needs no Ray
    assert row["status"] == "done" and row["env_steps"] == 256
    target = str(tmp_path / "pretrained")
    assert main(["--suite", str(path), "--out", out, "--export-pretrained", target]) == 0
    shipped = os.path.join(target, "ScoreG-P2-FC-XP")
    assert sorted(os.listdir(shipped)) == ["agent_0.zip", "agent_1.zip", "population.yml", "report.json"]
    with open(os.path.join(shipped, "report.json"), encoding="utf-8") as handle:
        assert json.load(handle)["run"] == "ScoreG-P2-FC-XP"  # the shipped folder, not this machine's path
    for i in range(2):
        original = os.path.join(spec.folder(out), "population", f"agent_{i}.zip")
        small = os.path.join(shipped, f"agent_{i}.zip")
        assert os.path.getsize(small) < 0.6 * os.path.getsize(original)
        a, b = RecurrentPPO.load(original), RecurrentPPO.load(small)
        for (name, x), (_, y) in zip(a.policy.state_dict().items(), b.policy.state_dict().items()):
            assert torch.equal(x, y), name
        assert not b.policy.optimizer.state_dict()["state"]
    report = evaluate_run(shipped, n_episodes=8, decoding=False, plots=False, progress=False,
                          output=str(tmp_path / "eval"))
    assert 0.0 <= report["pair_matrix"]["cross_sr"] <= 1.0

    # another seed already shipped there is kept unless --force, and a replacement is whole
    manifest = yaml.safe_load(open(os.path.join(shipped, "population.yml")))
    manifest["seed"] = 5
    with open(os.path.join(shipped, "population.yml"), "w") as f:
        yaml.safe_dump(manifest, f)
    os.remove(os.path.join(shipped, "report.json"))
    assert main(["--suite", str(path), "--out", out, "--export-pretrained", target]) == 1
    assert yaml.safe_load(open(os.path.join(shipped, "population.yml")))["seed"] == 5
    assert main(["--suite", str(path), "--out", out, "--export-pretrained", target, "--force"]) == 0
    assert yaml.safe_load(open(os.path.join(shipped, "population.yml")))["seed"] == 0
    assert sorted(os.listdir(target)) == ["ScoreG-P2-FC-XP"]  # no staging folder left beside it
    assert "report.json" in os.listdir(shipped)
    again = RecurrentPPO.load(os.path.join(shipped, "agent_0.zip")).policy.state_dict()
    first = RecurrentPPO.load(os.path.join(spec.folder(out), "population", "agent_0.zip")).policy.state_dict()
    assert all(torch.equal(again[k], first[k]) for k in first)


@pytest.mark.parametrize("argv", [["--dry-run", "--report"], ["--dry-run", "--export-pretrained", "x"],
                                  ["--report", "--export-pretrained"], ["--force"]])
def test_the_modes_that_replace_training_do_not_combine(tmp_path, capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(tmp_path / "out"), *argv])
    assert exc.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err or argv == ["--force"]
    assert not os.path.exists(tmp_path / "out")
