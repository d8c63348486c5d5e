"""SB3 training through PartnerVecEnv + PopulationSamplingCallback + TurnDriver, with fakes.

Stock ``RecurrentPPO`` (``MultiInputLstmPolicy``) on :class:`FakeGame` with a :class:`FakeBank`
partner: every value in the learner's rollout buffer can be checked against the game's rules.
"""

import csv

import numpy as np
import pytest
from sb3_contrib import RecurrentPPO
from scipy.stats import chisquare
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecMonitor

from sb3_foraging.population.callbacks import PopulationSamplingCallback
from sb3_foraging.population.turn_callbacks import TurnCallback
from sb3_foraging.population.driver import TurnDriver, make_logger
from sb3_foraging.population.experiment import _whole_rollouts
from sb3_foraging.population.networks import make_network
from sb3_foraging.population.sampling import PartnerSampler
from sb3_foraging.population.vec_env import PartnerVecEnv

from population_fakes import FakeBank, FakeGame

N_ENVS, N_STEPS = 8, 16


def make_model(seed=0, bank=None, n_envs=N_ENVS, n_steps=N_STEPS, **game_kwargs):
    game = FakeGame(num_envs=n_envs, seed=seed, **game_kwargs)
    env = VecMonitor(PartnerVecEnv(game, bank=bank or FakeBank(), seed=seed))
    model = RecurrentPPO(
        "MultiInputLstmPolicy", env, n_steps=n_steps, batch_size=32, n_epochs=2, seed=seed, learning_rate=3e-3,
        policy_kwargs=dict(lstm_hidden_size=16, net_arch=[16]), device="cpu",
    )
    return model, game


class BufferSnapshot(BaseCallback):
    """Copies the raw rollout buffer at every rollout end (before train() flattens it)."""

    def __init__(self):
        super().__init__()
        self.snapshots = []

    def _on_rollout_end(self):
        buf = self.model.rollout_buffer
        self.snapshots.append({
            "obs": {k: v.copy() for k, v in buf.observations.items()},
            "actions": buf.actions.copy(), "rewards": buf.rewards.copy(), "starts": buf.episode_starts.copy(),
        })

    def _on_step(self):
        return True


def test_learner_trains_only_on_its_own_seat():
    model, game = make_model()
    sampler = PartnerSampler(3, make_network("fc", 3), "xp", seed=0)
    snap = BufferSnapshot()
    model.learn(3 * N_ENVS * N_STEPS, callback=[PopulationSamplingCallback(sampler, 0), snap])
    for s in snap.snapshots:
        obs, actions, rewards, starts = s["obs"], s["actions"], s["rewards"], s["starts"].astype(bool)
        # the partner's env action is always 4; the learner's reward is its own (a == 0)
        np.testing.assert_array_equal(rewards, (actions[..., 0] == 0).astype(np.float32))
        assert (actions[..., 0] != 4).mean() > 0.5
        marker = obs["grid"][:, :, 0, 0, 0]
        same_episode = ~starts[1:]
        # the observation after step t shows the learner's own action at t (never the partner's 4)
        np.testing.assert_allclose(marker[1:][same_episode], ((actions[:-1, :, 0] + 1) / 10)[same_episode], atol=1e-6)
        # the message received is the partner's token (3) except at episode starts
        assert (obs["message"][1:][same_episode] == 3).all()
        seat = obs["position"][..., 0]
        assert (seat[1:][same_episode] == seat[:-1][same_episode]).all()  # one seat per episode


def test_partners_change_per_episode_and_follow_the_sampler(tmp_path):
    bank = FakeBank(constant=False)
    model, game = make_model(bank=bank, min_len=2, max_len=3)
    sampler = PartnerSampler(3, make_network("fc", 3), "xp", seed=1)
    callback = PopulationSamplingCallback(sampler, learner_id=0)
    model.set_logger(make_logger(csv_path=str(tmp_path / "progress.csv")))
    model.learn(4 * N_ENVS * N_STEPS, callback=callback)
    ids = np.stack([c[0] for c in bank.calls])
    starts = np.stack([c[1] for c in bank.calls])
    changed = ids[1:] != ids[:-1]
    assert not (changed & ~starts[1:]).any()  # a partner only changes at an episode start
    assert changed.sum() > 50  # ... and it does change, many times per rollout
    assert set(np.unique(ids)) == {1, 2}  # XP, learner 0: never itself
    assert chisquare(callback.counts[1:]).pvalue > 1e-3 and callback.counts[0] == 0
    model.logger.close()
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    shares = [float(r["population/partner_1"]) + float(r["population/partner_2"]) for r in rows if r["population/partner_1"]]
    assert shares and all(s == pytest.approx(1.0) for s in shares)


def test_sampling_callback_needs_a_partner_vec_env():
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env("CartPole-v1", n_envs=1)
    model = RecurrentPPO("MlpLstmPolicy", env, n_steps=8, batch_size=8, device="cpu")
    sampler = PartnerSampler(2, make_network("fc", 2), seed=0)
    with pytest.raises(ValueError, match="PartnerVecEnv"):
        model.learn(8, callback=PopulationSamplingCallback(sampler, 0))


