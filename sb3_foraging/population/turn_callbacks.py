"""Turn callbacks: population-level hooks that a driver calls after every turn with itself (all
agents at once), as SB3's callbacks are called by ``learn``.

:class:`PopulationEvalCallback` (Cross-SR / Self-SR on held-out test scores every ``eval_freq``
steps per agent, through :func:`sb3_foraging.analysis.evaluation.evaluate_population`, as SB3's
``EvalCallback`` calls ``evaluate_policy``), :class:`PopulationCheckpointCallback` (atomic
population checkpoints every ``save_freq`` steps per agent) and
:class:`PopulationProgressBarCallback`. Diagnostics, the T_max curriculum and Optuna pruning plug
in the same way: subclass :class:`TurnCallback`, return ``False`` from ``on_turn_end`` to stop
training, or raise (``optuna.TrialPruned``) to abort it.

Callbacks see the driver through :class:`PopulationView`, the counters and the few methods they
read, so this module does not import the driver (the driver imports it): the sequential
:class:`~sb3_foraging.population.driver.TurnDriver` and the parallel rounds'
``ParallelRoundsDriver`` both satisfy it.

Console output during training goes through :func:`emit` (``tqdm.write`` to stdout, flushed), so
that the one-line summaries print above the progress bar instead of through it, and appear at
once also when stdout is a pipe or a file.
"""

from __future__ import annotations

import csv
import os
import sys
import time
from typing import Any, Callable, Optional, Protocol, Sequence, runtime_checkable

import numpy as np

from sb3_foraging.analysis.evaluation import evaluate_population
from sb3_foraging.utils.seeding import derived_seed

__all__ = [
    "PopulationView",
    "TurnCallback",
    "EveryNSteps",
    "PopulationEvalCallback",
    "PopulationCheckpointCallback",
    "PopulationProgressBarCallback",
    "emit",
    "format_duration",
    "format_number",
    "check_confirm_margin",
    "reaches_target",
    "save_folder_atomically",
]


#: how far under the target a reading is still confirmed by default (``PopulationEvalCallback``)
CONFIRM_MARGIN = 0.03


def check_confirm_margin(margin, name: str = "confirm_margin") -> float:
    """``margin`` as a float, or a ValueError naming ``name`` and the bad value (a number in [0, 1))."""
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0 <= margin < 1:
        raise ValueError(f"{name}={margin!r} must be a number in [0, 1)")
    return float(margin)


def reaches_target(row: dict, target: float) -> bool:
    """Whether an evaluation row (of ``PopulationEvalCallback.history`` or a curve CSV) reaches
    Cross-SR ``target``. A row that holds a confirmation (``confirm_cross_sr``, see
    ``PopulationEvalCallback``) is judged on it alone: it plays five times the episodes on a set
    of its own, so it is the better measure, also where the curve's fixed set reads a population
    low. Rows without one (none asked, a reading below the confirmation's margin, or an older
    curve) are judged on ``cross_sr``; on those the reading is below the target whenever
    confirmations were asked, since a reading at the target is always confirmed."""
    confirm = row.get("confirm_cross_sr")
    if confirm is not None and np.isfinite(float(confirm)):
        return float(confirm) >= target
    cross = row.get("cross_sr")
    return cross is not None and float(cross) >= target


@runtime_checkable
class PopulationView(Protocol):
    """What a turn callback reads from the driver that calls it: the agents, the counters, the
    population logger and ``save``."""

    models: Sequence[Any]
    turn: int  # turns (rounds) completed over the population's life
    total_timesteps_per_agent: Optional[int]  # the budget the schedules anneal over
    logger: Any  # population-level SB3 logger (evaluation results), or None

    @property
    def n_agents(self) -> int: ...

    @property
    def min_steps(self) -> int: ...  # the smallest agent's env steps

    @property
    def total_steps(self) -> int: ...  # learner env steps summed over the population

    @property
    def wall_time(self) -> float: ...  # seconds of training over the population's life

    @property
    def bank_device(self) -> Any: ...  # where partner inference runs (evaluation banks go there too)

    def save(self, folder: Optional[str] = None) -> str: ...  # zips + population.yml, atomically


def emit(line: str) -> None:
    """Print one line to stdout above any progress bar (``tqdm.write``) and flush it."""
    from tqdm.auto import tqdm

    out = sys.stdout
    tqdm.write(line, file=out)
    out.flush()


def format_number(value: Any, digits: int = 3) -> str:
    """``value`` with ``digits`` decimals, ``n/a`` when missing (IC without cross-play successes)."""
    if value is None or not np.isfinite(value):
        return "n/a"
    return f"{value:.{digits}f}"


