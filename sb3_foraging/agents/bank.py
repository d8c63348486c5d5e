"""Frozen inference copies of K policies, batched over environments.

Partners in a population act through one :class:`PolicyBank`: each step, ``act`` preprocesses the
observations of all M rows once, then runs exactly one forward per distinct policy id over the
rows that use it (index-select, the policy's own one-step forward
:meth:`~sb3_foraging.agents.policy.ForagingLstmPolicy.step`, scatter back) and samples all rows
at once. One call per
environment instead costs ~100x more (measured in ``benchmarks/bench_policy.py``).

Copies are refreshed in place (``load_state_dict`` into the existing tensors, no re-allocation),
never trained (``requires_grad=False``, eval mode, ``torch.no_grad``). ``versions[slot]`` names the
weights a slot holds: the source model's update counter (``_n_updates``) when refreshed from a
model, so experience a partner gathered can later be matched to the learner it came from
(:mod:`sb3_foraging.population.experience`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.utils import get_device
from torch.nn import functional as F

from sb3_foraging.agents.extractor import ForagingExtractor
from sb3_foraging.agents.policy import ForagingLstmPolicy, PolicyStep
from sb3_foraging.agents.precision import autocast, resolve_precision

State = tuple[th.Tensor, th.Tensor]


def _as_policy(source: Any) -> ForagingLstmPolicy:
    """A policy or an SB3 model holding one."""
    policy = getattr(source, "policy", source)
    if not isinstance(policy, ForagingLstmPolicy) or not isinstance(policy.features_extractor, ForagingExtractor):
        raise ValueError(
            "PolicyBank needs ForagingLstmPolicy policies with a ForagingExtractor (or models holding one), "
            f"got {type(policy).__name__}"
        )
    return policy


class PolicyBank:
    """Frozen copies of K same-architecture policies; batched recurrent inference.

    :param policies: K ``ForagingLstmPolicy`` objects or models (``model.policy``).
    :param device: torch device of the copies.
    :param seed: seed of the bank's own sampling generator (``None``: nondeterministic).
    :param precision: ``"fp32"`` (default) or ``"bf16"`` (autocast for the forward, see
        :mod:`sb3_foraging.agents.precision`). fp32 even for bf16-trained models: partners act as
        their owners do in their own rollouts (which run in fp32), and one step over ~100 rows
        is faster in fp32 here (``bench_train.py``: partner inference 1.07 s fp32 vs 1.65 s bf16).
    """

    def __init__(self, policies: Sequence[Any], device: th.device | str = "cpu", seed: int | None = None,
                 precision: str = "fp32") -> None:
        self.precision = resolve_precision(precision)
        sources = [_as_policy(p) for p in policies]
        if not sources:
            raise ValueError("policies must hold at least one policy, got an empty sequence")
        self.device = get_device(device)  # SB3's resolution: "auto" is CUDA when there is one
        template = sources[0]
        for i, policy in enumerate(sources[1:], start=1):
            if policy.observation_space != template.observation_space or policy.action_space != template.action_space:
                raise ValueError(
                    f"policies[{i}] has spaces {policy.observation_space} / {policy.action_space}, "
                    f"policies[0] has {template.observation_space} / {template.action_space}"
                )
        self.policies: list[ForagingLstmPolicy] = []
        for policy in sources:
            copy = type(policy)(**policy._get_constructor_parameters()).to(self.device)
            copy.optimizer = None  # inference only
            copy.requires_grad_(False)
            copy.set_training_mode(False)
            self.policies.append(copy)
        self.observation_space = template.observation_space
        self.action_space = template.action_space
        self.n_layers = template.lstm_actor.num_layers
        self.hidden_size = template.lstm_actor.hidden_size
        self.head_sizes = template.head_sizes
        self.autoregressive = bool(template.autoregressive)
        if any(bool(p.autoregressive) != self.autoregressive for p in sources):
            raise ValueError("policies mix autoregressive and factorised action heads")
        self.n_messages = int(self.observation_space["message"].n)
        self.embed_dim = template.features_extractor.embed_dim
        self.generator = th.Generator(device=self.device)
        #: per slot: the update counter of the model the weights came from (negative: from a bare policy)
        self.versions = np.full(len(self.policies), -1, dtype=np.int64)
        self._anonymous_refreshes = 0
        self.seed(seed)
        self.refresh(policies)

    @property
    def n_policies(self) -> int:
        return len(self.policies)

    def seed(self, seed: int | None = None) -> None:
        """Re-seed the sampling generator (``None``: from OS entropy)."""
        if seed is None:
            self.generator.seed()
        else:
            self.generator.manual_seed(int(seed))

    def refresh(self, policies_or_models: Sequence[Any] | Mapping[int, Any], ids: Sequence[int] | None = None) -> None:
        """Copy current weights in place: all K (``ids=None``) or the listed bank slots.

        ``policies_or_models`` may also be a mapping ``{slot: policy_or_model}``.
        """
        if isinstance(policies_or_models, Mapping):
            slots, sources = list(policies_or_models.keys()), list(policies_or_models.values())
        elif ids is None:
            sources = list(policies_or_models)
            if len(sources) != self.n_policies:
                raise ValueError(f"refresh got {len(sources)} policies for a bank of {self.n_policies}; pass ids")
            slots = list(range(self.n_policies))
        else:
            sources, slots = list(policies_or_models), list(ids)
            if len(slots) != len(sources):
                raise ValueError(f"ids has {len(slots)} entries but {len(sources)} policies were given")
        for slot, source in zip(slots, sources, strict=True):
            if not 0 <= int(slot) < self.n_policies:
                raise ValueError(f"bank slot {slot} out of range [0, {self.n_policies})")
            self.policies[int(slot)].load_state_dict(_as_policy(source).state_dict())
            if hasattr(source, "_n_updates"):
                self.versions[int(slot)] = int(source._n_updates)
            else:  # a bare policy has no update counter: a fresh negative number, never equal to an old one
                self._anonymous_refreshes += 1
                self.versions[int(slot)] = -self._anonymous_refreshes

    def initial_state(self, n: int) -> State:
        """Zero LSTM state ``(n_layers, n, hidden)``."""
        shape = (self.n_layers, int(n), self.hidden_size)
        return th.zeros(shape, device=self.device), th.zeros(shape, device=self.device)

    def _preprocess(self, obs: Mapping[str, np.ndarray]) -> dict[str, th.Tensor]:
        """Tensors for all rows at once: float grid / position, message ids (one-hot for ``encoder="none"``).

        With the paper's encoder the message embedding is a table lookup by id, which equals
        SB3's one-hot-times-table exactly and skips the one-hot.
        """
        grid = th.as_tensor(np.asarray(obs["grid"]), dtype=th.float32, device=self.device)
        position = th.as_tensor(np.asarray(obs["position"]), dtype=th.float32, device=self.device)
        message = th.as_tensor(np.asarray(obs["message"]), device=self.device).reshape(-1).long()
        if grid.dim() != 4 or position.shape != (grid.shape[0], 2) or message.shape[0] != grid.shape[0]:
            raise ValueError(
                "obs must hold per-row arrays grid (M, C, K, K), position (M, 2), message (M,); got shapes "
                f"{tuple(grid.shape)}, {tuple(position.shape)}, {tuple(message.shape)}"
            )
        tensors = {"grid": grid, "position": position, "message": message}
        if "critic_scores" in obs:
            tensors["critic_scores"] = th.as_tensor(np.asarray(obs["critic_scores"]), dtype=th.float32, device=self.device)
        if "own_message" in obs:
            tensors["own_message"] = th.as_tensor(np.asarray(obs["own_message"]), device=self.device).reshape(-1).long()
        if self.policies[0].features_extractor.encoder == "none":
            return {key: (F.one_hot(value, self.n_messages).float() if key in ("message", "own_message") else value)
                    for key, value in tensors.items()}
        return tensors  # ids: embedding lookups

    def _token_shift(self, ids: np.ndarray, tokens: th.Tensor) -> th.Tensor:
        """Each row's :meth:`~ForagingLstmPolicy.token_shift` by its own policy (autoregressive heads)."""
        shift = th.empty((len(ids), self.head_sizes[0]), device=self.device)
        for slot in np.unique(ids):
            rows = th.as_tensor(np.flatnonzero(ids == slot), device=self.device)
            shift[rows] = self.policies[int(slot)].token_shift(tokens[rows])
        return shift

    @th.no_grad()
    def act(
        self,
        obs: Mapping[str, np.ndarray],
        policy_ids: np.ndarray,
        state: State,
        episode_starts: np.ndarray,
        deterministic: bool = False,
        return_embeddings: bool = False,
        return_extras: bool = False,
    ) -> tuple:
        """Actions for M rows, each from its own policy.

        :param obs: dict of NumPy arrays with leading dim M (one seat's observations).
        :param policy_ids: ``(M,)`` bank slot of each row.
        :param state: ``(h, c)`` each ``(n_layers, M, hidden)``; kept by the caller.
        :param episode_starts: ``(M,)`` bool; those rows start from a zero state.
        :param deterministic: argmax per head instead of sampling.
        :param return_embeddings: also return the received-message embeddings ``(M, embed_dim)``.
        :param return_extras: also return each row's joint log-probability of its action and its
            value estimate (float32 ``(M,)`` each), what a rollout buffer stores for PPO.
        :return: actions ``(M, 2)`` int64 NumPy, new state, [embeddings float32 NumPy],
            [log-probabilities, values].
        """
        tensors = self._preprocess(obs)
        ids, starts = self._check_rows(tensors, policy_ids, state, episode_starts)
        if ids.shape[0] == 0:
            return self._no_rows(state, return_embeddings, return_extras)
        step = self._forward(tensors, ids, self._reset(state, starts), with_value=return_extras)
        actions, log_prob = self._sample(step.logits, ids, deterministic, with_log_prob=return_extras)
        out: tuple = (actions, step.state)
        if return_embeddings:
            out += (step.embedding.float().cpu().numpy(),)
        if return_extras:
            out += (log_prob.cpu().numpy().astype(np.float32), step.value.cpu().numpy().astype(np.float32))
        return out

    @th.no_grad()
    def embed_messages(self, tokens: np.ndarray, policy_ids: np.ndarray) -> np.ndarray:
        """``(M, embed_dim)`` float32: row ``m``'s token mapped through policy ``policy_ids[m]``'s
        received-message lookup table (the embedding that policy computes when it reads that token).

        Per distinct policy one batched :meth:`ForagingExtractor.message_embedding_of` over its
        rows: the ``nn.Embedding`` row for the paper's encoder, the one-hot for ``encoder="none"``.
        Tokens lie in ``0 .. n_messages - 1`` (``n_messages - 1``: "nothing received"). The decoding
        sources use it to embed a speaker's token chain with its receiver's table.
        """
        tokens = np.asarray(tokens).reshape(-1)
        ids = np.asarray(policy_ids).reshape(-1)
        if ids.shape[0] != tokens.shape[0]:
            raise ValueError(f"policy_ids has {ids.shape[0]} rows, tokens has {tokens.shape[0]}")
        if tokens.size and not np.issubdtype(tokens.dtype, np.integer):
            raise ValueError(f"tokens must be integers, got dtype {tokens.dtype}")
        if tokens.size and (tokens.min() < 0 or tokens.max() >= self.n_messages):
            raise ValueError(f"tokens must lie in [0, {self.n_messages}), got range [{tokens.min()}, {tokens.max()}]")
        if ids.size and (ids.min() < 0 or ids.max() >= self.n_policies):
            raise ValueError(f"policy_ids must lie in [0, {self.n_policies}), got range [{ids.min()}, {ids.max()}]")
        out = np.zeros((tokens.shape[0], self.embed_dim), dtype=np.float32)
        for slot in np.unique(ids):
            rows = np.flatnonzero(ids == slot)
            message = th.as_tensor(tokens[rows].astype(np.int64), device=self.device)
            out[rows] = self.policies[int(slot)].features_extractor.message_embedding_of(message).float().cpu().numpy()
        return out

    # ------------------------------------------------------------- act's steps
    def _check_rows(self, tensors: dict[str, th.Tensor], policy_ids: np.ndarray, state: State,
                    episode_starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(M,)`` policy ids and episode starts, checked against the observations and the state."""
        n_rows = tensors["grid"].shape[0]
        ids = np.asarray(policy_ids).reshape(-1)
        if ids.shape[0] != n_rows:
            raise ValueError(f"policy_ids has {ids.shape[0]} rows, obs has {n_rows}")
        if n_rows and (ids.min() < 0 or ids.max() >= self.n_policies):
            raise ValueError(f"policy_ids must lie in [0, {self.n_policies}), got range [{ids.min()}, {ids.max()}]")
        h, c = state
        if h.shape != (self.n_layers, n_rows, self.hidden_size) or c.shape != h.shape:
            raise ValueError(
                f"state must be two tensors of shape {(self.n_layers, n_rows, self.hidden_size)}, "
                f"got {tuple(h.shape)} and {tuple(c.shape)}"
            )
        starts = np.asarray(episode_starts).reshape(-1)
        if starts.shape[0] != n_rows:
            raise ValueError(f"episode_starts has {starts.shape[0]} rows, obs has {n_rows}")
        return ids, starts

    def _no_rows(self, state: State, return_embeddings: bool, return_extras: bool) -> tuple:
        """What :meth:`act` returns for zero rows (empty arrays of the right shapes)."""
        out: tuple = (np.empty((0, 2), dtype=np.int64), state)
        if return_embeddings:
            out += (np.empty((0, self.embed_dim), np.float32),)
        if return_extras:
            out += (np.empty(0, np.float32), np.empty(0, np.float32))
        return out

    def _reset(self, state: State, starts: np.ndarray) -> State:
        """Zero the state of the rows whose episode starts now."""
        keep = 1.0 - th.as_tensor(starts, dtype=th.float32, device=self.device).reshape(1, -1, 1)
        return state[0] * keep, state[1] * keep

    def _forward(self, tensors: dict[str, th.Tensor], ids: np.ndarray, state: State, with_value: bool) -> PolicyStep:
        """One :meth:`ForagingLstmPolicy.step` per distinct policy over its rows, merged back in row order."""
        slots = np.unique(ids)
        with autocast(self.precision, self.device):
            if len(slots) == 1:  # one policy for every row: no gather / scatter
                return self.policies[int(slots[0])].step(tensors, state, with_value=with_value)
            groups = [th.as_tensor(np.flatnonzero(ids == slot), device=self.device) for slot in slots]
            steps = [
                self.policies[int(slot)].step({key: value.index_select(0, rows) for key, value in tensors.items()},
                                              (state[0].index_select(1, rows), state[1].index_select(1, rows)),
                                              with_value=with_value)
                for slot, rows in zip(slots, groups, strict=True)
            ]
            return self._merge(groups, steps, state)

    def _merge(self, groups: list[th.Tensor], steps: list[PolicyStep], state: State) -> PolicyStep:
        """The per-policy steps scattered back into one step over all rows (float32)."""
        n_rows = state[0].shape[1]
        logits = th.empty((n_rows, sum(self.head_sizes)), device=self.device)
        new_h, new_c = th.empty_like(state[0]), th.empty_like(state[1])
        embedding = th.empty((n_rows, self.embed_dim), device=self.device)
        value = th.empty(n_rows, device=self.device) if steps[0].value is not None else None
        for rows, step in zip(groups, steps, strict=True):
            logits[rows], new_h[:, rows], new_c[:, rows] = step.logits, step.state[0], step.state[1]
            embedding[rows] = step.embedding
            if value is not None:
                value[rows] = step.value
        return PolicyStep(logits, (new_h, new_c), embedding, value)

    def _sample(self, logits: th.Tensor, ids: np.ndarray, deterministic: bool,
                with_log_prob: bool) -> tuple[np.ndarray, th.Tensor | None]:
        """Actions ``(M, 2)`` for all rows at once from the bank's generator, and their joint log-probability.

        The factorised head draws the action, then the token; the autoregressive one draws the
        token first and shifts the action logits by each row's token table.
        """
        n_rows = logits.shape[0]
        actions = np.empty((n_rows, 2), dtype=np.int64)
        log_prob = th.zeros(n_rows, device=self.device) if with_log_prob else None
        action_logits, message_logits = th.split(logits, list(self.head_sizes), dim=1)
        for head in ((1, 0) if self.autoregressive else (0, 1)):
            head_logits = message_logits if head == 1 else action_logits
            if head == 0 and self.autoregressive:
                head_logits = head_logits + self._token_shift(ids, th.as_tensor(actions[:, 1], device=self.device))
            if deterministic:
                choice = head_logits.argmax(dim=1)
            else:
                choice = th.multinomial(th.softmax(head_logits, dim=1), 1, generator=self.generator).reshape(-1)
            actions[:, head] = choice.cpu().numpy()
            if log_prob is not None:
                log_prob += th.log_softmax(head_logits, dim=1).gather(1, choice.reshape(-1, 1)).reshape(-1)
        return actions, log_prob
