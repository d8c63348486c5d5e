"""Partner experience: the transitions a frozen partner snapshot generates, kept for its owner.

In a turn, agent A learns against frozen snapshots of B and C. Those snapshots hold exactly the
weights B and C have until their own next update, so every *complete* episode a snapshot plays is
on-policy data for its owner: B can train on it in its next turn as if it had collected it itself.
That is what the paper's (and its authors' code's) simultaneous pair training gets for free (both
seats of every episode feed a learner) and what one-learner turns would otherwise throw away;
with it every env step trains two agents.

:class:`PartnerExperienceRecorder` sits in one :class:`~sb3_foraging.population.vec_env.PartnerVecEnv`
and stores, per step, the partner seat's observation, action, log-probability, value, LSTM state
and episode-start flag, then its reward and done. An episode is kept only if it started and ended
while recording, with one partner whose weights (``PolicyBank.versions``) did not change in
between. :func:`gather_partner_experience` pops, over several recorders, the episodes of one
partner id whose weights equal the given version (the owner's current update counter) as flat
arrays in time order, ready for a single-column rollout buffer (complete episodes: no bootstrap).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Optional

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["PartnerExperienceRecorder", "PartnerExperienceCallback", "gather_partner_experience", "discard_partner_experience", "EXPERIENCE_FIELDS"]

#: Per-row arrays of a gathered batch (observations are under ``"obs"``, a dict).
EXPERIENCE_FIELDS = ("actions", "log_probs", "values", "rewards", "episode_starts", "hidden", "cell")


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
        self._ep_start = np.full(n, -1, dtype=np.int64)  # -1: no episode being recorded
        self._ep_pid = np.full(n, -1, dtype=np.int64)
        self._ep_version = np.zeros(n, dtype=np.int64)
        #: finished episodes: (env index, first step, last step, partner id, version)
        self.episodes: list[tuple[int, int, int, int, int]] = []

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
    ) -> None:
        """One step of all copies' partner seats.

        :param obs: the partner seat's observations the actions were chosen on (rows = copies).
        :param state: the partner LSTM state ``(h, c)`` passed *into* this step (before the
            episode-start reset, as SB3's rollout buffer stores it), each ``(n_layers, B, hidden)``.
        :param episode_starts: rows whose partner started from a fresh state at this step.
        :param versions: ``PolicyBank.versions`` now (indexed by partner id).
        :param rewards: the partner seat's rewards of this step; ``dones``: episodes that ended.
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
        self._ep_start[starts] = t
        self._ep_pid[starts] = pids[starts]
        self._ep_version[starts] = now[starts]
        # a partner replaced or re-weighted mid-episode spoils the episode
        spoiled = (self._ep_pid != pids) | (self._ep_version != now)
        self._ep_start[spoiled] = -1
        done_rows = np.flatnonzero(np.asarray(dones, dtype=bool).reshape(-1))
        kept = done_rows[self._ep_start[done_rows] >= 0]
        self.episodes.extend(zip(kept.tolist(), self._ep_start[kept].tolist(), [t] * kept.size,
                                 self._ep_pid[kept].tolist(), self._ep_version[kept].tolist()))
        self._ep_start[done_rows] = -1
        self._t += 1

    def pop(self, partner_id: int, version: int) -> list[dict[str, Any]]:
        """Take all finished episodes of ``partner_id``; return those played with weights ``version``.

        Episodes of that id with other weights are dropped (stale). Returns a list with at most
        one dict of flat arrays (rows of all kept episodes in time order) to concatenate.
        """
        keep = [e for e in self.episodes if e[3] == partner_id and e[4] == version]
        self.episodes = [e for e in self.episodes if e[3] != partner_id]
        out = [self._gather(keep)] if keep else []
        self._prune()
        return out

    def discard(self, partner_id: int) -> None:
        """Forget all finished episodes of ``partner_id``."""
        self.episodes = [e for e in self.episodes if e[3] != partner_id]
        self._prune()

    def _gather(self, episodes: Sequence[tuple[int, int, int, int, int]]) -> dict[str, Any]:
        lengths = np.array([e[2] - e[1] + 1 for e in episodes])
        envs = np.repeat([e[0] for e in episodes], lengths)
        steps = np.concatenate([np.arange(e[1], e[2] + 1) for e in episodes]) - self._first
        low, high = int(steps.min()), int(steps.max()) + 1
        window = self._records[low:high]
        steps -= low

        def stack(get) -> np.ndarray:
            return np.stack([get(r) for r in window])[steps, envs]

        data = {name: stack(lambda r, n=name: r[n]) for name in EXPERIENCE_FIELDS}
        data["obs"] = {key: stack(lambda r, k=key: r["obs"][k]) for key in window[0]["obs"]}
        data["episode_lengths"] = lengths
        return data

    def _prune(self) -> None:
        """Forget steps no open or finished episode refers to."""
        needed = [self._t]
        open_starts = self._ep_start[self._ep_start >= 0]
        if open_starts.size:
            needed.append(int(open_starts.min()))
        if self.episodes:
            needed.append(min(e[1] for e in self.episodes))
        drop = min(needed) - self._first
        if drop > 0:
            del self._records[:drop]
            self._first += drop


def gather_partner_experience(
    recorders: Sequence[PartnerExperienceRecorder], partner_id: int, version: int
) -> Optional[dict[str, Any]]:
    """Pop ``partner_id``'s episodes played with weights ``version`` from every recorder.

    :return: flat arrays (see :data:`EXPERIENCE_FIELDS`, ``obs`` a dict, ``episode_lengths``), or
        ``None`` when there are none.
    """
    parts = [part for rec in recorders for part in rec.pop(int(partner_id), int(version))]
    if not parts:
        return None
    out = {name: np.concatenate([p[name] for p in parts]) for name in (*EXPERIENCE_FIELDS, "episode_lengths")}
    out["obs"] = {key: np.concatenate([p["obs"][key] for p in parts]) for key in parts[0]["obs"]}
    return out


def discard_partner_experience(recorders: Sequence[PartnerExperienceRecorder], partner_id: int) -> None:
    """Drop every finished episode of ``partner_id`` from every recorder (an owner that does not train on them)."""
    for rec in recorders:
        rec.discard(int(partner_id))


class PartnerExperienceCallback(BaseCallback):
    """Hands an owner its partner episodes just before its update (data flows down from the driver).

    ``_on_rollout_end`` runs right before ``train()``: the episodes the owner's snapshots played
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
