"""Partner experience: the transitions a frozen partner snapshot generates, kept for its owner.

In a turn, agent A learns against frozen snapshots of B and C. Those snapshots hold exactly the
weights B and C have until their own next update, so every step a snapshot plays is on-policy
data for its owner: B can train on it in its next turn as if it had collected it itself. That is
what the paper's (and its authors' code's) simultaneous pair training gets for free (both seats
of every episode feed a learner) and what one-learner turns would otherwise throw away; with it
every env step trains two agents.

:class:`PartnerExperienceRecorder` sits in one :class:`~sb3_foraging.population.vec_env.PartnerVecEnv`
and stores, per step, the partner seat's observation, action, log-probability, value, LSTM state
and episode-start flag, then its reward and done. Its unit is the *fragment*: a run of steps of
one copy with one partner id and one version of its weights (``PolicyBank.versions``). An episode
that straddles a turn boundary (the partner's weights change between its steps) is therefore not
lost but split:

* the **head**, played with the old weights, is cut when its owner gathers it (just before the
  owner's update, while the owner still holds those weights). It ends *truncated*: the recorder
  hands over the partner's observation and LSTM state at the cut, and the owner bootstraps the
  fragment with its own value there (``ForagingRPPO._partner_experience_buffer``);
* the **tail**, played with the new weights from the LSTM state the old ones left (the state the
  env carries; the new snapshot really acted from it), is a fragment of its own: its first row is
  no episode start, its stored state is that carried state, and its rows are on-policy for the new
  weights. It ends with the episode or at the next cut.

Rows are dropped only when no owner can use them: a fragment whose weights changed before its
owner gathered it (stale), or one cut by a partner restart without a done (``reset()``,
reassignment mid-episode). :func:`gather_partner_experience` pops, over several recorders, the
fragments of one partner id played with the given version (the owner's current update counter) as
flat arrays in time order, ready for a single-column rollout buffer
(:func:`sb3_foraging.agents.buffer.experience_buffer`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple, Optional

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

__all__ = [
    "PartnerExperienceRecorder",
    "PartnerExperienceCallback",
    "Fragment",
    "gather_partner_experience",
    "discard_partner_experience",
    "EXPERIENCE_FIELDS",
]

#: Per-row arrays of a gathered batch (observations are under ``"obs"``, a dict). ``sequence_starts``
#: is 1 on every fragment's first row (an episode start or a cut: the LSTM sequence restarts
#: there from the stored state, reset only where ``episode_starts`` is 1).
EXPERIENCE_FIELDS = ("actions", "log_probs", "values", "rewards", "episode_starts", "sequence_starts", "hidden", "cell")


class Fragment(NamedTuple):
    """A finished run of one copy's partner steps (global step indices, both inclusive)."""

    env: int
    first: int
    last: int
    partner_id: int
    version: int
    #: True: the episode ended at ``last``; False: cut there (bootstrap from ``cut``)
    done: bool
    #: truncated fragments: ``(obs row dict, hidden, cell)`` of the partner at the cut
    cut: Optional[tuple] = None


