"""Per-turn learning diagnostics during training: is a language forming?

The measures themselves (speaker information, listener sensitivity) are pure functions of
:mod:`sb3_foraging.analysis.diagnostics`; outcome shares are
:func:`sb3_foraging.analysis.metrics.outcome_shares_of_counts`. This module computes them on the
rollouts every agent has just collected (no second rollout, no extra environment steps):

- :class:`LanguageDiagnosticsCallback` (an SB3 callback, one per agent) collects the per-step
  semantics in ``_on_step`` (the learner's token from ``locals["actions"]``, its seat's private
  information cached per episode from ``game.semantics()`` at episode starts, the outcomes of the
  episodes finished, from the VecEnv's ``infos``) and records ``diag/*`` into the agent's logger
  at every rollout end (so into ``agent_<i>.progress.csv`` and TensorBoard, next to ``train/*``),
  plus ``bias/*`` when a communication bias is on. The listener sensitivity re-evaluates up to
  ``n_samples`` steps of the rollout buffer.
- :class:`PopulationDiagnosticsCallback` (a turn callback) averages the agents' turn summaries
  into ``diag/*`` rows of the population logger (``population.progress.csv``, TensorBoard
  ``population``) and prints a one-line summary (:func:`format_summary`) at every evaluation.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any, Optional, Sequence

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_foraging.analysis.diagnostics import (
    SENSITIVITY_KEYS,
    private_information,
    sensitivity_from_buffer,
    token_information,
)
from sb3_foraging.analysis.metrics import OUTCOMES, outcome_shares_of_counts
from sb3_foraging.population.turn_callbacks import TurnCallback, emit

if TYPE_CHECKING:  # pragma: no cover
    from sb3_foraging.population.driver import TurnDriver

__all__ = [
    "outcome_row",
    "format_compact",
    "format_summary",
    "LanguageDiagnosticsCallback",
    "PopulationDiagnosticsCallback",
]

NAN = float("nan")


def outcome_row(counts: np.ndarray) -> dict:
    """``share_<outcome>`` of episode counts per outcome code (``none`` left out) and ``episodes``."""
    counts = np.asarray(counts, dtype=np.int64)
    out: dict[str, Any] = {f"share_{name}": value for name, value in outcome_shares_of_counts(counts, split=False).items()}
    out["episodes"] = int(counts.sum())
    return out


def _fmt(value: Any, digits: int = 3) -> str:
    """A number, or ``n/a`` when it is missing (the one spelling of every console line)."""
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def format_compact(row: dict, attribute: str = "score bin") -> str:
    """The part of the evaluation line that says whether a language forms: speaker MI against
    chance, listener sensitivity (msg->none / msg->other) and outcome shares."""
    shares = "/".join(_fmt(row.get(f"share_{k}"), 2) for k in ("success", "wrong_item", "timeout"))
    return (f"MI(token; {attribute}) {_fmt(row.get('mi_bin'))} bits (chance {_fmt(row.get('mi_bin_chance'))}), "
            f"listener TV {_fmt(row.get('sens_action_tv_nothing'))}/{_fmt(row.get('sens_action_tv_token'))}, "
            f"success/wrong/timeout {shares}")


def format_summary(row: dict, attribute: str = "score bin") -> str:
    """One line: speaker MI, listener sensitivity and outcome shares of a diagnostics row."""
    shares = "/".join(_fmt(row.get(f"share_{k}"), 2) for k in ("success", "wrong_item", "timeout"))
    heard = f"first heard {_fmt(row.get('mi_bin_first_heard'))}; " if "mi_bin_first_heard" in row else ""
    return (
        f"Language: MI(token; {attribute}) {_fmt(row.get('mi_bin'))} bits (chance {_fmt(row.get('mi_bin_chance'))}; "
        f"first token {_fmt(row.get('mi_bin_first'))}, chance {_fmt(row.get('mi_bin_first_chance'))}; {heard}"
        f"H {_fmt(row.get('h_bin'), 2)}), MI(token; mine is goal) {_fmt(row.get('mi_goal'))} "
        f"(first {_fmt(row.get('mi_goal_first'))}); "
        f"listener TV(action) msg->none {_fmt(row.get('sens_action_tv_nothing'))}, "
        f"msg->other {_fmt(row.get('sens_action_tv_token'))}; "
        f"success/wrong/timeout {shares}"
    )


# =========================================================================== SB3 callback
class LanguageDiagnosticsCallback(BaseCallback):
    """Per-agent diagnostics on its own rollouts (see module docstring).

    :param n_samples: rollout steps re-evaluated for the listener sensitivity (0: skip it).
    :param seed: seed of the step sampler.
    :param prefix: logger key prefix.

    After each rollout ``last_rollout`` holds that rollout's values; after each ``learn`` call
    (one turn of the agent) ``last_turn`` holds the turn's (MI and shares over all its rollouts,
    sensitivity averaged over them). ``time_s`` / ``turn_time_s``: seconds spent in this callback
    (all turns / last turn).
    """

    def __init__(self, n_samples: int = 256, seed: Optional[int] = 0, prefix: str = "diag", verbose: int = 0) -> None:
        super().__init__(verbose)
        if isinstance(n_samples, bool) or int(n_samples) != n_samples or n_samples < 0:
            raise ValueError(f"n_samples={n_samples!r} must be an integer >= 0")
        self.n_samples = int(n_samples)
        self.prefix = prefix
        self.rng = np.random.default_rng(seed)
        self.last_rollout: Optional[dict] = None
        self.last_turn: Optional[dict] = None
        self.time_s = 0.0
        self.turn_time_s = 0.0
        self.vec_env = None
        self._capacity = 0

    # ------------------------------------------------------------------ setup
    def _init_callback(self) -> None:
        env = self.training_env.unwrapped if self.training_env is not None else None
        if env is None or not hasattr(env, "game") or not hasattr(env, "seats"):
            raise ValueError(
                f"LanguageDiagnosticsCallback needs a PartnerVecEnv (with game and seats), got {type(env).__name__}"
            )
        self.vec_env = env
        self.game_name = getattr(env, "game_name", "ScoreG")
        self.attribute_name = "spawn time" if self.game_name == "TemporalG" else "score bin"
        self.vocab_size = int(env.game.vocab_size)
        self._outcome_index = {name: i for i, name in enumerate(OUTCOMES)}

    def _refresh(self, env_indices: Optional[np.ndarray] = None) -> None:
        """Cache the private information of the episodes now running in ``env_indices``."""
        vec = self.vec_env
        attribute, goal = private_information(vec.game.semantics(), vec.seats, self.game_name, env_indices)
        if env_indices is None:
            self._attr[:], self._goal[:] = attribute, goal
        else:
            self._attr[env_indices], self._goal[env_indices] = attribute, goal

    def _on_training_start(self) -> None:
        start = time.perf_counter()
        n_envs = self.vec_env.num_envs
        self._attr = np.full(n_envs, -1, dtype=np.int64)
        self._goal = np.full(n_envs, -1, dtype=np.int64)
        self._refresh()
        self._t = np.asarray(self.vec_env.game.get_state()["t"], dtype=np.int64).copy()
        capacity = int(getattr(self.model, "n_steps", 1))
        if capacity != self._capacity or self._tokens.shape[1] != n_envs:
            self._capacity = capacity
            self._tokens, self._attr_buf, self._goal_buf, self._step_buf = (
                np.zeros((capacity, n_envs), dtype=np.int64) for _ in range(4))
            self._first_heard_buf = np.zeros((capacity, n_envs), dtype=bool)
        # has a token of this episode reached the partner? Unknown for the episodes the last turn
        # left running: they give no first-heard token
        self._heard_before = self._t > 0
        self._row = 0
        self._turn_parts: list[tuple[np.ndarray, ...]] = []
        self._turn_sens: list[dict] = []
        self._turn_counts = np.zeros(len(OUTCOMES), dtype=np.int64)
        self._rollout_counts = np.zeros(len(OUTCOMES), dtype=np.int64)
        self.turn_time_s = time.perf_counter() - start

    _tokens = np.zeros((0, 0), dtype=np.int64)

    # ------------------------------------------------------------------ collection
    def _on_rollout_start(self) -> None:
        self._row = 0
        self._rollout_counts[:] = 0

    def _on_step(self) -> bool:
        start = time.perf_counter()
        actions = self.locals.get("actions")
        if actions is not None:
            row = self._row
            if row < self._capacity:
                self._tokens[row] = np.asarray(actions).reshape(self.vec_env.num_envs, -1)[:, 1]
                self._attr_buf[row] = self._attr
                self._goal_buf[row] = self._goal
                self._step_buf[row] = self._t
                self._first_heard_buf[row] = self._first_heard()
                self._row = row + 1
            self._t += 1
        dones = self.locals.get("dones")
        if dones is not None:
            done_idx = np.flatnonzero(np.asarray(dones))
            if done_idx.size:
                infos = self.locals.get("infos") or ()
                for b in done_idx:  # only the finished copies; infos are per-env dicts (SB3 contract)
                    code = self._outcome_index.get(infos[b].get("outcome")) if b < len(infos) else None
                    if code is not None:
                        self._rollout_counts[code] += 1
                self._t[done_idx] = 0
                self._heard_before[done_idx] = False
                self._refresh(done_idx)  # the VecEnv has already reset them and drawn new seats
        self.turn_time_s += time.perf_counter() - start
        return True

    def _first_heard(self) -> np.ndarray:
        """Per env: is the learner's token of this step the first of its episode to reach the
        partner? Talk in range is symmetric, so it reached the partner exactly when the learner's
        next observation holds a token; an episode's last token is never read."""
        new_obs = self.locals.get("new_obs")
        dones = self.locals.get("dones")
        if not isinstance(new_obs, dict) or "message" not in new_obs:
            return np.zeros(self.vec_env.num_envs, dtype=bool)
        heard = np.asarray(new_obs["message"]).reshape(self.vec_env.num_envs, -1)[:, 0] < self.vocab_size
        if dones is not None:
            heard &= ~np.asarray(dones, dtype=bool)
        first = heard & ~self._heard_before
        self._heard_before |= heard
        return first

    def _summary(self, parts: Sequence[tuple[np.ndarray, ...]], sens: Sequence[dict], counts: np.ndarray) -> dict:
        if parts:
            tokens, attribute, goal, step = (np.concatenate([p[i].reshape(-1) for p in parts]) for i in range(4))
            first_heard = np.concatenate([p[4].reshape(-1) for p in parts])
        else:
            tokens = attribute = goal = step = np.zeros(0, dtype=np.int64)
            first_heard = np.zeros(0, dtype=bool)
        row = token_information(tokens, attribute, goal, step, first_heard=first_heard)
        for key in SENSITIVITY_KEYS:
            values = [s[key] for s in sens if not math.isnan(s[key])]
            row[key] = float(np.mean(values)) if values else NAN
        row.update(outcome_row(counts))
        return row

    def _on_rollout_end(self) -> None:
        start = time.perf_counter()
        rows = self._row
        part = (self._tokens[:rows].copy(), self._attr_buf[:rows].copy(), self._goal_buf[:rows].copy(),
                self._step_buf[:rows].copy(), self._first_heard_buf[:rows].copy())
        sens = (sensitivity_from_buffer(self.model.policy, getattr(self.model, "rollout_buffer", None),
                                        self.vocab_size, self.n_samples, self.rng)
                if self.n_samples else {**{k: NAN for k in SENSITIVITY_KEYS}, "n_sensitivity": 0})
        summary = self._summary([part], [sens], self._rollout_counts)
        self._turn_parts.append(part)
        self._turn_sens.append(sens)
        self._turn_counts += self._rollout_counts
        self.last_rollout = summary
        for key, value in summary.items():
            self.logger.record(f"{self.prefix}/{key}", value)
        from sb3_foraging.agents.biases import pop_bias_stats

        for key, value in pop_bias_stats(self.model.policy).items():
            self.logger.record(f"bias/{key}", value)  # the previous train() of this agent
        self.turn_time_s += time.perf_counter() - start

    def _on_training_end(self) -> None:
        start = time.perf_counter()
        if len(self._turn_parts) == 1:  # the usual one-rollout turn: the rollout's summary
            self.last_turn = dict(self.last_rollout)
        elif self._turn_parts:
            self.last_turn = self._summary(self._turn_parts, self._turn_sens, self._turn_counts)
        self._turn_parts, self._turn_sens = [], []
        self.turn_time_s += time.perf_counter() - start
        self.time_s += self.turn_time_s


