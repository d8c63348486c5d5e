"""Recurrent Dict rollout buffer with vectorised minibatch assembly.

The stock ``RecurrentDictRolloutBuffer._get_samples`` pads each minibatch by building one small
tensor per sequence and field (~1,400 tensors per 1024-row minibatch here) and
``pad_sequence``-ing them: 25-33% of ``train()``. This subclass yields the *same* minibatches
(same ``np.random`` draw for the split point, same sequence cuts at episode starts and env
changes, same zero padding, masks and initial LSTM states) with a handful of index operations:
the flattened buffer fields are converted to torch once per rollout, with one extra all-zero row
that padding positions gather from.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import NamedTuple

import numpy as np
import torch as th
from sb3_contrib.common.recurrent.buffers import RecurrentDictRolloutBuffer
from sb3_contrib.common.recurrent.type_aliases import RNNStates

_FLAT_FIELDS = (
    "actions",
    "values",
    "log_probs",
    "advantages",
    "returns",
    "hidden_states_pi",
    "cell_states_pi",
    "hidden_states_vf",
    "cell_states_vf",
    "episode_starts",
)
_STATE_FIELDS = ("hidden_states_pi", "cell_states_pi", "hidden_states_vf", "cell_states_vf")


def padded_layout(seq_start: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Padded ``(n_seq, max_len)`` layout of a minibatch cut into sequences.

    :param seq_start: bool ``(batch,)``, True where a sequence starts (index 0 must be True).
    :return: ``heads`` (n_seq,) batch positions of the sequence starts, ``dest`` (batch,) the
        flat padded position ``seq * max_len + offset`` of every batch row, ``n_seq``, ``max_len``.
    """
    heads = np.flatnonzero(seq_start)
    n_rows = len(seq_start)
    lengths = np.diff(np.append(heads, n_rows))
    n_seq, max_len = len(heads), int(lengths.max())
    seq_id = np.cumsum(seq_start) - 1
    offset = np.arange(n_rows) - heads[seq_id]
    return heads, seq_id * max_len + offset, n_seq, max_len


