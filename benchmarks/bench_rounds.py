"""Wall time of parallel rounds (one Ray actor per agent) against sequential turns, same machine, same run.

Every mode trains the same population (the entry's hyperparameters, N agents, the same seed)
built through ``build_driver``, so what is timed is exactly what ``train.py`` runs:

- ``sequential:<t>``: today's turns in this process, torch on ``t`` threads;
- ``parallel``: synchronous rounds, one actor (one CPU, one torch thread) per agent.

A round (or a turn) is one rollout of every agent, so both modes do the same env steps per
round. All drivers are built and warmed up first (Ray's start and the actors' imports are not
timed); then each repeat times ``--rounds`` rounds of every mode in turn, so a load that drifts
during the run touches all modes alike. Printed: the median over repeats of the seconds per round
and the learner env steps per second (summed over agents), and the speed-up over the first mode.
The machine and its load average are printed too: timings compare only on the same machine,
and only with its cores free.

    python benchmarks/bench_rounds.py [--env ScoreG-v0] [--agents 3] [--n-envs 128] [--n-steps 32]
                                      [-params precision:fp32 n_epochs:4 batch_size:1024]
                                      [--rounds 2] [--repeats 5] [--warmup 1]
                                      [--modes sequential:1,sequential:2,parallel] [--csv PATH]
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import time


def _parse_modes(text: str) -> list[tuple[str, int]]:
    modes = []
    for item in text.split(","):
        name, _, threads = item.strip().partition(":")
        if name not in ("sequential", "parallel"):
            raise SystemExit(f"--modes: unknown mode {item!r} (sequential:<threads> or parallel)")
        modes.append((name, int(threads) if threads else 1))
    return modes


def _label(mode: tuple[str, int]) -> str:
    return f"sequential:{mode[1]}" if mode[0] == "sequential" else "parallel"


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="ScoreG-v0")
    parser.add_argument("--conf-entry", default=None, help="YAML entry (default: the env id's, the defaults)")
    parser.add_argument("-params", "--hyperparams", nargs="+", default=None, metavar="KEY:VALUE",
                        help="override the entry's hyperparameters, as train.py's -params")
    parser.add_argument("--agents", type=int, default=3)
    parser.add_argument("--regime", default="xp")
    parser.add_argument("--n-envs", type=int, default=None, help="default: the entry's")
    parser.add_argument("--n-steps", type=int, default=None, help="default: the entry's")
    parser.add_argument("--rounds", type=int, default=2, help="timed rounds per repeat and mode")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=1, help="untimed rounds per mode first")
    parser.add_argument("--modes", default="sequential:1,sequential:2,parallel")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-diagnostics", action="store_true", help="without the per-turn language diagnostics")
    parser.add_argument("--csv", default=None, help="also write one row per mode here")
    args = parser.parse_args(argv)
    modes = _parse_modes(args.modes)

    import torch

    from sb3_foraging.population.experiment import ExperimentConfig, build_driver, load_entry
    from sb3_foraging.utils.hyperparams import parse_key_values
    from sb3_foraging.utils.machine import machine_description

    entry, where = load_entry(args.env, entry=args.conf_entry)
    entry.update(parse_key_values(args.hyperparams, "--hyperparams"))
    if args.n_envs is not None:
        entry["n_envs"] = args.n_envs
    if args.n_steps is not None:
        entry["n_steps"] = args.n_steps
    rollout = int(entry["n_envs"]) * int(entry["n_steps"])
    entry["batch_size"] = min(int(entry.get("batch_size", rollout)), rollout)

    drivers = {}
    for mode in modes:
        cfg = ExperimentConfig(env_id=args.env, hyperparams=dict(entry), hyperparams_source=where,
                               population_size=args.agents, regime=args.regime, seed=args.seed, n_timesteps=10**9,
                               device="cpu", verbose=0, diagnostics=not args.no_diagnostics, rounds=mode[0])
        torch.set_num_threads(mode[1])
        drivers[mode], _ = build_driver(cfg)
        if args.warmup:
            drivers[mode].learn(max_turns=args.warmup)

    seconds: dict[tuple, list[float]] = {mode: [] for mode in modes}
    steps: dict[tuple, list[int]] = {mode: [] for mode in modes}
    loads = [os.getloadavg()[0]]
    try:
        for _ in range(args.repeats):
            for mode in modes:
                driver = drivers[mode]
                torch.set_num_threads(mode[1])
                before = driver.total_steps
                start = time.perf_counter()
                driver.learn(max_turns=args.rounds)
                seconds[mode].append(time.perf_counter() - start)
                steps[mode].append(driver.total_steps - before)
            loads.append(os.getloadavg()[0])
    finally:
        for driver in drivers.values():
            driver.close()

    print(f"{args.agents} agents, {args.env} {args.regime}, {entry['n_envs']} envs x {entry['n_steps']} steps "
          f"({rollout * args.agents} env steps per round), {entry.get('n_epochs')} epochs of minibatches of "
          f"{entry['batch_size']}, precision {entry.get('precision', 'auto')}, diagnostics {not args.no_diagnostics}, "
          f"{args.repeats} repeats of {args.rounds} rounds per mode")
    print(f"on {machine_description()}; 1-min load average during the timing: "
          f"{min(loads):.2f} .. {max(loads):.2f} (cores: {os.cpu_count()})")
    rows, base = [], None
    for mode in modes:
        per_round = statistics.median(s / args.rounds for s in seconds[mode])
        rate = statistics.median(n / s for n, s in zip(steps[mode], seconds[mode]))
        base = base or rate
        rows.append({"mode": _label(mode), "s_per_round": round(per_round, 3), "env_steps_per_s": round(rate, 1),
                     "speedup": round(rate / base, 3), "repeats": args.repeats, "rounds": args.rounds,
                     "agents": args.agents, "n_envs": entry["n_envs"], "n_steps": entry["n_steps"],
                     "load_min": round(min(loads), 2), "load_max": round(max(loads), 2),
                     "machine": machine_description()})
        print(f"  {_label(mode):14s} {per_round:7.2f} s per round (median)  {rate:8.0f} env steps/s  "
              f"x{rate / base:.2f}")
    if args.csv:
        with open(args.csv, "w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    return rows


if __name__ == "__main__":
    main()
