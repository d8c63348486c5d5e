"""SB3 callbacks of population training, passed to each agent's ``model.learn`` by the driver.

:class:`PopulationSamplingCallback` draws every env's partner at every episode start;
:class:`RolloutTimingCallback` splits an agent's wall time into rollout and train. The per-agent
language diagnostics are :class:`~sb3_foraging.population.diagnostics.LanguageDiagnosticsCallback`.
Population-level hooks, called once per turn with the driver, are in :mod:`.turn_callbacks`.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Optional

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

if TYPE_CHECKING:  # pragma: no cover
    from sb3_foraging.population.sampling import PartnerSampler

__all__ = ["PopulationSamplingCallback", "RolloutTimingCallback"]


class PopulationSamplingCallback(BaseCallback):
    """Draw each env's partner at every episode start, for one learner.

    At training start every env that has no partner yet gets one (a later ``learn()`` of the same
    agent, i.e. its next turn, keeps the partners of the episodes in progress). In ``_on_step``
    the envs whose ``dones`` are true have just been reset by the VecEnv; their new partner is
    drawn here and acts from the new episode's first step, because the partner forward happens in
    the following ``step_wait``. Pairs therefore change per episode, not per rollout.

    Logged at each rollout end: ``population/partner_<j>`` = share of the episodes started in
    this rollout with partner ``j``. ``counts`` holds the cumulative number of draws per partner.

    :param sampler: a :class:`~sb3_foraging.population.sampling.PartnerSampler`.
    :param learner_id: population id of the agent this callback serves.
    """

    def __init__(self, sampler: "PartnerSampler", learner_id: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.sampler = sampler
        self.learner_id = int(learner_id)
        sampler.candidates(self.learner_id)  # validates the id
        self.counts = np.zeros(sampler.n_agents, dtype=np.int64)
        self._rollout_counts = np.zeros(sampler.n_agents, dtype=np.int64)
        self.vec_env = None

    def _init_callback(self) -> None:
        from sb3_foraging.population.vec_env import PartnerVecEnv

        env = self.training_env.unwrapped if self.training_env is not None else None
        if not isinstance(env, PartnerVecEnv):
            raise ValueError(
                f"PopulationSamplingCallback needs a model trained on a PartnerVecEnv, got {type(env).__name__}"
            )
        self.vec_env = env
        env.learner_id = self.learner_id

    def _assign(self, env_indices: np.ndarray) -> None:
        if env_indices.size == 0:
            return
        ids = self.sampler.draw(self.learner_id, env_indices.size)
        self.vec_env.assign_partners(env_indices, ids)
        np.add.at(self.counts, ids, 1)
        np.add.at(self._rollout_counts, ids, 1)

    def _on_training_start(self) -> None:
        self._assign(np.flatnonzero(self.vec_env.partner_ids < 0))

    def _on_rollout_start(self) -> None:
        self._rollout_counts[:] = 0

    def _on_step(self) -> bool:
        dones = self.locals.get("dones")
        if dones is not None:
            self._assign(np.flatnonzero(np.asarray(dones)))
        return True

    def _on_rollout_end(self) -> None:
        total = self._rollout_counts.sum()
        if total:
            for j, count in enumerate(self._rollout_counts):
                self.logger.record(f"population/partner_{j}", float(count / total))


class RolloutTimingCallback(BaseCallback):
    """Accumulates wall seconds spent collecting rollouts (the rest of ``learn`` is training)."""

    def __init__(self) -> None:
        super().__init__(0)
        self.rollout_time = 0.0
        self._start: Optional[float] = None

    def _on_rollout_start(self) -> None:
        self._start = time.perf_counter()

    def _on_rollout_end(self) -> None:
        if self._start is not None:
            self.rollout_time += time.perf_counter() - self._start
            self._start = None

    def _on_step(self) -> bool:
        return True