def balanced_batch_size(rows: int, batch_size: int | None) -> int:
    """Minibatch size splitting ``rows`` into ``round(rows / batch_size)`` near-equal parts.

    A buffer whose size is not a multiple of ``batch_size`` (partner experience) would otherwise
    end in a short tail minibatch, down to one row, whose advantage std is NaN.
    """
    if not batch_size or rows <= batch_size:
        return rows
    return -(-rows // max(1, round(rows / batch_size)))


class SequenceLayout(NamedTuple):
    """Where the rows of a compact minibatch sit in the padded ``(n_seq, max_len)`` LSTM layout."""

    dest: th.Tensor  # (rows,) flat padded position of each row
    heads: th.Tensor  # (n_seq,) row index of each sequence's first row
    n_seq: int
    max_len: int


class ForagingRolloutSamples(NamedTuple):
    """The stock ``RecurrentDictRolloutBufferSamples`` fields, then the buffer rows and old per-head log-probs."""

    observations: dict
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    lstm_states: RNNStates
    episode_starts: th.Tensor
    mask: th.Tensor
    rows: th.Tensor
    old_head_log_prob: th.Tensor | None


class FastRecurrentDictRolloutBuffer(RecurrentDictRolloutBuffer):
    """``RecurrentDictRolloutBuffer`` whose ``get`` assembles minibatches by index arithmetic.

    ``compact=False``: output equals the stock buffer's for the same ``np.random`` state (tested).

    ``compact=True``: the same minibatches (same rows, same sequence cuts, same initial LSTM
    states) without padding rows: every field holds the ``batch`` real rows in batch order, the
    mask is all ones, and ``episode_starts`` carries a :class:`SequenceLayout` attribute
    ``sequence_layout`` with which :class:`ForagingLstmPolicy` runs the LSTM on the padded layout
    and everything else (extractor, heads, losses) on real rows only. The stock training loop is
    unchanged: it passes ``episode_starts`` untouched to ``policy.evaluate_actions``. Only a policy
    that understands the layout may consume compact minibatches (``ForagingRPPO`` checks).

    ``sequence_starts`` (optional, ``(buffer_size, n_envs)``, set after filling): extra rows where
    an LSTM sequence restarts from the stored state without an episode start (partner-experience
    fragments cut mid-episode); ``None`` (the default) cuts at episode starts and env changes only.

    Every minibatch also carries ``rows`` (the flat buffer row of each sample; the zero row for
    padding) and, once :meth:`set_old_head_log_probs` has stored them, ``old_head_log_prob``
    ``(rows, 2)`` (``ForagingRPPO.train`` needs per-head old log-probabilities for per-head clipping).
    """

    compact: bool = False

    def reset(self) -> None:
        super().reset()
        self.sequence_starts: np.ndarray | None = None
        self._torch: dict[str, th.Tensor] = {}
        self._torch_obs: dict[str, th.Tensor] = {}

    def _prepare(self) -> None:
        """Flatten env-major exactly like the stock buffer, then convert once to torch (+1 zero row)."""
        for name in _STATE_FIELDS:
            self.__dict__[name] = self.__dict__[name].swapaxes(1, 2)
        for key, obs in self.observations.items():
            self.observations[key] = self.swap_and_flatten(obs)
        for name in _FLAT_FIELDS:
            self.__dict__[name] = self.swap_and_flatten(self.__dict__[name])
        if self.sequence_starts is not None:
            self.sequence_starts = self.swap_and_flatten(self.sequence_starts)
        self.generator_ready = True

        def with_zero_row(array: np.ndarray) -> th.Tensor:
            tensor = th.as_tensor(np.ascontiguousarray(array), device=self.device)
            return th.cat((tensor, tensor.new_zeros((1, *tensor.shape[1:]))))

        self._torch = {name: with_zero_row(self.__dict__[name]) for name in _FLAT_FIELDS}
        self._torch["ones"] = with_zero_row(np.ones_like(self.returns))
        self._torch_obs = {key: with_zero_row(obs) for key, obs in self.observations.items()}

    def get(
        self, batch_size: int | None = None, shuffle: bool = True
    ) -> Generator[ForagingRolloutSamples, None, None]:
        """Minibatches as the stock buffer cuts them; ``shuffle=False``: split at row 0, no RNG draw."""
        assert self.full, "Rollout buffer must be full before sampling from it"
        if not self.generator_ready:
            self._prepare()
        total = self.buffer_size * self.n_envs
        if batch_size is None:
            batch_size = total
        # Same draw and same "split in two" shuffle as the stock buffer.
        split_index = np.random.randint(total) if shuffle else 0
        indices = np.concatenate((np.arange(split_index, total), np.arange(split_index)))
        # env-major flattening: a new environment starts every buffer_size rows
        env_change = (np.arange(total) % self.buffer_size) == 0
        episode_starts = self.episode_starts.reshape(-1).astype(bool) | env_change
        if self.sequence_starts is not None:
            episode_starts |= self.sequence_starts.reshape(-1).astype(bool)
        start_idx = 0
        while start_idx < total:
            batch_inds = indices[start_idx : start_idx + batch_size]
            yield self._get_samples_from_flags(batch_inds, episode_starts[batch_inds])
            start_idx += batch_size

    def set_old_head_log_probs(self, values: th.Tensor) -> None:
        """Store per-head log-probabilities ``(buffer_size * n_envs, 2)`` in flat row order."""
        if not self.generator_ready:
            self._prepare()
        self._torch["head_log_probs"] = th.cat((values.detach().float(), values.new_zeros((1, values.shape[1]))))

    def _get_samples(self, batch_inds: np.ndarray, env_change: np.ndarray, env=None) -> ForagingRolloutSamples:  # type: ignore[override]
        """Stock signature (``env_change`` float flags per flattened row), vectorised body."""
        if not self.generator_ready:
            self._prepare()
        flags = self.episode_starts.reshape(-1)[batch_inds].astype(bool) | env_change.reshape(-1)[batch_inds].astype(bool)
        if self.sequence_starts is not None:
            flags |= self.sequence_starts.reshape(-1)[batch_inds].astype(bool)
        return self._get_samples_from_flags(batch_inds, flags)

    def _get_samples_from_flags(self, batch_inds: np.ndarray, seq_start: np.ndarray) -> ForagingRolloutSamples:
        seq_start = seq_start.copy()
        seq_start[0] = True
        heads, dest, n_seq, max_len = padded_layout(seq_start)
        if self.compact:
            gather = batch_inds
        else:
            gather = np.full(n_seq * max_len, self.buffer_size * self.n_envs, dtype=np.int64)  # the zero row
            gather[dest] = batch_inds
        gather_t = th.as_tensor(gather, device=self.device)
        head_t = th.as_tensor(batch_inds[heads], device=self.device)

        def field(name: str) -> th.Tensor:
            return self._torch[name][gather_t]

        def states(prefix: str) -> tuple[th.Tensor, th.Tensor]:
            # (rows, n_layers, dim) -> (n_layers, n_seq, dim)
            return tuple(  # type: ignore[return-value]
                self._torch[f"{kind}_states_{prefix}"][head_t].swapaxes(0, 1).contiguous() for kind in ("hidden", "cell")
            )

        episode_starts = field("episode_starts").flatten()
        if self.compact:
            episode_starts.sequence_layout = SequenceLayout(  # type: ignore[attr-defined]
                th.as_tensor(dest, device=self.device), th.as_tensor(heads, device=self.device), n_seq, max_len
            )
        head_log_probs = self._torch.get("head_log_probs")
        return ForagingRolloutSamples(
            observations={key: obs[gather_t] for key, obs in self._torch_obs.items()},
            actions=field("actions"),
            old_values=field("values").flatten(),
            old_log_prob=field("log_probs").flatten(),
            advantages=field("advantages").flatten(),
            returns=field("returns").flatten(),
            lstm_states=RNNStates(states("pi"), states("vf")),
            episode_starts=episode_starts,
            mask=field("ones").flatten(),
            rows=gather_t,
            old_head_log_prob=None if head_log_probs is None else head_log_probs[gather_t],
        )


def fragment_gae(
    rewards: np.ndarray,
    values: np.ndarray,
    lengths: np.ndarray,
    done: np.ndarray,
    cut_values: np.ndarray,
    gamma: float,
    gae_lambda: float,
) -> tuple[np.ndarray, np.ndarray]:
    """GAE over consecutive fragments (SB3's recursion, restarted at every fragment end).

    :param lengths: rows of each fragment, in row order; ``done``: per fragment, True where it
        ends its episode (nothing to bootstrap: a T_max timeout is a terminal failure here too),
        False where it was cut (bootstrapped with the next entry of ``cut_values``).
    :return: advantages and returns (``advantages + values``), float32 ``(rows,)``.
    """
    rows = int(np.sum(lengths))
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    ends = np.cumsum(lengths) - 1
    next_values = np.append(values[1:], 0.0)
    cut = ends[~np.asarray(done, dtype=bool)]
    if len(cut) != len(cut_values):
        raise ValueError(f"{len(cut)} truncated fragments but {len(cut_values)} cut values")
    next_values[ends] = 0.0
    next_values[cut] = np.asarray(cut_values, dtype=np.float64).reshape(-1)
    deltas = np.asarray(rewards, dtype=np.float64).reshape(-1) + gamma * next_values - values
    # rows grouped by their distance to their fragment's end: one vectorised step per distance
    to_end = np.repeat(ends, lengths) - np.arange(rows)
    advantages = deltas.copy()
    order = np.argsort(to_end, kind="stable")
    bounds = np.searchsorted(to_end[order], np.arange(1, int(to_end.max(initial=0)) + 2))
    for k in range(1, len(bounds)):
        rows_k = order[bounds[k - 1]:bounds[k]]
        advantages[rows_k] += gamma * gae_lambda * advantages[rows_k + 1]
    return advantages.astype(np.float32), (advantages + values).astype(np.float32)


def experience_buffer(
    data: dict,
    observation_space,
    action_space,
    n_layers: int,
    hidden_size: int,
    device: th.device | str,
    gamma: float,
    gae_lambda: float,
    cut_values: np.ndarray | None = None,
) -> FastRecurrentDictRolloutBuffer:
    """A filled one-column buffer of partner-experience fragments with GAE computed.

    :param data: flat rows in time order as :func:`sb3_foraging.population.experience.gather_partner_experience`
        returns them (``obs`` dict, ``actions``, ``log_probs``, ``values``, ``rewards``,
        ``episode_starts``, ``sequence_starts``, ``hidden`` / ``cell`` ``(rows, n_layers, hidden)``,
        ``fragment_lengths``, ``fragment_done``). Without the fragment entries the rows are
        complete episodes, cut at their episode starts.
    :param cut_values: the owner's values at the cuts of the truncated fragments, in order
        (needed when any fragment is truncated).
    """
    rows = int(len(data["rewards"]))
    shape = (rows, n_layers, 1, hidden_size)
    buffer = FastRecurrentDictRolloutBuffer(rows, observation_space, action_space, shape, device,
                                            gamma=gamma, gae_lambda=gae_lambda, n_envs=1)
    for key, array in buffer.observations.items():
        array[:, 0] = np.asarray(data["obs"][key], dtype=array.dtype).reshape(array.shape[0], *array.shape[2:])
    buffer.actions[:, 0] = np.asarray(data["actions"]).reshape(rows, -1)
    buffer.rewards[:, 0] = data["rewards"]
    buffer.episode_starts[:, 0] = data["episode_starts"]
    buffer.values[:, 0] = data["values"]
    buffer.log_probs[:, 0] = data["log_probs"]
    for kind in ("hidden", "cell"):
        states = np.asarray(data[kind], dtype=np.float32).reshape(rows, n_layers, hidden_size)
        buffer.__dict__[f"{kind}_states_pi"][:, :, 0] = states
        buffer.__dict__[f"{kind}_states_vf"][:, :, 0] = states
    if "fragment_lengths" in data:
        lengths, done = np.asarray(data["fragment_lengths"]), np.asarray(data["fragment_done"], dtype=bool)
        buffer.sequence_starts = np.asarray(data["sequence_starts"], dtype=np.float32).reshape(rows, 1)
    else:
        heads = np.flatnonzero(np.asarray(data["episode_starts"]).reshape(-1))
        lengths, done = np.diff(np.append(heads, rows)), np.ones(len(heads), dtype=bool)
    if lengths.sum() != rows:
        raise ValueError(f"the fragments cover {lengths.sum()} rows, the data has {rows} (does row 0 start one?)")
    if cut_values is None:
        cut_values = np.zeros(0, dtype=np.float32)
    advantages, returns = fragment_gae(buffer.rewards[:, 0], buffer.values[:, 0], lengths, done, cut_values,
                                       gamma, gae_lambda)
    buffer.advantages[:, 0], buffer.returns[:, 0] = advantages, returns
    buffer.pos, buffer.full = rows, True
    return buffer