def save_folder_atomically(driver: PopulationView, folder: str) -> str:
    """``driver.save`` into a fresh sibling folder, then swap it in for ``folder`` by renames, so
    that ``folder`` never holds the zips of one save beside the manifest of another."""
    import shutil

    parent, name = os.path.split(os.path.abspath(folder))
    fresh = os.path.join(parent, f".{name}.new")
    old = os.path.join(parent, f".{name}.old")
    for stale in (fresh, old):
        shutil.rmtree(stale, ignore_errors=True)
    driver.save(fresh)
    if os.path.isdir(folder):
        os.rename(folder, old)
    os.rename(fresh, folder)
    shutil.rmtree(old, ignore_errors=True)
    return folder


def format_duration(seconds: float) -> str:
    """``h:mm:ss`` (``?`` when unknown)."""
    if seconds is None or not np.isfinite(seconds) or seconds < 0:
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}"


class TurnCallback:
    """Population-level hook of a driver (one call per turn, all agents; the driver as a :class:`PopulationView`).

    Override :meth:`on_turn_end` (return ``False`` to stop training); :meth:`init_callback` runs
    once when ``driver.learn`` starts and :meth:`on_training_end` when it stops (also on error);
    :meth:`on_agent_end` runs after each agent's part of a turn (progress display).
    """

    driver: Optional[PopulationView] = None

    def init_callback(self, driver: PopulationView) -> None:
        self.driver = driver

    def on_agent_end(self, driver: PopulationView, agent: int) -> None:
        pass

    def on_turn_end(self, driver: PopulationView) -> bool:
        return True

    def on_training_end(self, driver: PopulationView) -> None:
        pass


class EveryNSteps(TurnCallback):
    """Fires when the agents' smallest step count crosses a multiple of ``freq``."""

    def __init__(self, freq: int) -> None:
        if isinstance(freq, bool) or int(freq) != freq or freq < 1:
            raise ValueError(f"frequency={freq!r} must be an integer >= 1 (steps per agent)")
        self.freq = int(freq)
        self._last_bucket: Optional[int] = None

    def init_callback(self, driver: PopulationView) -> None:
        super().init_callback(driver)
        if self._last_bucket is None:
            self._last_bucket = driver.min_steps // self.freq

    def _due(self, driver: PopulationView) -> bool:
        bucket = driver.min_steps // self.freq
        if bucket > self._last_bucket:
            self._last_bucket = bucket
            return True
        return False


