"""report.json + plots of a run folder, and the evaluate / enjoy scripts (untrained agents)."""

from __future__ import annotations

import importlib.util
import io
import json
import os

import numpy as np
import pytest

from sb3_foraging.analysis import evaluation as ev
from sb3_foraging.analysis.report import condition_tag, evaluate_run, load_population, summary_lines, to_jsonable
from sb3_foraging.utils.run_folder import find_run_folder

from eval_helpers import make_run_folder

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _script(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "scripts", f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _finite_json(value):
    """True when the JSON holds only plain numbers (no NaN / inf sneaked through)."""
    if isinstance(value, dict):
        return all(_finite_json(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite_json(v) for v in value)
    if isinstance(value, float):
        return np.isfinite(value)
    return value is None or isinstance(value, (str, int, bool))


def test_to_jsonable_and_tags():
    out = to_jsonable({1: np.array([np.nan, 1.5]), "b": np.int64(3), "c": (np.float32(np.inf), True)})
    assert out == {"1": [None, 1.5], "b": 3, "c": [None, True]}
    assert condition_tag() == ""
    assert condition_tag("hard", "zero", True) == "_ablation-zero_split-hard_visible-1"
    assert condition_tag("test", "silence", None, {"max_steps": 40, "comm_range": 4}) == \
        "_ablation-silence_comm_range-4_max_steps-40"
    assert condition_tag(env_kwargs={"direction": "one way"}) != condition_tag(env_kwargs={"direction": "oneway"})
    assert condition_tag(env_kwargs={"comm_range_schedule": "4->1@0.5"}) == "_comm_range_schedule-4-%3E1%400.5"
    # sampled actions and another evaluation seed never replace the default report
    assert condition_tag(deterministic=False, seed=7) == "_stochastic_seed-7"
    assert condition_tag(seed=0, deterministic=True) == ""


def test_evaluate_run_writes_report_and_plots(score_run, tmp_path):
    report = evaluate_run(score_run, n_episodes=20, n_train=60, n_test=30, decoding_seeds=(0,), n_topsim=20,
                          tsne_per_agent=20, progress=False, output=str(tmp_path))
    path = tmp_path / "report.json"
    data = json.loads(path.read_text())
    assert _finite_json(data)
    pm = data["pair_matrix"]
    assert np.array(pm["sr_matrix"]).shape == (3, 3)
    assert pm["game_kwargs"]["score_split"] == "test"
    assert pm["episodes"]["all"]["episodes"] == 9 * 20
    assert data["condition"] == {"score_split": "test", "message_ablation": None, "partner_visible": False,
                                 "env_kwargs": {}}
    assert np.array(data["language"]["ls_matrix"]).shape == (3, 3)
    assert set(data["language"]["topsim"]["per_agent"]) == {"0", "1", "2"}
    assert set(data["decoding"]["mean"]) == {"score_bin", "row", "col"}
    assert data["social"]["distance"] == [[0, 1, 1], [1, 0, 1], [1, 1, 0]]
    for name in ("sr_matrix.png", "ls_matrix.png", "decoding.png", "tsne.png"):
        assert (tmp_path / name).stat().st_size > 1000, name
        assert name in data["plots"]
    assert report["report_path"] == str(path)


def test_evaluate_script_condition_and_errors(score_run, tmp_path, capsys):
    evaluate = _script("evaluate")
    rc = evaluate.main([score_run, "--n-episodes", "10", "--ablation", "zero", "--score-split", "hard",
                        "--no-plots", "--decode-agents", "1", "--decode-episodes", "40", "20", "--decode-seeds", "1",
                        "--no-progress", "--output", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "Cross-SR" in out and "population LS" in out
    data = json.loads((tmp_path / "report_ablation-zero_split-hard.json").read_text())
    assert data["condition"]["message_ablation"] == "zero" and data["condition"]["score_split"] == "hard"
    assert data["plots"] == []
    assert data["decoding"]["speakers"] == [0]
    assert evaluate.main([str(tmp_path / "missing"), "--no-progress"]) == 2

    # a smaller evaluation does not replace a larger one in the same place without --overwrite
    small = [score_run, "--n-episodes", "4", "--ablation", "zero", "--score-split", "hard", "--no-plots",
             "--no-decoding", "--no-progress", "--output", str(tmp_path)]
    capsys.readouterr()
    assert evaluate.main(small) == 2
    err = capsys.readouterr().err
    assert "holds 10 episodes per pair (this one: 4), decoding" in err and "--overwrite" in err
    assert json.loads((tmp_path / "report_ablation-zero_split-hard.json").read_text())["decoding"]
    assert evaluate.main([*small, "--overwrite"]) == 0
    data = json.loads((tmp_path / "report_ablation-zero_split-hard.json").read_text())
    assert data["pair_matrix"]["n_episodes_per_pair"] == 4 and not data.get("decoding")


def test_load_population(score_run):
    manifest, models, bank = load_population(score_run)
    assert manifest.n_agents == 3 and len(models) == 3 and bank.n_policies == 3


def test_enjoy_prints_render_and_writes_gif(score_run, tmp_path, capsys):
    enjoy = _script("enjoy")
    logs = os.path.dirname(os.path.dirname(score_run))
    assert find_run_folder(logs, "rppo", "ScoreG-v0", 0) == score_run  # 0 = latest
    rc = enjoy.main(["--algo", "rppo", "--env", "ScoreG-v0", "-f", logs, "--exp-id", "1", "--agents", "0", "2",
                     "--n-episodes", "2", "--deterministic", "--env-kwargs", "max_steps:3"])
    assert rc == 0
    out = capsys.readouterr().out
    assert out.count("=== episode") == 2 and "step 1: A:" in out and "received -" in out
    assert "success 0/2" in out
    gif = tmp_path / "pair.gif"
    assert enjoy.main(["--env", "ScoreG-v0", "-f", logs, "--exp-id", "1", "--gif", str(gif),
                       "--env-kwargs", "max_steps:2"]) == 0
    assert gif.stat().st_size > 100
    assert enjoy.main(["--env", "ScoreG-v0", "-f", logs, "--exp-id", "7"]) == 2
    assert enjoy.main(["--env", "ScoreG-v0", "-f", logs, "--agents", "0", "5"]) == 2


def test_play_summaries():
    from sb3_foraging.analysis.playback import play
    from sb3_foraging.analysis.scripted import SignallingAgents

    buf = io.StringIO()
    summaries, frames = play(SignallingAgents(2), "ScoreG", {"max_steps": 20}, (0, 1), n_episodes=2,
                                   out=buf)
    assert [s["success"] for s in summaries] == [True, True]
    assert "--> success" in buf.getvalue()
    _, frames = play(SignallingAgents(2), "ScoreG", {"max_steps": 20}, (0, 1), render="rgb_array")
    assert frames and frames[0].dtype == np.uint8 and frames[0].ndim == 3


def test_temporal_report_has_rendezvous_map(tmp_path):
    folder = make_run_folder(tmp_path / "logs", n=2, env_id="TemporalG-v0")
    data = evaluate_run(folder, n_episodes=30, n_train=60, n_test=30, decoding_seeds=(0,), tsne=False,
                        progress=False)
    assert "rendezvous" in data and np.array(data["rendezvous"]["counts"]).shape == (5, 5)
    assert os.path.isfile(os.path.join(folder, "rendezvous.png"))
    by_gap = data["rendezvous"]["by_spawn_gap"]  # cross-play episodes by |spawn step 0 - spawn step 1| (JSON keys)
    assert set(by_gap) <= {"1", "2", "3", "4", "5"} and sum(r["episodes"] for r in by_gap.values()) == 2 * 30
    correct = sum(r["correct"] * r["episodes"] for r in by_gap.values()) / 60
    assert correct == pytest.approx(data["pair_matrix"]["cross_sr"])
    # the same episodes played here: the gap is |spawn step of item 0 - of item 1|, cross-play only
    manifest, _, bank = load_population(folder)
    pm = ev.pair_matrix(bank, 2, "TemporalG", data["game_kwargs"], n_episodes=30, seed=0, score_split=None)
    cross = pm.agent_i != pm.agent_j
    spawn = pm.log.semantics["spawn_times"][cross]
    gap = np.abs(spawn[:, 0] - spawn[:, 1])
    for value, row in by_gap.items():
        mine = gap == int(value)
        assert row["episodes"] == mine.sum()
        assert row["correct"] == pytest.approx(pm.log.success[cross][mine].mean())
    assert any(line.startswith("SR by spawn gap: ") for line in summary_lines(data))
    assert set(data["decoding"]["mean"]) == {"spawn_time", "row", "col"}


def test_a_silent_population_reports_no_language(tmp_path):
    """Trained with talk=False its messages are constant: LS would read 1, decoding chance; neither is run."""
    folder = make_run_folder(tmp_path / "logs", n=2, env_kwargs={"talk": False})
    data = evaluate_run(folder, n_episodes=10, n_train=60, n_test=30, decoding_seeds=(0,), progress=False)
    assert "language" not in data and "decoding" not in data
    assert np.array(data["pair_matrix"]["sr_matrix"]).shape == (2, 2)
    assert data["pair_matrix"]["game_kwargs"]["talk"] is False
    # the outcome line speaks the training lines' words (success / wrong / timeout)
    outcomes = data["pair_matrix"]["episodes"]["all"]["outcomes"]
    line = next(line for line in summary_lines(data) if line.startswith("outcomes: "))
    assert (f"success {outcomes['correct']:.3f}  wrong {outcomes['wrong']:.3f}  "
            f"timeout (no pick-up) {outcomes['no_pickup']:.3f}") in line


def test_a_population_never_in_range_reports_ls_as_missing(tmp_path):
    """TemporalG at test-time range 0: no token ever arrives, every chain is empty. LS is then
    undefined (NaN), written as null, printed as n/a and shown as missing in the suite's
    table, never as 1 (two empty chains) or 0; topsim keeps no episode; decoding still runs."""
    from sb3_foraging.suite.report import format_cell, mean_std
    from sb3_foraging.suite.runner import _metrics

    folder = make_run_folder(tmp_path / "logs", n=3, env_id="TemporalG-v0")
    data = evaluate_run(folder, n_episodes=10, env_kwargs={"comm_range": 0}, n_train=40, n_test=20,
                        decoding_seeds=(0,), n_topsim=10, tsne=False, progress=False, output=str(tmp_path))
    saved = json.loads(open(data["report_path"]).read())
    assert _finite_json(saved)
    lang = saved["language"]
    assert lang["population_ls"] is None and lang["ls_silent_share"] == 1.0
    ls = lang["ls_matrix"]
    assert all(ls[i][j] is None for i in range(3) for j in range(3) if i != j) and ls[0][0] == 1.0
    assert all(v["n"] == 0 and v["topsim"] is None for v in lang["topsim"]["per_agent"].values())
    assert saved["social"]["ls_by_distance"]["1"]["count"] == 0
    assert any(line.startswith("population LS n/a") for line in summary_lines(data))
    assert set(saved["decoding"]["mean"]) == {"spawn_time", "row", "col"}
    assert _metrics(saved)["ls"] is None
    assert format_cell(mean_std([_metrics(saved)["ls"]]), 1) == "missing"


def test_score_gap_groups_cross_play_episodes_by_the_gap_between_the_two_scores():
    """Hand-made episodes: the gap |score 0 - score 1| puts each in the group of the first edge >= it."""
    from types import SimpleNamespace

    from sb3_foraging.analysis.report import SCORE_GAP_EDGES, _score_gap
    from sb3_foraging.games.core import OUTCOME_SUCCESS as S, OUTCOME_TIMEOUT as T, OUTCOME_WRONG_ITEM as W

    scores = np.array([[100, 102], [100, 104], [50, 60], [60, 72], [10, 250], [200, 10], [30, 34]])
    outcome = np.array([W, S, W, S, S, T, S])
    agent_i, agent_j = np.array([0, 0, 1, 1, 0, 1, 0]), np.array([1, 1, 0, 0, 1, 0, 0])  # the last is self-play
    pm = SimpleNamespace(n_agents=2, agent_i=agent_i, agent_j=agent_j,
                         log=SimpleNamespace(semantics={"scores": scores}, outcome=outcome))
    out = _score_gap(pm)
    assert out["edges"] == list(SCORE_GAP_EDGES) and out["episodes"] == "cross-play pairs"
    by = out["by_score_gap"]
    assert list(by) == [10, 20, 250]  # gaps 2, 4, 10 | 12 | 240, 190; the self-play episode is left out
    assert by[10]["episodes"] == 3 and by[10]["correct"] == pytest.approx(1 / 3) and by[10]["wrong"] == pytest.approx(2 / 3)
    assert by[20] == {**by[20], "episodes": 1, "correct": 1.0, "wrong": 0.0}
    assert by[250]["episodes"] == 2 and by[250]["correct"] == 0.5 and by[250]["no_pickup"] == 0.5
    pm.n_agents = 1
    assert sum(r["episodes"] for r in _score_gap(pm)["by_score_gap"].values()) == 7


def test_a_score_report_has_the_outcomes_by_score_gap(score_run, tmp_path):
    data = evaluate_run(score_run, n_episodes=10, language=False, decoding=False, plots=False, progress=False,
                        output=str(tmp_path))
    by_gap = data["score_gap"]["by_score_gap"]
    assert sum(r["episodes"] for r in by_gap.values()) == 6 * 10  # the 6 ordered cross pairs of N=3
    correct = sum(r["correct"] * r["episodes"] for r in by_gap.values()) / 60
    assert correct == pytest.approx(data["pair_matrix"]["cross_sr"])
    assert any(line.startswith("SR (wrong item) by score gap up to: ") for line in summary_lines(data))
