"""Language diagnostics: known answers on hand-made speakers / listeners, and a tiny real run."""

import csv
import os

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import Logger

from sb3_foraging.agents import ForagingLstmPolicy
from sb3_foraging.analysis.decoding import score_bins
from sb3_foraging.analysis.language import entropy
from sb3_foraging.analysis.diagnostics import message_sensitivity, private_information, token_information
from sb3_foraging.population.diagnostics import (
    LanguageDiagnosticsCallback,
    PopulationDiagnosticsCallback,
    format_summary,
    outcome_row,
)
from sb3_foraging.population.experiment import ExperimentConfig, build_driver, load_entry, run_experiment
from sb3_foraging.population.vec_env import PartnerVecEnv

from population_fakes import FakeBank

TINY = dict(n_envs=8, n_steps=8, batch_size=32, n_epochs=1)
ROLLOUT = 64


def tiny_config(tmp_path=None, **kwargs):
    entry, where = load_entry("ScoreG-v0")
    entry.update(TINY)
    defaults = dict(env_id="ScoreG-v0", hyperparams=entry, hyperparams_source=where, population_size=2, seed=3,
                    n_timesteps=2 * ROLLOUT, device="cpu", verbose=0, eval_episodes=4, final_eval=False,
                    log_path=str(tmp_path) if tmp_path is not None else None)
    defaults.update(kwargs)
    return ExperimentConfig(**defaults)


# --------------------------------------------------------------------------- speaker information
def test_token_equal_to_its_bin_gives_mi_equal_to_the_bin_entropy():
    rng = np.random.default_rng(0)
    bins = rng.integers(0, 10, 5000)
    goal = rng.integers(0, 2, 5000)
    step = rng.integers(0, 5, 5000)
    info = token_information(bins, bins, goal, step)
    assert info["mi_bin"] == pytest.approx(entropy(bins)) == pytest.approx(info["h_bin"])
    assert info["mi_bin_first"] == pytest.approx(entropy(bins[step == 0]))
    assert info["mi_goal"] < 0.01 and info["mi_bin_chance"] < 0.05  # goal independent of the token; chance low
    # the token is the goal bit: 1 bit about "my item is the higher one"
    info = token_information(goal, bins, goal, step)
    assert info["mi_goal"] == pytest.approx(entropy(goal)) and info["mi_goal"] > 0.99
    assert info["n_tokens"] == 5000 and info["n_first"] == int((step == 0).sum())


