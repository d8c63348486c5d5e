"""Glue between ``scripts/train.py`` (rl-zoo style flags) and the tuning library, plus a worker.

``train.py`` calls :func:`add_optimize_args` on its parser, then either
:func:`replay_from_args` (``--trial-id``: hyperparameters of a stored trial, then a normal
training run) or :func:`optimize_from_args` (``-optimize``: run the sweep, write the report).

The bare sweep worker for any ``TrainFn`` is :mod:`sb3_foraging.tuning.worker`.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass
from typing import Any, Mapping, Optional, Sequence

import optuna

from sb3_foraging.tuning.objective import OBJECTIVES, TrainFn, make_objective, queue_resumptions
from sb3_foraging.tuning.report import replay_trial, write_report
from sb3_foraging.tuning.space import DEFAULT_RPPO_SPACE, RppoSearchSpace, space_from_json, space_to_json
from sb3_foraging.utils.seeding import draw_seed
from sb3_foraging.utils.signals import stop_exit_status
from sb3_foraging.tuning.study import (
    PRUNERS,
    AllTrialsFailedError,
    SAMPLERS,
    create_study,
    describe_storage,
    make_pruner,
    make_sampler,
    make_storage,
    run_study,
    storage_file,
)

__all__ = ["add_optimize_args", "optimize_from_args", "replay_from_args", "OptimizeResult",
           "default_study_name", "sweep_seed"]

DEFAULT_N_EVALUATIONS = 10


def add_optimize_args(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the zoo's hyperparameter-optimisation flags (skipping any the parser already has)."""
    have = set(parser._option_string_actions)  # noqa: SLF001 - argparse has no public lookup

    def add(*flags: str, **kwargs: Any) -> None:
        flags = tuple(f for f in flags if f not in have)
        if flags:
            parser.add_argument(*flags, **kwargs)

    add("-optimize", "--optimize-hyperparameters", action="store_true", default=False,
        dest="optimize_hyperparameters", help="Run an Optuna hyperparameter sweep")
    add("--n-trials", type=int, default=20, help="Trials this worker runs (default 20)")
    add("--max-total-trials", type=int, default=None,
        help="Cap on trials of the study across all workers (complete + pruned + running)")
    add("--n-jobs", type=int, default=1, help="Parallel trials in this process (threads)")
    add("--sampler", type=str, default="tpe", choices=list(SAMPLERS), help="Optuna sampler")
    add("--pruner", type=str, default="median", choices=list(PRUNERS), help="Optuna pruner")
    add("--n-startup-trials", type=int, default=10,
        help="Random trials before TPE/CMA-ES, and trials before the median pruner acts")
    add("--n-evaluations", type=int, default=None,
        help=f"Evaluations per trial, evenly spaced over its budget (default {DEFAULT_N_EVALUATIONS})")
    add("--objective", type=str, default="cross_sr", choices=list(OBJECTIVES),
        help="What a trial maximises: population Cross-SR on the training scores, or mean return")
    add("--storage", type=str, default=None,
        help="Study storage: none = in-memory, PATH.log = journal file, or a database URL "
             "(sqlite:///study.db, postgresql://user:pw@host:5432/db)")
    add("--study-name", type=str, default=None,
        help="Study name (default '<algo>_<env>' when a storage is given)")
    add("--trial-id", type=int, default=None,
        help="Train with the hyperparameters of this trial number of the stored study")
    add("--optimization-log-path", type=str, default=None,
        help="Per-trial folders (trial_<n>/) for the training runs of a sweep")
    add("--no-optim-plots", action="store_true", default=False,
        help="Do not write the optimisation plots")
    return parser


def sweep_seed(seed: Optional[int]) -> int:
    """``seed`` when given (``>= 0``), else a drawn one (the sampler's and every trial's).
    :func:`optimize_from_args` prints it once the study is open, so that the sweep can be repeated
    (rl-zoo draws and reports a seed too) and a refused storage prints no seed first."""
    if seed is not None and seed >= 0:
        return int(seed)
    return draw_seed()


def default_study_name(args: argparse.Namespace) -> Optional[str]:
    """``--study-name``, else ``<algo>_<env>`` for a persistent storage (so reruns resume)."""
    name = getattr(args, "study_name", None)
    if name:
        return name
    if getattr(args, "storage", None):
        return f"{getattr(args, 'algo', 'rppo')}_{getattr(args, 'env', 'env')}"
    return None


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.+" else "_" for c in name)


@dataclass
class OptimizeResult:
    """What a sweep left behind."""

    study: optuna.Study
    log_dir: str
    report: dict
    best_hyperparams: Optional[dict]
    interrupted: bool = False
    #: the process's exit status: 0, or 130 / 143 when Ctrl-C / SIGTERM stopped the sweep
    exit_status: int = 0


