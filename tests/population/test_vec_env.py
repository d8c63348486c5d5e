"""PartnerVecEnv honours the SB3 VecEnv contract and only ever hands the learner its own seat."""


import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

from sb3_foraging.population.vec_env import PartnerVecEnv

from population_fakes import FakeBank, FakeGame


def make_env(n=6, seed=0, constant=True, **kwargs):
    game = FakeGame(num_envs=n, seed=seed, **kwargs)
    bank = FakeBank(constant=constant)
    env = PartnerVecEnv(game, bank=bank, seed=seed)
    return env, game, bank


def random_actions(rng, n):
    return np.stack([rng.integers(0, 5, n), rng.integers(0, 4, n)], axis=1)


def test_reset_returns_learner_seat_and_reset_infos():
    env, game, _ = make_env()
    obs = env.reset()
    assert isinstance(env, VecEnv)
    assert obs["grid"].shape == (6, 1, 3, 3) and obs["position"].shape == (6, 2) and obs["message"].shape == (6,)
    np.testing.assert_array_equal(obs["position"][:, 0], env.seats)  # FakeGame: position[0] = seat
    assert [info["seat"] for info in env.reset_infos] == env.seats.tolist()
    assert len(env.reset_infos) == 6


def test_step_without_partner_or_bank_is_a_clear_error():
    env, _, _ = make_env()
    env.reset()
    with pytest.raises(RuntimeError, match="no partner assigned"):
        env.step(np.zeros((6, 2), np.int64))
    bare = PartnerVecEnv(FakeGame(num_envs=2))
    bare.reset()
    with pytest.raises(RuntimeError, match="no PolicyBank"):
        bare.step(np.zeros((2, 2), np.int64))


def test_one_batched_partner_call_per_step_and_joint_actions():
    env, game, bank = make_env(n=8, constant=False)
    env.reset()
    ids = np.array([0, 1, 2, 0, 1, 2, 0, 1])
    env.assign_partners(np.arange(8), ids)
    rng = np.random.default_rng(0)
    for step in range(12):
        seats = env.seats.copy()
        partners = env.partner_ids.copy()
        actions = random_actions(rng, 8)
        obs, rewards, dones, infos = env.step(actions)
        assert len(bank.calls) == step + 1  # exactly one bank.act per step, over all envs
        called_ids, _, partner_obs = bank.calls[-1]
        np.testing.assert_array_equal(called_ids, partners)
        np.testing.assert_array_equal(partner_obs["position"][:, 0], 1 - seats)  # the partner's own seat
        joint = game.action_log[-1]
        np.testing.assert_array_equal(joint[np.arange(8), seats], actions)
        np.testing.assert_array_equal(joint[np.arange(8), 1 - seats, 0], partners % 5)
        np.testing.assert_array_equal(joint[np.arange(8), 1 - seats, 1], 3)
        np.testing.assert_array_equal(rewards, (actions[:, 0] == 0).astype(np.float32))  # learner seat's reward


def test_auto_reset_terminal_observation_and_infos():
    env, game, bank = make_env(n=5)
    env.reset()
    env.assign_partners(np.arange(5), [1] * 5)
    rng = np.random.default_rng(1)
    seen_done = 0
    for _ in range(30):
        seats, lengths = env.seats.copy(), game.lengths.copy()
        actions = random_actions(rng, 5)
        obs, rewards, dones, infos = env.step(actions)
        for b in range(5):
            if dones[b]:
                seen_done += 1
                info = infos[b]
                term = info["terminal_observation"]
                assert set(term) == {"grid", "position", "message"} and term["grid"].shape == (1, 3, 3)
                assert term["position"][0] == seats[b]  # learner seat of the finished episode
                assert term["position"][1] == pytest.approx(lengths[b] / 100)  # its last step
                assert term["grid"][0, 0, 0] == pytest.approx((actions[b, 0] + 1) / 10)
                assert term["message"] == 3  # the partner's token
                assert info["TimeLimit.truncated"] is False
                assert info["is_success"] == info["success"] and info["outcome"] in ("success", "timeout")
                assert info["partner_id"] == 1 and info["seat"] == seats[b]
                assert info["episode_steps"] == lengths[b]
                assert obs["position"][b, 1] == 0 and obs["message"][b] == game.vocab_size  # new episode
                assert obs["position"][b, 0] == env.seats[b]
            else:
                assert infos[b] == {}
        np.testing.assert_array_equal(game.reset_log[-1] if dones.any() else [], np.flatnonzero(dones))
        starts = bank.calls[-1][1]
        assert starts.dtype == bool
    assert seen_done > 10


