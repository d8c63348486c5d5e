"""Train a population of RecurrentPPO agents on a Foraging Game, rl-baselines3-zoo style.

    python scripts/train.py --algo rppo --env ScoreG-v0
    python scripts/train.py --algo rppo --env ScoreG-v0 --population-size 3 --regime xp --network fc \
        -n 2000000 --seed 0 -params learning_rate:lin_1e-3 n_steps:64 --env-kwargs max_steps:20 -tb tb/
    python scripts/train.py --algo rppo --env ScoreG-v0 -i logs/rppo/ScoreG-v0_1     # continue a population

(``sb3f-train`` and ``python -m sb3_foraging.cli.train`` are the same program.) Writes
``<log-folder>/<algo>/<env>_<n>/`` (next free n): ``agent_<i>.zip``, ``population.yml``,
``args.yml``, ``config.yml``, ``agent_<i>.progress.csv`` (``agent_<i>.monitor.csv`` with ``--monitor``),
``evaluations.csv``, ``best/`` (the best population by Cross-SR so far), ``final_evaluation.yml``
(layout: ``sb3_foraging.population.experiment``). ``-n`` counts env steps **per agent**, rounded
up to whole rollouts (``n_steps * n_envs``), and the recorded budget is the one trained. Ctrl-C,
``kill -INT`` (also of a run started as a background job, which inherits SIGINT ignored) and
SIGTERM (``timeout``, SLURM) save the population, then exit with status 130 (SIGINT) or 143
(SIGTERM). ``-i`` continues a saved population into a new folder: its size, regime, network and
seed are the saved run's (a different value given is an error).

Progress: in a terminal a bar over the population's env steps (``-P`` forces it, ``--no-progress``
turns it off); every evaluation prints one line (Cross-SR, Self-SR, IC, the language summary:
speaker MI, listener sensitivity, outcome shares; env steps/s, ETA; ``diag/*`` in the progress CSVs
and TensorBoard, see ``sb3_foraging.population.diagnostics``). ``--verbose 0`` prints nothing.
torch runs one thread per population unless ``--num-threads`` asks for more.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from typing import Optional, Sequence

from sb3_foraging.utils.cli import (ArgumentParser, add_num_threads_arg, device_arg, print_error, set_num_threads,
                                    step_count)
from sb3_foraging.utils.signals import install_stop_handlers, stop_exit_status

__all__ = ["build_parser", "config_from_args", "main", "resolve_run_flags", "show_progress"]

#: what a new population gets when the flag is not given (a continued run keeps its own)
NEW_RUN_DEFAULTS = {"population_size": 3, "regime": "xp", "network": "fc"}

#: flags a continued run cannot change: (argument, manifest field, flag)
RESUME_FIXED = (
    ("population_size", "n_agents", "--population-size"),
    ("regime", "regime", "--regime"),
    ("network", "network", "--network"),
    ("network_seed", "network_seed", "--network-seed"),
    ("seed", "seed", "--seed"),
)


def build_parser() -> argparse.ArgumentParser:
    """The zoo-style flags (``-optimize`` flags are added by :mod:`sb3_foraging.tuning.cli`)."""
    from sb3_foraging.envs.registration import ENV_IDS
    from sb3_foraging.population.networks import NETWORKS
    from sb3_foraging.population.sampling import REGIMES
    from sb3_foraging.tuning.cli import add_optimize_args
    from sb3_foraging.utils.hyperparams import ALGOS

    p = ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", type=str, default="rppo", choices=sorted(ALGOS), help="RL algorithm (ppo_lstm = rppo)")
    p.add_argument("--env", type=str, default="ScoreG-v0", help=f"Environment id, one of {sorted(ENV_IDS)}")
    p.add_argument("--population-size", type=int, default=None,
                   help="Number of agents N (default 3; with -i: the saved run's)")
    p.add_argument("--regime", type=str, default=None, choices=list(REGIMES),
                   help="xp: partners are other agents; xpsp: the learner's own snapshot too (default xp)")
    p.add_argument("--network", type=str, default=None, choices=list(NETWORKS), help="Social network (default fc)")
    p.add_argument("--network-seed", type=int, default=None, help="Seed of the ws network (default: --seed)")
    p.add_argument("-n", "--n-timesteps", type=step_count, default=None,
                   help="Env steps PER AGENT, >= 1 (2e5 or 200000), rounded up to whole rollouts (default: the YAML "
                        "n_timesteps; with -i: the rest of the saved run's budget, and -n that many more)")
    p.add_argument("--seed", type=int, default=None,
                   help="Random seed (default or -1: draw one and record it; with -i: the saved run's)")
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
                   help="Evaluate Cross-SR on test scores every n steps per agent and keep the best population "
                        "in <run>/best/ (-1: never)")
    p.add_argument("--eval-episodes", type=int, default=100, help="Evaluation episodes per ordered pair")
    p.add_argument("--eval-seed", type=int, default=None, help="Seed of the evaluation episodes")
    p.add_argument("--save-freq", type=int, default=-1, help="Checkpoint the population every n steps per agent")
    add_num_threads_arg(p)
    p.add_argument("-i", "--trained-agent", type=str, default="", help="Population folder to continue training")
    p.add_argument("--turn-steps", type=int, default=None,
                   help="Env steps per agent per turn (default: one rollout, n_steps * n_envs)")
    p.add_argument("--rounds", type=str, default="sequential", choices=["sequential", "parallel"],
                   help="sequential: the agents take turns in this process; parallel: synchronous rounds, one Ray "
                        "actor (one CPU) per agent, all collecting against the round's snapshots, then all updating "
                        "(sb3_foraging.distributed.rounds)")
    p.add_argument("--max-steps-schedule", type=str, default=None, metavar="SPEC",
                   help="T_max curriculum over the budget, e.g. '30->10@0.5' (30, then 10 from half of the budget) "
                        "or '30->10@0.2:0.8' (linear ramp); evaluations use the final value. Default: the YAML "
                        "key max_steps_schedule, if any (sb3_foraging.population.curriculum)")
    p.add_argument("--no-diagnostics", action="store_true", default=False,
                   help="Do not log the per-turn language diagnostics (diag/* keys, language part of the eval line)")
    p.add_argument("--monitor", action="store_true", default=False,
                   help="Write the per-episode monitor CSVs agent_<i>.monitor.csv (~100 MB per agent in a full run)")
    p.add_argument("--verbose", type=int, default=1,
                   help="0: quiet, 1: info (one line per evaluation: Cross-SR, Self-SR, language, env steps/s, ETA), "
                        "2: per-update tables")
    p.add_argument("--device", type=device_arg, default="auto", help="PyTorch device (cpu, cuda, auto)")
    add_optimize_args(p)
    p.add_argument("--search-space", type=str, default="default", metavar="NAME",
                   help="What -optimize samples (sb3_foraging.tuning.space.SEARCH_SPACES): 'default' (wide), "
                        "'speaker' (the probe study's narrow space) or 'language' (the full game's time-to-language "
                        "knobs, with the token-exploration anneal)")
    return p


def show_progress(args: argparse.Namespace, stream=None) -> bool:
    """``-P`` / ``--no-progress`` if given, else on when ``stream`` (stdout) is a terminal and
    ``--verbose`` is at least 1 (SB3 / rl-zoo users expect a bar in an interactive run)."""
    if args.progress is not None:
        return bool(args.progress)
    stream = sys.stdout if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    return bool(args.verbose >= 1 and isatty is not None and isatty())


def check_flags(args: argparse.Namespace) -> None:
    """Flag values that are wrong whatever the run (``ValueError`` naming the value)."""
    if args.n_timesteps is not None and args.n_timesteps < 1:
        raise ValueError(f"-n/--n-timesteps must be >= 1 env steps per agent, got {args.n_timesteps} "
                         "(leave it out for the YAML budget)")
    if args.seed is not None and args.seed < -1:
        raise ValueError(f"--seed must be >= 0 (or -1: draw one), got {args.seed}")
    if args.rounds == "parallel" and args.num_threads not in (None, 1):
        raise ValueError(f"--num-threads {args.num_threads}: parallel rounds run one torch thread per agent, each "
                         "on a CPU of its own; leave --num-threads out")
    if getattr(args, "optimize_hyperparameters", False):
        if getattr(args, "trial_id", None) is not None:
            raise ValueError(f"--trial-id {args.trial_id} replays a stored trial in a training run; leave out -optimize")
        if args.rounds == "parallel" and (getattr(args, "n_jobs", 1) or 1) > 1:
            raise ValueError(f"--n-jobs {args.n_jobs}: with --rounds parallel each trial holds one CPU per agent; "
                             "run one trial at a time (--n-jobs 1), or several workers on one --storage")


def resolve_run_flags(args: argparse.Namespace) -> None:
    """Fill the run's population flags into ``args`` (so that ``args.yml`` records what ran).

    A new run takes :data:`NEW_RUN_DEFAULTS` for the flags not given. A continued run (``-i``)
    takes the saved run's size, regime, network and seeds; a flag given with another value is a
    ``ValueError`` naming both, since the saved agents cannot become another population.
    """
    if args.seed is not None and args.seed < 0:
        args.seed = None  # -1: draw one
    if not args.trained_agent:
        for name, value in NEW_RUN_DEFAULTS.items():
            if getattr(args, name) is None:
                setattr(args, name, value)
        return
    from sb3_foraging.utils.run_folder import PopulationManifest

    saved = PopulationManifest.load(args.trained_agent)
    if saved.env_id and args.env != saved.env_id:
        raise ValueError(f"--env {args.env} clashes with the continued run {args.trained_agent!r}, which is a "
                         f"{saved.env_id} run: pass --env {saved.env_id} (or train a new run)")
    for name, field, flag in RESUME_FIXED:
        given, kept = getattr(args, name), getattr(saved, field)
        if name == "network_seed" and kept is None:
            kept = saved.seed
        if given is not None and kept is not None and given != kept:
            raise ValueError(f"{flag} {given} clashes with the continued run {args.trained_agent!r}, which has "
                             f"{field}={kept}: a continued population keeps it (leave {flag} out, or train a new run)")
        setattr(args, name, kept if kept is not None else given)


def config_from_args(args: argparse.Namespace, log_path: Optional[str]):
    """The :class:`ExperimentConfig` the flags describe (checked by ``make_plan``)."""
    from sb3_foraging.population.experiment import ExperimentConfig, load_entry
    from sb3_foraging.utils.hyperparams import parse_key_values

    conf_file = args.conf_file
    if conf_file is None and args.trained_agent and os.path.isfile(os.path.join(args.trained_agent, "config.yml")):
        conf_file = os.path.join(args.trained_agent, "config.yml")  # continue with the saved hyperparameters
    entry, where = load_entry(args.env, conf_file, args.conf_entry, args.algo)
    entry.update(parse_key_values(args.hyperparams, "--hyperparams"))
    defaults = {name: NEW_RUN_DEFAULTS[name] if getattr(args, name) is None else getattr(args, name)
                for name in NEW_RUN_DEFAULTS}
    return ExperimentConfig(
        env_id=args.env,
        algo=args.algo,
        hyperparams=entry,
        hyperparams_source=where,
        population_size=defaults["population_size"],
        regime=defaults["regime"],
        network=defaults["network"],
        network_seed=args.network_seed,
        seed=None if args.seed is None or args.seed < 0 else args.seed,
        n_timesteps=args.n_timesteps,
        env_kwargs=parse_key_values(args.env_kwargs, "--env-kwargs"),
        turn_timesteps=args.turn_steps,
        rounds=args.rounds,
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
        monitor=args.monitor,
    )


def recorded_args(args: argparse.Namespace, plan) -> dict:
    """``args.yml``: the flags with the values that ran (seed, population, budget per agent)."""
    done = max(plan.resume.steps_per_agent) if plan.resume is not None else 0
    return {**vars(args), "population_size": plan.n_agents, "regime": plan.regime, "network": plan.network,
            "seed": plan.seed, "n_timesteps": plan.total_timesteps_per_agent - done}


def _optimize(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``-optimize``: an Optuna sweep whose trials are population runs; returns the exit status."""
    from sb3_foraging.population.experiment import make_plan, make_train_fn
    from sb3_foraging.tuning.cli import optimize_from_args, sweep_seed
    from sb3_foraging.tuning.space import search_space, space_for_run, space_holding
    from sb3_foraging.tuning.study import AllTrialsFailedError
    from sb3_foraging.utils.hyperparams import parse_key_values

    args.seed = sweep_seed(args.seed)
    try:
        cfg = dataclasses.replace(config_from_args(args, log_path=None), verbose=max(0, args.verbose - 1))
        make_plan(cfg)
        # -params keys the space samples are held at their values (else every trial would draw its own)
        space = space_holding(space_for_run(search_space(args.search_space), args.rounds, args.turn_steps),
                              parse_key_values(args.hyperparams, "--hyperparams"), cfg.hyperparams.get("n_envs", 1))
        result = optimize_from_args(args, make_train_fn(cfg), base_hyperparams=cfg.hyperparams,
                                    space=space, verbose=args.verbose)
    except ValueError as exc:
        parser.error(str(exc))
    except AllTrialsFailedError as exc:  # the report's trials.csv says why, per trial
        print_error(parser.prog, exc)
        return 1
    return result.exit_status


