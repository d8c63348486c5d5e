"""``ForagingRPPO``: sb3-contrib ``RecurrentPPO`` with the fast buffer and population progress.

What differs from ``RecurrentPPO`` (nothing of ``train`` is copied):

* ``_setup_model`` swaps the stock Dict buffer for :class:`FastRecurrentDictRolloutBuffer`
  (sb3-contrib's ``RecurrentPPO`` takes no ``rollout_buffer_class``);
* ``ent_coef`` is fixed to 1.0: :class:`ForagingLstmPolicy` returns the weighted entropy
  ``action_ent_coef * H_a + message_ent_coef * H_m``; optional ``action_ent_coef`` /
  ``message_ent_coef`` arguments (floats or schedules of the progress remaining) drive the
  policy's coefficients before each ``train()``, which also logs the raw per-head entropies;
* ``progress_total_timesteps``: when set, the learning-rate / clip schedules follow
  ``num_timesteps / progress_total_timesteps`` (the agent's whole planned budget), so that calling
  ``learn()`` once per turn with ``reset_num_timesteps=False`` anneals over the population run
  rather than over each turn;
* ``compact_minibatches`` (default True): the buffer yields minibatches without padding rows and
  the policy pads only inside the LSTM call, so the extractor and heads process the ~1024 real
  rows instead of ~1.5-1.7x as many (same samples, same sequence cuts; equal to the stock path
  within float rounding, tested);
* ``num_threads`` (default ``None``: leave torch's setting; scripts choose it, see below);
* ``partner_experience`` (default False): each ``train()`` also uses the complete episodes this
  agent's frozen snapshots played as other learners' partners since its last update (on-policy:
  same weights), fetched through ``partner_experience_source`` (the population driver sets it;
  see :mod:`sb3_foraging.population.experience`). Their minibatches follow the rollout's own in
  each epoch of the stock ``train()``.

Saved zips are ordinary ``RecurrentPPO`` zips: ``RecurrentPPO.load(path)`` works (the policy class
is pickled by reference to ``sb3_foraging.agents.policy``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.buffers import RecurrentDictRolloutBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file

from sb3_foraging.agents.buffer import FastRecurrentDictRolloutBuffer, experience_buffer
from sb3_foraging.agents.policy import ForagingLstmPolicy

Coef = float | Callable[[float], float] | None


class ForagingRPPO(RecurrentPPO):
    """RecurrentPPO for Foraging agents (see module docstring).

    :param progress_total_timesteps: planned env steps of this agent over the whole run (``None``:
        stock behaviour, progress relative to the current ``learn()`` call).
    :param action_ent_coef: ``None`` (keep the policy's value) or a float / schedule
        ``f(progress_remaining)`` written into ``policy.action_ent_coef`` before each update.
    :param message_ent_coef: same for ``policy.message_ent_coef``.
    :param num_threads: ``torch.set_num_threads(num_threads)`` at construction (process-wide);
        ``None`` (default) leaves torch's setting alone: a library constructor should not change
        process-wide state behind the caller's back. ``scripts/train.py --num-threads`` picks it.
        On the 2-core machine two threads make ``train()`` faster when the machine is otherwise
        idle, but several times *slower* as soon as another process competes for the cores
        (OpenMP threads spin-wait), and the thread count can change float rounding.
    :param compact_minibatches: train on unpadded minibatches (needs ``ForagingLstmPolicy``; the
        LSTM still runs on the padded layout, extractor / heads / losses on real rows only).
    :param partner_experience: also train on this agent's partner-seat episodes (see module
        docstring); needs a ``ForagingLstmPolicy`` and a driver that records them.
    Other arguments are ``RecurrentPPO``'s; with a ``ForagingLstmPolicy`` ``ent_coef`` must be 1.0
    (the default; with any other recurrent policy it defaults to RecurrentPPO's 0.0).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        **RecurrentPPO.policy_aliases,
        "ForagingLstmPolicy": ForagingLstmPolicy,
    }

    def __init__(
        self,
        policy: str | type[ForagingLstmPolicy],
        env: Any,
        ent_coef: float | None = None,
        progress_total_timesteps: int | None = None,
        action_ent_coef: Coef = None,
        message_ent_coef: Coef = None,
        num_threads: int | None = None,
        compact_minibatches: bool = True,
        partner_experience: bool = False,
        **kwargs: Any,
    ) -> None:
        policy_class = self.policy_aliases.get(policy, policy) if isinstance(policy, str) else policy
        foraging_policy = isinstance(policy_class, type) and issubclass(policy_class, ForagingLstmPolicy)
        if ent_coef is None:
            ent_coef = 1.0 if foraging_policy else 0.0
        if foraging_policy and ent_coef != 1.0:
            raise ValueError(
                f"ForagingRPPO needs ent_coef=1.0 (got ent_coef={ent_coef!r}): the policy weights the entropies "
                "itself; set action_ent_coef / message_ent_coef instead"
            )
        if progress_total_timesteps is not None and progress_total_timesteps <= 0:
            raise ValueError(f"progress_total_timesteps must be positive or None, got {progress_total_timesteps!r}")
        for name, value in (("action_ent_coef", action_ent_coef), ("message_ent_coef", message_ent_coef)):
            if value is not None and not callable(value) and (not np.isfinite(value) or value < 0):
                raise ValueError(f"{name} must be None, a schedule or a finite number >= 0, got {value!r}")
        if num_threads is not None:
            if int(num_threads) < 1:
                raise ValueError(f"num_threads must be >= 1, got {num_threads!r}")
            th.set_num_threads(int(num_threads))
        self.progress_total_timesteps = progress_total_timesteps
        self.action_ent_coef = action_ent_coef
        self.message_ent_coef = message_ent_coef
        self.compact_minibatches = bool(compact_minibatches)
        if partner_experience and not foraging_policy:
            raise ValueError("partner_experience=True needs a ForagingLstmPolicy")
        self.partner_experience = bool(partner_experience)
        #: partner-experience rows trained on so far (own rollout rows are num_timesteps)
        self.partner_experience_rows = 0
        #: ``f(version) -> rows or None``: this agent's partner episodes played with weights ``version``
        self.partner_experience_source: Callable[[int], dict | None] | None = None
        super().__init__(policy, env, ent_coef=ent_coef, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        stock = self.rollout_buffer
        if type(stock) is RecurrentDictRolloutBuffer:
            self.rollout_buffer = FastRecurrentDictRolloutBuffer(
                self.n_steps,
                self.observation_space,
                self.action_space,
                stock.hidden_state_shape,
                self.device,
                gamma=self.gamma,
                gae_lambda=self.gae_lambda,
                n_envs=self.n_envs,
            )
            self.rollout_buffer.compact = bool(getattr(self, "compact_minibatches", True)) and isinstance(
                self.policy, ForagingLstmPolicy
            )

    def _update_current_progress_remaining(self, num_timesteps: int, total_timesteps: int) -> None:
        if self.progress_total_timesteps:
            self._current_progress_remaining = max(0.0, 1.0 - float(num_timesteps) / float(self.progress_total_timesteps))
        else:
            super()._update_current_progress_remaining(num_timesteps, total_timesteps)

    def _apply_entropy_schedules(self) -> None:
        for name in ("action_ent_coef", "message_ent_coef"):
            value = getattr(self, name, None)
            if value is not None and hasattr(self.policy, name):
                setattr(self.policy, name, float(value(self._current_progress_remaining) if callable(value) else value))

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "partner_experience_source"]

    def _attach_partner_experience(self) -> int:
        """Hang this agent's partner episodes under the rollout buffer; returns their row count."""
        source = getattr(self, "partner_experience_source", None)
        if not getattr(self, "partner_experience", False) or source is None:
            return 0
        data = source(int(self._n_updates))
        if data is None or len(data["rewards"]) < 2:  # a 1-row minibatch has no advantage std
            return 0
        lstm = self.policy.lstm_actor
        self.rollout_buffer.extra = experience_buffer(
            data, self.observation_space, self.action_space, lstm.num_layers, lstm.hidden_size, self.device,
            self.gamma, self.gae_lambda,
        )
        return int(len(data["rewards"]))

    def train(self) -> None:
        """Stock ``RecurrentPPO.train`` plus partner experience and per-head entropy logging."""
        self._apply_entropy_schedules()
        extra_rows = self._attach_partner_experience()
        policy, buffer = self.policy, self.rollout_buffer
        record = isinstance(policy, ForagingLstmPolicy) and isinstance(buffer, FastRecurrentDictRolloutBuffer)
        if record:
            policy.entropy_log, buffer.mask_log = [], []
        try:
            super().train()
            entropies = policy.entropy_log if record else None
            masks = buffer.mask_log if record else None
        finally:
            if record:
                policy.entropy_log, buffer.mask_log = None, None
            if isinstance(buffer, FastRecurrentDictRolloutBuffer):
                buffer.extra = None
        if getattr(self, "partner_experience", False):
            self.partner_experience_rows += extra_rows
            self.logger.record("train/partner_experience_rows", extra_rows)
        if record and entropies and len(entropies) == len(masks):
            weights = th.cat(masks)
            sums = (th.cat(entropies) * weights[:, None]).sum(dim=0) / weights.sum()
            self.logger.record("train/action_entropy", sums[0].item())
            self.logger.record("train/message_entropy", sums[1].item())
        if isinstance(policy, ForagingLstmPolicy):
            self.logger.record("train/action_ent_coef", policy.action_ent_coef)
            self.logger.record("train/message_ent_coef", policy.message_ent_coef)


