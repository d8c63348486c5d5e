"""sb3_foraging: Stable-Baselines3 extension for emergent communication in Foraging Games.

Importing the package registers the Gymnasium ids ``ScoreG-v0``, ``TemporalG-v0``,
``IndividualG-v0`` and ``ScoreRG-v0`` and makes the custom policy importable, so that agents
saved by this package load with plain ``RecurrentPPO.load(path)``.
"""

from sb3_foraging.envs.registration import register_envs

__version__ = "0.1.0"

register_envs()