class PartnerExperienceRecorder:
    """Records the partner seat of every copy of one vector env (see module docstring).

    :param num_envs: copies of the vector env.
    """

    def __init__(self, num_envs: int) -> None:
        self.num_envs = int(num_envs)
        self._records: list[dict[str, Any]] = []
        self._first = 0  # global step index of self._records[0]
        self._t = 0  # global index of the next step
        n = self.num_envs
        self._frag_start = np.full(n, -1, dtype=np.int64)  # -1: the next step opens a fragment
        self._frag_pid = np.full(n, -1, dtype=np.int64)
        self._frag_version = np.zeros(n, dtype=np.int64)
        #: the partner seat after the last step: its next observations and LSTM state (cuts read them)
        self._next: Optional[tuple[Mapping[str, np.ndarray], tuple[Any, Any]]] = None
        #: finished fragments waiting for their owner
        self.fragments: list[Fragment] = []
        #: partner rows recorded / handed to owners / dropped (stale or cut without a bootstrap)
        self.rows_recorded = 0
        self.rows_kept = 0
        self.rows_dropped = 0

    @property
    def n_steps_held(self) -> int:
        return len(self._records)

    def record(
        self,
        obs: Mapping[str, np.ndarray],
        actions: np.ndarray,
        log_probs: np.ndarray,
        values: np.ndarray,
        state: tuple[Any, Any],
        episode_starts: np.ndarray,
        partner_ids: np.ndarray,
        versions: np.ndarray,
        rewards: np.ndarray,
        dones: np.ndarray,
        next_obs: Optional[Mapping[str, np.ndarray]] = None,
        next_state: Optional[tuple[Any, Any]] = None,
    ) -> None:
        """One step of all copies' partner seats.

        :param obs: the partner seat's observations the actions were chosen on (rows = copies).
        :param state: the partner LSTM state ``(h, c)`` passed *into* this step (before the
            episode-start reset, as SB3's rollout buffer stores it), each ``(n_layers, B, hidden)``.
        :param episode_starts: rows whose partner started from a fresh state at this step.
        :param versions: ``PolicyBank.versions`` now (indexed by partner id).
        :param rewards: the partner seat's rewards of this step; ``dones``: episodes that ended.
        :param next_obs: the partner seat's observations for the next step, ``next_state`` its LSTM
            state after this one: what a cut bootstraps from. Kept by reference, never copied (the
            caller must not write them in place). Without them open fragments are not cut when
            gathered (they stay open and go stale when the weights change).
        """
        starts = np.asarray(episode_starts, dtype=bool).reshape(-1)
        pids = np.asarray(partner_ids, dtype=np.int64).reshape(-1)
        now = np.asarray(versions, dtype=np.int64)[pids]
        t = self._t
        self._records.append({
            "obs": {key: np.array(value, copy=True) for key, value in obs.items()},
            "actions": np.asarray(actions, dtype=np.int64).copy(),
            "log_probs": np.asarray(log_probs, dtype=np.float32).copy(),
            "values": np.asarray(values, dtype=np.float32).copy(),
            "rewards": np.asarray(rewards, dtype=np.float32).copy(),
            "episode_starts": starts.astype(np.float32),
            # (B, n_layers, hidden); the tensors are never written in place, a NumPy view is enough
            "hidden": np.asarray(state[0].cpu()).swapaxes(0, 1),
            "cell": np.asarray(state[1].cpu()).swapaxes(0, 1),
        })
        self.rows_recorded += self.num_envs
        # an open fragment ends before this step where the partner restarts or its id / weights
        # change: with no done and nobody holding the old weights, its rows cannot be bootstrapped
        start = self._frag_start
        is_open = start >= 0
        broken = is_open & (starts | (self._frag_pid != pids) | (self._frag_version != now))
        self.rows_dropped += int((t - start[broken]).sum())
        opening = ~is_open | broken
        start[opening] = t
        self._frag_pid[opening] = pids[opening]
        self._frag_version[opening] = now[opening]
        done_rows = np.flatnonzero(np.asarray(dones, dtype=bool).reshape(-1))
        self.fragments.extend(
            Fragment(b, s, t, p, v, True)
            for b, s, p, v in zip(done_rows.tolist(), start[done_rows].tolist(), self._frag_pid[done_rows].tolist(),
                                  self._frag_version[done_rows].tolist())
        )
        start[done_rows] = -1
        self._next = None if next_obs is None or next_state is None else (next_obs, next_state)
        self._t += 1

    def _cut_open(self, partner_id: int, version: int) -> None:
        """End the non-empty open fragments of ``partner_id`` after the last step (see module docstring).

        Fragments played with ``version`` become truncated fragments carrying the partner's state
        at the cut; those of other versions are stale and dropped. Either way the copy's next step
        continues in a new fragment (unless its id and weights are unchanged: then it continues
        the old one's run as a fragment of its own, from the stored state).
        """
        t, start = self._t, self._frag_start
        rows = np.flatnonzero((start >= 0) & (start < t) & (self._frag_pid == partner_id))
        if not rows.size:
            return
        current = self._frag_version[rows] == version
        stale = rows[~current]
        self.rows_dropped += int((t - start[stale]).sum())
        start[stale] = t
        if self._next is None:  # nothing to bootstrap from: the current ones stay open
            return
        current = rows[current]
        next_obs, (h, c) = self._next
        hidden = np.asarray(h.cpu()).swapaxes(0, 1)
        cell = np.asarray(c.cpu()).swapaxes(0, 1)
        for b in current.tolist():
            cut = ({key: np.asarray(value)[b] for key, value in next_obs.items()}, hidden[b], cell[b])
            self.fragments.append(Fragment(b, int(start[b]), t - 1, int(partner_id), int(version), False, cut))
        start[current] = t

    def pop(self, partner_id: int, version: int) -> list[dict[str, Any]]:
        """Take all fragments of ``partner_id``; return those played with weights ``version``.

        Open fragments of that id are cut first (truncated, with their bootstrap state).
        Fragments of that id with other weights are dropped (stale). Returns a list with at most
        one dict of flat arrays (rows of all kept fragments in time order) to concatenate.
        """
        self._cut_open(partner_id, version)
        keep = [f for f in self.fragments if f.partner_id == partner_id and f.version == version]
        self.rows_dropped += sum(f.last - f.first + 1 for f in self.fragments
                                 if f.partner_id == partner_id and f.version != version)
        self.fragments = [f for f in self.fragments if f.partner_id != partner_id]
        out = [self._gather(keep)] if keep else []
        self.rows_kept += sum(f.last - f.first + 1 for f in keep)
        self._prune()
        return out

    def discard(self, partner_id: int) -> None:
        """Forget every fragment of ``partner_id``, open ones included (an owner that does not train on them)."""
        t, start = self._t, self._frag_start
        rows = (start >= 0) & (self._frag_pid == partner_id)
        self.rows_dropped += int((t - start[rows]).sum())
        start[rows] = t
        self.rows_dropped += sum(f.last - f.first + 1 for f in self.fragments if f.partner_id == partner_id)
        self.fragments = [f for f in self.fragments if f.partner_id != partner_id]
        self._prune()

    def _gather(self, fragments: Sequence[Fragment]) -> dict[str, Any]:
        lengths = np.array([f.last - f.first + 1 for f in fragments])
        envs = np.repeat([f.env for f in fragments], lengths)
        global_steps = np.concatenate([np.arange(f.first, f.last + 1) for f in fragments])
        steps = global_steps - self._first
        low, high = int(steps.min()), int(steps.max()) + 1
        window = self._records[low:high]
        steps -= low

        def stack(get) -> np.ndarray:
            return np.stack([get(r) for r in window])[steps, envs]

        names = [name for name in EXPERIENCE_FIELDS if name != "sequence_starts"]
        data = {name: stack(lambda r, n=name: r[n]) for name in names}
        data["obs"] = {key: stack(lambda r, k=key: r["obs"][k]) for key in window[0]["obs"]}
        heads = np.zeros(len(steps), dtype=np.float32)
        heads[np.cumsum(lengths) - lengths] = 1.0
        data["sequence_starts"] = heads
        data["fragment_lengths"] = lengths
        data["fragment_done"] = np.array([f.done for f in fragments], dtype=bool)
        cuts = [f.cut for f in fragments if not f.done]
        if cuts:
            data["cut_obs"] = {key: np.stack([c[0][key] for c in cuts]) for key in cuts[0][0]}
            data["cut_hidden"] = np.stack([c[1] for c in cuts]).astype(np.float32)
            data["cut_cell"] = np.stack([c[2] for c in cuts]).astype(np.float32)
        data["origin"] = np.stack([np.zeros_like(envs), envs, global_steps], axis=1)
        return data

    def _prune(self) -> None:
        """Forget steps no open or finished fragment refers to."""
        needed = [self._t]
        open_starts = self._frag_start[self._frag_start >= 0]
        if open_starts.size:
            needed.append(int(open_starts.min()))
        if self.fragments:
            needed.append(min(f.first for f in self.fragments))
        drop = min(needed) - self._first
        if drop > 0:
            del self._records[:drop]
            self._first += drop


