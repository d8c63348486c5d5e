"""Time to solve: train ScoreG N=3 XP until Cross-SR >= 0.95 on held-out test scores.

Trains with the defaults of ``hyperparams/rppo.yml`` (or ``--conf-entry`` / ``-params``),
evaluating the population every ``--eval-every`` steps per agent on the test score split
(deterministic policies, every ordered pair on the same seeded episodes), until the target
Cross-SR or the budget (``--budget``: env steps summed over the population, default 3e7).
Prints the curve (env steps, wall seconds, Cross-SR, Self-SR) and writes it as CSV to
``benchmarks/results/time_to_solve_<env>_N<n>_<regime>_seed<s>.csv`` (or ``--out``).

    python benchmarks/time_to_solve.py [--budget 3e7] [--eval-every 100000] [--seed 0]
        [--conf-entry ScoreG-v0-paper] [-params learning_rate:lin_1e-3] [--threads 2]
        [--log-path logs/tts]   # also keep the population (resumable with train.py -i)
        [--max-wall-s 2700]     # also stop at the issue's 45-minute limit
    python benchmarks/time_to_solve.py -i logs/tts --out <the curve> --max-wall-s 5400 ...
                                # continue a saved population (its size and seed) to the same
                                # budget, saved to logs/tts_1 (or --log-path, not logs/tts); the
                                # curve is appended (env steps and training seconds count from the start)
"""

from __future__ import annotations

import argparse
import csv
import os

HERE = os.path.dirname(os.path.abspath(__file__))


