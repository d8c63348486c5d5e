"""Probe partners reach their known success rates with hand-written learners; the probe runner."""

import csv

import numpy as np
import pytest

from sb3_foraging.analysis.probe_partners import (
    FollowerPartner,
    LeaderPartner,
    ListeningLearner,
    ThresholdSpeaker,
    walk_to,
)
from sb3_foraging.analysis.scripted import ACTION_DOWN, ACTION_LEFT, ACTION_PICK_UP, ACTION_RIGHT, ACTION_UP
from sb3_foraging.population.probes import make_probe, run_probe, summarise
from sb3_foraging.population.vec_env import PartnerVecEnv


def play(partner_class, learner, n_episodes=2000, num_envs=256, seed=0, **game_kwargs):
    """Success rate of ``learner`` (a hand-written learner seat) with the scripted partner."""
    vec = PartnerVecEnv("ScoreG", num_envs=num_envs, seed=seed, **game_kwargs)
    partner = partner_class(vocab_size=vec.game.vocab_size).bind(vec)
    vec.set_bank(partner)
    vec.assign_partners(np.arange(num_envs), np.zeros(num_envs, dtype=np.int64))
    learner.bind(vec)
    obs, starts, outcomes = vec.reset(), np.ones(num_envs, bool), []
    while len(outcomes) < n_episodes:
        obs, _, dones, infos = vec.step(learner.act(obs, starts))
        outcomes += [infos[b]["success"] for b in np.flatnonzero(dones)]
        starts = dones
    return float(np.mean(outcomes)), len(outcomes)


def test_walk_to_known_moves():
    pos = np.array([[1, 1], [1, 1], [3, 0], [3, 4], [3, 2]])
    item = np.array([[4, 1], [0, 2], [4, 3], [4, 1], [4, 3]])
    assert walk_to(pos, item).tolist() == [ACTION_DOWN, ACTION_PICK_UP, ACTION_RIGHT, ACTION_LEFT, ACTION_PICK_UP]
    assert walk_to(np.array([[3, 1]]), np.array([[0, 1]])).tolist() == [ACTION_UP]


def test_leader_with_a_perfect_listener_succeeds():
    sr, n = play(LeaderPartner, ListeningLearner())
    assert n >= 2000 and sr > 0.97


def test_follower_with_the_best_threshold_speaker_gets_three_quarters():
    sr, n = play(FollowerPartner, ThresholdSpeaker(threshold=127.5))
    assert n >= 2000 and sr == pytest.approx(0.75, abs=0.03)


def test_follower_with_a_constant_speaker_gets_one_half():
    sr, n = play(FollowerPartner, ThresholdSpeaker(threshold=None))
    assert n >= 2000 and sr == pytest.approx(0.5, abs=0.03)


def test_leader_says_who_is_higher_and_follower_obeys_only_the_first_token():
    vec = PartnerVecEnv("ScoreG", num_envs=64, seed=3)
    leader = LeaderPartner().bind(vec)
    vec.set_bank(leader)
    vec.assign_partners(np.arange(64), np.zeros(64, dtype=np.int64))
    obs = vec.reset()
    game, rows = vec.game, np.arange(64)
    partner_obs = {k: v[rows, 1 - vec.seats] for k, v in game.observe().items()}
    actions, _ = leader.act(partner_obs, np.zeros(64), leader.initial_state(64), np.ones(64, bool))
    mine = game.scores[rows, game.seen[rows, 1 - vec.seats]] > game.scores[rows, game.seen[rows, vec.seats]]
    assert np.array_equal(actions[:, 1], np.where(mine, 0, 1))
    follower = FollowerPartner(vocab_size=4).bind(vec)
    state = follower.initial_state(64)
    heard = {"message": np.full(64, 3), **{k: v for k, v in partner_obs.items() if k != "message"}}
    _, state = follower.act(heard, None, state, np.ones(64, bool))
    assert (state[:, 1] == 3).all()
    later = {**heard, "message": np.zeros(64, dtype=np.int64)}
    _, state = follower.act(later, None, state, np.zeros(64, bool))
    assert (state[:, 1] == 3).all()  # a later token does not change its mind


def test_unbound_partner_and_wrong_game_fail_clearly():
    with pytest.raises(RuntimeError, match="bind"):
        LeaderPartner().act({"message": np.zeros(2)}, None, np.zeros((2, 2), np.int64), np.ones(2, bool))
    with pytest.raises(ValueError, match="ScoreG"):
        LeaderPartner().bind(PartnerVecEnv("TemporalG", num_envs=2, seed=0))
    with pytest.raises(ValueError, match="unknown probe 'talker'"):
        make_probe("talker", {"n_envs": 2}, seed=0, steps=10)