def test_partner_state_restarts_at_episode_start():
    env, game, bank = make_env(n=4)
    env.reset()
    env.assign_partners(np.arange(4), [0, 1, 2, 0])
    rng = np.random.default_rng(2)
    prev_dones = np.ones(4, bool)
    for _ in range(25):
        env.step(random_actions(rng, 4))
        _, starts, _ = bank.calls[-1]
        np.testing.assert_array_equal(starts, prev_dones)  # first step of each episode only
        h = env._partner_state[0][0, :, 0].numpy()
        assert (h[prev_dones] == 1).all()
        prev_dones = np.array([game.t[b] == 0 for b in range(4)])


def test_reassigning_a_partner_restarts_its_state():
    env, _, bank = make_env(n=3)
    env.reset()
    env.assign_partners([0, 1, 2], [0, 0, 0])
    env.step(np.zeros((3, 2), np.int64))
    env.assign_partners([0, 1, 2], [0, 2, 0])
    env.step(np.zeros((3, 2), np.int64))
    np.testing.assert_array_equal(bank.calls[-1][1], [False, True, False])


def test_seats_are_random_per_episode_and_seeded():
    env, game, _ = make_env(n=64, seed=4)
    env.reset()
    env.assign_partners(np.arange(64), np.zeros(64, np.int64))
    seats = []
    rng = np.random.default_rng(0)
    for _ in range(40):
        _, _, dones, infos = env.step(random_actions(rng, 64))
        seats += [infos[b]["seat"] for b in np.flatnonzero(dones)]
    assert len(seats) > 300 and 0.42 < np.mean(seats) < 0.58
    a, _, _ = make_env(n=16, seed=7)
    b, _, _ = make_env(n=16, seed=7)
    np.testing.assert_array_equal(a.reset()["position"], b.reset()["position"])
    assert a.seed(3) == [3] * 16


def test_attribute_access_is_per_copy_and_list_returning():
    env, game, _ = make_env(n=3)
    env.reset()
    assert env.get_attr("seat") == env.seats.tolist()
    assert env.get_attr("vocab_size") == [4, 4, 4]  # falls back to the game
    assert env.get_attr("seat", indices=[2]) == [int(env.seats[2])]
    env.set_attr("partner_id", 2, indices=[0, 1])
    assert env.partner_ids.tolist()[:2] == [2, 2]
    env.set_attr("note", "x", indices=1)
    assert env.get_attr("note", indices=[1]) == ["x"]
    with pytest.raises(AttributeError):
        env.get_attr("no_such_thing")
    assert env.env_method("render") == ["copy 0: t=0", "copy 1: t=0", "copy 2: t=0"]
    assert env.env_method("semantics", indices=[1])[0]["t"] == 0
    assert env.env_is_wrapped(object) == [False, False, False]
    assert env.has_attr("seat") and not env.has_attr("nope")


def test_render_modes():
    env = PartnerVecEnv(FakeGame(num_envs=4), bank=FakeBank(), render_mode="rgb_array")
    env.reset()
    assert env.render().shape == (8, 8, 3)
    assert "copy 0" in env.render("ansi")
    with pytest.raises(ValueError, match="render_mode"):
        PartnerVecEnv(FakeGame(num_envs=1), render_mode="human")


def test_vec_monitor_writes_episode_csv(tmp_path):
    from sb3_foraging.population.vec_env import MONITOR_KEYWORDS

    env, _, _ = make_env(n=4)
    monitored = VecMonitor(env, filename=str(tmp_path / "agent_0"), info_keywords=MONITOR_KEYWORDS)
    monitored.reset()
    env.assign_partners(np.arange(4), [2, 2, 2, 2])
    for _ in range(20):
        monitored.step(np.zeros((4, 2), np.int64))
    monitored.close()
    lines = open(tmp_path / "agent_0.monitor.csv").read().splitlines()
    assert lines[1] == "r,l,t,is_success,outcome,bumps,partner_id,seat"
    assert len(lines) > 6 and all(",2," in line for line in lines[2:])


def test_bad_construction_arguments():
    with pytest.raises(ValueError, match="num_envs=3"):
        PartnerVecEnv(FakeGame(num_envs=2), num_envs=3)
    with pytest.raises(ValueError, match="unknown env id 'Nope-v0'"):
        PartnerVecEnv("Nope-v0")
    env, _, _ = make_env(n=2)
    with pytest.raises(ValueError, match="partner ids"):
        env.assign_partners([0], [3])
    with pytest.raises(ValueError, match="env_indices"):
        env.assign_partners([5], [0])


def test_real_game_builds_by_env_id():
    env = PartnerVecEnv("ScoreG-v0", num_envs=4, seed=0)
    obs = env.reset()
    assert obs["grid"].shape[0] == 4 and env.game_name == "ScoreG"
    assert env.spec is not None and env.spec.id == "ScoreG-v0"
