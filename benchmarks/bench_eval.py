"""Wall time of the full pair matrix: N agents x N partners x E episodes (target: <= 60 s at 15 x 1000).

Freshly initialised paper-network agents (``ForagingRPPO`` + ``ForagingLstmPolicy``) are the
worst case: they never pick up together, so every episode runs to T_max. The pair matrix runs
all ``N * N`` ordered pairs batched (``--max-batch`` copies per game), one forward per distinct
agent per step; the LS matrix from the same logs is timed separately.

    python benchmarks/bench_eval.py [--agents 15] [--episodes 1000] [--threads 2] [--max-batch 32768]
"""

from __future__ import annotations

import argparse
import time

import torch as th


def build_bank(n_agents: int, env_id: str, seed: int):
    """A PolicyBank of ``n_agents`` untrained paper agents."""
    import gymnasium as gym

    import sb3_foraging  # noqa: F401  (registers the ids)
    from sb3_foraging.agents import ForagingRPPO, PolicyBank

    env = gym.make(env_id)
    models = [ForagingRPPO("ForagingLstmPolicy", env, n_steps=32, seed=seed + k, device="cpu")
              for k in range(n_agents)]
    return PolicyBank(models, device="cpu", seed=seed)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", type=int, default=15)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--game", default="ScoreG")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--max-batch", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--stochastic", action="store_true", help="sample actions (default: argmax)")
    args = parser.parse_args(argv)

    from sb3_foraging.analysis import evaluation as ev

    th.set_num_threads(args.threads)
    bank = build_bank(args.agents, f"{args.game}-v0", seed=0)
    max_batch = args.max_batch or ev.DEFAULT_MAX_BATCH
    n_pairs = args.agents * args.agents
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        result = ev.pair_matrix(bank, args.agents, args.game, None, n_episodes=args.episodes, seed=0,
                                deterministic=not args.stochastic, max_batch=max_batch)
        times.append(time.perf_counter() - start)
    start = time.perf_counter()
    ls = ev.ls_report(result)
    t_ls = time.perf_counter() - start
    n_eps = n_pairs * args.episodes
    steps = int(result.log.length.sum())
    best = min(times)
    print(f"pair matrix: {args.agents} agents, {n_pairs} pairs x {args.episodes} episodes = {n_eps} "
          f"episodes, {steps} env steps ({steps * 2} agent rows), mean length "
          f"{result.log.length.mean():.2f}, threads={args.threads}, max_batch={max_batch}")
    print(f"pair matrix time: {best:.2f} s (runs: {', '.join(f'{t:.2f}' for t in times)}); "
          f"{n_eps / best:.0f} episodes/s, {steps / best:.0f} env steps/s")
    print(f"LS matrix ({len(ls['references'])} references): {t_ls:.2f} s; "
          f"Cross-SR {result.summary['cross_sr']:.3f}, population LS {ls['population_ls']:.3f}")
    print(f"target <= 60 s for 15 agents x 1000 episodes: {'PASS' if best <= 60 else 'FAIL'}"
          if args.agents == 15 and args.episodes == 1000 else "")


if __name__ == "__main__":
    main()
