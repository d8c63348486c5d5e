"""Partner experience against a trace of every partner-seat step of a real population run.

Each env's partner inference and game step are wrapped to log what the snapshots really did
(observation, LSTM state in and out, action, log-probability, value, weights version, reward,
done). The owners' partner experience must hold every one of those steps exactly once, with the
traced numbers, and its advantages must be the textbook GAE over the traced fragments, where a
fragment cut at a turn boundary is bootstrapped with the owner's value (under the weights it had
when it gathered) at the traced next observation and state.
"""

from collections import Counter

import numpy as np
import torch as th

from sb3_foraging.agents.bank import PolicyBank
from sb3_foraging.population.experience import gather_partner_experience
from sb3_foraging.population.experiment import ExperimentConfig, build_driver, load_entry

TINY = dict(n_envs=8, n_steps=16, batch_size=64, n_epochs=2, partner_experience=True)


class TracingBank:
    """Delegates to the real bank and logs every ``act`` of one env."""

    def __init__(self, bank, vec, log):
        self._bank, self._vec, self._log = bank, vec, log

    def __getattr__(self, name):
        return getattr(self._bank, name)

    def act(self, obs, ids, state, starts, **kwargs):
        out = self._bank.act(obs, ids, state, starts, **kwargs)
        self._log.append(dict(
            obs={k: np.array(v) for k, v in obs.items()}, ids=np.array(ids), starts=np.array(starts, bool),
            h_in=state[0].clone(), c_in=state[1].clone(), versions=self._bank.versions.copy(),
            seats=self._vec.seats.copy(), actions=out[0].copy(), h_out=out[1][0].clone(), c_out=out[1][1].clone(),
            log_probs=out[2].copy(), values=out[3].copy(),
        ))
        return out


def _trace(driver):
    logs = []
    for vec in driver.vec_envs:
        log = []
        vec.bank = TracingBank(driver.bank, vec, log)
        step = vec.game.step

        def traced_step(joint, _step=step, _log=log):
            obs, rewards, terminated, info = _step(joint)
            _log[-1].update(rewards=np.array(rewards), dones=np.array(terminated, bool))
            return obs, rewards, terminated, info

        vec.game.step = traced_step
        logs.append(log)
    return logs


def _gae(rewards, values, done, cut_value, gamma, lam):
    n, adv, out = len(rewards), 0.0, np.zeros(len(rewards))
    for k in reversed(range(n)):
        last = k == n - 1
        next_value = (0.0 if done else cut_value) if last else values[k + 1]
        adv = rewards[k] + gamma * next_value - values[k] + gamma * lam * (0.0 if last else adv)
        out[k] = adv
    return out