#: the flags that make two sweeps comparable: a stored study records them, and going on with others is refused
SWEEP_FLAGS = ("env", "algo", "conf_file", "conf_entry", "hyperparams", "n_timesteps", "objective", "n_evaluations",
               "population_size", "regime", "network", "network_seed", "rounds", "env_kwargs", "turn_steps",
               "max_steps_schedule", "eval_episodes", "eval_seed", "probe", "steps")


def sweep_signature(args: argparse.Namespace, n_evaluations: int) -> dict:
    """What a trial's value depends on beside its sampled parameters (JSON-safe, for the study)."""
    signature = {}
    for name in SWEEP_FLAGS:
        value = n_evaluations if name == "n_evaluations" else getattr(args, name, None)
        # KEY:VALUE lists compare as sets: the same keys in another order are the same sweep
        signature[name] = sorted(value) if isinstance(value, (list, tuple)) else value
    return signature


def _check_same_sweep(study: optuna.Study, signature: dict) -> None:
    """A stored study goes on only with the flags it was started with (its values would not compare).
    A study in which no trial has started yet takes the flags of the command that runs it."""
    saved = study.user_attrs.get("sweep")
    if saved is None or _nothing_ran(study):
        study.set_user_attr("sweep", signature)
        return
    differ = [f"--{k.replace('_', '-')} {signature.get(k)!r} (the study has {saved.get(k)!r})"
              for k in SWEEP_FLAGS if saved.get(k) != signature.get(k)]
    if differ:
        raise ValueError(f"study {study.study_name!r} was started with other settings: {'; '.join(differ)}; "
                         "go on with the same flags, or name a new study (--study-name)")


def _check_same_space(study: optuna.Study, space: RppoSearchSpace) -> None:
    """A stored study goes on only in the space its trials were drawn from (``--search-space``):
    TPE would model values the new space cannot draw, and the report would mix two sweeps."""
    stored = study.user_attrs.get("space")
    if stored is None or _nothing_ran(study) or space_from_json(stored) == space:
        return
    differ = sorted(k for k, v in space_to_json(space).items() if stored.get(k) != v)
    raise ValueError(f"study {study.study_name!r} was drawn from another search space (it differs in "
                     f"{', '.join(differ)}); go on with the same --search-space, or name a new study (--study-name)")


def _nothing_ran(study: optuna.Study) -> bool:
    """No trial has started (at most the baseline waits in the queue): nothing to compare against."""
    return all(t.state == optuna.trial.TrialState.WAITING for t in study.get_trials(deepcopy=False))


def _validate(args: argparse.Namespace) -> None:
    """Fail on bad flag values before a storage is opened or a trial is started."""
    make_sampler(getattr(args, "sampler", "tpe"), getattr(args, "n_startup_trials", 10))
    make_pruner(getattr(args, "pruner", "median"), getattr(args, "n_startup_trials", 10))
    for name in ("n_trials", "n_jobs", "n_evaluations", "max_total_trials"):
        value = getattr(args, name, None)
        if value is not None and int(value) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {value!r}")
    if getattr(args, "objective", "cross_sr") not in OBJECTIVES:
        raise ValueError(f"--objective must be one of {OBJECTIVES}, got {args.objective!r}")


