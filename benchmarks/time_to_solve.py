"""Time to solve: train a population until Cross-SR >= 0.95 on held-out test scores.

Trains with the defaults of ``hyperparams/rppo.yml`` (or ``--conf-entry`` / ``-params``) through
the suite's recorded run (:func:`sb3_foraging.suite.runner.run_setting`, the one way a setting is
trained and its curve recorded), evaluating the population every ``--eval-every`` steps per agent
on the test score split (deterministic policies, every ordered pair on the same seeded episodes),
until the target Cross-SR, the budget (``--budget``: env steps summed over the population) or
``--max-wall-s`` training seconds. The run counts as solved when ``--confirm-episodes`` more
episodes per ordered pair (other seeded episodes; default 1000) read the target: a reading of
200 episodes per pair plays the same episodes every time and can read a population high, or low
for the whole run, by 0.01-0.02 (``PopulationEvalCallback``). A reading within
``--confirm-margin`` (default 0.03) under the target is confirmed; the confirmation is the
curve's ``confirm_cross_sr`` column, empty where the reading was below the margin. The
population is checkpointed at every evaluation in ``--log-path`` (default
``logs/time_to_solve/<env>_N<n>_<regime>_seed<s>/``); Ctrl-C or SIGTERM saves it too, and the
same command run again goes on from there. The curve (env steps, wall
seconds, Cross-SR, Self-SR, outcome shares, the machine and the rounds mode) is written as CSV to
``benchmarks/results/time_to_solve_<env>_N<n>_<regime>_seed<s>.csv`` (or ``--out``).

    python benchmarks/time_to_solve.py [--budget 3e7] [--eval-every 100000] [--seed 0]
        [--conf-entry ScoreG-v0-paper] [-params learning_rate:lin_1e-3] [--threads 1]
        [--max-wall-s 2700]              # also stop after 45 minutes of training
        [--rounds parallel]              # one population on every core: synchronous rounds on Ray
    python benchmarks/time_to_solve.py ... --max-wall-s 5400      # the same command: goes on
    python benchmarks/time_to_solve.py -i logs/old_population --log-path logs/tts ...
                                         # go on from a population folder of train.py

A curve that goes on from ``-i`` starts at the source's env steps and wall seconds, so it reads as
a time to solve from scratch; the summary line also gives the branch's own steps and seconds.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
NETWORKS = {"fc": "FC", "ring": "Ring", "clq": "Clq", "ws": "WS", "lrc": "LRC"}
REGIMES = {"xp": "XP", "xpsp": "XP+SP"}


def build_parser() -> argparse.ArgumentParser:
    from sb3_foraging.population.turn_callbacks import CONFIRM_MARGIN
    from sb3_foraging.utils.cli import ArgumentParser

    parser = ArgumentParser(prog="time_to_solve.py", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="ScoreG-v0")
    parser.add_argument("--conf-entry", default=None, help="YAML entry (default: the env id)")
    parser.add_argument("-conf", "--conf-file", default=None)
    parser.add_argument("-params", "--hyperparams", nargs="+", default=None, metavar="KEY:VALUE")
    parser.add_argument("--env-kwargs", nargs="+", default=None, metavar="KEY:VALUE")
    parser.add_argument("--population-size", type=int, default=3)
    parser.add_argument("--regime", default="xp", choices=sorted(REGIMES))
    parser.add_argument("--network", default="fc", choices=sorted(NETWORKS))
    parser.add_argument("--budget", type=float, default=3e7, help="env steps over the whole population")
    parser.add_argument("--target", type=float, default=0.95, help="Cross-SR to reach")
    parser.add_argument("--confirm-episodes", type=int, default=1000,
                        help="episodes per ordered pair, on other seeded episodes, that must confirm a reading "
                             "at the target before the run counts as solved (0: the reading alone)")
    parser.add_argument("--confirm-margin", type=float, default=CONFIRM_MARGIN,
                        help="confirm readings from this far under the target on (the curve's fixed episodes "
                             "can read a population low for a whole run)")
    parser.add_argument("--eval-every", type=int, default=100_000, help="steps per agent between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=200, help="episodes per ordered pair")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--rounds", default="sequential", choices=["sequential", "parallel"],
                        help="sequential: the agents take turns in this process; parallel: synchronous rounds, "
                             "one Ray actor (one CPU) per agent")
    parser.add_argument("--log-path", default=None, help="run folder (default logs/time_to_solve/<run>)")
    parser.add_argument("--out", default=None, help="CSV path of the curve")
    parser.add_argument("--max-wall-s", type=float, default=None,
                        help="also stop after this many training seconds, counted over every continuation")
    parser.add_argument("-i", "--trained-agent", default=None,
                        help="a population folder (agent_<i>.zip + population.yml) to go on from, copied into "
                             "--log-path when that holds no population yet")
    return parser


def _spec(args):
    from sb3_foraging.envs.registration import game_name
    from sb3_foraging.suite.settings import RunSpec, Setting
    from sb3_foraging.utils.hyperparams import parse_key_values

    game = game_name(args.env)
    n = args.population_size
    per_agent = int(args.budget) // n
    if n < 1 or per_agent < 1:
        raise ValueError(f"--budget {args.budget:g} with --population-size {n} leaves no env steps per agent")
    if args.confirm_episodes < 0:
        raise ValueError(f"--confirm-episodes {args.confirm_episodes} must be >= 0 (0: no confirmation)")
    if not 0 <= args.confirm_margin < 1:
        raise ValueError(f"--confirm-margin {args.confirm_margin:g} must be in [0, 1)")
    name = f"{game}-P{n}-{NETWORKS[args.network]}-{REGIMES[args.regime]}"
    setting = Setting(name=name, game=game, env_id=args.env, n_agents=n, network=args.network, regime=args.regime,
                      variant=None, seeds=(args.seed,), budget=per_agent, eval_every=args.eval_every,
                      eval_episodes=args.eval_episodes, checkpoint_every=args.eval_every, stop_cross_sr=args.target,
                      confirm_episodes=args.confirm_episodes, confirm_margin=args.confirm_margin,
                      hyperparams=parse_key_values(args.hyperparams, "--hyperparams"),
                      env_kwargs=parse_key_values(args.env_kwargs, "--env-kwargs"), conf_entry=args.conf_entry,
                      rounds=args.rounds)
    return RunSpec(setting, args.seed)


def _adopt(population: str, folder: str) -> None:
    """Start ``folder`` from a population folder of ``train.py`` (or an older time_to_solve run)."""
    from sb3_foraging.utils.run_folder import PopulationManifest

    target = os.path.join(folder, "population")
    if os.path.isdir(target):
        return
    manifest = PopulationManifest.load(population)  # a clear error if it is not a population folder
    os.makedirs(folder, exist_ok=True)
    shutil.copytree(population, target + ".new", ignore=shutil.ignore_patterns("*.csv", "checkpoints", "*.tfevents*"))
    os.replace(target + ".new", target)
    print(f"Going on from {population} ({sum(manifest.steps_per_agent)} env steps)")


def main(argv=None) -> list:
    parser = build_parser()
    args = parser.parse_args(argv)
    from sb3_foraging.population.turn_callbacks import reaches_target
    from sb3_foraging.suite.runner import read_curve, run_setting, trained_steps
    from sb3_foraging.utils.cli import set_num_threads
    from sb3_foraging.utils.machine import machine_description
    from sb3_foraging.utils.signals import install_stop_handlers, stop_exit_status

    set_num_threads(args.threads, parser)
    if args.rounds == "parallel" and args.threads != 1:
        parser.error(f"--threads {args.threads}: parallel rounds run one torch thread per agent, each on a CPU "
                     "of its own; leave --threads out")
    try:
        spec = _spec(args)
    except ValueError as exc:
        parser.error(str(exc))
    tag = f"{args.env}_N{args.population_size}_{args.regime}_seed{args.seed}"
    folder = args.log_path or os.path.join("logs", "time_to_solve", tag)
    out = args.out or os.path.join(HERE, "results", f"time_to_solve_{tag}.csv")
    if args.trained_agent:
        _adopt(args.trained_agent, folder)
    if os.path.isfile(out) and trained_steps(folder) is None:  # a new run would write over that curve
        parser.error(f"{out} holds the curve of another run and {folder} has no population to go on from: "
                     "pass --out for this run's curve (or --log-path of the run that curve belongs to)")
    install_stop_handlers()
    print(f"{spec.setting.name} ({args.env}), seed {args.seed}: budget {int(args.budget)} env steps, "
          f"target Cross-SR {args.target}; run folder {folder}")
    threads = "1 torch thread per agent (parallel rounds)" if args.rounds == "parallel" else f"{args.threads} torch thread(s)"
    print(f"on {machine_description()}, {threads}", flush=True)
    try:
        row = run_setting(spec, folder, hyperparams_file=args.conf_file, device=args.device, threads=args.threads,
                          max_wall_s=args.max_wall_s, evaluate=False, curve_path=out, log=print)
    except KeyboardInterrupt as exc:
        print(f"Stopped; the population is saved in {folder}: the same command goes on from there", flush=True)
        sys.exit(stop_exit_status(exc))
    except ValueError as exc:
        parser.error(str(exc))
    rows = read_curve(out)
    solved = [r for r in rows if reaches_target(r, args.target)]
    if solved:
        confirm = solved[0].get("confirm_cross_sr")
        print(f"Solved: Cross-SR {solved[0]['cross_sr']:.3f}"
              + ("" if confirm is None else f" (confirmed: {confirm:.3f} on {args.confirm_episodes} episodes per pair)")
              + f" at {solved[0]['total_env_steps']} env steps, {solved[0]['wall_s']:.0f} s")
    elif rows:
        best = max(rows, key=lambda r: float(r["cross_sr"]))
        print(f"Not solved within {row['env_steps']} env steps ({row['wall_s']:.0f} s of training); "
              f"best Cross-SR {best['cross_sr']:.3f} at {best['total_env_steps']} env steps")
    if rows and rows[0]["total_env_steps"] > 0:  # a branch (-i): its own cost is what came after its first row
        print(f"This curve took over at {rows[0]['total_env_steps']} env steps and {rows[0]['wall_s']:.0f} s "
              f"(the source's); since then {rows[-1]['total_env_steps'] - rows[0]['total_env_steps']} env steps, "
              f"{rows[-1]['wall_s'] - rows[0]['wall_s']:.0f} s")
    print(f"Curve written to {out}")
    return rows


if __name__ == "__main__":
    main()