def main(argv=None) -> list:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="ScoreG-v0")
    parser.add_argument("--conf-entry", default=None, help="YAML entry (default: the env id)")
    parser.add_argument("-conf", "--conf-file", default=None)
    parser.add_argument("-params", "--hyperparams", nargs="+", default=None, metavar="KEY:VALUE")
    parser.add_argument("--env-kwargs", nargs="+", default=None, metavar="KEY:VALUE")
    parser.add_argument("--population-size", type=int, default=None, help="default 3 (with -i: the saved run's)")
    parser.add_argument("--regime", default="xp")
    parser.add_argument("--network", default="fc")
    parser.add_argument("--budget", type=float, default=3e7, help="env steps over the whole population")
    parser.add_argument("--target", type=float, default=0.95, help="Cross-SR to reach")
    parser.add_argument("--eval-every", type=int, default=100_000, help="steps per agent between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=200, help="episodes per ordered pair")
    parser.add_argument("--seed", type=int, default=None, help="default 0 (with -i: the saved run's)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--log-path", default=None,
                        help="save the population here (with -i: default <the -i folder>_<k>, the first free k)")
    parser.add_argument("--out", default=None, help="CSV path of the curve")
    parser.add_argument("--max-wall-s", type=float, default=None,
                        help="also stop after this many training seconds (the issue's 45 min: 2700); "
                             "with -i counted from the run's start")
    parser.add_argument("-i", "--trained-agent", default=None,
                        help="population folder (a --log-path) to continue; give the same -params / --env-kwargs")
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(args.threads)
    from sb3_foraging.population.turn_callbacks import PopulationEvalCallback, TurnCallback
    from sb3_foraging.population.experiment import ExperimentConfig, build_driver, load_entry
    from sb3_foraging.utils.hyperparams import parse_key_values
    from sb3_foraging.utils.machine import machine_description

    entry, where = load_entry(args.env, args.conf_file, args.conf_entry)
    entry.update(parse_key_values(args.hyperparams, "--hyperparams"))
    earlier: list[dict] = []
    done = 0
    if args.trained_agent:  # -i: the saved run's size and seed, the steps still missing, the curve so far
        from sb3_foraging.utils.run_folder import PopulationManifest

        saved = PopulationManifest.load(args.trained_agent)
        for flag, given, kept in (("--population-size", args.population_size, saved.n_agents),
                                  ("--seed", args.seed, saved.seed)):
            if given is not None and kept is not None and given != kept:
                raise SystemExit(f"{flag} {given} does not match the saved run in {args.trained_agent!r} ({kept})")
        args.population_size, args.seed = saved.n_agents, saved.seed if saved.seed is not None else 0
        if args.log_path is None:  # a new folder, as the zoo's -i: the saved run's logs stay as they are
            k = 1
            while os.path.exists(f"{args.trained_agent.rstrip(os.sep)}_{k}"):
                k += 1
            args.log_path = f"{args.trained_agent.rstrip(os.sep)}_{k}"
        done = int(max(saved.steps_per_agent))
    args.population_size = 3 if args.population_size is None else args.population_size
    args.seed = 0 if args.seed is None else args.seed
    out = args.out or os.path.join(
        HERE, "results", f"time_to_solve_{args.env}_N{args.population_size}_{args.regime}_seed{args.seed}.csv")
    per_agent = int(args.budget) // args.population_size - done
    if args.trained_agent:
        if os.path.isfile(out):  # rows past the saved state come from a continuation that was killed
            with open(out, newline="", encoding="utf-8") as handle:
                earlier = [r for r in csv.DictReader(handle) if int(r["total_env_steps"]) <= sum(saved.steps_per_agent)]
        reason = ("the budget is spent" if per_agent <= 0 else
                  "the saved run is past --max-wall-s" if args.max_wall_s and saved.wall_time_s >= args.max_wall_s else
                  "the saved run already reached the target" if any(float(r["cross_sr"]) >= args.target for r in earlier)
                  else None)
        if reason:
            print(f"Nothing to continue in {args.trained_agent}: {reason} "
                  f"({sum(saved.steps_per_agent)} env steps, {saved.wall_time_s:.0f} s)")
            return earlier
    cfg = ExperimentConfig(env_id=args.env, hyperparams=entry, hyperparams_source=where,
                           population_size=args.population_size, regime=args.regime, network=args.network,
                           seed=args.seed, n_timesteps=per_agent, env_kwargs=parse_key_values(args.env_kwargs, "--env-kwargs"),
                           device=args.device, verbose=0, log_path=args.log_path, final_eval=False,
                           trained_agent=args.trained_agent)
    driver, _ = build_driver(cfg)
    curve = PopulationEvalCallback(args.eval_every, args.env, driver.manifest.env_kwargs, args.eval_episodes,
                                   seed=10_000 + args.seed, stop_cross_sr=args.target, verbose=0,
                                   eval_at_start=not earlier)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)

    class Printer(TurnCallback):
        printed = 0

        def on_turn_end(self, drv):
            for row in curve.history[self.printed:]:
                print(f"{row['total_env_steps']:>11d} {row['wall_s']:>9.1f} {row['cross_sr']:>8.3f} {row['self_sr']:>8.3f}"
                      f" {row.get('share_wrong_item', 0):>8.3f} {row.get('share_timeout', 0):>8.3f}", flush=True)
                self.printed += 1
            write(curve.history)
            return not (args.max_wall_s and drv.wall_time >= args.max_wall_s)

    def write(rows):
        rows = earlier + rows
        if rows:
            with open(out, "w", newline="", encoding="utf-8") as handle:
                writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
                writer.writeheader()
                writer.writerows(rows)

    printer = Printer()
    # evaluation and printer after the diagnostics, before a T_max curriculum (which sets the next turn)
    from sb3_foraging.population.curriculum import MaxStepsCurriculumCallback

    callbacks = list(driver.turn_callbacks)
    at = next((i for i, cb in enumerate(callbacks) if isinstance(cb, MaxStepsCurriculumCallback)), len(callbacks))
    driver.turn_callbacks = [*callbacks[:at], curve, printer, *callbacks[at:]]
    print(f"{args.env} N={args.population_size} {args.regime}/{args.network}, seed {args.seed}, from {where}; "
          f"budget {int(args.budget)} env steps, target Cross-SR {args.target}")
    print(f"on {machine_description()}, {args.threads} torch thread(s)")
    print(f"{'env_steps':>11} {'wall_s':>9} {'cross_sr':>8} {'self_sr':>8} {'wrong':>8} {'timeout':>8}")
    try:
        driver.learn()
    except KeyboardInterrupt:
        print("interrupted")
    printer.on_turn_end(driver)
    if args.log_path:  # before the summary, so nothing trained is lost
        driver.save(args.log_path)
    rows = earlier + curve.history
    solved = [r for r in rows if float(r["cross_sr"]) >= args.target]
    if solved:
        print(f"Solved: Cross-SR {float(solved[0]['cross_sr']):.3f} at {solved[0]['total_env_steps']} env steps, "
              f"{float(solved[0]['wall_s']):.0f} s")
    elif rows:
        best = max(rows, key=lambda r: float(r["cross_sr"]))
        print(f"Not solved within {driver.total_steps} env steps ({driver.wall_time:.0f} s of training); "
              f"best Cross-SR {float(best['cross_sr']):.3f} at {best['total_env_steps']} env steps")
    print(f"Curve written to {out}")
    driver.close()
    return curve.history


if __name__ == "__main__":
    main()
