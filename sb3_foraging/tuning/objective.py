"""Optuna objective around a population training run, with evaluation-time pruning.

The training code is plugged in through a small protocol so this module never imports it::

    TrainFn = Callable[[dict, TrialReporter], float | None]

``train_fn(hyperparams, reporter)`` trains a population with the YAML-level ``hyperparams``
(see :mod:`sb3_foraging.tuning.space`), calls ``reporter.report(value, step)`` after each
evaluation (``reporter.due(step, total)`` says when one is scheduled) and returns the final
objective: the population's Cross-SR on fresh episodes of the training scores
(``reporter.objective == "cross_sr"``) or its mean return (``"mean_return"``). ``report`` raises
``optuna.TrialPruned`` when the pruner stops the trial; ``train_fn`` must let it propagate.

A trial stopped by Ctrl-C or SIGTERM saves its population into its trial folder and is marked
FAIL. A ``train_fn`` with ``resumable = True`` can go on from there: the next run of the sweep
queues a trial with the same parameters and ``user_attrs["resumes"]`` set to the stopped trial's
number (:func:`queue_resumptions`); it replays the stopped trial's reports and gets the stopped
folder as ``reporter.resume_from``, so an interrupted trial costs only the turn it was in.

Intermediate values are reported at the *evaluation index* (0, 1, ..., n_evaluations - 1), as
the zoo does: every trial has the same ``n_timesteps`` budget and evaluates at the same budget
fractions, so the pruner compares like with like even when trials sample different rollout
or turn lengths (their exact env-step counts differ).
"""

from __future__ import annotations

import logging
import math
import os
import signal
from typing import Any, Callable, Mapping, Optional

import optuna

from sb3_foraging.tuning.space import DEFAULT_RPPO_SPACE, RppoSearchSpace, sample_rppo_params

__all__ = ["OBJECTIVES", "TrainFn", "TrialReporter", "make_objective", "evaluation_steps", "queue_resumptions",
           "RESUMES_ATTR"]

#: Objective names: population Cross-SR (on the training scores), or mean episode return.
OBJECTIVES = ("cross_sr", "mean_return")
#: User attribute of a trial that goes on from a stopped trial's saved population (its number).
RESUMES_ATTR = "resumes"
#: The file a saved population folder always has (``sb3_foraging.utils.run_folder.MANIFEST_NAME``).
_SAVED_POPULATION = "population.yml"