class PopulationEvalCallback(EveryNSteps):
    """Cross-SR / Self-SR on held-out test scores every ``eval_freq`` steps per agent.

    Each evaluation is appended to ``<log_path>/evaluations.csv`` (columns ``turn``,
    ``steps_per_agent``, ``total_env_steps``, ``wall_s``, ``cross_sr``, ``self_sr``, ``ic``,
    ``mean_return``, outcome shares), recorded as ``eval/*`` on the driver's population logger
    and kept in ``history``. Training stops early once Cross-SR reaches ``stop_cross_sr``.

    With ``confirm_episodes``, a reading at or above ``stop_cross_sr - confirm_margin`` is
    confirmed: the population plays ``confirm_episodes`` more per ordered pair on other seeded
    episodes (``derived_seed(seed, "confirm")``), recorded as the row's ``confirm_cross_sr``
    (empty on rows below the margin), and training stops when the confirmation reaches
    ``stop_cross_sr`` (:func:`reaches_target`). Why: every reading plays the same seeded
    episodes, and at 100-200 per ordered pair readings of one ScoreG population on different
    episode sets spread with a standard deviation of 0.007-0.014. Two populations at Cross-SR
    0.94 (5,000 episodes per pair) read 0.95 or more on 12-33 % of the sets, and their runs had
    stopped on such a reading (0.961 and 0.956); at 1,000 per pair the spread was 0.004-0.007
    and no set read them at 0.95. The fixed set errs the other way as well, and for the whole
    run, since the set is the seed's: the set of seed 2 read two of its populations 0.018-0.019
    under the mean of ten other sets, and one run of it ended on its budget unconfirmed,
    reading 0.941 where 1,000 other episodes per pair read 0.961. The margin (0.03 by default,
    two to four of those deviations) lets the confirmation judge such readings.

    With ``verbose`` it prints one line per evaluation: steps per agent (of the budget),
    Cross-SR, Self-SR, IC, what ``summary()`` adds (``train.py``: the turn's language summary),
    the population's env steps per second since this ``learn`` started (evaluations included)
    and the ETA of the remaining budget at that rate. With ``best_model_save_path`` the
    population of the best Cross-SR so far is kept there (``agent_<i>.zip`` + ``population.yml``,
    swapped in whole), as SB3's ``EvalCallback`` keeps ``best_model.zip``.
    """

    def __init__(
        self,
        eval_freq: int,
        env_id: str,
        env_kwargs: Optional[dict] = None,
        n_episodes: int = 100,
        seed: int = 0,
        log_path: Optional[str] = None,
        stop_cross_sr: Optional[float] = None,
        deterministic: bool = True,
        verbose: int = 1,
        eval_at_start: bool = False,
        summary: Optional[Callable[[], Optional[str]]] = None,
        best_model_save_path: Optional[str] = None,
        confirm_episodes: Optional[int] = None,
        confirm_margin: float = CONFIRM_MARGIN,
    ) -> None:
        super().__init__(eval_freq)
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs or {})
        self.n_episodes = int(n_episodes)
        self.seed = int(seed)
        self.log_path = log_path
        self.stop_cross_sr = stop_cross_sr
        self.deterministic = deterministic
        self.verbose = verbose
        self.eval_at_start = eval_at_start
        #: more for the evaluation's line (the language summary of the turn), ``None``: nothing
        self.summary = summary
        #: where the best population by Cross-SR so far is kept, as SB3's ``best_model_save_path``
        self.best_model_save_path = best_model_save_path
        if confirm_episodes is not None and (isinstance(confirm_episodes, bool) or int(confirm_episodes) < 0
                                             or int(confirm_episodes) != confirm_episodes):
            raise ValueError(f"confirm_episodes={confirm_episodes!r} must be an integer >= 0 (0: no confirmation)")
        #: episodes per ordered pair that confirm a reading at the target (0: none; see the class docstring)
        self.confirm_episodes = int(confirm_episodes or 0)
        #: how far under ``stop_cross_sr`` a reading is still confirmed (see the class docstring)
        self.confirm_margin = check_confirm_margin(confirm_margin)
        self.confirm_seed = derived_seed(self.seed, "confirm")
        self.best_cross_sr = -np.inf
        self.history: list[dict] = []
        self.last_result: Optional[dict] = None
        self._bank = None
        self._clock: Optional[tuple[float, int]] = None  # (time, population env steps) at learn start

    def init_callback(self, driver: PopulationView) -> None:
        super().init_callback(driver)
        self._clock = (time.perf_counter(), driver.total_steps)
        if self.eval_at_start and not self.history:
            self.evaluate(driver)

    def speed(self, driver: PopulationView) -> tuple[float, float]:
        """(population env steps per second since ``learn`` started, ETA in seconds)."""
        if self._clock is None:
            return float("nan"), float("nan")
        start, steps0 = self._clock
        elapsed = time.perf_counter() - start
        done = driver.total_steps - steps0
        rate = done / elapsed if elapsed > 0 and done > 0 else float("nan")
        total = driver.total_timesteps_per_agent
        remaining = max(0, int(total) * driver.n_agents - driver.total_steps) if total else float("nan")
        eta = remaining / rate if np.isfinite(rate) else float("nan")
        return rate, eta

    def evaluate(self, driver: PopulationView) -> dict:
        """Run one evaluation now; log it and return the result dict."""
        if self._bank is None:
            from sb3_foraging.agents import PolicyBank

            self._bank = PolicyBank(driver.models, device=driver.bank_device, seed=self.seed)
        result = evaluate_population(
            driver.models, self.env_id, self.env_kwargs, self.n_episodes, self.seed,
            bank=self._bank, deterministic=self.deterministic,
        )
        row = {
            "turn": driver.turn,
            "steps_per_agent": driver.min_steps,
            "total_env_steps": driver.total_steps,
            "wall_s": round(driver.wall_time, 3),
            "cross_sr": result["cross_sr"],
            "self_sr": result["self_sr"],
            "ic": result["ic"],
            "mean_return": result["mean_return"],
            **{f"share_{k}": v for k, v in result["outcome_shares"].items()},
        }
        if self.confirm_episodes and self.stop_cross_sr is not None:
            row["confirm_cross_sr"] = None
            if result["cross_sr"] >= self.stop_cross_sr - self.confirm_margin:
                row["confirm_cross_sr"] = evaluate_population(
                    driver.models, self.env_id, self.env_kwargs, self.confirm_episodes, self.confirm_seed,
                    bank=self._bank, deterministic=self.deterministic)["cross_sr"]
        self.history.append(row)
        self.last_result = result
        if self.log_path:
            self._append_csv(row)
        logger = driver.logger
        if logger is not None:
            for key in ("cross_sr", "self_sr", "ic", "mean_return", "confirm_cross_sr"):
                if row.get(key) is not None:
                    logger.record(f"eval/{key}", row[key])
            for key, value in result["outcome_shares"].items():
                logger.record(f"eval/share_{key}", value)
            logger.record("eval/steps_per_agent", row["steps_per_agent"])
            logger.dump(step=row["total_env_steps"])
        if self.best_model_save_path and np.isfinite(row["cross_sr"]) and row["cross_sr"] > self.best_cross_sr:
            self.best_cross_sr = float(row["cross_sr"])
            save_folder_atomically(driver, self.best_model_save_path)
        if self.verbose:
            rate, eta = self.speed(driver)
            total = driver.total_timesteps_per_agent
            extra = self.summary() if self.summary is not None else None
            emit(
                f"Eval turn {row['turn']}: {row['steps_per_agent']}"
                + (f"/{total}" if total else "")
                + f" steps/agent ({row['total_env_steps']} env steps, {row['wall_s']:.0f} s): "
                f"Cross-SR {row['cross_sr']:.3f}, Self-SR {row['self_sr']:.3f}, IC {format_number(row['ic'])} | "
                + (f"{extra} | " if extra else "")
                + (f"{rate:,.0f} env steps/s" if np.isfinite(rate) else "? env steps/s")
                + f", ETA {format_duration(eta)}"
            )
        return result

    def _append_csv(self, row: dict) -> None:
        os.makedirs(self.log_path, exist_ok=True)
        path = os.path.join(self.log_path, "evaluations.csv")
        new = not os.path.exists(path)
        with open(path, "a", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(row))
            if new:
                writer.writeheader()
            writer.writerow(row)

    def on_turn_end(self, driver: PopulationView) -> bool:
        if not self._due(driver):
            return True
        self.evaluate(driver)
        row = self.history[-1]
        if self.stop_cross_sr is None or (row.get("confirm_cross_sr") is None and row["cross_sr"] < self.stop_cross_sr):
            return True
        confirm = row.get("confirm_cross_sr")
        said = "" if confirm is None else f", {confirm:.3f} on {self.confirm_episodes} more episodes per pair"
        if reaches_target(row, self.stop_cross_sr):
            if self.verbose:
                emit(f"Cross-SR {row['cross_sr']:.3f}{said} >= {self.stop_cross_sr}: stopping")
            return False
        if self.verbose:
            emit(f"Cross-SR {row['cross_sr']:.3f}{said}: not confirmed at {self.stop_cross_sr}, going on")
        return True