# =========================================================================== turn callback
class PopulationDiagnosticsCallback(TurnCallback):
    """Population means of the agents' turn diagnostics, logged every ``log_every`` turns.

    Rows (``history``, and ``diag/*`` on the driver's population logger, dumped at the
    population's env-step count) hold the mean over agents of each ``last_turn`` value, plus
    ``turn``, ``steps_per_agent``, ``total_env_steps``, ``wall_s`` and ``overhead_s`` (seconds the
    diagnostics took this turn, all agents). Every ``print_freq`` steps per agent (the eval
    frequency in ``train.py``) a one-line summary is printed when ``verbose``.
    """

    def __init__(self, agent_callbacks: Sequence[LanguageDiagnosticsCallback], print_freq: Optional[int] = None,
                 log_every: int = 1, verbose: int = 1) -> None:
        if isinstance(log_every, bool) or int(log_every) != log_every or log_every < 1:
            raise ValueError(f"log_every={log_every!r} must be an integer >= 1 (turns)")
        if print_freq is not None and (isinstance(print_freq, bool) or int(print_freq) < 1):
            raise ValueError(f"print_freq={print_freq!r} must be None or an integer >= 1 (steps per agent)")
        self.agent_callbacks = list(agent_callbacks)
        self.print_freq = None if print_freq is None else int(print_freq)
        self.log_every = int(log_every)
        self.verbose = verbose
        self.history: list[dict] = []
        self.last: Optional[dict] = None
        self._turns = 0
        self._last_bucket: Optional[int] = None

    @property
    def attribute_name(self) -> str:
        names = [getattr(cb, "attribute_name", None) for cb in self.agent_callbacks]
        return next((n for n in names if n), "score bin")

    def init_callback(self, driver: "TurnDriver") -> None:
        super().init_callback(driver)
        if self.print_freq and self._last_bucket is None:
            self._last_bucket = driver.min_steps // self.print_freq

    def summarise(self, driver: "TurnDriver") -> Optional[dict]:
        """The population row of the agents' latest turns (``None`` before any turn)."""
        turns = [cb.last_turn for cb in self.agent_callbacks if cb.last_turn]
        if not turns:
            return None
        row: dict[str, Any] = {
            "turn": driver.turn,
            "steps_per_agent": driver.min_steps,
            "total_env_steps": driver.total_steps,
            "wall_s": round(driver.wall_time, 3),
        }
        for key in turns[0]:
            values = np.array([t.get(key, NAN) for t in turns], dtype=np.float64)
            finite = values[np.isfinite(values)]
            row[key] = float(finite.mean()) if finite.size else NAN
        row["overhead_s"] = float(sum(cb.turn_time_s for cb in self.agent_callbacks))
        return row

    def on_turn_end(self, driver: "TurnDriver") -> bool:
        self._turns += 1
        row = self.summarise(driver)
        if row is None:
            return True
        self.last = row
        self.history.append(row)
        logger = driver.logger
        if logger is not None and self._turns % self.log_every == 0:
            for key, value in row.items():
                if key not in ("turn", "total_env_steps", "wall_s"):
                    logger.record(f"diag/{key}", value)
            logger.dump(step=row["total_env_steps"])
        if self.print_freq and self.verbose:
            bucket = driver.min_steps // self.print_freq
            if self._last_bucket is None or bucket > self._last_bucket:
                self._last_bucket = bucket
                emit(format_summary(row, self.attribute_name))
        return True
