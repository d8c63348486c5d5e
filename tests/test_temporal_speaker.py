"""benchmarks/temporal_speaker.py: the windows of a TemporalG speaker's tokens on hand-made logs,
and the script end to end on a saved population."""

import csv
import importlib.util
import os
import sys

import numpy as np

from sb3_foraging.analysis.rollouts import PAD, EpisodeLog

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests", "evaluation"))
from eval_helpers import make_run_folder  # noqa: E402


def _module():
    spec = importlib.util.spec_from_file_location("_temporal_speaker",
                                                  os.path.join(ROOT, "benchmarks", "temporal_speaker.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_windows_cut_the_chain_at_the_freeze_and_the_first_heard_token():
    vocab, t = 2, 5
    sent = np.array([[[0, 1, 0, 1, 1], [1, 1, 1, 1, 1]], [[1, 0, PAD, PAD, PAD], [0, 0, PAD, PAD, PAD]]], dtype=np.int8)
    log = EpisodeLog(seat_ids=np.zeros((2, 2), int), episode_ids=np.arange(2), success=np.zeros(2, bool),
                     outcome=np.zeros(2, np.int8), length=np.array([5, 2]), returns=np.zeros((2, 2)),
                     bumps=np.zeros((2, 2), int), rendezvous_step=np.array([3, -1]),
                     talk_start=np.array([2, -1]),  # the move of step 2 brings them adjacent
                     rendezvous_cells=np.zeros((2, 2, 2), int), sent=sent, vocab_size=vocab,
                     memory=np.arange(2 * 2 * t * 3, dtype=np.float32).reshape(2, 2, t, 3))
    feats = _module().windows(log, np.array([0, 0]), freeze_steps=2)

    def decode(row):  # one-hot rows back to tokens, the padding value as -1
        return [int(np.argmax(v)) if np.argmax(v) < vocab else -1 for v in row.reshape(-1, vocab + 1)]

    assert decode(feats["tokens, whole episode"][0]) == [0, 1, 0, 1, 1]
    assert decode(feats["tokens, frozen steps (first 2)"][0]) == [0, 1, -1, -1, -1]
    assert decode(feats["tokens, before the first heard one"][0]) == [0, 1, -1, -1, -1]
    assert decode(feats["tokens, from the first heard one (paper)"][0]) == [0, 1, 1, -1, -1]
    assert decode(feats["tokens, before the first heard one"][1]) == [1, 0, -1, -1, -1]  # never heard: all of it
    assert decode(feats["tokens, from the first heard one (paper)"][1]) == [-1] * 5
    assert decode(feats["first heard token"]) == [0, -1]
    assert np.array_equal(feats["memory at the first adjacency"][0], log.memory[0, 0, 3])


def test_the_script_on_a_saved_population(tmp_path, capsys):
    speaker = _module()
    run = make_run_folder(tmp_path, n=2, env_id="TemporalG-v0", network="fc")
    out = str(tmp_path / "rows.csv")
    assert speaker.main([run, "--episodes", "40", "--csv", out]) == 0
    printed = capsys.readouterr().out
    assert "memory at the first adjacency" in printed and "tokens, from the first heard one (paper)" in printed
    rows = list(csv.DictReader(open(out)))
    assert len(rows) == 9 and all(0.0 <= float(r["accuracy"]) <= 1.0 for r in rows)
    score = make_run_folder(tmp_path, n=2, env_id="ScoreG-v0", network="fc", exp_id=2)
    assert speaker.main([score, "--episodes", "40"]) == 2
    assert "TemporalG population is needed" in capsys.readouterr().err