def test_run_probe_writes_a_curve(tmp_path):
    params = dict(n_envs=8, n_steps=16, batch_size=64, n_epochs=1, policy="ForagingLstmPolicy")
    path = tmp_path / "follower.csv"
    result = run_probe("follower", params, seed=0, steps=512, log_every=128, csv_path=str(path))
    with open(path) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(result.rows) >= 3
    row = rows[-1]
    assert 0.0 <= float(row["sr"]) <= 1.0 and float(row["mi_first_token_score_bin"]) >= 0.0
    shares = [float(row[f"first_token_{k}"]) for k in range(4)]
    assert sum(shares) == pytest.approx(1.0)
    assert int(row["env_steps"]) == 512
    assert np.isnan(summarise(result.rows)["sr_1e6"])  # the run stopped short of 1e6
    # the argmax evaluation on held-out scores runs at the end (eval_every is longer than the run)
    assert np.isnan(float(rows[0]["det_sr"])) and 0.0 <= float(row["det_sr"]) <= 1.0
    assert summarise(result.rows)["det_sr_final"] == float(row["det_sr"])


def test_probe_is_reproducible_with_a_seed():
    params = dict(n_envs=8, n_steps=16, batch_size=64, n_epochs=1)
    a = run_probe("leader", params, seed=5, steps=256, log_every=128).rows
    b = run_probe("leader", params, seed=5, steps=256, log_every=128).rows
    strip = lambda rows: [{k: (None if v != v else v) for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert strip(a) == strip(b)
    assert not np.isnan(a[-1]["det_sr"])  # the argmax evaluation at the end is seeded too


class _ScriptedModel:
    """SB3's ``predict`` over a hand-written learner seat (it keeps its own state)."""

    def __init__(self, learner):
        self.learner = learner

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.learner.act(obs, np.asarray(episode_start, dtype=bool)), state


@pytest.mark.parametrize("threshold, expected_sr, low_stay, high_stay", [("median", 0.75, 1.0, 0.0), (None, 0.5, 0.0, 0.0)])
def test_evaluate_probe_measures_known_speakers_on_test_scores(threshold, expected_sr, low_stay, high_stay):
    from sb3_foraging.games.scores import score_set
    from sb3_foraging.population.probes import evaluate_probe, probe_env

    if threshold == "median":  # "stay" exactly for the test scores below the test set's median
        threshold = float(np.median(score_set("test"))) - 0.5
    vec = probe_env("follower", 128, seed=5, score_split="test")
    speaker = ThresholdSpeaker(threshold=threshold).bind(vec)
    result = evaluate_probe(_ScriptedModel(speaker), "follower", n_episodes=3000, vec=vec)
    assert result["det_sr"] == pytest.approx(expected_sr, abs=0.03)
    assert result["det_stay_share_low_score"] == low_stay and result["det_stay_share_high_score"] == high_stay
    # a threshold speaker's token is (but for the bin holding the median) a function of the score bin:
    # MI close to H(token) = 1 bit; a constant speaker's token says nothing
    mi = result["det_mi_first_token_score_bin"]
    assert 0.9 < mi <= 1.0 if threshold else mi == 0.0


def test_breakdown_table_known_answer():
    from sb3_foraging.population.probes import breakdown_table

    # token, score, success, length: bin 1-25 says stay twice (one success), come once (failure)
    played = np.array([[2, 10, 1, 5], [3, 20, 0, 10], [0, 5, 0, 6], [0, 240, 1, 4]])
    table = breakdown_table(played, vocab_size=4).splitlines()
    assert table[2] == "| 1-25 | 3 | 0.67 | 0.50 | 0.00 | 7.50 / 6.00 |"
    assert table[3] == "| 226-250 | 1 | 0.00 | - | 1.00 | - / 4.00 |"


class _HalfStalling(_ScriptedModel):
    """Even copies play the learner-seat speaker; odd copies walk up and never pick up (timeouts)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        actions, state = super().predict(obs, state, episode_start, deterministic)
        actions = np.array(actions)
        actions[1::2, 0] = ACTION_UP
        return actions, state


def test_play_probe_counts_a_fixed_quota_of_episodes_per_copy():
    from sb3_foraging.population.probes import play_probe, probe_env

    vec = probe_env("follower", 16, seed=3, score_split="test")
    played = play_probe(_HalfStalling(ThresholdSpeaker(threshold=127.5).bind(vec)), vec, n_episodes=64)
    assert len(played) == 64
    # 4 episodes from each copy: the 8 stalling copies give 32 timeouts, although their episodes are the
    # longest (stopping at the first 64 episodes to finish would count mostly the quick copies')
    stalled = (played[:, 3] == 10) & (played[:, 2] == 0)
    assert stalled.sum() >= 32 and played[:, 2].sum() > 0


def test_run_probe_evaluates_on_the_game_it_trains_on():
    # the entry's env_kwargs (own_message) reach the argmax evaluation too: the learner's
    # observation has the own-token key there, so predict works
    params = dict(n_envs=8, n_steps=16, batch_size=64, n_epochs=1, env_kwargs="dict(own_message=True)")
    result = run_probe("follower", params, seed=0, steps=256, log_every=128)
    assert "own_message" in result.model.observation_space.spaces
    assert 0.0 <= result.rows[-1]["det_sr"] <= 1.0
