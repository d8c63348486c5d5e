"""Opt-in communication biases of Eccles et al. (2019), as extra per-sample loss terms.

**Departures from reward-only learning.** The paper this project reproduces trains on the game
reward only; these two auxiliary losses (Eccles, Bachrach, Lever, Lazaridou, Graepel: "Biases
for Emergent Communication in Multi-agent Reinforcement Learning", NeurIPS 2019) push the agents
to *talk* and to *listen* whatever the reward says. They are off by default
(``positive_signalling_coef = positive_listening_coef = 0``) and exist for the controlled
plateau experiments (docs/plateau.md); a result obtained with them is not a reward-only result.

- **Positive signalling** (speaker): maximise the entropy of the *batch-average* message policy
  ``H(mean_t pi_M(.|h_t))`` while keeping each state's message entropy near a target:
  ``L_ps(t) = coef * ( -H(pi_bar_M) + target_coef * (H(pi_M(.|h_t)) - H_target)^2 )``.
  Together the terms favour a high ``H(m) - H(m|h)``, i.e. messages that depend on the state.
  Defaults as in the paper's appendix: ``target_coef = 3``, ``H_target = 0.5 ln(vocab)`` nats.
  ``pi_bar_M`` averages the minibatch rows; with ``ForagingRPPO``'s compact minibatches (its
  default) those are exactly the real rows (padded minibatches would include padding rows).
- **Positive listening** (listener): maximise the total-variation distance (half the L1 norm the
  paper uses; the factor goes into the coefficient) between the action distribution with the
  messages received and the one with every received message of the sequence replaced by
  *nothing received*, from the same initial LSTM state:
  ``L_pl(t) = -coef * TV(pi_A(.|h_t), pi_A(.|h'_t))``. The no-message branch is a stop-gradient
  reference (the paper also keeps its no-message policy out of this loss), so the gradient
  moves the policy that acts on real messages away from what it would do without them.

How the terms reach the loss without copying ``RecurrentPPO.train``: ``ForagingRPPO`` runs with
``ent_coef = 1.0`` and SB3 adds ``-mean(entropy)`` to the loss, where ``entropy`` is what the
policy's ``evaluate_actions`` returns. With a bias active the policy returns
``weighted_entropy - bias_loss`` per sample, so the loss gains ``+mean(bias_loss)``. (SB3's
``train/entropy_loss`` log then includes the bias terms; ``bias/*`` keys log them separately.)
With both coefficients 0 the policy never calls into this module: bit-for-bit the old loss.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
import torch as th

__all__ = [
    "BiasConfig",
    "BIAS_KWARGS",
    "positive_signalling_loss",
    "total_variation",
    "bias_loss",
    "pop_bias_stats",
]

#: policy keyword arguments of the biases (``ForagingLstmPolicy`` accepts and saves them)
BIAS_KWARGS = (
    "positive_signalling_coef",
    "positive_listening_coef",
    "positive_signalling_target_entropy",
    "positive_signalling_target_coef",
)


def _check_nonneg(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or not np.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class BiasConfig:
    """Validated coefficients of the two biases (see module docstring).

    :param positive_signalling_coef: weight of ``L_ps`` (0: off).
    :param positive_listening_coef: weight of ``L_pl`` (0: off).
    :param positive_signalling_target_entropy: ``H_target`` in nats (``None``: 0.5 ln(vocab)).
    :param positive_signalling_target_coef: weight of the squared entropy gap inside ``L_ps``.
    """

    positive_signalling_coef: float = 0.0
    positive_listening_coef: float = 0.0
    positive_signalling_target_entropy: Optional[float] = None
    positive_signalling_target_coef: float = 3.0

    def __post_init__(self) -> None:
        for name in ("positive_signalling_coef", "positive_listening_coef", "positive_signalling_target_coef"):
            object.__setattr__(self, name, _check_nonneg(name, getattr(self, name)))
        if self.positive_signalling_target_entropy is not None:
            object.__setattr__(self, "positive_signalling_target_entropy",
                               _check_nonneg("positive_signalling_target_entropy", self.positive_signalling_target_entropy))

    @property
    def active(self) -> bool:
        return self.positive_signalling_coef > 0.0 or self.positive_listening_coef > 0.0

    def target_entropy(self, vocab_size: int) -> float:
        """``H_target`` in nats for a vocabulary of ``vocab_size`` tokens."""
        if self.positive_signalling_target_entropy is not None:
            return self.positive_signalling_target_entropy
        return 0.5 * math.log(vocab_size)

    def kwargs(self) -> dict:
        """The policy keyword arguments (for ``_get_constructor_parameters``)."""
        return {name: getattr(self, name) for name in BIAS_KWARGS}


def _entropy(probs: th.Tensor) -> th.Tensor:
    """Entropy (nats) along the last axis; 0 log 0 = 0."""
    return -(probs * th.log(probs.clamp_min(1e-12))).sum(dim=-1)


def positive_signalling_loss(
    message_probs: th.Tensor,
    message_entropy: th.Tensor,
    coef: float,
    target_entropy: float,
    target_coef: float,
) -> tuple[th.Tensor, th.Tensor]:
    """Per-sample ``L_ps`` ``(rows,)`` and the batch-average policy's entropy (nats).

    :param message_probs: ``(rows, vocab)`` message-head probabilities of the minibatch.
    :param message_entropy: ``(rows,)`` per-state message entropies (nats).
    """
    mean_entropy = _entropy(message_probs.mean(dim=0))
    gap = message_entropy - float(target_entropy)
    return float(coef) * (float(target_coef) * gap * gap - mean_entropy), mean_entropy


def total_variation(p: th.Tensor, q: th.Tensor) -> th.Tensor:
    """``0.5 * sum |p - q|`` along the last axis."""
    return 0.5 * (p - q).abs().sum(dim=-1)


def _no_message_obs(obs: dict, vocab_size: int) -> dict:
    """``obs`` with every received message replaced by *nothing received* (value ``vocab_size``)."""
    message = obs["message"]
    if message.is_floating_point() and message.dim() >= 2 and message.shape[-1] == vocab_size + 1:
        nothing = th.zeros_like(message)
        nothing[..., vocab_size] = 1.0  # already one-hot
    else:
        nothing = th.full_like(message, vocab_size)
    return {**obs, "message": nothing}


def _add_stats(policy: Any, **values: th.Tensor) -> None:
    stats = getattr(policy, "bias_stats", None)
    if stats is None:
        stats = policy.bias_stats = {}
    for key, value in values.items():
        total, count = stats.get(key, (0.0, 0))
        stats[key] = (total + float(value), count + 1)


def pop_bias_stats(policy: Any) -> dict[str, float]:
    """Means of the bias terms since the last call (per minibatch), then reset; ``{}`` if none."""
    stats = getattr(policy, "bias_stats", None)
    if not stats:
        return {}
    policy.bias_stats = {}
    return {key: total / count for key, (total, count) in stats.items() if count}


def bias_loss(policy: Any, obs: Any, distribution: Any, entropies: th.Tensor, lstm_states: Any,
              episode_starts: th.Tensor) -> th.Tensor:
    """Per-sample bias loss of ``policy.biases`` for one minibatch (zeros when none is active).

    ``ForagingLstmPolicy.evaluate_actions`` subtracts it from the weighted entropy it returns, so
    with ``ent_coef=1`` RecurrentPPO's loss gains ``+mean(bias_loss)`` and nothing else changes.
    """
    config: BiasConfig = policy.biases
    bias = th.zeros_like(entropies[:, 0])
    n_actions, vocab_size = policy.head_sizes
    if config.positive_signalling_coef > 0.0:
        loss_ps, mean_entropy = positive_signalling_loss(
            distribution.distribution[1].probs, entropies[:, 1], config.positive_signalling_coef,
            config.target_entropy(vocab_size), config.positive_signalling_target_coef,
        )
        bias = bias + loss_ps
        _add_stats(policy, positive_signalling_loss=loss_ps.detach().mean(), average_message_entropy=mean_entropy.detach())
    if config.positive_listening_coef > 0.0:
        with th.no_grad():
            silent_obs = _no_message_obs(obs, vocab_size)
            features = policy.extract_features(silent_obs)
            latent, _ = policy._process_sequence(features, lstm_states.pi, episode_starts, policy.lstm_actor)
            logits = policy.actor_logits(policy.mlp_extractor.forward_actor(latent))
            silent_probs = th.softmax(logits[:, :n_actions], dim=1)
        tv = total_variation(distribution.distribution[0].probs, silent_probs)
        bias = bias - config.positive_listening_coef * tv
        _add_stats(policy, positive_listening_tv=tv.detach().mean())
    return bias
