#!/usr/bin/env python
"""Train a population of RecurrentPPO agents on a Foraging Game, rl-baselines3-zoo style.

    python scripts/train.py --algo rppo --env ScoreG-v0
    python scripts/train.py --algo rppo --env ScoreG-v0 --population-size 3 --regime xp --network fc \
        -n 2000000 --seed 0 -params learning_rate:lin_1e-3 n_steps:64 --env-kwargs max_steps:20 -tb tb/
    python scripts/train.py --algo rppo --env ScoreG-v0 -i logs/rppo/ScoreG-v0_1     # continue a population

Writes ``<log-folder>/<algo>/<env>_<n>/`` (next free n): ``agent_<i>.zip``, ``population.yml``,
``args.yml``, ``config.yml``, ``agent_<i>.monitor.csv``, ``agent_<i>.progress.csv``,
``evaluations.csv``, ``final_evaluation.yml`` (layout: ``sb3_foraging.population.experiment``).
``-n`` counts env steps **per agent**. Ctrl-C (or ``kill -INT``, also of a run started as a
background job, which inherits SIGINT ignored) saves the population and exits cleanly.

Progress: in a terminal a bar over the population's env steps (``-P`` forces it, ``--no-progress``
turns it off); every evaluation prints one line (Cross-SR, Self-SR, env steps/s, ETA) and a
one-line language summary (speaker MI, listener sensitivity, outcome shares; ``diag/*`` in the
progress CSVs and TensorBoard, see ``sb3_foraging.population.diagnostics``). ``--verbose 0``
prints nothing.

This file only parses flags; the run itself is library code (:mod:`sb3_foraging.population.experiment`)
that an Optuna objective calls too (``-optimize``, :mod:`sb3_foraging.tuning`).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from typing import Optional, Sequence

import sb3_foraging  # noqa: F401  (registers the env ids)
from sb3_foraging.envs.registration import ENV_IDS, game_name
from sb3_foraging.population.experiment import ALGOS, ExperimentConfig, load_entry, make_plan, run_experiment
from sb3_foraging.population.networks import NETWORKS
from sb3_foraging.population.sampling import REGIMES
from sb3_foraging.tuning.cli import add_optimize_args
from sb3_foraging.utils.hyperparams import parse_key_values
from sb3_foraging.utils.run_folder import next_run_folder
from sb3_foraging.utils.signals import install_sigint_handler


def build_parser() -> argparse.ArgumentParser:
    """The zoo-style flags (``-optimize`` flags are added by :mod:`sb3_foraging.tuning.cli`)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", type=str, default="rppo", choices=sorted(ALGOS), help="RL algorithm (ppo_lstm = rppo)")
    p.add_argument("--env", type=str, default="ScoreG-v0", help=f"Environment id, one of {sorted(ENV_IDS)}")
    p.add_argument("--population-size", type=int, default=3, help="Number of agents N (default 3)")
    p.add_argument("--regime", type=str, default="xp", choices=list(REGIMES),
                   help="xp: partners are other agents; xpsp: the learner's own snapshot too")
    p.add_argument("--network", type=str, default="fc", choices=list(NETWORKS), help="Social network")
    p.add_argument("--network-seed", type=int, default=None, help="Seed of the ws network (default: --seed)")
    p.add_argument("-n", "--n-timesteps", type=int, default=-1,
                   help="Env steps PER AGENT (default: the YAML n_timesteps; with -i: additional steps)")
    p.add_argument("--seed", type=int, default=-1, help="Random seed (-1: draw one and record it)")
    p.add_argument("-f", "--log-folder", type=str, default="logs", help="Log folder")
    p.add_argument("-params", "--hyperparams", type=str, nargs="+", default=None, metavar="KEY:VALUE",
                   help="Overwrite hyperparameters, e.g. learning_rate:lin_1e-3 n_steps:64")
    p.add_argument("--env-kwargs", type=str, nargs="+", default=None, metavar="KEY:VALUE",
                   help="Game keyword arguments, e.g. max_steps:20 vocab_size:8")
    p.add_argument("-conf", "--conf-file", type=str, default=None,
                   help="Hyperparameter YAML (default hyperparams/<algo>.yml)")
    p.add_argument("--conf-entry", type=str, default=None,
                   help="Entry of the YAML to use (default: the env id; e.g. ScoreG-v0-paper)")
    p.add_argument("-tb", "--tensorboard-log", type=str, default="", help="TensorBoard log dir")
    p.add_argument("-P", "--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="Progress bar over the population's env steps (default: on when stdout is a terminal "
                        "and --verbose >= 1; -P forces it, also with --verbose 0)")
    p.add_argument("--eval-freq", type=int, default=100_000,
                   help="Evaluate Cross-SR on test scores every n steps per agent (-1: never)")
    p.add_argument("--eval-episodes", type=int, default=100, help="Evaluation episodes per ordered pair")
    p.add_argument("--eval-seed", type=int, default=None, help="Seed of the evaluation episodes")
    p.add_argument("--save-freq", type=int, default=-1, help="Checkpoint the population every n steps per agent")
    p.add_argument("--num-threads", type=int, default=-1, help="torch threads (-1: leave torch's default)")
    p.add_argument("-i", "--trained-agent", type=str, default="", help="Population folder to continue training")
    p.add_argument("--turn-steps", type=int, default=None,
                   help="Env steps per agent per turn (default: one rollout, n_steps * n_envs)")
    p.add_argument("--max-steps-schedule", type=str, default=None, metavar="SPEC",
                   help="T_max curriculum over the budget, e.g. '30->10@0.5' (30, then 10 from half of the budget) "
                        "or '30->10@0.2:0.8' (linear ramp); evaluations use the final value. Default: the YAML "
                        "key max_steps_schedule, if any (sb3_foraging.population.curriculum)")
    p.add_argument("--no-diagnostics", action="store_true", default=False,
                   help="Do not log the per-turn language diagnostics (diag/* keys, one-line summary per eval)")
    p.add_argument("--verbose", type=int, default=1,
                   help="0: quiet, 1: info (one line per evaluation: Cross-SR, Self-SR, env steps/s, ETA), "
                        "2: per-update tables")
    p.add_argument("--device", type=str, default="auto", help="PyTorch device (cpu, cuda, auto)")
    add_optimize_args(p)
    return p


