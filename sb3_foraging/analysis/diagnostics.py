"""Training diagnostics as pure functions: is a language forming?

The plateau (SR ~0.5: agents agree on *one* item without exchanging information) looks the same
in the success rate whether or not the agents have started to talk. Two cheap measures tell the
cases apart on the rollouts an agent has just collected (no extra environment steps); the
callbacks that compute them during training are in :mod:`sb3_foraging.population.diagnostics`.

- **Speaker information** (:func:`token_information`): plug-in mutual information (bits,
  :func:`~sb3_foraging.analysis.language.mutual_information`) between the tokens a seat sent and
  its private information (:func:`private_information`): in ScoreG / ScoreRG the score bin of the
  item its seat sees (10 bins of 25, :func:`~sb3_foraging.analysis.decoding.score_bins`), in
  TemporalG the spawn time of its item; and between the tokens and the bit "my item is the goal"
  (the higher score; the first to spawn). Pooled, and split into the first token of an episode
  (``_first``: sent from the first observation only) and later tokens (``_later``), and the first
  token of an episode that reaches the partner (``_first_heard``: under TemporalG's range the
  tokens sent before the agents meet are never delivered, so ``_first`` says little there). The plug-in
  estimate is biased upward by about ``(|tokens|-1)(|bins|-1) / (2 n ln 2)`` bits (~0.005 bits for
  4 tokens x 10 bins over one 4096-step rollout, ~0.04 bits over its ~450 first tokens), so
  ``*_chance`` keys give the same estimate with the attribute shuffled: the level of no information.
- **Listener sensitivity** (:func:`message_sensitivity`): rows (rollout steps on which a message
  was received) are re-evaluated from their stored LSTM state with the received message replaced
  by every other value (each other token, and *nothing received*) in one batched forward;
  ``sens_action_tv_nothing`` / ``sens_action_tv_token`` are the mean total-variation changes of
  the action head, ``sens_message_tv_*`` those of the message head. A listener that ignores
  messages scores 0.

Outcome shares are :func:`sb3_foraging.analysis.metrics.outcome_shares_of_counts`.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from sb3_foraging.analysis.decoding import score_bins
from sb3_foraging.analysis.language import entropy, mutual_information

__all__ = [
    "SENSITIVITY_KEYS",
    "private_information",
    "token_information",
    "message_sensitivity",
    "sensitivity_from_buffer",
]

NAN = float("nan")
#: the listener-sensitivity keys of :func:`message_sensitivity` (besides ``n_sensitivity``)
SENSITIVITY_KEYS = ("sens_action_tv_nothing", "sens_action_tv_token", "sens_message_tv_nothing",
                    "sens_message_tv_token")


def _no_sensitivity() -> dict:
    return {**{k: NAN for k in SENSITIVITY_KEYS}, "n_sensitivity": 0}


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


def token_information(tokens: np.ndarray, attribute: np.ndarray, goal: np.ndarray, step: np.ndarray,
                      first_heard: Optional[np.ndarray] = None) -> dict:
    """MI (bits) of tokens with the private attribute and the goal bit: pooled, first, later.

    All inputs are flat arrays over the same samples; samples with ``attribute < 0`` are left
    out. Keys ``mi_bin``, ``mi_bin_first``, ``mi_bin_later``, ``mi_goal``, ``mi_goal_first``,
    ``mi_goal_later``, ``h_token`` (token entropy), ``h_bin`` (attribute entropy: the most
    ``mi_bin`` can be), ``n_tokens``, ``n_first``; ``mi_bin_chance``, ``mi_bin_first_chance``,
    ``mi_goal_chance``, ``mi_goal_first_chance``: the same estimates with the attribute shuffled
    (a fixed permutation), i.e. the plug-in bias at this sample size. NaN where fewer than 2
    samples qualify. ``first_heard`` (bool, per sample: the first token of its episode that the
    partner received) adds ``mi_bin_first_heard``, ``mi_goal_first_heard``, their ``_chance``
    and ``n_first_heard``.
    """
    tokens, attribute, goal, step = (np.asarray(a).reshape(-1) for a in (tokens, attribute, goal, step))
    if not tokens.shape == attribute.shape == goal.shape == step.shape:
        raise ValueError(f"tokens/attribute/goal/step must have the same length, got {tokens.shape}, "
                         f"{attribute.shape}, {goal.shape}, {step.shape}")
    valid = attribute >= 0
    splits = [("", valid), ("_first", valid & (step == 0)), ("_later", valid & (step > 0))]
    if first_heard is not None:
        first_heard = np.asarray(first_heard, dtype=bool).reshape(-1)
        if first_heard.shape != tokens.shape:
            raise ValueError(f"first_heard must have the length of tokens {tokens.shape}, got {first_heard.shape}")
        splits.append(("_first_heard", valid & first_heard))
    out: dict[str, float] = {}
    for suffix, sel in splits:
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
    if first_heard is not None:
        out["n_first_heard"] = int((valid & first_heard).sum())
    return out


def _distribution_probs(policy: Any, obs: dict, states: tuple, starts: Any) -> tuple[Any, Any]:
    """(action probs, message probs) of a policy whose ``get_distribution`` gives a MultiCategorical."""
    distribution, _ = policy.get_distribution(obs, states, starts)
    heads = distribution.distribution  # SB3 reuses this object at the next call: read it now
    return heads[0].probs, heads[1].probs


def _head_probs(policy: Any, obs: dict, states: tuple, starts: Any) -> tuple[Any, Any]:
    """(action probs, message probs) per row: a ``ForagingLstmPolicy`` through
    :meth:`~sb3_foraging.agents.policy.ForagingLstmPolicy.head_probs` (the message mixture
    included), any other policy through ``get_distribution``."""
    from sb3_foraging.agents import ForagingLstmPolicy

    if not isinstance(policy, ForagingLstmPolicy):
        return _distribution_probs(policy, obs, states, starts)
    return policy.head_probs(obs, states, starts)


def message_sensitivity(policy: Any, obs: dict, states: tuple[np.ndarray, np.ndarray], vocab_size: int) -> dict:
    """Mean total-variation change of the policy's heads when the received message is replaced.

    Rows ``i`` (one rollout step each) are evaluated from their stored LSTM states ``states``
    (``h, c`` of shape ``(n_layers, n, hidden)``) with every message value ``0 .. vocab_size``
    (``vocab_size`` = nothing received) in **one** forward of ``n * (vocab_size + 1)`` rows.

    :param policy: a ``ForagingLstmPolicy``, or anything with SB3's recurrent
        ``get_distribution(obs, lstm_states, episode_starts)`` returning a MultiCategorical
        (action head, message head).
    :param obs: the rows' observations, every key of the policy's observation space with leading
        dimension ``n``; ``obs["message"]`` ``(n,)`` is the message actually received (a token
        ``< vocab_size``).
    :return: ``sens_action_tv_nothing`` (real vs nothing received), ``sens_action_tv_token`` (real
        vs each other token, averaged), the same two for the message head, ``n_sensitivity``.
    """
    import torch as th

    message = np.asarray(obs["message"]).reshape(-1).astype(np.int64)
    n = message.shape[0]
    if n == 0:
        return _no_sensitivity()
    if message.min() < 0 or message.max() >= vocab_size:
        raise ValueError(f"message: expected received tokens in [0, {vocab_size}), got range "
                         f"[{message.min()}, {message.max()}]")
    device = getattr(policy, "device", th.device("cpu"))
    k = vocab_size + 1
    rows_obs = {key: th.as_tensor(np.asarray(value), device=device).repeat_interleave(k, dim=0)
                for key, value in obs.items() if key != "message"}
    rows_obs = {key: value.float() if value.is_floating_point() else value for key, value in rows_obs.items()}
    rows_obs["message"] = th.arange(k, device=device).repeat(n)
    with th.no_grad():
        h, c = (th.as_tensor(np.asarray(s), dtype=th.float32, device=device).repeat_interleave(k, dim=1)
                for s in states)
        starts = th.zeros(n * k, dtype=th.float32, device=device)
        action_probs, message_probs = _head_probs(policy, rows_obs, (h, c), starts)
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
    if buffer is None or not getattr(buffer, "full", False) or getattr(buffer, "generator_ready", True):
        return _no_sensitivity()
    observations = getattr(buffer, "observations", None)
    if not isinstance(observations, dict) or "message" not in observations:
        return _no_sensitivity()
    message = np.asarray(observations["message"]).reshape(buffer.buffer_size, buffer.n_envs)
    candidates = np.flatnonzero(message.reshape(-1) < vocab_size)
    if candidates.size == 0:
        return _no_sensitivity()
    chosen = rng.choice(candidates, size=min(int(n_samples), candidates.size), replace=False)
    step, env = np.divmod(chosen, buffer.n_envs)
    h = np.asarray(buffer.hidden_states_pi)[step, :, env].swapaxes(0, 1)  # (n_layers, n, hidden)
    c = np.asarray(buffer.cell_states_pi)[step, :, env].swapaxes(0, 1)
    obs = {key: np.asarray(value)[step, env] for key, value in observations.items() if key != "message"}
    obs["message"] = message[step, env].astype(np.int64)
    return message_sensitivity(policy, obs, (h, c), vocab_size)
