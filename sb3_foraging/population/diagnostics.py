"""Per-turn learning diagnostics: is a language forming?

Issue 6's plateau (SR ~0.5: agents agree on *one* item without exchanging information) looks the
same in the success rate whether or not the agents have started to talk. Three cheap numbers
tell the cases apart, computed for every agent on the rollouts it has just collected (no second
rollout, no extra environment steps):

- **Speaker information**: plug-in mutual information (bits,
  :func:`sb3_foraging.analysis.language.mutual_information`) between the tokens the learner sent
  and its private information: in ScoreG / ScoreRG the score bin of the item its seat sees (10
  bins of 25, :func:`sb3_foraging.analysis.decoding.score_bins`), in TemporalG the spawn time of
  its item; and between the tokens and the bit "my item is the goal" (the higher score; the
  first to spawn). Pooled over the rollout, and split into the first token of an episode
  (``_first``: sent from the first observation only) and later tokens (``_later``). The plug-in
  estimate is biased upward by about ``(|tokens|-1)(|bins|-1) / (2 n ln 2)`` bits (~0.005 bits
  for 4 tokens x 10 bins over one 4096-step rollout, ~0.04 bits over its ~450 first tokens), so
  ``*_chance`` keys give the same estimate with the attribute shuffled: the level of no information.
- **Listener sensitivity**: for up to ``n_samples`` rollout steps on which a message was
  received, the policy is re-evaluated from the stored LSTM state with the received message
  replaced by every other value (each other token, and *nothing received*) in one batched
  forward; ``sens_action_tv_nothing`` / ``sens_action_tv_token`` are the mean total-variation
  changes of the action head, ``sens_message_tv_*`` those of the message head. A listener that
  ignores messages scores 0.
- **Outcome shares** of the episodes finished during the rollout / turn (``share_success``,
  ``share_wrong_item``, ``share_timeout``, ... from the VecEnv's ``infos``).

:class:`LanguageDiagnosticsCallback` (an SB3 callback, one per agent) collects the per-step
semantics in ``_on_step`` (the learner's token from ``locals["actions"]``, its seat's private
information cached per episode from ``game.semantics()`` at episode starts) and records
``diag/*`` into the agent's logger at every rollout end (so into ``agent_<i>.progress.csv`` and
TensorBoard, next to ``train/*``), plus ``bias/*`` when a communication bias is on.
:class:`PopulationDiagnosticsCallback` (a turn callback) averages the agents' turn summaries into
``diag/*`` rows of the population logger (``population.progress.csv``, TensorBoard
``population``) and prints a one-line summary at every evaluation.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any, Optional, Sequence

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_foraging.analysis.decoding import score_bins
from sb3_foraging.analysis.language import entropy, mutual_information
from sb3_foraging.population.callbacks import TurnCallback, emit

if TYPE_CHECKING:  # pragma: no cover
    from sb3_foraging.population.driver import TurnDriver

__all__ = [
    "private_information",
    "token_information",
    "message_sensitivity",
    "sensitivity_from_buffer",
    "outcome_shares",
    "format_summary",
    "LanguageDiagnosticsCallback",
    "PopulationDiagnosticsCallback",
]

NAN = float("nan")
_SENS_KEYS = ("sens_action_tv_nothing", "sens_action_tv_token", "sens_message_tv_nothing", "sens_message_tv_token")


# =========================================================================== pure functions
def private_information(semantics: dict, seats: np.ndarray, game_name: str = "ScoreG",
                        env_indices: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
    """The learner seat's private attribute and goal bit per copy, ``-1`` where it has none.

    :param semantics: ``game.semantics()`` (arrays with leading dim B).
    :param seats: ``(B,)`` learner seat per copy.
    :param game_name: ``"TemporalG"`` uses the spawn time of the seat's item; other games the
        score bin of the item the seat sees (``-1`` where the score is 0: no score shown).
    :param env_indices: only these copies (default all).
    :return: ``attribute (n,)`` int64 and ``goal (n,)`` int64 (1 = the seat's item is the goal).
    """
    idx = np.arange(len(seats)) if env_indices is None else np.asarray(env_indices, dtype=np.int64)
    seen = np.asarray(semantics["seen_item"])[idx, np.asarray(seats)[idx]]
    valid = seen >= 0
    item = np.maximum(seen, 0)
    if game_name == "TemporalG":
        attribute = np.asarray(semantics["spawn_times"])[idx, item].astype(np.int64)
    else:
        scores = np.asarray(semantics["scores"])[idx, item]
        valid &= scores > 0
        attribute = score_bins(scores)
    goal = (seen == np.asarray(semantics["goal_item"])[idx]).astype(np.int64)
    return np.where(valid, attribute, -1), np.where(valid, goal, -1)


def _mi(x: np.ndarray, y: np.ndarray) -> float:
    return mutual_information(x, y) if x.size >= 2 else NAN


def token_information(tokens: np.ndarray, attribute: np.ndarray, goal: np.ndarray, step: np.ndarray) -> dict:
    """MI (bits) of tokens with the private attribute and the goal bit: pooled, first, later.

    All inputs are flat arrays over the same samples; samples with ``attribute < 0`` are left
    out. Keys ``mi_bin``, ``mi_bin_first``, ``mi_bin_later``, ``mi_goal``, ``mi_goal_first``,
    ``mi_goal_later``, ``h_token`` (token entropy), ``h_bin`` (attribute entropy: the most
    ``mi_bin`` can be), ``n_tokens``, ``n_first``; ``mi_bin_chance``, ``mi_bin_first_chance``,
    ``mi_goal_chance``, ``mi_goal_first_chance``: the same estimates with the attribute shuffled
    (a fixed permutation), i.e. the plug-in bias at this sample size. NaN where fewer than 2
    samples qualify.
    """
    tokens, attribute, goal, step = (np.asarray(a).reshape(-1) for a in (tokens, attribute, goal, step))
    if not tokens.shape == attribute.shape == goal.shape == step.shape:
        raise ValueError(f"tokens/attribute/goal/step must have the same length, got {tokens.shape}, "
                         f"{attribute.shape}, {goal.shape}, {step.shape}")
    valid = attribute >= 0
    out: dict[str, float] = {}
    for suffix, sel in (("", valid), ("_first", valid & (step == 0)), ("_later", valid & (step > 0))):
        out[f"mi_bin{suffix}"] = _mi(tokens[sel], attribute[sel])
        out[f"mi_goal{suffix}"] = _mi(tokens[sel], goal[sel])
        if suffix != "_later":
            perm = np.random.default_rng(0).permutation(int(sel.sum()))
            out[f"mi_bin{suffix}_chance"] = _mi(tokens[sel], attribute[sel][perm])
            out[f"mi_goal{suffix}_chance"] = _mi(tokens[sel], goal[sel][perm])
    out["h_token"] = entropy(tokens[valid]) if valid.any() else NAN
    out["h_bin"] = entropy(attribute[valid]) if valid.any() else NAN
    out["n_tokens"] = int(valid.sum())
    out["n_first"] = int((valid & (step == 0)).sum())
    return out


def _distribution_probs(policy: Any, obs: dict, states: tuple, starts: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """(action probs, message probs) of a policy whose ``get_distribution`` gives a MultiCategorical."""
    distribution, _ = policy.get_distribution(obs, states, starts)
    heads = distribution.distribution  # SB3 reuses this object at the next call: read it now
    return heads[0].probs, heads[1].probs


def _all_message_probs(policy: Any, grid: th.Tensor, position: th.Tensor, states: tuple, k: int):
    """Head probabilities of every row with every message value, rows-major ``(n * k, dim)``.

    A ``ForagingLstmPolicy`` with the paper's encoder computes the grid and position encoders once
    per row and the message encoder once per value (the features are a concatenation), then one
    LSTM step over the ``n * k`` rows; any other policy goes through ``get_distribution``.
    """
    from sb3_foraging.agents import ForagingLstmPolicy

    n = grid.shape[0]
    extractor = getattr(policy, "features_extractor", None)
    if isinstance(policy, ForagingLstmPolicy) and getattr(extractor, "encoder", None) == "paper" \
            and policy.share_features_extractor:
        grid_features = extractor.grid_net(grid.reshape(n, -1))
        position_features = extractor.position_net(position.reshape(n, 2))
        message_features = extractor.message_net(extractor.message_embedding.weight)  # (k, dim)
        features = th.cat((grid_features.repeat_interleave(k, dim=0), position_features.repeat_interleave(k, dim=0),
                           message_features.repeat(n, 1)), dim=1)
        starts = th.zeros(n * k, dtype=th.float32, device=features.device)
        latent, _ = policy._process_sequence(features, states, starts, policy.lstm_actor)
        logits = policy.action_net(policy.mlp_extractor.forward_actor(latent))
        n_actions, _ = policy.head_sizes
        return th.softmax(logits[:, :n_actions], dim=1), th.softmax(logits[:, n_actions:], dim=1)
    obs = {"grid": grid.repeat_interleave(k, dim=0), "position": position.reshape(n, 2).repeat_interleave(k, dim=0),
           "message": th.arange(k, device=grid.device).repeat(n)}
    return _distribution_probs(policy, obs, states, th.zeros(n * k, dtype=th.float32, device=grid.device))


@th.no_grad()
def message_sensitivity(policy: Any, grid: np.ndarray, position: np.ndarray, message: np.ndarray,
                        states: tuple[np.ndarray, np.ndarray], vocab_size: int) -> dict:
    """Mean total-variation change of the policy's heads when the received message is replaced.

    Rows ``i`` (one rollout step each) are evaluated from their stored LSTM states ``states``
    (``h, c`` of shape ``(n_layers, n, hidden)``) with every message value ``0 .. vocab_size``
    (``vocab_size`` = nothing received) in **one** forward of ``n * (vocab_size + 1)`` rows.

    :param policy: anything with SB3's recurrent ``get_distribution(obs, lstm_states,
        episode_starts)`` returning a MultiCategorical (action head, message head).
    :param message: ``(n,)`` the message actually received (a token ``< vocab_size``).
    :return: ``sens_action_tv_nothing`` (real vs nothing received), ``sens_action_tv_token`` (real
        vs each other token, averaged), the same two for the message head, ``n_sensitivity``.
    """
    message = np.asarray(message).reshape(-1).astype(np.int64)
    n = message.shape[0]
    if n == 0:
        return {**{k: NAN for k in _SENS_KEYS}, "n_sensitivity": 0}
    if message.min() < 0 or message.max() >= vocab_size:
        raise ValueError(f"message: expected received tokens in [0, {vocab_size}), got range "
                         f"[{message.min()}, {message.max()}]")
    device = getattr(policy, "device", th.device("cpu"))
    k = vocab_size + 1
    grid_t = th.as_tensor(np.asarray(grid), dtype=th.float32, device=device)
    pos_t = th.as_tensor(np.asarray(position), dtype=th.float32, device=device)
    h, c = (th.as_tensor(np.asarray(s), dtype=th.float32, device=device).repeat_interleave(k, dim=1) for s in states)
    action_probs, message_probs = _all_message_probs(policy, grid_t, pos_t, (h, c), k)
    out: dict[str, Any] = {"n_sensitivity": n}
    rows = th.arange(n, device=device)
    real_msg = th.as_tensor(message, device=device)
    other = th.ones((n, vocab_size), dtype=th.bool, device=device)
    other[rows, real_msg] = False
    for head, probs in (("action", action_probs), ("message", message_probs)):
        probs = probs.reshape(n, k, -1)
        real = probs[rows, real_msg]  # (n, dim)
        tv = 0.5 * (probs - real[:, None, :]).abs().sum(dim=-1)  # (n, k)
        out[f"sens_{head}_tv_nothing"] = float(tv[:, vocab_size].mean())
        out[f"sens_{head}_tv_token"] = float(tv[:, :vocab_size][other].mean()) if vocab_size > 1 else NAN
    return out


def sensitivity_from_buffer(policy: Any, buffer: Any, vocab_size: int, n_samples: int,
                            rng: np.random.Generator) -> dict:
    """:func:`message_sensitivity` on up to ``n_samples`` random steps of a full recurrent buffer.

    Uses the buffer's ``(n_steps, n_envs, ...)`` arrays before training reshapes them (i.e. at
    rollout end); steps where nothing was received are skipped. NaNs when unavailable.
    """
    empty = {**{k: NAN for k in _SENS_KEYS}, "n_sensitivity": 0}
    if buffer is None or not getattr(buffer, "full", False) or getattr(buffer, "generator_ready", True):
        return empty
    observations = getattr(buffer, "observations", None)
    if not isinstance(observations, dict) or "message" not in observations:
        return empty
    message = np.asarray(observations["message"]).reshape(buffer.buffer_size, buffer.n_envs)
    candidates = np.flatnonzero(message.reshape(-1) < vocab_size)
    if candidates.size == 0:
        return empty
    chosen = rng.choice(candidates, size=min(int(n_samples), candidates.size), replace=False)
    step, env = np.divmod(chosen, buffer.n_envs)
    h = np.asarray(buffer.hidden_states_pi)[step, :, env].swapaxes(0, 1)  # (n_layers, n, hidden)
    c = np.asarray(buffer.cell_states_pi)[step, :, env].swapaxes(0, 1)
    return message_sensitivity(
        policy, observations["grid"][step, env], observations["position"][step, env],
        message[step, env].astype(np.int64), (h, c), vocab_size,
    )


def outcome_shares(counts: np.ndarray, names: Sequence[str]) -> dict:
    """``share_<name>`` of the finished episodes per outcome name (``none`` left out), ``episodes``."""
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum())
    out: dict[str, Any] = {f"share_{name}": (float(counts[i]) / total if total else NAN)
                           for i, name in enumerate(names) if name != "none"}
    out["episodes"] = total
    return out


def _fmt(value: Any, digits: int = 3) -> str:
    return "nan" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def format_summary(row: dict, attribute: str = "score bin") -> str:
    """One line: speaker MI, listener sensitivity and outcome shares of a diagnostics row."""
    shares = "/".join(_fmt(row.get(f"share_{k}"), 2) for k in ("success", "wrong_item", "timeout"))
    return (
        f"Language: MI(token; {attribute}) {_fmt(row.get('mi_bin'))} bits (chance {_fmt(row.get('mi_bin_chance'))}; "
        f"first token {_fmt(row.get('mi_bin_first'))}, chance {_fmt(row.get('mi_bin_first_chance'))}; "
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
        self.outcome_names = tuple(getattr(env, "outcome_names", ()))
        self._outcome_index = {name: i for i, name in enumerate(self.outcome_names)}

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
        self._row = 0
        self._turn_parts: list[tuple[np.ndarray, ...]] = []
        self._turn_sens: list[dict] = []
        self._turn_counts = np.zeros(len(self.outcome_names), dtype=np.int64)
        self._rollout_counts = np.zeros(len(self.outcome_names), dtype=np.int64)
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
                self._refresh(done_idx)  # the VecEnv has already reset them and drawn new seats
        self.turn_time_s += time.perf_counter() - start
        return True

    def _summary(self, parts: Sequence[tuple[np.ndarray, ...]], sens: Sequence[dict], counts: np.ndarray) -> dict:
        if parts:
            tokens, attribute, goal, step = (np.concatenate([p[i].reshape(-1) for p in parts]) for i in range(4))
        else:
            tokens = attribute = goal = step = np.zeros(0, dtype=np.int64)
        row = token_information(tokens, attribute, goal, step)
        for key in _SENS_KEYS:
            values = [s[key] for s in sens if not math.isnan(s[key])]
            row[key] = float(np.mean(values)) if values else NAN
        row.update(outcome_shares(counts, self.outcome_names))
        return row

    def _on_rollout_end(self) -> None:
        start = time.perf_counter()
        rows = self._row
        part = (self._tokens[:rows].copy(), self._attr_buf[:rows].copy(), self._goal_buf[:rows].copy(),
                self._step_buf[:rows].copy())
        sens = (sensitivity_from_buffer(self.model.policy, getattr(self.model, "rollout_buffer", None),
                                        self.vocab_size, self.n_samples, self.rng)
                if self.n_samples else {**{k: NAN for k in _SENS_KEYS}, "n_sensitivity": 0})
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