def evaluation_steps(total_timesteps: int, n_evaluations: int) -> list[int]:
    """``n_evaluations`` evenly spaced evaluation points over the budget, the last at the end."""
    total, n = int(total_timesteps), int(n_evaluations)
    if total < 1:
        raise ValueError(f"total_timesteps must be >= 1, got {total_timesteps!r}")
    if n < 1:
        raise ValueError(f"n_evaluations must be >= 1, got {n_evaluations!r}")
    return [max(1, (total * (k + 1)) // n) for k in range(n)]


class TrialReporter:
    """What a training run sees of its trial: report intermediate values, get pruned.

    Attributes: ``trial`` (the Optuna trial), ``n_evaluations``, ``objective``, ``number``
    (trial number), ``log_dir`` (per-trial folder under ``--optimization-log-path``, or None),
    ``history`` (list of ``(index, step, value)`` reported so far), ``resume_from`` (the saved
    folder of the stopped trial this one goes on from, or None).
    """

    def __init__(self, trial: optuna.Trial, n_evaluations: int, objective: str = "cross_sr",
                 log_dir: Optional[str] = None, resume_from: Optional[str] = None) -> None:
        if int(n_evaluations) < 1:
            raise ValueError(f"n_evaluations must be >= 1, got {n_evaluations!r}")
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
        self.trial = trial
        self.n_evaluations = int(n_evaluations)
        self.objective = objective
        self.log_dir = log_dir
        self.resume_from = resume_from
        self.history: list[tuple[int, Optional[int], float]] = []

    def replay(self, earlier: optuna.trial.FrozenTrial) -> None:
        """Report the evaluations of the stopped trial this one goes on from (no pruning: they
        passed then), so that the curve is whole and the next evaluation point is the next one."""
        step = earlier.user_attrs.get("last_eval_step")
        values = sorted(earlier.intermediate_values.items())
        for k, (index, value) in enumerate(values):
            self.trial.report(float(value), int(index))
            self.history.append((int(index), int(step) if step is not None and k == len(values) - 1 else None,
                                 float(value)))
        if step is not None:
            self.trial.set_user_attr("last_eval_step", int(step))

    @property
    def number(self) -> int:
        return self.trial.number

    @property
    def last_value(self) -> Optional[float]:
        return self.history[-1][2] if self.history else None

    def evaluation_steps(self, total_timesteps: int) -> list[int]:
        """Env-step points (over this trial's budget) at which to evaluate and report."""
        return evaluation_steps(total_timesteps, self.n_evaluations)

    def _index_for(self, step: Optional[int], total_timesteps: Optional[int]) -> int:
        if step is None or total_timesteps is None:
            return len(self.history)
        points = self.evaluation_steps(total_timesteps)
        crossed = sum(1 for p in points if step >= p)
        return max(crossed - 1, 0)

    def due(self, step: int, total_timesteps: int) -> bool:
        """True when ``step`` has reached the next evaluation point not yet reported."""
        points = self.evaluation_steps(total_timesteps)
        done = self.history[-1][0] + 1 if self.history else 0
        return done < len(points) and step >= points[done]

    def report(self, value: float, step: Optional[int] = None,
               total_timesteps: Optional[int] = None) -> None:
        """Report one evaluation; raise ``optuna.TrialPruned`` if the pruner says stop.

        With ``step`` and ``total_timesteps`` the index is that of the latest evaluation point
        reached (several points crossed by one long turn count as one report); otherwise the
        index is the number of reports so far. A non-finite value (a diverged run) prunes.
        """
        value = float(value)
        index = self._index_for(step, total_timesteps)
        if self.history and index <= self.history[-1][0]:
            index = self.history[-1][0] + 1  # never report the same index twice
        if not math.isfinite(value):
            self.trial.set_user_attr("pruned_reason", f"non-finite value {value} at evaluation {index}")
            raise optuna.TrialPruned(f"trial {self.number}: non-finite objective {value}")
        self.history.append((index, None if step is None else int(step), value))
        self.trial.report(value, index)
        if step is not None:
            self.trial.set_user_attr("last_eval_step", int(step))
        if self.trial.should_prune():
            raise optuna.TrialPruned(f"trial {self.number} pruned at evaluation {index} (value {value:.4g})")


TrainFn = Callable[[dict, TrialReporter], Optional[float]]


def _stop_name(exc: BaseException) -> str:
    return "SIGTERM" if getattr(exc, "signum", None) == signal.SIGTERM else "Ctrl-C / SIGINT"


class _StopWithoutTraceback(logging.Filter):
    """Optuna logs a trial stopped by Ctrl-C or SIGTERM as failed, with the traceback of the
    interrupted training: keep its one line, drop the traceback and the "failed with value None"."""

    def __init__(self) -> None:
        super().__init__()
        self._stopped: set[str] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        text = str(record.msg)
        if record.exc_info and isinstance(record.exc_info[1], KeyboardInterrupt):
            record.exc_info, record.exc_text = None, None
            self._stopped.add(text.split(" failed", 1)[0])
            return True
        if text.endswith("failed with value None.") and text.split(" failed", 1)[0] in self._stopped:
            return False
        return True


logging.getLogger("optuna.study._optimize").addFilter(_StopWithoutTraceback())


def make_objective(
    base_hyperparams: Mapping[str, Any] | None,
    train_fn: TrainFn,
    n_evaluations: int,
    objective: str = "cross_sr",
    space: RppoSearchSpace = DEFAULT_RPPO_SPACE,
    sample_fn: Callable[..., dict] = sample_rppo_params,
    optimization_log_path: Optional[str] = None,
) -> Callable[[optuna.Trial], float]:
    """Build ``objective(trial) -> float`` (maximised): sample, train, return the final value.

    ``train_fn`` may return None to mean "the last reported value". A non-finite final value
    prunes the trial. Derived hyperparameters (batch size, turn length, learning rate string)
    are stored as user attributes so ``trials.csv`` shows what was actually trained.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if int(n_evaluations) < 1:
        raise ValueError(f"n_evaluations must be >= 1, got {n_evaluations!r}")
    if not callable(train_fn):
        raise ValueError(f"train_fn must be callable, got {type(train_fn).__name__}")
    base = dict(base_hyperparams or {})

    def _objective(trial: optuna.Trial) -> float:
        hyperparams = sample_fn(trial, base, space) if space is not None else sample_fn(trial, base)
        for key in ("learning_rate", "batch_size", "turn_timesteps"):
            if key in hyperparams:
                trial.set_user_attr(key, hyperparams[key])
        log_dir = None
        if optimization_log_path:
            log_dir = os.path.join(optimization_log_path, f"trial_{trial.number}")
        earlier = _resumed_trial(trial)
        try:
            if log_dir is not None:
                if os.path.isdir(log_dir) and os.listdir(log_dir):  # another sweep's trial: never overwritten
                    raise ValueError(f"trial folder {log_dir!r} already holds a run (of another sweep); "
                                     "use another --optimization-log-path")
                os.makedirs(log_dir, exist_ok=True)
            resume_from = None
            if earlier is not None and optimization_log_path:
                resume_from = os.path.join(optimization_log_path, f"trial_{earlier.number}")
            reporter = TrialReporter(trial, n_evaluations, objective, log_dir, resume_from=resume_from)
            if earlier is not None:
                reporter.replay(earlier)
            value = train_fn(hyperparams, reporter)
        except optuna.TrialPruned:
            raise
        except KeyboardInterrupt as exc:  # Ctrl-C / SIGTERM: Optuna fails the trial and stops the sweep
            trial.set_user_attr("fail_reason", f"stopped by {_stop_name(exc)}")
            raise
        except Exception as exc:  # record why, for trials.csv and run_study's all-failed check
            trial.set_user_attr("fail_reason", f"{type(exc).__name__}: {exc}"[:500])
            raise
        if value is None:
            value = reporter.last_value
            if value is None:
                raise ValueError(f"train_fn returned None and reported nothing in trial {trial.number}")
        value = float(value)
        if not math.isfinite(value):
            trial.set_user_attr("pruned_reason", f"non-finite final value {value}")
            raise optuna.TrialPruned(f"trial {trial.number}: non-finite final objective {value}")
        return value

    return _objective


def _resumed_trial(trial: optuna.Trial) -> Optional[optuna.trial.FrozenTrial]:
    """The stopped trial ``trial`` goes on from (its ``resumes`` attribute), or None."""
    number = trial.user_attrs.get(RESUMES_ATTR)
    if number is None:
        return None
    for earlier in trial.study.get_trials(deepcopy=False):
        if earlier.number == int(number):
            return earlier
    raise ValueError(f"trial {trial.number} resumes trial {number}, which the study does not hold")


def queue_resumptions(study: optuna.Study, optimization_log_path: Optional[str]) -> list[int]:
    """Queue one trial for each trial stopped by Ctrl-C / SIGTERM whose folder holds its saved
    population and that no other trial goes on from yet; return the stopped trials' numbers.

    Two workers that start at the same instant may both queue one: the population then goes on
    twice, in two folders, and nothing is lost.
    """
    if not optimization_log_path:
        return []
    trials = study.get_trials(deepcopy=False)
    taken = {t.user_attrs.get(RESUMES_ATTR) for t in trials}
    queued = []
    for t in trials:
        stopped = (t.state == optuna.trial.TrialState.FAIL
                   and str(t.user_attrs.get("fail_reason", "")).startswith("stopped by"))
        folder = os.path.join(optimization_log_path, f"trial_{t.number}")
        if stopped and t.number not in taken and os.path.isfile(os.path.join(folder, _SAVED_POPULATION)):
            study.enqueue_trial(dict(t.params), user_attrs={RESUMES_ATTR: t.number})
            queued.append(t.number)
    return queued
