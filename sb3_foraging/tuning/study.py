"""Sampler, pruner and storage factories, study creation and the optimisation loop.

Storage strings (validated before anything is opened, errors name the value):
- ``None`` / ``""``: in-memory (one process; ``n_jobs`` threads share it);
- ``path/to/study.log``: Optuna's journal file (several processes on one machine, no server);
- ``sqlite:///path/to/study.db`` or any SQLAlchemy URL, e.g.
  ``postgresql://user:pw@host:5432/db`` (several machines). SQLAlchemy 2.x maps a bare
  ``postgresql://`` to psycopg 3; when only psycopg2 is installed the URL is switched to
  ``postgresql+psycopg2://``.

Database storages get a heartbeat: a worker that dies leaves its trial RUNNING; after the grace
period another worker marks it FAIL and re-queues its parameters once, so no trial is lost.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import time
import warnings
from typing import Any, Callable, Iterable, Optional, Sequence

import optuna
from optuna.storages import RetryHeartbeatStaleTrialCallback
from optuna.trial import TrialState

__all__ = [
    "SAMPLERS",
    "PRUNERS",
    "COUNTED_STATES",
    "make_sampler",
    "make_pruner",
    "make_storage",
    "storage_file",
    "describe_storage",
    "create_study",
    "run_study",
    "worker_seed",
]

SAMPLERS = ("tpe", "random", "cmaes")
PRUNERS = ("median", "halving", "none")
#: States that count towards ``max_total_trials``: finished trials, and RUNNING ones so that
#: several workers do not each start "the last" trial. FAIL does not count (a failed trial is
#: replaced; a dead worker's stale trial is re-queued as WAITING, which must still get to run);
#: each worker's ``n_trials`` bounds a run of failures.
COUNTED_STATES = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)
#: Exceptions of ``train_fn`` recorded as a FAILed trial instead of stopping the sweep: the
#: usual symptoms of a diverged run (NaN logits -> torch ValueError, assertion, float error).
DEFAULT_CATCH: tuple[type[Exception], ...] = (ValueError, AssertionError, ArithmeticError)

_log = logging.getLogger(__name__)


class AllTrialsFailedError(RuntimeError):
    """Every trial of a run failed: a wiring bug more likely than bad luck (each reason is in trials.csv)."""


# --------------------------------------------------------------------------- factories


def _check_name(kind: str, name: Any, choices: Sequence[str]) -> str:
    if not isinstance(name, str) or name.lower() not in choices:
        raise ValueError(f"unknown {kind} {name!r}: expected one of {', '.join(choices)}")
    return name.lower()


def make_sampler(name: str | optuna.samplers.BaseSampler = "tpe", n_startup_trials: int = 10,
                 seed: Optional[int] = None) -> optuna.samplers.BaseSampler:
    """``tpe`` (multivariate TPE), ``random`` or ``cmaes`` (needs the ``cmaes`` package)."""
    if isinstance(name, optuna.samplers.BaseSampler):
        return name
    name = _check_name("sampler", name, SAMPLERS)
    if int(n_startup_trials) < 0:
        raise ValueError(f"n_startup_trials must be >= 0, got {n_startup_trials!r}")
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if name == "tpe":
        return optuna.samplers.TPESampler(n_startup_trials=int(n_startup_trials), seed=seed,
                                          multivariate=True)
    if importlib.util.find_spec("cmaes") is None:
        raise ImportError("sampler 'cmaes' needs the 'cmaes' package: pip install cmaes")
    # Categorical parameters are outside CMA-ES; they fall back to a random sampler, silently.
    return optuna.samplers.CmaEsSampler(n_startup_trials=int(n_startup_trials), seed=seed,
                                        warn_independent_sampling=False)


def make_pruner(name: str | optuna.pruners.BasePruner = "median", n_startup_trials: int = 10,
                n_evaluations: int = 10) -> optuna.pruners.BasePruner:
    """``median`` (warm-up: a third of the evaluations, as the zoo), ``halving``, ``none``."""
    if isinstance(name, optuna.pruners.BasePruner):
        return name
    name = _check_name("pruner", name, PRUNERS)
    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=int(n_startup_trials),
                                           n_warmup_steps=int(n_evaluations) // 3)
    if name == "halving":
        return optuna.pruners.SuccessiveHalvingPruner(min_resource=1, reduction_factor=4,
                                                      min_early_stopping_rate=0)
    return optuna.pruners.NopPruner()


def describe_storage(storage: Optional[str]) -> str:
    """The storage string with any password hidden (for logs and error messages)."""
    if not storage:
        return "in-memory"
    if "://" in storage:
        try:
            from sqlalchemy.engine import make_url

            return make_url(storage).render_as_string(hide_password=True)
        except Exception:  # noqa: BLE001 - only used for display
            return storage.split("://", 1)[0] + "://***"
    return storage


def _resolve_url(storage: str):
    """Parse and check a SQLAlchemy URL up front: dialect known, DB driver importable."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    shown = describe_storage(storage)
    try:
        url = make_url(storage)
    except (ArgumentError, ValueError) as exc:  # ValueError: e.g. a non-integer port
        raise ValueError(f"storage {shown!r} is not a valid database URL ({exc}; "
                         "expected e.g. sqlite:///study.db or postgresql://user:pw@host/db)") from None
    backend = url.get_backend_name()
    if backend == "postgresql" and "+" not in url.drivername:
        for module, driver in (("psycopg", "psycopg"), ("psycopg2", "psycopg2")):
            if importlib.util.find_spec(module) is not None:
                url = url.set(drivername=f"postgresql+{driver}")
                break
        else:
            raise ValueError(f"storage {shown!r} needs a PostgreSQL driver: "
                             "pip install psycopg2-binary (or psycopg)")
    try:
        dialect = url.get_dialect()
    except NoSuchModuleError:
        raise ValueError(f"storage {shown!r}: unknown database dialect {url.drivername!r} "
                         "(use sqlite:///..., postgresql://..., mysql://...)") from None
    try:
        dialect.import_dbapi()
    except ImportError as exc:
        raise ValueError(f"storage {shown!r}: the database driver for {url.drivername!r} is not "
                         f"installed ({exc})") from None
    if backend == "sqlite":
        if url.database in (None, "", ":memory:"):
            raise ValueError(f"storage {shown!r} is an in-memory SQLite database that worker "
                             "processes cannot share; use sqlite:///path/to/study.db or no storage")
        parent = os.path.dirname(os.path.abspath(url.database))
        os.makedirs(parent, exist_ok=True)
    return url