def make_driver(seed=0, n_agents=2, turn_timesteps=None, **kwargs):
    bank = FakeBank(n_policies=n_agents)
    models, games = zip(*[make_model(seed=seed + i, bank=bank) for i in range(n_agents)])
    sampler = [PartnerSampler(n_agents, make_network("fc", n_agents), "xpsp", seed=seed + 10 + i) for i in range(n_agents)]
    driver = TurnDriver(list(models), bank=bank, samplers=sampler, turn_timesteps=turn_timesteps, **kwargs)
    return driver, games, bank


def test_turns_keep_each_agents_env_and_episodes_running():
    driver, games, bank = make_driver(total_timesteps_per_agent=5 * N_ENVS * N_STEPS)
    driver.learn()
    assert driver.turn == 5 and bank.refreshes == 5 * 2  # fresh snapshots at each agent's turn start
    assert driver.steps_per_agent == [5 * N_ENVS * N_STEPS] * 2
    for game in games:
        full = [r for r in game.reset_log if len(r) == game.num_envs and np.array_equal(r, np.arange(game.num_envs))]
        assert len(full) == 1  # env reset once: later turns continue the running episodes
    t = driver.timing()
    assert t["learn"] > 0 and 0 < t["rollout"] < t["learn"] and t["partner"] > 0


def test_turn_length_rounds_up_to_whole_rollouts():
    driver, _, _ = make_driver(total_timesteps_per_agent=6 * N_ENVS * N_STEPS, turn_timesteps=2 * N_ENVS * N_STEPS + 1)
    driver.learn()
    assert driver.turn == 2 and driver.steps_per_agent == [6 * N_ENVS * N_STEPS] * 2


def test_a_population_stopped_inside_a_rollout_ends_within_one_rollout_of_its_budget():
    """Agents a stop left a few steps apart (one inside a rollout) each train on to the budget and
    less than one rollout past it: the budget is not rounded to the agent ahead."""
    rollout = N_ENVS * N_STEPS
    budget = 4 * rollout
    driver, _, _ = make_driver(total_timesteps_per_agent=budget)
    steps = [2 * rollout, 2 * rollout + N_ENVS]
    for model, s in zip(driver.models, steps):
        model.num_timesteps = s
    driver.learn(_whole_rollouts(budget, steps, rollout))
    assert all(budget <= s < budget + rollout for s in driver.steps_per_agent), driver.steps_per_agent
    # agents in step with each other: rounded up to whole rollouts, all at the same end
    assert _whole_rollouts(budget + 1, steps[:1] * 2, rollout) == budget + rollout
    assert _whole_rollouts(budget, [0, 0], rollout) == budget


def test_turn_callback_can_stop_and_max_turns():
    class StopAfter(TurnCallback):
        def on_turn_end(self, driver):
            return driver.turn < 2

    driver, _, _ = make_driver(total_timesteps_per_agent=10**6, turn_callbacks=[StopAfter()])
    driver.learn()
    assert driver.turn == 2
    driver.learn(max_turns=1)
    assert driver.turn == 3


def test_keyboard_interrupt_saves_then_reraises(tmp_path):
    class Interrupt(TurnCallback):
        def on_turn_end(self, driver):
            if driver.turn == 2:
                raise KeyboardInterrupt

    driver, _, _ = make_driver(total_timesteps_per_agent=10**6, turn_callbacks=[Interrupt()], save_path=str(tmp_path))
    with pytest.raises(KeyboardInterrupt):
        driver.learn()
    for i in range(2):
        loaded = RecurrentPPO.load(str(tmp_path / f"agent_{i}.zip"), device="cpu")
        assert loaded.num_timesteps == 2 * N_ENVS * N_STEPS


def test_learning_on_the_fake_game():
    """The fake rewards env action 0: a learner's return must rise within a few rollouts."""
    driver, games, _ = make_driver(total_timesteps_per_agent=20 * N_ENVS * N_STEPS)
    model = driver.models[0]
    first = None
    driver.learn(max_turns=2)
    first = np.mean([ep["r"] / ep["l"] for ep in model.ep_info_buffer])
    driver.learn()
    last = np.mean([ep["r"] / ep["l"] for ep in model.ep_info_buffer])
    assert first < 0.45 and last > first + 0.25, (first, last)


def test_driver_argument_errors():
    bank = FakeBank(n_policies=2)
    models = [make_model(seed=i, bank=bank)[0] for i in range(2)]
    sampler = PartnerSampler(2, {(0, 1)}, "xp")
    with pytest.raises(ValueError, match="samplers"):
        TurnDriver(models, bank=bank)
    with pytest.raises(ValueError, match="bank"):
        TurnDriver(models, samplers=sampler)
    with pytest.raises(ValueError, match="turn_timesteps"):
        TurnDriver(models, bank=bank, samplers=sampler, turn_timesteps=0)
    with pytest.raises(ValueError, match="3 agents"):
        TurnDriver(models, bank=bank, samplers=PartnerSampler(3, {(0, 1), (1, 2)}, "xp"))
    driver = TurnDriver(models, bank=bank, samplers=sampler)
    with pytest.raises(ValueError, match="total_timesteps_per_agent"):
        driver.learn()