class PopulationCheckpointCallback(EveryNSteps):
    """Atomic population checkpoint every ``save_freq`` steps per agent.

    Writes ``<save_path>/<name_prefix>_<steps>_steps/`` (``agent_<i>.zip`` + ``population.yml``,
    each written to a temp file and renamed), a folder that ``train.py -i`` resumes from.
    """

    def __init__(self, save_freq: int, save_path: str, name_prefix: str = "population", verbose: int = 0) -> None:
        super().__init__(save_freq)
        self.save_path = save_path
        self.name_prefix = name_prefix
        self.verbose = verbose
        self.saved: list[str] = []

    def on_turn_end(self, driver: PopulationView) -> bool:
        if self._due(driver):
            folder = os.path.join(self.save_path, f"{self.name_prefix}_{driver.min_steps}_steps")
            driver.save(folder)
            self.saved.append(folder)
            if self.verbose:
                emit(f"Saved population checkpoint to {folder}")
        return True


class PopulationProgressBarCallback(TurnCallback):
    """A tqdm bar over the population's planned env steps (one bar for all agents and turns).

    Updated after every agent's part of a turn; written to ``file`` (default: stdout, as SB3's
    ``progress_bar`` does). :func:`emit` lines print above it.
    """

    def __init__(self, file: Any = None) -> None:
        self.bar = None
        self.file = file

    def init_callback(self, driver: PopulationView) -> None:
        super().init_callback(driver)
        from tqdm.auto import tqdm

        total = driver.total_timesteps_per_agent * driver.n_agents
        self.bar = tqdm(total=total, initial=min(driver.total_steps, total), unit="step", unit_scale=True,
                        desc="env steps", dynamic_ncols=True, file=self.file if self.file is not None else sys.stdout)

    def _update(self, driver: PopulationView) -> None:
        if self.bar is not None:
            self.bar.update(max(0, min(driver.total_steps, self.bar.total) - self.bar.n))

    def on_agent_end(self, driver: PopulationView, agent: int) -> None:
        self._update(driver)

    def on_turn_end(self, driver: PopulationView) -> bool:
        self._update(driver)
        return True

    def on_training_end(self, driver: PopulationView) -> None:
        if self.bar is not None:
            self._update(driver)
            self.bar.close()
            self.bar = None