def _say_stopped(exc: KeyboardInterrupt, log_path: str, verbose: int) -> None:
    from sb3_foraging.utils.run_folder import MANIFEST_NAME

    if not verbose:
        return
    what = "SIGTERM" if stop_exit_status(exc) == 143 else "Ctrl-C / SIGINT"
    if os.path.isfile(os.path.join(log_path, MANIFEST_NAME)):
        print(f"Stopped by {what}: saved the population to {log_path} (interrupted; continue it with "
              f"-i {log_path})", flush=True)
    else:
        print(f"Stopped by {what} before anything was trained", flush=True)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Parse the flags, train (or sweep); returns the exit status (130 / 143 when stopped)."""
    install_stop_handlers()  # Ctrl-C and SIGTERM save the population, also in a background job
    parser = build_parser()
    args = parser.parse_args(argv)
    from sb3_foraging.envs.registration import game_name

    try:
        game_name(args.env)
        check_flags(args)
        resolve_run_flags(args)
    except ValueError as exc:
        parser.error(str(exc))
    set_num_threads(args.num_threads, parser)
    try:
        if getattr(args, "optimize_hyperparameters", False):
            return _optimize(args, parser)
        return _train(args, parser)
    except KeyboardInterrupt as exc:  # a stop before or after the part that saves
        return stop_exit_status(exc)


def _train(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from sb3_foraging.utils.run_folder import claim_run_folder, release_run_folder

    log_path = claim_run_folder(args.log_folder, args.algo, args.env)
    try:
        return _train_into(args, parser, log_path)
    finally:  # a bad flag, a crash or a stop before anything was logged: no empty run left behind
        release_run_folder(log_path)  # a folder with a population or logged rows is kept


def _train_into(args: argparse.Namespace, parser: argparse.ArgumentParser, log_path: str) -> int:
    from sb3_foraging.population.experiment import make_plan, run_experiment

    try:
        cfg = config_from_args(args, log_path)
        if getattr(args, "trial_id", None) is not None:
            from sb3_foraging.tuning.cli import replay_from_args

            cfg = dataclasses.replace(cfg, hyperparams=replay_from_args(args, cfg.hyperparams))
        plan = make_plan(cfg)
    except ValueError as exc:
        parser.error(str(exc))
    record = recorded_args(args, plan)
    if args.verbose and args.n_timesteps is not None and record["n_timesteps"] != args.n_timesteps:
        print(f"-n {args.n_timesteps} rounded up to whole rollouts: {record['n_timesteps']} env steps per agent",
              flush=True)
    try:
        run_experiment(plan, record_args=record, catch_interrupt=False)
    except KeyboardInterrupt as exc:
        _say_stopped(exc, log_path, args.verbose)
        return stop_exit_status(exc)
    if args.verbose:
        print(f"Saved the population to {log_path}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