def _is_journal_file(storage: str) -> bool:
    return storage.endswith(".log") and "://" not in storage


def storage_file(storage: str) -> Optional[str]:
    """The file behind a journal (``*.log``) or SQLite storage string, so a caller can check it
    exists before :func:`make_storage` creates it; ``None`` for a database server or a string that
    :func:`make_storage` refuses with its own message."""
    storage = storage.strip()
    if "://" not in storage:
        return storage if _is_journal_file(storage) else None
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    try:
        url = make_url(storage)
    except (ArgumentError, ValueError):
        return None
    if url.get_backend_name() != "sqlite" or url.database in (None, "", ":memory:"):
        return None
    return url.database


def make_storage(storage: Optional[str], heartbeat_interval: Optional[int] = 60,
                 grace_period: Optional[int] = None) -> Optional[optuna.storages.BaseStorage]:
    """Build the Optuna storage for ``storage`` (see the module docstring); None = in-memory.

    ``heartbeat_interval`` (seconds, database storages only; None disables) lets other workers
    detect a dead worker's trial after ``grace_period`` (default 3 heartbeats) and retry it.
    """
    if storage is None or (isinstance(storage, str) and not storage.strip()):
        return None
    if isinstance(storage, optuna.storages.BaseStorage):
        return storage
    if not isinstance(storage, str):
        raise ValueError(f"storage must be a string or None, got {type(storage).__name__}")
    storage = storage.strip()
    if _is_journal_file(storage):
        parent = os.path.dirname(os.path.abspath(storage))
        if os.path.exists(parent) and not os.path.isdir(parent):
            raise ValueError(f"storage {storage!r}: {parent!r} is not a directory")
        os.makedirs(parent, exist_ok=True)
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        return JournalStorage(JournalFileBackend(storage))
    if "://" not in storage:
        raise ValueError(f"storage {storage!r} is neither a journal file ending in '.log' nor a "
                         "database URL (sqlite:///study.db, postgresql://user:pw@host/db)")
    url = _resolve_url(storage)
    engine_kwargs: dict[str, Any] = {"pool_pre_ping": True}
    if url.get_backend_name() == "sqlite":
        # Worker processes wait for the file lock instead of failing with "database is locked".
        engine_kwargs = {"connect_args": {"timeout": 60}}
    heartbeat: dict[str, Any] = {}
    if heartbeat_interval:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            retry = RetryHeartbeatStaleTrialCallback(max_retry=1)
        heartbeat = dict(heartbeat_interval=int(heartbeat_interval),
                         grace_period=int(grace_period or 3 * int(heartbeat_interval)),
                         heartbeat_stale_trial_callback=retry)
    for attempt in range(_CREATE_RETRIES):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.storages.RDBStorage(url.render_as_string(hide_password=False),
                                                  engine_kwargs=engine_kwargs, **heartbeat)
        except ImportError as exc:
            raise ValueError(f"storage {describe_storage(storage)!r}: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - SQLAlchemy OperationalError & co: say what failed
            if _is_creation_race(exc) and attempt + 1 < _CREATE_RETRIES:
                time.sleep(0.1 + 0.2 * attempt)  # another worker is creating the tables
                continue
            orig = getattr(exc, "orig", None) or exc
            first = str(orig).strip().splitlines()[0] if str(orig).strip() else type(orig).__name__
            raise ValueError(f"could not open storage {describe_storage(storage)!r}: {first}") from None
    raise AssertionError("unreachable")


_CREATE_RETRIES = 8


def _is_creation_race(exc: Exception) -> bool:
    """Errors seen when two workers create the Optuna tables of a new database at once."""
    from sqlalchemy.exc import IntegrityError

    text = str(exc).lower()
    return isinstance(exc, IntegrityError) or any(
        s in text for s in ("already exists", "unique constraint", "duplicate key", "database is locked"))


# --------------------------------------------------------------------------- study


def create_study(storage: Optional[str | optuna.storages.BaseStorage] = None,
                 study_name: Optional[str] = None,
                 sampler: str | optuna.samplers.BaseSampler = "tpe",
                 pruner: str | optuna.pruners.BasePruner = "median",
                 n_startup_trials: int = 10, n_evaluations: int = 10,
                 seed: Optional[int] = None, direction: str = "maximize",
                 heartbeat_interval: Optional[int] = 60) -> optuna.Study:
    """Create the study, or load it when another worker already did (``load_if_exists``).

    Names are validated before any storage is opened. With a storage, the sampler's seed is
    made unique per worker and per resumption (:func:`worker_seed`).
    """
    if direction not in ("maximize", "minimize"):
        raise ValueError(f"direction must be 'maximize' or 'minimize', got {direction!r}")
    sampler_obj = make_sampler(sampler, n_startup_trials, seed)
    pruner_obj = make_pruner(pruner, n_startup_trials, n_evaluations)
    storage_obj = make_storage(storage, heartbeat_interval) if not isinstance(
        storage, optuna.storages.BaseStorage) else storage
    last_exc: Optional[Exception] = None
    for attempt in range(5):  # two workers creating the same new study/tables can race
        try:
            study = optuna.create_study(storage=storage_obj, sampler=sampler_obj, pruner=pruner_obj,
                                        study_name=study_name, direction=direction,
                                        load_if_exists=True)
            if storage_obj is not None and seed is not None and isinstance(sampler, str):
                study.sampler = make_sampler(sampler, n_startup_trials,
                                             worker_seed(seed, len(study.get_trials(deepcopy=False))))
            return study
        except optuna.exceptions.DuplicatedStudyError as exc:
            last_exc = exc
        except Exception as exc:  # noqa: BLE001 - e.g. sqlite "table already exists" race
            if storage_obj is None or attempt == 4:
                raise
            last_exc = exc
        time.sleep(0.2 * (attempt + 1))
    raise RuntimeError(f"could not create or load study {study_name!r}: {last_exc}")


def worker_seed(seed: int, n_existing_trials: int, pid: Optional[int] = None) -> int:
    """Sampler seed of one worker of a shared study: ``seed`` mixed with the process id and
    the trials already stored, so concurrent workers and resumed runs never replay the same
    random start-up trials (an in-memory study keeps ``seed`` itself: reproducible)."""
    import numpy as np

    pid = os.getpid() if pid is None else pid
    return int(np.random.SeedSequence([int(seed) % 2**32, pid, int(n_existing_trials)]).generate_state(1)[0])


def _fail_stale_trials(study: optuna.Study) -> None:
    """Fail the RUNNING trials whose heartbeat stopped (database storages with a heartbeat only)."""
    interval = getattr(getattr(study, "_storage", None), "get_heartbeat_interval", None)
    if interval is not None and interval():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)