#: per-fragment and bootstrap entries of a gathered batch, concatenated like the per-row fields
_FRAGMENT_FIELDS = ("fragment_lengths", "fragment_done", "origin")
_CUT_FIELDS = ("cut_hidden", "cut_cell")


def gather_partner_experience(
    recorders: Sequence[PartnerExperienceRecorder], partner_id: int, version: int
) -> Optional[dict[str, Any]]:
    """Pop ``partner_id``'s fragments played with weights ``version`` from every recorder.

    :return: ``None`` when there are none, else flat arrays: the per-row fields of
        :data:`EXPERIENCE_FIELDS` (``obs`` a dict), per fragment ``fragment_lengths`` and
        ``fragment_done`` (False: truncated), per truncated fragment (in order) ``cut_obs`` (a
        dict), ``cut_hidden`` and ``cut_cell`` ``(n_cut, n_layers, hidden)``: the partner's next
        observation and LSTM state at the cut, and per row ``origin`` ``(recorder index, copy,
        step)``.
    """
    parts = []
    for index, rec in enumerate(recorders):
        for part in rec.pop(int(partner_id), int(version)):
            part["origin"][:, 0] = index
            parts.append(part)
    if not parts:
        return None
    out = {name: np.concatenate([p[name] for p in parts]) for name in (*EXPERIENCE_FIELDS, *_FRAGMENT_FIELDS)}
    out["obs"] = {key: np.concatenate([p["obs"][key] for p in parts]) for key in parts[0]["obs"]}
    cut_parts = [p for p in parts if "cut_obs" in p]
    if cut_parts:
        for name in _CUT_FIELDS:
            out[name] = np.concatenate([p[name] for p in cut_parts])
        out["cut_obs"] = {key: np.concatenate([p["cut_obs"][key] for p in cut_parts])
                          for key in cut_parts[0]["cut_obs"]}
    return out


def discard_partner_experience(recorders: Sequence[PartnerExperienceRecorder], partner_id: int) -> None:
    """Drop every fragment of ``partner_id`` from every recorder (an owner that does not train on them)."""
    for rec in recorders:
        rec.discard(int(partner_id))


class PartnerExperienceCallback(BaseCallback):
    """Hands an owner its partner fragments just before its update (data flows down from the driver).

    ``_on_rollout_end`` runs right before ``train()``: the fragments the owner's snapshots played
    with exactly its current weights (version ``_n_updates``) are popped from the recorders and
    given to ``model.set_partner_experience``.
    """

    def __init__(self, recorders: Sequence[PartnerExperienceRecorder], agent_id: int) -> None:
        super().__init__()
        self.recorders = recorders
        self.agent_id = int(agent_id)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.model.set_partner_experience(
            gather_partner_experience(self.recorders, self.agent_id, int(self.model._n_updates))
        )