def test_first_and_later_tokens_are_split_and_invalid_samples_dropped():
    rng = np.random.default_rng(1)
    n = 4000
    bins = rng.integers(0, 4, n)
    step = np.tile([0, 1, 2, 3], n // 4)
    tokens = np.where(step == 0, bins, rng.integers(0, 4, n))  # informative first token only
    bins_with_invalid = bins.copy()
    bins_with_invalid[::7] = -1  # seats that see no score are left out
    info = token_information(tokens, bins_with_invalid, np.zeros(n, int), step)
    keep = bins_with_invalid >= 0
    assert info["mi_bin_first"] == pytest.approx(entropy(bins[keep & (step == 0)]))
    assert info["mi_bin_later"] < 0.01
    assert info["n_tokens"] == int(keep.sum())
    empty = token_information(np.zeros(3, int), -np.ones(3, int), np.zeros(3, int), np.zeros(3, int))
    assert np.isnan(empty["mi_bin"]) and empty["n_tokens"] == 0
    with pytest.raises(ValueError, match="same length"):
        token_information(np.zeros(3), np.zeros(4), np.zeros(3), np.zeros(3))


def test_the_first_token_that_reaches_the_partner_is_split_out():
    rng = np.random.default_rng(2)
    n = 4000
    bins = rng.integers(0, 4, n)
    first_heard = rng.random(n) < 0.2
    tokens = np.where(first_heard, bins, rng.integers(0, 4, n))  # only the first heard token informs
    info = token_information(tokens, bins, np.zeros(n, int), rng.integers(0, 10, n), first_heard=first_heard)
    assert info["mi_bin_first_heard"] == pytest.approx(entropy(bins[first_heard]))
    assert info["mi_bin_first_heard_chance"] < 0.05 and info["n_first_heard"] == int(first_heard.sum())
    assert "mi_bin_first_heard" not in token_information(tokens, bins, bins, bins)
    with pytest.raises(ValueError, match="first_heard"):
        token_information(tokens, bins, bins, bins, first_heard=first_heard[:-1])


def test_callback_finds_the_first_token_heard_under_temporal_range():
    """TemporalG: a speaker whose every token is its spawn time. Tokens pass only within range, so
    the first heard token of an episode is the one sent on the step before the learner first reads
    a token; the callback counts one per episode that met, each carrying the spawn time."""
    n_envs, n_steps = 32, 120
    vec, callback = _started_callback("TemporalG", n_envs, n_steps, seed=1, vocab_size=6)
    rng = np.random.default_rng(0)
    ar = np.arange(n_envs)
    heard_before, expected = np.zeros(n_envs, bool), 0
    for _ in range(n_steps):
        semantics = vec.game.semantics()
        spawn = semantics["spawn_times"][ar, semantics["seen_item"][ar, vec.seats]]
        actions = np.stack([rng.integers(0, 4, n_envs), spawn - 1], axis=1)  # moves only: nobody lifts
        new_obs, _, dones, infos = vec.step(actions)
        heard = (new_obs["message"].reshape(n_envs) < 6) & ~dones
        expected += int((heard & ~heard_before).sum())
        heard_before = (heard_before | heard) & ~dones
        callback.update_locals({"actions": actions, "dones": dones, "infos": infos, "new_obs": new_obs})
        callback.on_step()
    callback.on_rollout_end()
    callback.on_training_end()
    row = callback.last_turn
    assert 10 < row["n_first_heard"] == expected < row["n_tokens"]
    assert row["mi_bin_first_heard"] == pytest.approx(row["h_bin"], abs=0.35) and row["mi_bin_first_heard"] > 2.0


def test_private_information_of_hand_semantics():
    semantics = {
        "scores": np.array([[30, 200], [5, 250], [0, 0]]),
        "seen_item": np.array([[1, 0], [0, 1], [-1, -1]]),
        "goal_item": np.array([1, 1, -1]),
        "spawn_times": np.array([[3, 1], [2, 5], [0, 0]]),
    }
    seats = np.array([0, 0, 1])
    attribute, goal = private_information(semantics, seats, "ScoreG")
    assert attribute.tolist() == [score_bins(200), score_bins(5), -1] == [7, 0, -1]
    assert goal.tolist() == [1, 0, -1]
    attribute, goal = private_information(semantics, seats, "TemporalG", env_indices=np.array([0, 1]))
    assert attribute.tolist() == [1, 2] and goal.tolist() == [1, 0]


def test_outcome_shares_and_summary_line():
    shares = outcome_row(np.array([0, 3, 1, 0, 4]))
    assert shares == {"share_success": 0.375, "share_wrong_item": 0.125, "share_wrong_order": 0.0,
                      "share_timeout": 0.5, "episodes": 8}
    line = format_summary({"mi_bin": 0.5, **shares})
    assert "MI(token; score bin) 0.500" in line and "0.38/0.12/0.50" in line and "\n" not in line


# --------------------------------------------------------------------------- listener sensitivity
class _Categorical:
    def __init__(self, probs):
        self.probs = probs


class _Dist:
    def __init__(self, *heads):
        self.distribution = [_Categorical(p) for p in heads]


class _CopyListener:
    """Acts on the received token: action = token (one-hot); nothing received -> uniform. Message constant."""

    device = th.device("cpu")

    def __init__(self, copy=True):
        self.copy = copy

    def get_distribution(self, obs, states, starts):
        message = obs["message"].long().reshape(-1)
        n = message.shape[0]
        actions = th.full((n, 5), 0.2)
        if self.copy:
            real = message < 4
            actions[real] = th.nn.functional.one_hot(message[real], 5).float()
        return _Dist(actions, th.full((n, 4), 0.25)), states


def _rows(n=6, vocab=4, seed=0):
    rng = np.random.default_rng(seed)
    grid = rng.random((n, 2, 3, 3)).astype(np.float32)
    position = rng.random((n, 2)).astype(np.float32)
    message = rng.integers(0, vocab, n)
    states = (rng.standard_normal((1, n, 128)).astype(np.float32) * 0.1,
              rng.standard_normal((1, n, 128)).astype(np.float32) * 0.1)
    return {"grid": grid, "position": position, "message": message}, states


def test_a_listener_that_ignores_messages_scores_zero_and_a_copier_scores_high():
    obs, states = _rows()
    ignore = message_sensitivity(_CopyListener(copy=False), obs, states, vocab_size=4)
    assert ignore["sens_action_tv_nothing"] == 0.0 and ignore["sens_action_tv_token"] == 0.0
    copier = message_sensitivity(_CopyListener(copy=True), obs, states, vocab_size=4)
    assert copier["sens_action_tv_nothing"] == pytest.approx(0.8)  # one-hot vs uniform over 5
    assert copier["sens_action_tv_token"] == pytest.approx(1.0)  # another token: another action
    assert copier["sens_message_tv_nothing"] == 0.0 and copier["n_sensitivity"] == 6
    with pytest.raises(ValueError, match="received tokens"):
        message_sensitivity(_CopyListener(), {**obs, "message": np.full(6, 4)}, states, vocab_size=4)


def _policy():
    from gymnasium import spaces

    obs_space = spaces.Dict({"grid": spaces.Box(0, 1, (2, 3, 3), np.float32),
                             "position": spaces.Box(0, 1, (2,), np.float32), "message": spaces.Discrete(5)})
    return ForagingLstmPolicy(obs_space, spaces.MultiDiscrete([5, 4]), lambda _: 1e-3)


def test_real_policy_with_a_blind_message_encoder_is_insensitive():
    th.manual_seed(0)
    policy = _policy()
    obs, states = _rows()
    base = message_sensitivity(policy, obs, states, vocab_size=4)
    assert base["sens_action_tv_nothing"] > 0.0
    with th.no_grad():
        policy.features_extractor.message_embedding.weight.zero_()
    blind = message_sensitivity(policy, obs, states, vocab_size=4)
    assert blind["sens_action_tv_nothing"] == 0.0 and blind["sens_action_tv_token"] == 0.0


# --------------------------------------------------------------------------- the callback
class _StubModel:
    """What BaseCallback needs: an env, a logger, n_steps (no buffer: sensitivity is skipped)."""

    def __init__(self, env, n_steps):
        self.env, self.n_steps, self.num_timesteps = env, n_steps, 0
        self.logger = Logger(folder=None, output_formats=[])
        self.policy, self.rollout_buffer = None, None

    def get_env(self):
        return self.env


def _started_callback(game: str, n_envs: int, n_steps: int, seed: int, vocab_size: int):
    """A reset PartnerVecEnv of ``game`` against a fake partner, and a diagnostics callback on
    it, inside its first rollout (the caller steps the env and feeds the callback's locals)."""
    vec = PartnerVecEnv(game, num_envs=n_envs, seed=seed, vocab_size=vocab_size, bank=FakeBank(2))
    vec.assign_partners(np.arange(n_envs), np.ones(n_envs, np.int64))
    callback = LanguageDiagnosticsCallback(n_samples=0)
    callback.init_callback(_StubModel(vec, n_steps))
    vec.reset()
    callback.on_training_start({}, {})
    callback.on_rollout_start()
    return vec, callback


def test_callback_follows_episode_semantics_across_resets():
    """A speaker whose token is the score bin of its seat's item: MI = H(bin) through the callback."""
    n_envs, n_steps = 16, 40
    vec, callback = _started_callback("ScoreG", n_envs, n_steps, seed=0, vocab_size=10)
    rng = np.random.default_rng(0)
    episodes, ar = 0, np.arange(n_envs)
    for _ in range(n_steps):
        semantics = vec.game.semantics()
        seen = semantics["seen_item"][ar, vec.seats]
        actions = np.stack([rng.integers(0, 5, n_envs), score_bins(semantics["scores"][ar, seen])], axis=1)
        _, _, dones, infos = vec.step(actions)
        episodes += int(dones.sum())
        callback.update_locals({"actions": actions, "dones": dones, "infos": infos})
        callback.on_step()
    callback.on_rollout_end()
    callback.on_training_end()
    row = callback.last_turn
    assert episodes > n_envs  # several resets happened
    assert row["mi_bin"] == pytest.approx(row["h_bin"]) and row["h_bin"] > 2.5
    assert row["n_tokens"] == n_envs * n_steps and row["episodes"] == episodes
    assert sum(row[k] for k in ("share_success", "share_wrong_item", "share_timeout")) == pytest.approx(1.0)
    assert np.isnan(row["sens_action_tv_nothing"]) and callback.turn_time_s > 0


def test_diagnostics_in_the_logger_and_csv_of_a_tiny_run(tmp_path):
    result = run_experiment(tiny_config(tmp_path))
    population = list(csv.DictReader(open(os.path.join(tmp_path, "population.progress.csv"))))
    assert len(population) == 2  # one row per turn
    for key in ("diag/mi_bin", "diag/mi_goal", "diag/sens_action_tv_nothing", "diag/share_success",
                "diag/share_timeout", "diag/overhead_s"):
        assert key in population[0], key
    assert float(population[-1]["diag/steps_per_agent"]) == 2 * ROLLOUT
    assert 0.0 <= float(population[-1]["diag/sens_action_tv_nothing"]) <= 1.0  # computed, not NaN
    agent = list(csv.DictReader(open(os.path.join(tmp_path, "agent_0.progress.csv"))))
    assert "diag/mi_bin_first" in agent[0] and "diag/sens_message_tv_token" in agent[0]
    diag = [cb for cb in result.driver.turn_callbacks if isinstance(cb, PopulationDiagnosticsCallback)]
    assert len(diag) == 1 and len(diag[0].history) == 2


def test_diagnostics_do_not_change_training():
    weights = []
    for on in (True, False):
        driver, _ = build_driver(tiny_config(diagnostics=on))
        driver.learn(max_turns=2)
        weights.append(driver.models[1].policy.state_dict())
    assert all(th.equal(weights[0][k], weights[1][k]) for k in weights[0])


@pytest.mark.parametrize("message_mix", [0.0, 0.5])
def test_the_policy_path_equals_get_distribution_with_the_message_mixture(message_mix):
    from sb3_foraging.analysis import diagnostics

    th.manual_seed(1)
    policy = _policy()
    policy.message_mix.fill_(message_mix)
    obs, states = _rows(n=5)
    k = 5
    rows = {"grid": th.as_tensor(obs["grid"]).repeat_interleave(k, 0),
            "position": th.as_tensor(obs["position"]).repeat_interleave(k, 0), "message": th.arange(k).repeat(5)}
    states = tuple(th.as_tensor(s).repeat_interleave(k, dim=1) for s in states)
    with th.no_grad():
        own = diagnostics._head_probs(policy, rows, states, th.zeros(5 * k))
        generic = diagnostics._distribution_probs(policy, rows, states, th.zeros(5 * k))
    for a, b in zip(own, generic):
        assert th.allclose(a, b, atol=1e-6)
    if message_mix:
        assert float(own[1].min()) >= message_mix / 4 - 1e-6  # the mixture's uniform floor


def test_listener_sensitivity_reads_every_observation_key_of_the_buffer(tmp_path):
    """own_message and critic_scores inputs reach the re-evaluated rows (every key of the buffer)."""
    result = run_experiment(tiny_config(tmp_path, env_kwargs={"own_message": True, "critic_scores": True}))
    population = list(csv.DictReader(open(os.path.join(tmp_path, "population.progress.csv"))))
    assert 0.0 <= float(population[-1]["diag/sens_action_tv_nothing"]) <= 1.0
    assert result.driver.models[0].policy.central_critic
