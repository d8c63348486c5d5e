"""Partner sampling for population training: which frozen agent plays with the learner.

The learner is fixed during its turn (turn-based training), so the spec's "ordered pair allowed by
the network" becomes "a partner drawn for the learner":

- ``xp``   (cross-play): uniform over the learner's network neighbours.
- ``xpsp`` (cross-play + self-play): uniform over the neighbours **and the learner itself** (its
  frozen snapshot from the turn start). In a fully connected population that is uniform over all
  N agents, so P(self) = 1/N exactly as in the reference code, which drew pairs uniformly with
  replacement; on sparse networks the self share is 1/(degree + 1).

Seats are not drawn here: the environment draws the learner's seat per episode.
"""

from __future__ import annotations

from typing import Iterable, Optional

import numpy as np

from sb3_foraging.population.networks import neighbours

__all__ = ["REGIMES", "PartnerSampler"]

#: Regime names accepted by :class:`PartnerSampler`.
REGIMES = ("xp", "xpsp")


class PartnerSampler:
    """Seeded draws of partner ids for each learner.

    :param n_agents: population size N (>= 2).
    :param network_edges: undirected edges ``(i, j)``, e.g. from :func:`make_network`.
    :param regime: ``"xp"`` or ``"xpsp"``.
    :param seed: seed of the sampler's own ``numpy.random.Generator``.
    """

    def __init__(self, n_agents: int, network_edges: Iterable, regime: str = "xp", seed: Optional[int] = None):
        if not isinstance(regime, str) or regime.lower() not in REGIMES:
            raise ValueError(f"unknown regime={regime!r}; valid regimes: {list(REGIMES)}")
        self.n_agents = int(n_agents)
        self.regime = regime.lower()
        self.edges = frozenset(tuple(e) for e in network_edges)
        nbrs = neighbours(self.edges, self.n_agents)
        self._candidates = []
        for agent, agent_nbrs in enumerate(nbrs):
            if self.regime == "xp" and agent_nbrs.size == 0:
                raise ValueError(f"agent {agent} has no neighbour in network_edges: no cross-play partner exists")
            cands = agent_nbrs if self.regime == "xp" else np.sort(np.append(agent_nbrs, agent))
            self._candidates.append(cands.astype(np.int64))
        self.rng = np.random.default_rng(seed)

    def seed(self, seed: Optional[int]) -> None:
        """Re-key the sampler's generator."""
        self.rng = np.random.default_rng(seed)

    def candidates(self, learner_id: int) -> np.ndarray:
        """The ids a partner of ``learner_id`` is drawn from (uniformly), sorted."""
        return self._candidates[self._check_learner(learner_id)].copy()

    def probabilities(self, learner_id: int) -> np.ndarray:
        """``(N,)`` probability of each agent being drawn as ``learner_id``'s partner."""
        p = np.zeros(self.n_agents)
        cands = self._candidates[self._check_learner(learner_id)]
        p[cands] = 1.0 / cands.size
        return p

    def draw(self, learner_id: int, size: int) -> np.ndarray:
        """``size`` independent partner ids (int64) for ``learner_id``."""
        cands = self._candidates[self._check_learner(learner_id)]
        if isinstance(size, bool) or int(size) != size or size < 0:
            raise ValueError(f"size={size!r} must be an integer >= 0")
        return cands[self.rng.integers(cands.size, size=int(size))]

    def _check_learner(self, learner_id: int) -> int:
        if isinstance(learner_id, bool) or int(learner_id) != learner_id or not 0 <= learner_id < self.n_agents:
            raise ValueError(f"learner_id={learner_id!r} is not an agent id in 0..{self.n_agents - 1}")
        return int(learner_id)

    def __repr__(self) -> str:
        return f"PartnerSampler(n_agents={self.n_agents}, regime={self.regime!r}, edges={len(self.edges)})"
