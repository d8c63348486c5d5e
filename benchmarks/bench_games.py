"""Env steps per second of the batched games (copies x steps), as a training loop drives them.

Random actions are pre-generated; finished copies are reset with ``reset(mask)`` after every
step, exactly as a rollout collector does. Prints the median over ``--repeats`` runs of
``--seconds`` each, per game and batch size.

    python benchmarks/bench_games.py --games ScoreG TemporalG --batch-sizes 1 128 1024
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sb3_foraging.games import GAMES, make_game


def bench(
    name: str, num_envs: int, seconds: float, repeats: int, seed: int = 0, clock: str = "wall"
) -> float:
    """Median env steps/s of game ``name`` at batch size ``num_envs``.

    ``clock="cpu"`` divides by this process's CPU time instead of wall time (steadier on a
    machine shared with other jobs).
    """
    timer = time.process_time if clock == "cpu" else time.perf_counter
    game = make_game(name, num_envs=num_envs, seed=seed)
    rng = np.random.default_rng(seed)
    n_pre = 256
    pre = np.stack(
        [
            rng.integers(0, game.n_actions, (n_pre, num_envs, 2)),
            rng.integers(0, game.vocab_size, (n_pre, num_envs, 2)),
        ],
        -1,
    ).astype(np.int64)
    game.reset()
    rates = []
    for _ in range(repeats):
        steps, k = 0, 0
        start = timer()
        while True:
            for _ in range(32):
                _, _, terminated, _ = game.step(pre[k % n_pre])
                k += 1
                if terminated.any():
                    game.reset(terminated)
            steps += 32
            elapsed = timer() - start
            if elapsed >= seconds:
                break
        rates.append(steps * num_envs / elapsed)
    return float(np.median(rates))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", nargs="+", default=list(GAMES), choices=list(GAMES))
    parser.add_argument("--batch-sizes", nargs="+", type=int, default=[1, 128, 1024])
    parser.add_argument("--seconds", type=float, default=1.0, help="length of one repeat")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--clock", choices=["wall", "cpu"], default="wall",
                        help="wall time (default) or process CPU time (shared machines)")
    args = parser.parse_args(argv)
    header = f"{'game':<12}" + "".join(f"{'B=' + str(b):>14}" for b in args.batch_sizes)
    print(f"env steps/s (copies x steps, {args.clock} clock), median of {args.repeats} repeats")
    print(header)
    for name in args.games:
        row = [
            bench(name, b, args.seconds, args.repeats, clock=args.clock)
            for b in args.batch_sizes
        ]
        print(f"{name:<12}" + "".join(f"{r:>14.3g}" for r in row), flush=True)


if __name__ == "__main__":
    main()
