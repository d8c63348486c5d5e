"""TemporalG probe partners reach their known success rates with hand-written learner seats."""

import collections

import numpy as np
import pytest

from sb3_foraging.analysis.scripted import ACTION_DOWN, ACTION_PICK_UP, ACTION_RIGHT
from sb3_foraging.analysis.temporal_probe_partners import (
    YOURS,
    SpawnSpeaker,
    TemporalFollower,
    TemporalLeader,
    TemporalListener,
    column_group,
    next_moves,
)
from sb3_foraging.games.geometry import Geometry
from sb3_foraging.population.probes import PROBES, probe_game, run_probe, summarise
from sb3_foraging.population.vec_env import PartnerVecEnv


def play(partner_class, learner, n_episodes=3000, num_envs=256, seed=0, **game_kwargs):
    """Outcome shares of ``learner`` (a hand-written learner seat) with the scripted partner."""
    vec = PartnerVecEnv("TemporalG", num_envs=num_envs, seed=seed, **game_kwargs)
    vec.set_bank(partner_class(vocab_size=vec.game.vocab_size).bind(vec))
    vec.assign_partners(np.arange(num_envs), np.zeros(num_envs, dtype=np.int64))
    learner.bind(vec)
    obs, starts, outcomes = vec.reset(), np.ones(num_envs, bool), []
    while len(outcomes) < n_episodes:
        obs, _, dones, infos = vec.step(learner.act(obs, starts))
        outcomes += [infos[b]["outcome"] for b in np.flatnonzero(dones)]
        starts = dones
    counts = collections.Counter(outcomes)
    return {k: counts[k] / len(outcomes) for k in ("success", "wrong_order", "timeout")}


def test_next_moves_known_answers():
    g = Geometry(5, 3)
    cells = np.arange(g.PP)
    pos = g.to_flat(np.array([[0, 0], [2, 2], [4, 4]]))
    goal = np.zeros((3, g.PP), bool)
    goal[0, g.to_flat(np.array([3, 0]))] = True  # straight down
    goal[1, g.to_flat(np.array([2, 2]))] = True  # already there
    goal[2, g.to_flat(np.array([4, 4]))] = False  # unreachable: nowhere to go
    blocked = np.zeros((3, g.PP), bool)
    assert next_moves(g, pos, goal, blocked).tolist() == [ACTION_DOWN, ACTION_PICK_UP, ACTION_PICK_UP]
    # a wall of items in column 1 (rows 0-3) sends the walk from (0, 0) to (0, 2) round by row 4
    walled = np.isin(cells, g.to_flat(np.array([[0, 1], [1, 1], [2, 1], [3, 1]])))[None, :]
    goal = (cells == g.to_flat(np.array([0, 2])))[None, :]
    assert next_moves(g, g.to_flat(np.array([[0, 0]])), goal, walled).tolist() == [ACTION_DOWN]
    assert next_moves(g, g.to_flat(np.array([[4, 1]])), goal, walled).tolist() == [ACTION_RIGHT]
    assert column_group(np.arange(5), 5).tolist() == [0, 0, 1, 2, 2]


def test_leader_with_a_perfect_listener_succeeds_and_never_lifts_out_of_order():
    # measured 0.944 / 0.937 on 6000 episodes (seeds 0 / 1); the rest are timeouts of crossing walks
    for seed in (0, 1):
        shares = play(TemporalLeader, TemporalListener(), n_episodes=2000, seed=seed)
        assert shares["success"] > 0.91 and shares["wrong_order"] == 0.0


def test_follower_obeys_a_speaker_that_knows_the_order():
    shares = play(TemporalFollower, SpawnSpeaker(oracle=True))
    assert shares["success"] > 0.95 and shares["wrong_order"] == 0.0


@pytest.mark.parametrize("threshold, wrong", [(-1.0, 0.2), (None, 0.5)])
def test_follower_with_a_spawn_time_speaker_fails_where_its_guess_is_wrong(threshold, wrong):
    # "mine first" for spawn times 1..3: wrong in (0 + 1 + 2 + 2 + 1 + 0) / 30 = 0.2 of the episodes;
    # always "mine first": wrong in 0.5. Measured 0.205 / 0.503 wrong order, 0.778 / 0.481 success.
    shares = play(TemporalFollower, SpawnSpeaker(threshold=threshold))
    assert shares["wrong_order"] == pytest.approx(wrong, abs=0.03)
    assert shares["success"] == pytest.approx(1 - wrong - 0.02, abs=0.04)


def _partner_obs(vec, message):
    rows = np.arange(vec.num_envs)
    obs = {k: v[rows, 1 - vec.seats] for k, v in vec.game.observe().items()}
    obs["message"] = np.full(vec.num_envs, message, dtype=np.int64)
    return obs


