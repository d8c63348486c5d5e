"""Micro-benchmark of the agents layer: ``train()`` stock vs fast path, and PolicyBank inference.

    python benchmarks/bench_policy.py [--threads 1] [--repeats 3] [--env cue|ScoreG-v0] [--learn-steps 65536]

1. ``train()`` on one filled buffer (128 envs x 32 steps, batch 1024, 4 epochs, paper network):
   the stock sb3-contrib path (``RecurrentPPO`` + stock buffer + stock LSTM loop + plain Adam) vs
   ``ForagingRPPO`` with padded minibatches (fast buffer + one-call LSTM) and with the default
   compact minibatches (+ no padding rows outside the LSTM). All use ``ForagingLstmPolicy``, so
   the network and the losses are identical.
2. ``learn()`` env steps/s on a trivial NumPy-batched VecEnv with the Foraging spaces, with the
   rollout / train split (on a 2-core CPU the stock path ran at ~7.2e3 env steps/s with train()
   ~90 % of the time: the reason for the fast path).
3. ``PolicyBank.act`` over 128 rows from 3 policies vs one ``policy.predict`` call per env.
Prints a table; numbers depend on the machine's load (2 shared cores here).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_foraging.agents import ForagingLstmPolicy, ForagingRPPO, PolicyBank


class CueVecEnv(VecEnv):
    """B copies of a trivial game with the Foraging seat spaces, stepped with NumPy.

    Reward 1 when the action names the cue shown on the grid; episodes last 3-10 steps.
    """

    def __init__(self, num_envs: int = 128, channels: int = 2, view: int = 3, vocab: int = 4, seed: int = 0):
        observation_space = spaces.Dict(
            {
                "grid": spaces.Box(0.0, 1.0, (channels, view, view), np.float32),
                "position": spaces.Box(0.0, 1.0, (2,), np.float32),
                "message": spaces.Discrete(vocab + 1),
            }
        )
        super().__init__(num_envs, observation_space, spaces.MultiDiscrete([5, vocab]))
        self.rng = np.random.default_rng(seed)
        self.vocab = vocab
        self.t = np.zeros(num_envs, np.int64)
        self.length = self.rng.integers(3, 11, num_envs)
        self.cue = self.rng.integers(0, 5, num_envs)
        self.message = np.full(num_envs, vocab, np.int64)
        self.returns = np.zeros(num_envs)

    def _obs(self) -> dict[str, np.ndarray]:
        grid = np.zeros((self.num_envs, *self.observation_space["grid"].shape), np.float32)
        grid[np.arange(self.num_envs), 0, self.cue // 3, self.cue % 3] = 1.0
        return {"grid": grid, "position": self.rng.random((self.num_envs, 2), dtype=np.float32), "message": self.message.copy()}

    def reset(self):
        return self._obs()

    def step_async(self, actions):
        self._actions = np.asarray(actions)

    def step_wait(self):
        reward = (self._actions[:, 0] == self.cue).astype(np.float32)
        self.returns += reward
        self.t += 1
        done = self.t >= self.length
        infos = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i]["episode"] = {"r": float(self.returns[i]), "l": int(self.t[i]), "t": 0.0}
        self.message = np.where(done, self.vocab, self._actions[:, 1])
        self.t[done], self.returns[done] = 0, 0.0
        self.length[done] = self.rng.integers(3, 11, int(done.sum()))
        self.cue = self.rng.integers(0, 5, self.num_envs)
        return self._obs(), reward, done, infos

    def close(self):
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name, value, indices=None):
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self, method_name)(*args, **kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._get_indices(indices))


class _Timer(BaseCallback):
    """Splits learn() wall time into rollout and train."""

    def __init__(self):
        super().__init__()
        self.rollout = 0.0

    def _on_rollout_start(self):
        self._t0 = time.perf_counter()

    def _on_rollout_end(self):
        self.rollout += time.perf_counter() - self._t0

    def _on_step(self):
        return True


PARAMS = dict(n_steps=32, batch_size=1024, n_epochs=4, learning_rate=2.5e-4, clip_range=0.1, clip_range_vf=0.1, seed=0)
KINDS = {
    "stock": "stock RecurrentPPO (stock buffer, LSTM loop, Adam)",
    "padded": "ForagingRPPO, compact_minibatches=False",
    "fast": "ForagingRPPO (default)",
}


def build(kind: str, env: VecEnv):
    if kind == "stock":  # the sb3-contrib code path with the paper's network
        policy_kwargs = dict(fast_lstm=False, optimizer_kwargs=dict(eps=1e-5))
        return RecurrentPPO(ForagingLstmPolicy, env, ent_coef=1.0, policy_kwargs=policy_kwargs, **PARAMS)
    return ForagingRPPO(ForagingLstmPolicy, env, compact_minibatches=kind == "fast", num_threads=None, **PARAMS)


def make_env(name: str, n_envs: int = 128) -> VecEnv:
    if name == "cue":
        return CueVecEnv(n_envs)
    import sb3_foraging  # noqa: F401  (registers the ids)
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env(name, n_envs=n_envs, seed=0)


def fill(model) -> None:
    _, callback = model._setup_learn(10**9, None)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)


def padding_ratio(model) -> float:
    """Rows the network processes per real sample in the stock layout (n_seq * max_len / batch)."""
    rows = real = 0
    for data in model.rollout_buffer.get(model.batch_size):
        layout = getattr(data.episode_starts, "sequence_layout", None)
        rows += layout.n_seq * layout.max_len if layout is not None else data.mask.numel()
        real += int(data.mask.sum())
    return rows / real


def bench_train(repeats: int, env_name: str) -> dict[str, float]:
    """Interleaved timings (min over repeats) of train() on one filled buffer per model."""
    models = {kind: build(kind, make_env(env_name)) for kind in KINDS}
    out = {}
    for kind, model in models.items():
        fill(model)
        out[f"{kind}_pad"] = padding_ratio(model)
        model.train()  # warm-up
    times = {kind: [] for kind in KINDS}
    for _ in range(repeats):
        for kind, model in models.items():
            t0 = time.perf_counter()
            model.train()
            times[kind].append(time.perf_counter() - t0)
    out.update({kind: min(values) for kind, values in times.items()})
    return out


def bench_learn(steps: int) -> dict[str, tuple[float, float]]:
    out = {}
    for kind in ("stock", "fast"):
        model = build(kind, CueVecEnv(128))
        timer = _Timer()
        model.learn(4096, callback=timer)  # warm-up
        timer.rollout = 0.0
        t0 = time.perf_counter()
        model.learn(steps, callback=timer, reset_num_timesteps=False)
        wall = time.perf_counter() - t0
        out[kind] = (steps / wall, 1.0 - timer.rollout / wall)
    return out


def bench_bank(repeats: int, n_rows: int = 128, k: int = 3) -> tuple[float, float]:
    env = CueVecEnv(n_rows)
    policies = [
        ForagingLstmPolicy(env.observation_space, env.action_space, lambda _: 2.5e-4) for _ in range(k)
    ]
    bank = PolicyBank(policies, seed=0)
    obs = env.reset()
    ids = np.arange(n_rows) % k
    state = bank.initial_state(n_rows)
    starts = np.zeros(n_rows, bool)
    bank.act(obs, ids, state, starts)
    t0 = time.perf_counter()
    for _ in range(repeats * 20):
        _, state = bank.act(obs, ids, state, starts)
    batched = (time.perf_counter() - t0) / (repeats * 20)
    np_state = [(np.zeros((1, 1, 128), np.float32),) * 2 for _ in range(n_rows)]
    t0 = time.perf_counter()
    for _ in range(repeats):
        for i in range(n_rows):
            row = {key: value[i : i + 1] for key, value in obs.items()}
            _, np_state[i] = policies[ids[i]].predict(row, state=np_state[i], episode_start=starts[i : i + 1])
    per_env = (time.perf_counter() - t0) / repeats
    return batched, per_env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--env", default="cue", help="'cue' (trivial batched env) or a gym id, e.g. ScoreG-v0")
    parser.add_argument("--learn-steps", type=int, default=65536, help="env steps per learn() timing (0: skip)")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    print(f"torch threads: {th.get_num_threads()}")
    train = bench_train(args.repeats, args.env)
    print(f"\n| train() on {args.env} 128x32, batch 1024, 4 epochs | seconds | speed-up | rows per real sample |")
    print("|---|---|---|---|")
    for kind, name in KINDS.items():
        rows = 1.0 if kind == "fast" else train[f"{kind}_pad"]
        print(f"| {name} | {train[kind]:.3f} | {train['stock'] / train[kind]:.2f}x | {rows:.2f} (LSTM {train[f'{kind}_pad']:.2f}) |")
    if args.learn_steps:
        learn = bench_learn(args.learn_steps)
        print("\n| learn() on a trivial batched env | env steps/s | train share | speed-up |")
        print("|---|---|---|---|")
        for kind, name in (("stock", "stock RecurrentPPO"), ("fast", "ForagingRPPO")):
            fps, share = learn[kind]
            print(f"| {name} | {fps:.0f} | {share:.0%} | {fps / learn['stock'][0]:.2f}x |")
    batched, per_env = bench_bank(args.repeats)
    print("\n| partner inference, 128 rows, 3 policies | ms per step | ratio |")
    print("|---|---|---|")
    print(f"| PolicyBank.act (batched) | {batched * 1e3:.2f} | 1x |")
    print(f"| one policy.predict per env | {per_env * 1e3:.1f} | {per_env / batched:.0f}x |")


if __name__ == "__main__":
    main()
