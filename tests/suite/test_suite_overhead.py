"""The curve records what evaluation, diagnostics and checkpoints cost beside training, across
legs, and the run's row gives the share of the wall time they took."""

import yaml

from sb3_foraging.suite.runner import read_curve, run_setting
from sb3_foraging.suite.settings import load_suite

TINY = {"n_envs": 8, "n_steps": 8, "batch_size": 32, "n_epochs": 1}


def _suite(tmp_path, budget):
    path = tmp_path / f"suite_{budget}.yml"
    path.write_text(yaml.safe_dump({
        "defaults": {"seeds": [0], "budget": budget, "eval_every": 64, "eval_episodes": 16, "checkpoint_every": 64,
                     "hyperparams": TINY, "evaluation": {"n_episodes": 8, "decoding": False, "plots": False}},
        "settings": {"ScoreG-P2-FC-XP": {}}}), encoding="utf-8")
    return load_suite(str(path)).select()[0]


def test_curve_records_evaluation_and_checkpoint_seconds_across_legs(tmp_path):
    out = str(tmp_path / "out")
    first = _suite(tmp_path, 128)
    folder = first.folder(out)
    run_setting(first, folder, evaluate=False)
    leg1 = read_curve(folder + "/curve.csv")
    assert [r["steps_per_agent"] for r in leg1] == [0, 64, 128]
    spent = [r["eval_s"] for r in leg1]
    assert spent[0] > 0 and spent == sorted(spent)  # the evaluation at the start is timed too
    assert all(r["checkpoint_s"] >= 0 and r["diagnostics_s"] >= 0 for r in leg1)
    row = run_setting(_suite(tmp_path, 192), folder)  # a second leg goes on from the first's seconds
    curve = read_curve(folder + "/curve.csv")
    columns = ("steps_per_agent", "eval_s", "diagnostics_s", "checkpoint_s")
    assert [[r[c] for c in columns] for r in curve[:3]] == [[r[c] for c in columns] for r in leg1]
    assert curve[3]["eval_s"] > leg1[-1]["eval_s"]
    last = curve[-1]
    share = (last["eval_s"] + last["diagnostics_s"]) / last["wall_s"]
    assert 0 < share < 1 and abs(row["overhead_share"] - round(share, 4)) < 1e-9


def test_a_curve_reads_its_int_columns_as_ints_even_when_written_as_floats(tmp_path):
    path = tmp_path / "curve.csv"
    path.write_text("turn,steps_per_agent,total_env_steps,wall_s,cross_sr,max_steps,machine\n"
                    "0,0,0,0.0,0.0,,cpu\n4.0,128,256.0,1.5,0.25,10.0,cpu\n", encoding="utf-8")
    first, second = read_curve(str(path))
    assert first["max_steps"] is None and first["machine"] == "cpu"  # an empty cell is missing, not 0
    assert (second["turn"], second["total_env_steps"], second["max_steps"]) == (4, 256, 10)
    assert all(type(second[k]) is int for k in ("turn", "steps_per_agent", "total_env_steps", "max_steps"))
    assert second["wall_s"] == 1.5 and second["cross_sr"] == 0.25