def _vocab_of(observation_space: spaces.Space, action_space: spaces.Space) -> int | None:
    """Vocabulary size implied by the spaces (message head width), or None if not a Foraging agent."""
    if isinstance(action_space, spaces.MultiDiscrete) and len(action_space.nvec) == 2:
        return int(action_space.nvec[1])
    if isinstance(observation_space, spaces.Dict) and isinstance(observation_space.spaces.get("message"), spaces.Discrete):
        return int(observation_space["message"].n) - 1
    return None


def check_agent_spaces(path: str | Path, observation_space: Any, action_space: Any) -> None:
    """Raise ``ValueError`` unless the zip at ``path`` was saved for these spaces.

    The message names both vocabulary sizes (the usual cause: an agent trained with
    ``vocab_size=4`` loaded for a ``vocab_size=8`` game) and both spaces.
    """
    data, _, _ = load_from_zip_file(path, device="cpu", load_data=True, print_system_info=False)
    if data is None or "observation_space" not in data or "action_space" not in data:
        raise ValueError(f"{path} is not an SB3 agent zip (no saved spaces)")
    saved_obs, saved_act = data["observation_space"], data["action_space"]
    if saved_obs != observation_space or saved_act != action_space:
        saved_vocab, env_vocab = _vocab_of(saved_obs, saved_act), _vocab_of(observation_space, action_space)
        reason = (
            f"vocabulary mismatch: agent vocab_size={saved_vocab}, env vocab_size={env_vocab}"
            if saved_vocab != env_vocab
            else f"space mismatch (agent vocab_size={saved_vocab}, env vocab_size={env_vocab})"
        )
        raise ValueError(
            f"cannot load {path} for this env: {reason}; agent observation_space={saved_obs}, "
            f"action_space={saved_act}; env observation_space={observation_space}, action_space={action_space}"
        )


def load_agent(
    path: str | Path,
    env: Any = None,
    cls: type[RecurrentPPO] = ForagingRPPO,
    device: th.device | str = "auto",
    **kwargs: Any,
) -> RecurrentPPO:
    """Load an agent zip, checking first that its spaces match ``env`` (if given).

    A mismatch raises ``ValueError`` naming both vocabulary sizes (the usual cause: an agent
    trained with ``vocab_size=4`` evaluated on a ``vocab_size=8`` game) and both spaces.
    """
    if env is not None:
        check_agent_spaces(path, env.observation_space, env.action_space)
    return cls.load(path, env=env, device=device, **kwargs)