def run_study(
    objective: Callable[[optuna.Trial], float],
    n_trials: Optional[int] = None,
    n_jobs: int = 1,
    sampler: str | optuna.samplers.BaseSampler = "tpe",
    pruner: str | optuna.pruners.BasePruner = "median",
    n_startup_trials: int = 10,
    storage: Optional[str | optuna.storages.BaseStorage] = None,
    study_name: Optional[str] = None,
    seed: Optional[int] = None,
    *,
    n_evaluations: int = 10,
    max_total_trials: Optional[int] = None,
    timeout: Optional[float] = None,
    direction: str = "maximize",
    catch: Iterable[type[Exception]] = DEFAULT_CATCH,
    heartbeat_interval: Optional[int] = 60,
    show_progress_bar: bool = False,
    study: Optional[optuna.Study] = None,
) -> optuna.Study:
    """Run ``n_trials`` trials in this process (``n_jobs`` threads) and return the study.

    ``max_total_trials`` caps the study across *all* workers sharing the storage (complete,
    pruned and running trials count; failed ones are replaced), as the zoo's
    ``--max-total-trials``; with several workers
    the total can exceed it by at most (workers - 1) trials started at the same instant.
    Exceptions in ``catch`` fail the trial and the sweep goes on; if every trial of this run
    fails, a RuntimeError with the first error is raised (a wiring bug, not bad luck).
    """
    if n_trials is None and max_total_trials is None and timeout is None:
        raise ValueError("run_study needs n_trials, max_total_trials or timeout (else it never stops)")
    for name, value in (("n_trials", n_trials), ("max_total_trials", max_total_trials)):
        if value is not None and int(value) < 1:
            raise ValueError(f"{name} must be >= 1, got {value!r}")
    if int(n_jobs) < 1:
        raise ValueError(f"n_jobs must be >= 1, got {n_jobs!r}")
    if study is None:
        study = create_study(storage, study_name, sampler, pruner, n_startup_trials,
                             n_evaluations, seed, direction, heartbeat_interval)

    callbacks: list = []
    if max_total_trials is not None:
        _fail_stale_trials(study)  # a dead worker's trial must not fill the cap (Optuna does this only in optimize)
        counted = study.get_trials(deepcopy=False, states=COUNTED_STATES)
        if len(counted) >= int(max_total_trials):
            running = [t.number for t in counted if t.state == TrialState.RUNNING]
            _log.warning("study %s already has %d trials: nothing to run%s", study.study_name, len(counted),
                         f" (trials {running} are RUNNING: if their workers are gone, as a killed worker's "
                         "trial stays in a journal file, raise --max-total-trials)" if running else "")
            return study
        callbacks.append(optuna.study.MaxTrialsCallback(int(max_total_trials), states=COUNTED_STATES))

    mine: list[optuna.trial.FrozenTrial] = []
    callbacks.append(lambda _study, frozen: mine.append(frozen))
    study.optimize(objective, n_trials=None if n_trials is None else int(n_trials),
                   timeout=timeout, n_jobs=int(n_jobs), catch=tuple(catch), callbacks=callbacks,
                   gc_after_trial=True, show_progress_bar=show_progress_bar)
    if mine and all(t.state == TrialState.FAIL for t in mine):
        reason = mine[0].user_attrs.get("fail_reason", "see the log above")
        raise AllTrialsFailedError(f"all {len(mine)} trials of this run failed; first: {reason}")
    return study