def test_leader_tokens_say_whose_item_is_first_then_where_its_own_is():
    vec = PartnerVecEnv("TemporalG", num_envs=64, seed=3)
    leader = TemporalLeader().bind(vec)
    vec.set_bank(leader)
    vec.assign_partners(np.arange(64), np.zeros(64, dtype=np.int64))
    vec.reset()
    game, rows = vec.game, np.arange(64)
    mine = game.seen[rows, 1 - vec.seats]
    mine_first = np.argmin(game.spawn, axis=1) == mine
    group = 1 + column_group(game.geom.to_rc(game.ipos[rows, mine])[:, 1], 5)
    assert 0 < mine_first.sum() < 64
    actions, state = leader.act(_partner_obs(vec, 4), None, leader.initial_state(64), np.ones(64, bool))
    assert np.array_equal(actions[:, 1], np.where(mine_first, group, YOURS))
    assert (actions[:, 0] == ACTION_PICK_UP).all()  # frozen: it waits
    actions, state = leader.act(_partner_obs(vec, 2), None, state, np.zeros(64, bool))  # it heard the learner
    assert np.array_equal(actions[:, 1], group) and (state[:, 2] == 1).all()


def test_follower_obeys_only_the_first_token_and_tells_only_where_its_item_is():
    vec = PartnerVecEnv("TemporalG", num_envs=16, seed=5)
    follower = TemporalFollower().bind(vec)
    vec.set_bank(follower)
    vec.assign_partners(np.arange(16), np.zeros(16, dtype=np.int64))
    vec.reset()
    rows = np.arange(16)
    mine = vec.game.seen[rows, 1 - vec.seats]
    group = 1 + column_group(vec.game.geom.to_rc(vec.game.ipos[rows, mine])[:, 1], 5)
    actions, state = follower.act(_partner_obs(vec, 4), None, follower.initial_state(16), np.ones(16, bool))
    assert np.array_equal(actions[:, 1], group) and (state[:, 1] == -1).all()
    _, state = follower.act(_partner_obs(vec, 3), None, state, np.zeros(16, bool))
    _, state = follower.act(_partner_obs(vec, 0), None, state, np.zeros(16, bool))
    assert (state[:, 1] == 3).all() and (state[:, 2] == 2).all()  # a later token does not change its mind


def test_temporal_probe_agents_refuse_what_they_cannot_play():
    with pytest.raises(ValueError, match="play TemporalG, got a 'ScoreG'"):
        TemporalLeader().bind(PartnerVecEnv("ScoreG", num_envs=2, seed=0))
    with pytest.raises(ValueError, match="grid_size 5"):
        TemporalFollower().bind(PartnerVecEnv("TemporalG", num_envs=2, seed=0, grid_size=8, max_steps=40))
    with pytest.raises(ValueError, match="vocab_size must be >= 4"):
        TemporalLeader(vocab_size=2)
    with pytest.raises(ValueError, match="comm_range"):
        TemporalLeader().bind(PartnerVecEnv("TemporalG", num_envs=2, seed=0, talk=False))
    with pytest.raises(RuntimeError, match="bind"):
        TemporalLeader().act({"message": np.zeros(2)}, None, np.zeros((2, 3), np.int64), np.ones(2, bool))
    assert probe_game("temporal_leader") == "TemporalG" and probe_game("leader") == "ScoreG"
    assert {"leader", "follower", "temporal_leader", "temporal_follower"} <= set(PROBES)


def test_run_probe_on_temporalg_writes_a_curve(tmp_path):
    params = dict(n_envs=8, n_steps=32, batch_size=256, n_epochs=1, env_kwargs="dict(own_message=True)")
    path = tmp_path / "temporal_leader.csv"
    result = run_probe("temporal_leader", params, seed=0, steps=512, log_every=256, csv_path=str(path),
                       eval_episodes=32)
    rows = result.rows
    assert path.exists() and rows[-1]["env_steps"] == 512 and rows[-1]["episodes"] > 0
    assert 0.0 <= rows[-1]["sr"] <= 1.0 and 0.0 <= rows[-1]["det_sr"] <= 1.0
    shares = [rows[-1][f"first_token_{k}"] for k in range(4)]
    assert np.nansum(shares) == pytest.approx(1.0) or np.isnan(shares).all()
    assert summarise(rows)["det_sr_final"] == rows[-1]["det_sr"]


def test_a_probe_plays_the_final_value_of_the_entrys_game_curriculum():
    # the TemporalG-v0 entry's range curriculum is the population's (turn boundaries); a probe of
    # one learner plays where the population is evaluated: the schedule's final range
    from sb3_foraging.population.experiment import load_entry
    from sb3_foraging.population.probes import make_probe, probe_hyperparams

    entry = {**load_entry("TemporalG-v0")[0], "n_envs": 4, "n_steps": 8, "batch_size": 16}
    assert entry["comm_range_schedule"] == "4->1@0.37"
    _, vec, kwargs = make_probe("temporal_leader", probe_hyperparams(entry), seed=0, steps=64)
    assert kwargs["comm_range"] == 1 and vec.game.comm_range == 1
    entry["comm_range_schedule"] = "1->3@0.5"
    _, vec, kwargs = make_probe("temporal_leader", probe_hyperparams(entry), seed=0, steps=64)
    assert vec.game.comm_range == 3
    _, vec, _ = make_probe("temporal_leader", probe_hyperparams(entry), seed=0, steps=64, env_kwargs={"comm_range": 2})
    assert vec.game.comm_range == 2  # the probe's own env_kwargs win
    with pytest.raises(ValueError, match="comm_range_schedule"):
        make_probe("temporal_leader", probe_hyperparams({**entry, "comm_range_schedule": "4->"}), seed=0, steps=64)