def test_every_partner_step_is_trained_on_once_with_bootstrapped_cuts():
    entry, where = load_entry("ScoreG-v0")
    entry.update(TINY, precision="fp32")
    cfg = ExperimentConfig(env_id="ScoreG-v0", hyperparams=entry, hyperparams_source=where, population_size=3,
                           seed=7, n_timesteps=10**6, device="cpu", verbose=0)
    driver, _ = build_driver(cfg)
    logs = _trace(driver)
    handed = []  # (owner, data, weights before the update, advantages, returns)
    for i, model in enumerate(driver.models):
        build = model._partner_experience_buffer

        def spy(_i=i, _model=model, _build=build):
            data = _model._partner_experience_data
            weights = {k: v.clone() for k, v in _model.policy.state_dict().items()}
            buffer = _build()
            if buffer is not None:
                handed.append((_i, data, weights, buffer.advantages[:, 0].copy(), buffer.returns[:, 0].copy()))
            return buffer

        model._partner_experience_buffer = spy
    driver.learn(max_turns=3)
    # what is still pending at the end (the owners have not updated since): gather it now
    recorders = driver.partner_recorders
    pending = [gather_partner_experience(recorders, j, m._n_updates) for j, m in enumerate(driver.models)]

    # 1. every traced partner step appears exactly once, with the traced numbers
    origins = Counter()
    for data in [h[1] for h in handed] + [p for p in pending if p is not None]:
        for row, (env, copy, t) in enumerate(data["origin"].tolist()):
            origins[env, copy, t] += 1
            step = logs[env][t]
            assert data["log_probs"][row] == step["log_probs"][copy] and data["values"][row] == step["values"][copy]
            assert (data["actions"][row] == step["actions"][copy]).all()
            assert data["rewards"][row] == step["rewards"][copy, 1 - step["seats"][copy]]
            assert data["episode_starts"][row] == step["starts"][copy]
            np.testing.assert_array_equal(data["hidden"][row], step["h_in"][:, copy].numpy())
            np.testing.assert_array_equal(data["cell"][row], step["c_in"][:, copy].numpy())
            np.testing.assert_array_equal(data["obs"]["grid"][row], step["obs"]["grid"][copy])
    traced = {(env, copy, t) for env, log in enumerate(logs) for t in range(len(log)) for copy in range(8)}
    assert set(origins) == traced and set(origins.values()) == {1}
    assert sum(r.rows_dropped for r in recorders) == 0
    assert sum(r.rows_kept for r in recorders) == sum(r.rows_recorded for r in recorders) == len(traced)

    # 2. fragments: a new one wherever the partner restarts, its weights change or the last step ended
    # the episode; fragments cut without a done are bootstrapped; the GAE is the textbook one
    n_cut = n_tail = 0
    for owner, data, weights, advantages, returns in handed:
        policy = driver.models[owner].policy
        judge = PolicyBank([type(policy)(**policy._get_constructor_parameters())])
        judge.policies[0].load_state_dict(weights)
        bounds = np.concatenate([[0], np.cumsum(data["fragment_lengths"])])
        cut_index = 0
        for f, done in enumerate(data["fragment_done"]):
            rows = np.arange(bounds[f], bounds[f + 1])
            env, copy, first = data["origin"][rows[0]]
            last = data["origin"][rows[-1], 2]
            assert (data["origin"][rows, 2] == np.arange(first, last + 1)).all()
            assert (data["origin"][rows, :2] == (env, copy)).all()
            log = logs[env]
            version = log[first]["versions"][owner]
            assert all(log[t]["ids"][copy] == owner and log[t]["versions"][owner] == version
                       for t in range(first, last + 1))
            if first > 0 and not log[first]["starts"][copy] and not log[first - 1]["dones"][copy]:
                n_tail += 1  # starts mid-episode: the previous step is another fragment's (other weights)
                assert log[first - 1]["versions"][owner] != version or log[first - 1]["ids"][copy] != owner
            assert bool(done) == bool(log[last]["dones"][copy])
            cut_value = None
            if not done:
                n_cut += 1
                if last + 1 < len(log):  # the env went on: the traced next step is the cut
                    nxt = log[last + 1]
                    obs = {k: v[copy:copy + 1] for k, v in nxt["obs"].items()}
                    assert not nxt["starts"][copy] and th.equal(nxt["h_in"][:, copy], log[last]["h_out"][:, copy])
                else:  # the env has not stepped since: its current partner observation
                    vec = driver.vec_envs[env]
                    obs = {k: v[copy:copy + 1, 1 - vec.seats[copy]] for k, v in vec._obs.items()}
                state = (log[last]["h_out"][:, copy:copy + 1], log[last]["c_out"][:, copy:copy + 1])
                # the owner's value at the cut, by the bank's one-step path (not the update's)
                cut_value = judge.act(obs, np.zeros(1, int), state, np.zeros(1, bool), return_extras=True)[3][0]
                cut_index += 1
            rewards = np.array([log[t]["rewards"][copy, 1 - log[t]["seats"][copy]] for t in range(first, last + 1)])
            values = np.array([log[t]["values"][copy] for t in range(first, last + 1)], dtype=np.float64)
            expected = _gae(rewards, values, bool(done), cut_value, driver.models[owner].gamma,
                            driver.models[owner].gae_lambda)
            np.testing.assert_allclose(advantages[rows], expected, atol=2e-5)
            np.testing.assert_allclose(returns[rows], expected + values, atol=2e-5)
        assert cut_index == int((~data["fragment_done"]).sum())
    assert n_cut > 0 and n_tail > 0  # straddling episodes were exercised (heads cut, tails kept)