def show_progress(args: argparse.Namespace, stream=None) -> bool:
    """``-P`` / ``--no-progress`` if given, else on when ``stream`` (stdout) is a terminal and
    ``--verbose`` is at least 1 (SB3 / rl-zoo users expect a bar in an interactive run)."""
    if args.progress is not None:
        return bool(args.progress)
    stream = sys.stdout if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    return bool(args.verbose >= 1 and isatty is not None and isatty())


def config_from_args(args: argparse.Namespace, log_path: Optional[str]) -> ExperimentConfig:
    """The :class:`ExperimentConfig` the flags describe (checked by :func:`make_plan`)."""
    conf_file = args.conf_file
    if conf_file is None and args.trained_agent and os.path.isfile(os.path.join(args.trained_agent, "config.yml")):
        conf_file = os.path.join(args.trained_agent, "config.yml")  # continue with the saved hyperparameters
    entry, where = load_entry(args.env, conf_file, args.conf_entry, args.algo)
    entry.update(parse_key_values(args.hyperparams, "--hyperparams"))
    return ExperimentConfig(
        env_id=args.env,
        algo=args.algo,
        hyperparams=entry,
        hyperparams_source=where,
        population_size=args.population_size,
        regime=args.regime,
        network=args.network,
        network_seed=args.network_seed,
        seed=None if args.seed is None or args.seed < 0 else args.seed,
        n_timesteps=None if args.n_timesteps is None or args.n_timesteps <= 0 else args.n_timesteps,
        env_kwargs=parse_key_values(args.env_kwargs, "--env-kwargs"),
        turn_timesteps=args.turn_steps,
        device=args.device,
        verbose=args.verbose,
        log_path=log_path,
        tensorboard_log=args.tensorboard_log or None,
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        eval_seed=args.eval_seed,
        save_freq=args.save_freq,
        progress=show_progress(args),
        trained_agent=args.trained_agent or None,
        max_steps_schedule=args.max_steps_schedule,
        diagnostics=not args.no_diagnostics,
    )


def _optimize(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``-optimize``: an Optuna sweep whose trials are population runs."""
    from sb3_foraging.population.experiment import make_train_fn
    from sb3_foraging.tuning.cli import optimize_from_args, sweep_seed

    args.seed = sweep_seed(args.seed, verbose=args.verbose)
    try:
        cfg = dataclasses.replace(config_from_args(args, log_path=None), verbose=max(0, args.verbose - 1))
        make_plan(cfg)
        optimize_from_args(args, make_train_fn(cfg), base_hyperparams=cfg.hyperparams, verbose=args.verbose)
    except ValueError as exc:
        parser.error(str(exc))
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    install_sigint_handler()  # Ctrl-C saves the population also when started as a background job
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        game_name(args.env)
    except ValueError as exc:
        parser.error(str(exc))
    if args.num_threads > 0:
        import torch

        torch.set_num_threads(args.num_threads)
    if getattr(args, "optimize_hyperparameters", False):
        return _optimize(args, parser)

    log_path = next_run_folder(args.log_folder, args.algo, args.env)
    try:
        cfg = config_from_args(args, log_path)
        if getattr(args, "trial_id", None) is not None:
            from sb3_foraging.tuning.cli import replay_from_args

            cfg = dataclasses.replace(cfg, hyperparams=replay_from_args(args, cfg.hyperparams))
        plan = make_plan(cfg)
    except ValueError as exc:
        parser.error(str(exc))
    result = run_experiment(plan, record_args=vars(args))
    if args.verbose:
        print(f"Saved the population to {log_path}" + (" (interrupted)" if result.interrupted else ""), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
