"""Env steps/s of population training: a 3-agent ScoreG XP population at 128 envs x 32 steps.

The paper's network and PPO values (``ScoreG-v0-paper`` entry of ``hyperparams/rppo.yml``),
trained in turns through the real stack (PartnerVecEnv + PolicyBank + ForagingRPPO + TurnDriver).
Steps are learner env steps summed over the agents (each agent's env also steps its partner).
The wall time is split into rollout collection (of which partner inference and the game core)
and training (``train()``: the PPO epochs), from the driver's timers.

    python benchmarks/bench_train.py [--turns 6] [--warmup 1] [--threads 2] [--agents 3]
                                     [--n-envs 128] [--n-steps 32] [--device cpu]
                                     [--precision fp32|bf16] [--clip joint|per_head] [--partner-experience]
"""

from __future__ import annotations

import argparse
import time


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="ScoreG-v0")
    parser.add_argument("--conf-entry", default="ScoreG-v0-paper")
    parser.add_argument("--agents", type=int, default=3)
    parser.add_argument("--regime", default="xp")
    parser.add_argument("--network", default="fc")
    parser.add_argument("--n-envs", type=int, default=128)
    parser.add_argument("--n-steps", type=int, default=32)
    parser.add_argument("--batch-size", type=int, default=1024)
    parser.add_argument("--turns", type=int, default=6, help="timed turns (one rollout per agent each)")
    parser.add_argument("--warmup", type=int, default=1, help="untimed turns first")
    parser.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--partner-experience", action="store_true",
                        help="owners also train on their snapshots' partner episodes (partner_experience=True)")
    parser.add_argument("--precision", default=None, choices=["fp32", "bf16"],
                        help="ForagingRPPO precision (default: the YAML entry's)")
    parser.add_argument("--clip", default=None, choices=["joint", "per_head"],
                        help="ratio clipping (default: the YAML entry's clip_per_head)")
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(args.threads)
    from sb3_foraging.population.experiment import ExperimentConfig, build_driver, load_entry

    entry, where = load_entry(args.env, entry=args.conf_entry)
    entry.update(n_envs=args.n_envs, n_steps=args.n_steps, batch_size=min(args.batch_size, args.n_envs * args.n_steps))
    if args.partner_experience:
        entry["partner_experience"] = True
    if args.precision is not None:
        entry["precision"] = args.precision
    if args.clip is not None:
        entry["clip_per_head"] = args.clip == "per_head"
    cfg = ExperimentConfig(env_id=args.env, hyperparams=entry, hyperparams_source=where,
                           population_size=args.agents, regime=args.regime, network=args.network, seed=args.seed,
                           n_timesteps=10**9, device=args.device, verbose=0)
    driver, _ = build_driver(cfg)
    if args.warmup:
        driver.learn(max_turns=args.warmup)
    def partner_rows() -> int:
        return sum(getattr(m, "partner_experience_rows", 0) for m in driver.models)

    before, steps_before, rows_before = driver.timing(), driver.total_steps, partner_rows()
    start = time.perf_counter()
    driver.learn(max_turns=args.turns)
    wall = time.perf_counter() - start
    after = driver.timing()
    split = {k: after[k] - before[k] for k in after}
    steps = driver.total_steps - steps_before
    result = {
        "env_steps": steps,
        "wall_s": wall,
        "steps_per_s": steps / wall,
        "rollout_s": split["rollout"],
        "train_s": split["train"],
        "partner_s": split["partner"],
        "game_s": split["game"],
        "other_s": wall - split["learn"],
    }
    print(f"{args.agents} agents, {args.env} {args.regime}/{args.network}, {args.n_envs} envs x {args.n_steps} steps, "
          f"torch threads {args.threads}, device {args.device}, partner experience {args.partner_experience}, "
          f"precision {entry.get('precision', 'fp32')}, clip_per_head {entry.get('clip_per_head', False)}")
    from sb3_foraging.utils.machine import machine_description

    print(f"on {machine_description()}")
    print(f"{steps} env steps in {wall:.2f} s: {result['steps_per_s']:.0f} env steps/s")
    print(f"  rollout  {split['rollout']:7.2f} s ({100 * split['rollout'] / wall:4.1f} %)"
          f"  of which partner inference {split['partner']:.2f} s, game core {split['game']:.2f} s")
    print(f"  train    {split['train']:7.2f} s ({100 * split['train'] / wall:4.1f} %)")
    print(f"  other    {result['other_s']:7.2f} s (bank refresh, driver)")
    if args.partner_experience:
        result["partner_rows"] = partner_rows() - rows_before
        print(f"  partner-experience rows trained on: {result['partner_rows']} "
              f"({result['partner_rows'] / steps:.2f} per own env step)")
    driver.close()
    return result


if __name__ == "__main__":
    main()
