"""Autoregressive action-plus-message head: the token first, then the action given the token.

Why: with the paper's factorised head ``pi(a|h) phi(m|h)`` the action
and the token of one step are sampled independently, so a policy cannot express "if I say
*stay*, I walk" within a step, and PPO's per-head gradients never see the joint change that the
speaking trap needs. Here ``pi(a, m | h) = phi(m | h) pi(a | h, m)`` with
``logits_a(h, m) = W_a h + b_a + E[m]``, ``E`` an ``(vocab, n_actions)`` table initialised to
zero (at initialisation the policy is exactly the paper's). Still reward-only and decentralised;
the network gains ``vocab * n_actions`` parameters (20 for ScoreG).

:class:`TokenThenActionDistribution` implements SB3's ``Distribution`` API (sampling, mode,
log-probability of ``[action, token]`` rows, entropy ``H(m) + H(a | m)``); ``distribution`` holds
the two ``Categorical`` heads as SB3's ``MultiCategoricalDistribution`` does, the action head
conditioned on the token once one is known (sampled, or given to :meth:`log_prob`), before that
the exact marginal ``sum_m phi(m) pi(a|m)``.
"""

from __future__ import annotations

import torch as th
from stable_baselines3.common.distributions import Distribution
from torch import nn
from torch.distributions import Categorical


class TokenThenActionDistribution(Distribution):
    """``phi(m | h) pi(a | h, m)`` over ``[action, token]`` rows (see module docstring)."""

    def __init__(self, n_actions: int, vocab_size: int) -> None:
        super().__init__()
        self.n_actions, self.vocab_size = int(n_actions), int(vocab_size)
        self.distribution: list[Categorical] = []

    def proba_distribution_net(self, latent_dim: int) -> nn.Module:
        return nn.Linear(latent_dim, self.n_actions + self.vocab_size)

    def proba_distribution(self, action_logits: th.Tensor, shift: th.Tensor) -> "TokenThenActionDistribution":  # type: ignore[override]
        """:param action_logits: ``(rows, n_actions + vocab)`` (base action logits, message logits);
        :param shift: ``(vocab, n_actions)`` the table ``E``."""
        self.base = action_logits[:, : self.n_actions]
        self.message = Categorical(logits=action_logits[:, self.n_actions :])
        self.shift = shift
        marginal = (self.message.probs[:, :, None] * th.softmax(self.base[:, None, :] + shift[None], dim=-1)).sum(1)
        self.distribution = [Categorical(probs=marginal), self.message]
        return self

    def condition(self, tokens: th.Tensor) -> Categorical:
        """Condition the action head on ``tokens`` ``(rows,)``; returns ``pi(a | h, m)``."""
        action = Categorical(logits=self.base + self.shift[tokens.long()])
        self.distribution = [action, self.message]
        return action

    def log_prob(self, actions: th.Tensor) -> th.Tensor:
        action = self.condition(actions[:, 1])
        return action.log_prob(actions[:, 0].long()) + self.message.log_prob(actions[:, 1].long())

    def entropy(self) -> th.Tensor:
        return self.distribution[0].entropy() + self.message.entropy()

    def sample(self) -> th.Tensor:
        tokens = self.message.sample()
        return th.stack([self.condition(tokens).sample(), tokens], dim=1)

    def mode(self) -> th.Tensor:
        tokens = th.argmax(self.message.probs, dim=1)
        return th.stack([th.argmax(self.condition(tokens).probs, dim=1), tokens], dim=1)

    def actions_from_params(self, action_logits: th.Tensor, shift: th.Tensor, deterministic: bool = False) -> th.Tensor:  # type: ignore[override]
        self.proba_distribution(action_logits, shift)
        return self.get_actions(deterministic=deterministic)

    def log_prob_from_params(self, action_logits: th.Tensor, shift: th.Tensor) -> tuple[th.Tensor, th.Tensor]:  # type: ignore[override]
        actions = self.actions_from_params(action_logits, shift)
        return actions, self.log_prob(actions)
