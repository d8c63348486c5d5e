"""A run's random streams, all derived from its one seed through a named table.

Every stream is ``numpy.random.SeedSequence([seed mod 2**32, SEED_STREAMS[name], *ids])``
(:func:`seed_sequence`; :func:`derived_seed` is its first 32-bit word), so streams of different
names, agents or turns never share randomness and each one is reproducible from the seed alone.
New models take SB3's own seed ``seed + i`` (agent ``i``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["SEED_STREAMS", "draw_seed", "seed_sequence", "derived_seed"]

#: stream name -> its tag in the seed sequence (the values are part of every saved run's randomness)
SEED_STREAMS = {
    "env": 1,  # ids (agent): the agent's training env (game copies, seats)
    "sampler": 2,  # ids (agent, turns at start): partner draws
    "bank": 3,  # ids (turns at start): the partners' sampled actions
    "eval": 4,  # the evaluation episodes (unless given)
    "resume": 5,  # ids (agent, turns at start): torch / env re-keyed when a saved agent is loaded
    "diagnostics": 6,  # ids (agent): the steps the listener sensitivity re-evaluates
    "confirm": 7,  # the episodes that confirm an evaluation at the target (seeded by the evaluation's seed)
}


def draw_seed() -> int:
    """A fresh seed in ``[0, 2**31 - 1)`` (rl-zoo draws one when none is given and records it)."""
    return int(np.random.randint(2**31 - 1))


def seed_sequence(seed: int, stream: str, *ids: int) -> np.random.SeedSequence:
    """The seed sequence of ``stream`` (a :data:`SEED_STREAMS` name) for ``ids`` under ``seed``."""
    if stream not in SEED_STREAMS:
        raise ValueError(f"unknown seed stream {stream!r}; streams: {sorted(SEED_STREAMS)}")
    return np.random.SeedSequence([int(seed) & 0xFFFFFFFF, SEED_STREAMS[stream], *(int(i) for i in ids)])


def derived_seed(seed: int, stream: str, *ids: int) -> int:
    """A 32-bit integer seed of ``stream`` for ``ids`` under ``seed``."""
    return int(seed_sequence(seed, stream, *ids).generate_state(1)[0])