def optimize_from_args(args: argparse.Namespace, train_fn: TrainFn,
                       base_hyperparams: Mapping[str, Any] | None,
                       log_dir: Optional[str] = None,
                       space: RppoSearchSpace = DEFAULT_RPPO_SPACE,
                       verbose: int = 1, enqueue: Sequence[Mapping[str, Any]] = ()) -> OptimizeResult:
    """Run the sweep the flags describe and write the report (also after Ctrl-C or SIGTERM, which
    stop the running trials at their next turn: each saves its population, if it has a folder,
    and is marked FAIL with the stop as its reason; ``exit_status`` is then 130 / 143).

    ``base_hyperparams`` is the env's entry of ``hyperparams/rppo.yml`` as loaded (before
    ``lin_`` / ``policy_kwargs`` preprocessing); ``train_fn(hyperparams, reporter)`` trains one
    trial (see :mod:`sb3_foraging.tuning.objective`). The report goes to ``log_dir``, by default
    ``<-f>/<algo>/<env>_optuna_<study name>/``. ``enqueue``: parameter sets (the space's names)
    that a new study tries first, e.g. the YAML's own values as the baseline trial.
    """
    _validate(args)
    algo, env_id = getattr(args, "algo", "rppo"), getattr(args, "env", "ScoreG-v0")
    n_evaluations = getattr(args, "n_evaluations", None) or DEFAULT_N_EVALUATIONS
    study_name = default_study_name(args)
    if log_dir is None:
        tag = study_name or time.strftime("%Y%m%d-%H%M%S")
        log_dir = os.path.join(getattr(args, "log_folder", None) or "logs", algo,
                               f"{_safe(env_id)}_optuna_{_safe(tag)}")
    objective = make_objective(base_hyperparams, train_fn, n_evaluations,
                               objective=getattr(args, "objective", "cross_sr"), space=space,
                               optimization_log_path=getattr(args, "optimization_log_path", None))
    study = create_study(getattr(args, "storage", None), study_name, getattr(args, "sampler", "tpe"),
                         getattr(args, "pruner", "median"), getattr(args, "n_startup_trials", 10),
                         n_evaluations, getattr(args, "seed", None))
    _check_same_sweep(study, sweep_signature(args, n_evaluations))
    _check_same_space(study, space)
    if "space" not in study.user_attrs or _nothing_ran(study):  # --trial-id replays a trial in its own space
        study.set_user_attr("space", space_to_json(space))
    trials_path = getattr(args, "optimization_log_path", None)
    if not study.get_trials(deepcopy=False) and trials_path and os.path.isdir(trials_path):
        earlier = sorted(name for name in os.listdir(trials_path) if name.startswith("trial_"))
        if earlier:  # a new study numbers its trials from 0 again: they would land on these
            raise ValueError(f"--optimization-log-path {trials_path!r} holds the trials of another sweep "
                             f"({', '.join(earlier[:3])}{', ...' if len(earlier) > 3 else ''}); use another folder")
    if not study.get_trials(deepcopy=False):  # a resumed or shared study already has its baseline
        for params in enqueue:
            study.enqueue_trial(dict(params))
    resumed = queue_resumptions(study, trials_path) if getattr(train_fn, "resumable", False) else []
    if verbose:
        seed = getattr(args, "seed", None)
        repeat = f"seed {seed} (pass --seed {seed} to repeat this sweep), " if seed is not None and seed >= 0 else ""
        print(f"Optuna study '{study.study_name}' on {describe_storage(getattr(args, 'storage', None))}: "
              f"sampler {getattr(args, 'sampler', 'tpe')}, pruner {getattr(args, 'pruner', 'median')}, "
              f"{n_evaluations} evaluations per trial, "
              f"{repeat}report in {log_dir}")
        for number in resumed:
            print(f"Trial {number} was stopped: a new trial goes on from its saved population "
                  f"({os.path.join(trials_path, f'trial_{number}')})")
    interrupted, exit_status = False, 0
    try:
        run_study(objective, n_trials=getattr(args, "n_trials", None),
                  n_jobs=getattr(args, "n_jobs", 1) or 1, n_evaluations=n_evaluations,
                  max_total_trials=getattr(args, "max_total_trials", None), study=study)
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: the running trials saved and failed
        interrupted, exit_status = True, stop_exit_status(exc)
        print(f"Interrupted ({'SIGTERM' if exit_status == 143 else 'Ctrl-C / SIGINT'}): writing the report "
              "of the trials so far", flush=True)
    except AllTrialsFailedError as exc:  # the report's trials.csv holds each trial's reason
        write_report(study, log_dir, env_id, base_hyperparams, space, plots=False)
        raise AllTrialsFailedError(f"{exc} (every trial's reason: {os.path.join(log_dir, 'trials.csv')})") from None
    report = write_report(study, log_dir, env_id, base_hyperparams, space,
                          plots=not getattr(args, "no_optim_plots", False))
    best = None
    try:
        best_trial = study.best_trial
    except ValueError:
        best_trial = None
    if best_trial is not None:
        best = replay_trial(best_trial, base_hyperparams, space=space)
        if verbose:
            print(f"Best trial {best_trial.number}: value {best_trial.value:.4g}, "
                  f"params {best_trial.params}\nBest hyperparameters: {report['best_hyperparams']}")
    elif verbose:
        print("No trial completed")
    return OptimizeResult(study, log_dir, report, best, interrupted, exit_status)


def replay_from_args(args: argparse.Namespace, base_hyperparams: Mapping[str, Any] | None,
                     space: RppoSearchSpace = DEFAULT_RPPO_SPACE) -> dict:
    """``--trial-id N``: trial N's hyperparameters of the stored study merged over the base."""
    storage = getattr(args, "storage", None)
    if not storage:
        raise ValueError("--trial-id needs --storage (and --study-name) of a stored study")
    stored_file = storage_file(storage)
    if stored_file is not None and not os.path.isfile(stored_file):  # opening it would leave an empty study file
        raise ValueError(f"--storage {storage!r}: no such file {stored_file!r}; --trial-id replays a study stored there")
    storage_obj = make_storage(storage, heartbeat_interval=None)
    study_name = default_study_name(args)
    names = [s.study_name for s in optuna.get_all_study_summaries(storage_obj)]
    if study_name not in names:
        raise ValueError(f"study {study_name!r} not found in {describe_storage(storage)!r} "
                         f"(studies there: {names})")
    study = optuna.load_study(study_name=study_name, storage=storage_obj)
    stored = study.user_attrs.get("space")  # the sweep's own space (held values, no turn length)
    return replay_trial(study, base_hyperparams, trial_id=args.trial_id,
                        space=space_from_json(stored) if stored else space)
