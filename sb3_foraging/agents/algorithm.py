"""``ForagingRPPO``: sb3-contrib ``RecurrentPPO`` with its own update, the fast buffer and population progress.

What differs from ``RecurrentPPO`` (no SB3 code is copied):

* ``train`` is written here (non-Foraging policies keep the stock one): per minibatch
  ``policy.evaluate_heads`` gives values, per-head log-probs and raw entropies; the clipped
  surrogate uses the joint ratio ``r_a * r_m`` (SB3's) or, with ``clip_per_head=True``, the
  paper's ``J_a + J_m`` with each head's ratio clipped on its own (per-head old log-probs from a
  no-grad pass before the first weight change); clipped value loss, weighted entropies, and the
  opt-in biases as an explicit term. With joint clipping and fp32 it equals the stock update (tested);
* ``precision="bf16"``: bf16 autocast around the update's forward passes (:mod:`.precision`);
* ``message_explore`` / ``message_explore_steps``: the message head mixed with the uniform
  distribution, annealed over the agent's first env steps (``ForagingLstmPolicy.actor_logits``);
* ``learning_rate_after`` / ``learning_rate_after_steps``: from the agent's
  ``learning_rate_after_steps``-th env step on, the learning rate is ``learning_rate_after``
  (a high rate forms the code and leaves the plateau sooner, a lower one climbs the last
  points faster: docs/plateau.md); counted in env steps like the exploration, not in budget;

* ``_setup_model`` swaps the stock Dict buffer for :class:`FastRecurrentDictRolloutBuffer`
  (sb3-contrib's ``RecurrentPPO`` takes no ``rollout_buffer_class``);
* ``ent_coef`` is fixed to 1.0 (the policy's ``evaluate_actions`` returns the weighted entropy
  ``action_ent_coef * H_a + message_ent_coef * H_m``, so a plain ``RecurrentPPO`` loading a zip
  still trains the paper's loss); optional ``action_ent_coef`` /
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
* ``partner_experience`` (default False): each ``train()`` also uses the steps this agent's
  frozen snapshots played as other learners' partners with its current weights (on-policy),
  handed down by the population driver before each update through ``set_partner_experience``
  (:class:`sb3_foraging.population.experience.PartnerExperienceCallback`): complete episodes
  and fragments of episodes that straddle a turn boundary. A fragment cut at the turn boundary is
  bootstrapped with this agent's value at the cut (computed here, before the update, with the
  snapshot's weights); one that starts there starts from the LSTM state its snapshot acted from.
  Their minibatches follow the rollout's own in each epoch;
* ``train/message_entropy`` is the entropy of the message distribution the agent samples from
  (with ``message_explore`` the mixture, ``log V`` at weight 1); ``train/message_entropy_head``
  that of the message head alone (the policy's own softmax, what the mixture anneals to).

Saved zips are ordinary ``RecurrentPPO`` zips: ``RecurrentPPO.load(path)`` works (the policy class
is pickled by reference to ``sb3_foraging.agents.policy``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.buffers import RecurrentDictRolloutBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.utils import explained_variance, obs_as_tensor, update_learning_rate

from sb3_foraging.agents.biases import bias_loss
from sb3_foraging.agents.buffer import (
    FastRecurrentDictRolloutBuffer,
    ForagingRolloutSamples,
    balanced_batch_size,
    experience_buffer,
)
from sb3_foraging.agents.policy import ForagingLstmPolicy
from sb3_foraging.agents.precision import autocast, resolve_precision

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
    #: constructor arguments kept under another attribute (what a continued run compares and sets)
    HYPERPARAMETER_ATTRIBUTES: ClassVar[dict[str, str]] = {"precision": "precision_requested"}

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
        clip_per_head: bool = False,
        precision: str = "fp32",
        message_explore: float = 0.0,
        message_explore_steps: int | None = None,
        learning_rate_after: float | None = None,
        learning_rate_after_steps: int | None = None,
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
        if isinstance(message_explore, bool) or not isinstance(message_explore, (int, float)) or not 0.0 <= message_explore <= 1.0:
            raise ValueError(f"message_explore must be a number in [0, 1], got {message_explore!r}")
        if message_explore_steps is not None and (isinstance(message_explore_steps, bool) or int(message_explore_steps) < 1):
            raise ValueError(f"message_explore_steps must be None or an integer >= 1, got {message_explore_steps!r}")
        if (learning_rate_after is None) != (learning_rate_after_steps is None):
            raise ValueError("learning_rate_after and learning_rate_after_steps go together, got "
                             f"learning_rate_after={learning_rate_after!r}, "
                             f"learning_rate_after_steps={learning_rate_after_steps!r}")
        if learning_rate_after is not None and (isinstance(learning_rate_after, bool)
                                                or not isinstance(learning_rate_after, (int, float))
                                                or not 0.0 < learning_rate_after < float("inf")):
            raise ValueError(f"learning_rate_after must be a number > 0, got {learning_rate_after!r}")
        if learning_rate_after_steps is not None and (isinstance(learning_rate_after_steps, bool)
                                                      or int(learning_rate_after_steps) < 0):
            raise ValueError(f"learning_rate_after_steps must be an integer >= 0, got {learning_rate_after_steps!r}")
        self.learning_rate_after = None if learning_rate_after is None else float(learning_rate_after)
        self.learning_rate_after_steps = None if learning_rate_after_steps is None else int(learning_rate_after_steps)
        self.message_explore = float(message_explore)
        self.message_explore_steps = None if message_explore_steps is None else int(message_explore_steps)
        if not isinstance(clip_per_head, (bool, np.bool_)):
            raise ValueError(f"clip_per_head must be True or False, got {clip_per_head!r}")
        self.clip_per_head = bool(clip_per_head)
        #: the precision asked for ("fp32" | "bf16") and the one used here (bf16 falls back to fp32 without support)
        self.precision_requested = precision
        self.precision = resolve_precision(precision)
        self.progress_total_timesteps = progress_total_timesteps
        self.action_ent_coef = action_ent_coef
        self.message_ent_coef = message_ent_coef
        self.compact_minibatches = bool(compact_minibatches)
        if partner_experience and not foraging_policy:
            raise ValueError("partner_experience=True needs a ForagingLstmPolicy")
        self.partner_experience = bool(partner_experience)
        #: partner-experience rows trained on so far (own rollout rows are num_timesteps)
        self.partner_experience_rows = 0
        #: partner episodes handed down for the next update (``set_partner_experience``)
        self._partner_experience_data: dict | None = None
        super().__init__(policy, env, ent_coef=ent_coef, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        # a zip saved with precision="bf16" and loaded on a CPU without bf16 falls back here
        self.precision = resolve_precision(getattr(self, "precision_requested", "fp32"))
        # the mixture from the start: a PolicyBank built before the first learn() copies it
        self._set_message_mix()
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

    def _update_learning_rate(self, optimizers: Any) -> None:
        """SB3's schedule, or ``learning_rate_after`` once this agent has ``learning_rate_after_steps`` env steps."""
        after = getattr(self, "learning_rate_after", None)
        if after is None or self.num_timesteps < self.learning_rate_after_steps:
            return super()._update_learning_rate(optimizers)
        self.logger.record("train/learning_rate", after)
        for optimizer in optimizers if isinstance(optimizers, (list, tuple)) else [optimizers]:
            update_learning_rate(optimizer, after)

    def message_mix_now(self) -> float:
        """Uniform-message weight for the next rollout: ``message_explore`` annealed linearly to 0 over
        the agent's first ``message_explore_steps`` env steps (constant when that is None)."""
        if self.message_explore <= 0.0:
            return 0.0
        if self.message_explore_steps is None:
            return self.message_explore
        return self.message_explore * max(0.0, 1.0 - self.num_timesteps / self.message_explore_steps)

    def _set_message_mix(self) -> None:
        """Write :meth:`message_mix_now` into the policy (rollouts, the update and snapshots use it)."""
        if isinstance(self.policy, ForagingLstmPolicy):
            self.policy.message_mix.fill_(self.message_mix_now())

    def _setup_learn(self, *args: Any, **kwargs: Any):
        result = super()._setup_learn(*args, **kwargs)
        self._set_message_mix()
        return result

    def _apply_entropy_schedules(self) -> None:
        for name in ("action_ent_coef", "message_ent_coef"):
            value = getattr(self, name, None)
            if value is not None and hasattr(self.policy, name):
                setattr(self.policy, name, float(value(self._current_progress_remaining) if callable(value) else value))

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_partner_experience_data", "_action_net_outputs"]

    def set_partner_experience(self, data: dict | None) -> None:
        """Partner episodes for the next update (the population driver hands them down before each one).

        :param data: rows as :func:`sb3_foraging.population.experience.gather_partner_experience`
            returns them, played with exactly this agent's current weights; ``None``: none.
        """
        self._partner_experience_data = data

    def _partner_experience_buffer(self) -> FastRecurrentDictRolloutBuffer | None:
        """The partner episodes handed down for this update, as a filled buffer (or None); consumed."""
        data, self._partner_experience_data = getattr(self, "_partner_experience_data", None), None
        if not getattr(self, "partner_experience", False):
            return None
        if data is None or len(data["rewards"]) < 2:  # a 1-row minibatch has no advantage std
            return None
        lstm = self.policy.lstm_actor
        cut_values = self._partner_cut_values(data) if "cut_hidden" in data else None
        buffer = experience_buffer(
            data, self.observation_space, self.action_space, lstm.num_layers, lstm.hidden_size, self.device,
            self.gamma, self.gae_lambda, cut_values=cut_values,
        )
        buffer.compact = self.rollout_buffer.compact
        return buffer

    @th.no_grad()
    def _partner_cut_values(self, data: dict) -> np.ndarray:
        """This agent's values where its truncated partner fragments were cut.

        Called before the update, so the weights are the snapshot's; fp32 and eval mode, as SB3
        bootstraps the end of a rollout (``collect_rollouts``).
        """
        policy, was_training = self.policy, self.policy.training
        obs = obs_as_tensor({key: np.asarray(value) for key, value in data["cut_obs"].items()}, self.device)
        state = tuple(
            th.as_tensor(np.asarray(data[name], dtype=np.float32), device=self.device).swapaxes(0, 1).contiguous()
            for name in ("cut_hidden", "cut_cell")
        )
        policy.set_training_mode(False)
        try:
            values = policy.predict_values(obs, state, th.zeros(state[0].shape[1], device=self.device))
        finally:
            policy.set_training_mode(was_training)
        return values.float().cpu().numpy().reshape(-1)

    def _autocast(self) -> contextlib.AbstractContextManager:
        """bf16 autocast for the forward passes when ``precision="bf16"`` (a no-op context otherwise)."""
        return autocast(self.precision, self.device)

    def _minibatches(self, buffers: list[FastRecurrentDictRolloutBuffer]) -> Iterator[ForagingRolloutSamples]:
        """One epoch: the rollout's own minibatches, then the partner experience's (balanced sizes)."""
        yield from buffers[0].get(self.batch_size)
        for extra in buffers[1:]:
            yield from extra.get(balanced_batch_size(extra.buffer_size * extra.n_envs, self.batch_size))

    #: rows per no-grad pass of :meth:`_store_old_head_log_probs`: large passes are ~9 % faster
    #: than minibatch-sized ones (bf16, 1 thread); the cap bounds the pass's activation memory
    old_log_prob_batch_size: int = 8192

    @th.no_grad()
    def _store_old_head_log_probs(self, buffer: FastRecurrentDictRolloutBuffer) -> None:
        """Per-head log-probs of the stored actions under the weights that collected them.

        ``train`` runs before any weight change of this update, so these are the behaviour
        policy's (as the stored joint log-probs are, but per head and in the update's precision).
        """
        policy, rows = self.policy, buffer.buffer_size * buffer.n_envs
        values = th.zeros((rows + 1, 2), device=self.device)
        for data in buffer.get(self.old_log_prob_batch_size, shuffle=False):
            with self._autocast():
                out = policy.evaluate_heads(data.observations, data.actions, data.lstm_states, data.episode_starts)
            values[data.rows] = out.log_probs.float()
        buffer.set_old_head_log_probs(values[:rows])

    def _minibatch_loss(self, data: ForagingRolloutSamples, clip_range: float, clip_range_vf: float | None) -> tuple:
        """PPO loss of one minibatch and its parts (see the class docstring for the terms)."""
        policy = self.policy
        mask = data.mask > 1e-8
        captured = getattr(self, "_action_net_outputs", None)
        if captured is not None:
            captured.clear()
        with self._autocast():
            out = policy.evaluate_heads(data.observations, data.actions, data.lstm_states, data.episode_starts)
        raw_logits = captured[0].detach() if captured else None
        advantages = data.advantages
        if self.normalize_advantage:
            advantages = (advantages - advantages[mask].mean()) / (advantages[mask].std() + 1e-8)
        if data.old_head_log_prob is not None:
            log_ratio_heads = out.log_probs - data.old_head_log_prob
            log_ratio = log_ratio_heads.sum(dim=1)
        else:
            log_ratio_heads, log_ratio = None, out.log_probs.sum(dim=1) - data.old_log_prob
        if self.clip_per_head:
            ratio = th.exp(log_ratio_heads)  # (rows, 2): J_a + J_m, each clipped on its own
            surrogate = th.min(advantages[:, None] * ratio, advantages[:, None] * th.clamp(ratio, 1 - clip_range, 1 + clip_range))
            policy_loss = -surrogate.sum(dim=1)[mask].mean()
            clip_fraction = (th.abs(ratio - 1) > clip_range).float()[mask].mean(dim=0)
        else:
            ratio = th.exp(log_ratio)
            surrogate = th.min(advantages * ratio, advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range))
            policy_loss = -surrogate[mask].mean()
            clip_fraction = (th.abs(ratio - 1) > clip_range).float()[mask].mean().reshape(1)
        values = out.values
        if clip_range_vf is not None:
            values = data.old_values + th.clamp(values - data.old_values, -clip_range_vf, clip_range_vf)
        value_loss = ((data.returns - values) ** 2)[mask].mean()
        entropy_loss = -policy.weighted_entropy(out.entropies)[mask].mean()
        loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
        bias = None
        if policy.biases.active:
            bias = bias_loss(policy, data.observations, out.distribution, out.entropies, data.lstm_states,
                             data.episode_starts)[mask].mean()
            loss = loss + bias
        with th.no_grad():
            approx_kl = ((th.exp(log_ratio) - 1) - log_ratio)[mask].mean()
            head_entropies = out.entropies[mask].mean(dim=0)
            # the message head's own entropy (= the mixture's when there is no mixture)
            message_head = head_entropies[1:]
            if raw_logits is not None:
                log_p = th.log_softmax(raw_logits[:, policy.head_sizes[0]:].float(), dim=1)
                message_head = -(log_p.exp() * log_p).sum(dim=1)[mask].mean().reshape(1)
            head_entropies = th.cat((head_entropies, message_head))
        return loss, policy_loss, value_loss, entropy_loss, bias, approx_kl, clip_fraction, head_entropies

    def train(self) -> None:
        """One PPO update, written here (see the class docstring); non-Foraging policies get the stock one."""
        policy = self.policy
        if not isinstance(policy, ForagingLstmPolicy) or not isinstance(self.rollout_buffer, FastRecurrentDictRolloutBuffer):
            return super().train()
        self._apply_entropy_schedules()
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        clip_range = float(self.clip_range(self._current_progress_remaining))
        clip_range_vf = None if self.clip_range_vf is None else float(self.clip_range_vf(self._current_progress_remaining))
        extra = self._partner_experience_buffer()
        buffers = [self.rollout_buffer] + ([extra] if extra is not None else [])
        if self.clip_per_head or self.precision != "fp32":
            for buffer in buffers:
                self._store_old_head_log_probs(buffer)
        logs: dict[str, list] = {key: [] for key in ("pg", "value", "entropy", "bias", "kl", "clip", "heads")}
        with self._capture_message_logits():
            loss = self._epochs(buffers, clip_range, clip_range_vf, logs)
        self._record_update(logs, loss, clip_range, clip_range_vf, extra)
        # the next rollout's mixture: set after the update, so the weights and the mixture of a
        # snapshot taken now are exactly what this agent's next rollout and update use
        self._set_message_mix()

    @contextlib.contextmanager
    def _capture_message_logits(self) -> Iterator[None]:
        """With a message mixture on, keep the raw head logits of each forward (``action_net``'s
        output) for ``train/message_entropy_head``: the mixture hides them from the distribution."""
        if float(self.policy.message_mix) <= 0.0:
            yield
            return
        self._action_net_outputs: list | None = []
        handle = self.policy.action_net.register_forward_hook(
            lambda module, inputs, output: self._action_net_outputs.append(output)
        )
        try:
            yield
        finally:
            handle.remove()
            self._action_net_outputs = None

    def _epochs(self, buffers: list[FastRecurrentDictRolloutBuffer], clip_range: float, clip_range_vf: float | None,
                logs: dict[str, list]) -> th.Tensor:
        """The update's epochs over ``buffers``; returns the last minibatch's loss."""
        policy, continue_training = self.policy, True
        for epoch in range(self.n_epochs):
            approx_kls = []
            for data in self._minibatches(buffers):
                loss, pg, value, entropy, bias, kl, clip, heads = self._minibatch_loss(data, clip_range, clip_range_vf)
                logs["pg"].append(pg.item())
                logs["value"].append(value.item())
                logs["entropy"].append(entropy.item())
                logs["clip"].append(clip.detach().cpu().numpy())
                logs["heads"].append(heads.cpu().numpy())
                if bias is not None:
                    logs["bias"].append(bias.item())
                approx_kls.append(kl.item())
                if self.target_kl is not None and approx_kls[-1] > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kls[-1]:.2f}")
                    break
                policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(policy.parameters(), self.max_grad_norm)
                policy.optimizer.step()
            logs["kl"] = approx_kls
            self._n_updates += 1
            if not continue_training:
                break
        return loss

    def _record_update(self, logs: dict, loss: th.Tensor, clip_range: float, clip_range_vf: float | None,
                       extra: FastRecurrentDictRolloutBuffer | None) -> None:
        """SB3's ``train/*`` keys, plus per-head entropies / clip fractions and partner-experience rows."""
        buffer, record = self.rollout_buffer, self.logger.record
        record("train/entropy_loss", float(np.mean(logs["entropy"])))
        record("train/policy_gradient_loss", float(np.mean(logs["pg"])))
        record("train/value_loss", float(np.mean(logs["value"])))
        record("train/approx_kl", float(np.mean(logs["kl"])))
        clip = np.mean(logs["clip"], axis=0)
        record("train/clip_fraction", float(clip.mean()))
        if self.clip_per_head:
            record("train/clip_fraction_action", float(clip[0]))
            record("train/clip_fraction_message", float(clip[1]))
        record("train/loss", loss.item())
        record("train/explained_variance", float(explained_variance(buffer.values.flatten(), buffer.returns.flatten())))
        record("train/n_updates", self._n_updates, exclude="tensorboard")
        record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            record("train/clip_range_vf", clip_range_vf)
        heads = np.mean(logs["heads"], axis=0)
        record("train/action_entropy", float(heads[0]))
        record("train/message_entropy", float(heads[1]))
        record("train/message_entropy_head", float(heads[2]))
        record("train/action_ent_coef", self.policy.action_ent_coef)
        record("train/message_ent_coef", self.policy.message_ent_coef)
        if self.message_explore > 0.0:
            record("train/message_mix", float(self.policy.message_mix))
        if logs["bias"]:
            record("train/bias_loss", float(np.mean(logs["bias"])))
        if getattr(self, "partner_experience", False):
            rows = 0 if extra is None else extra.buffer_size
            self.partner_experience_rows += rows
            record("train/partner_experience_rows", rows)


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
    from sb3_foraging.envs.compat import space_mismatch

    data, _, _ = load_from_zip_file(path, device="cpu", load_data=True, print_system_info=False)
    if data is None or "observation_space" not in data or "action_space" not in data:
        raise ValueError(f"{path} is not an SB3 agent zip (no saved spaces)")
    saved_obs, saved_act = data["observation_space"], data["action_space"]
    if saved_obs != observation_space or saved_act != action_space:
        saved_vocab, env_vocab = _vocab_of(saved_obs, saved_act), _vocab_of(observation_space, action_space)
        reason = (
            f"vocabulary mismatch: agent vocab_size={saved_vocab}, env vocab_size={env_vocab}"
            if saved_vocab != env_vocab
            else f"space mismatch: {space_mismatch(saved_obs, saved_act, observation_space, action_space)}"
        )
        raise ValueError(
            f"cannot load {path} for this env: {reason}; agent observation_space={saved_obs}, "
            f"action_space={saved_act}; env observation_space={observation_space}, action_space={action_space}"
        )
