"""Population training: social networks, partner sampling, the partner VecEnv, the turn driver.

Public names: :func:`make_network`, :func:`neighbours`, :class:`PartnerSampler`,
:class:`PartnerVecEnv`, :class:`PopulationSamplingCallback`, :class:`TurnDriver`,
:class:`PopulationManifest` (:mod:`sb3_foraging.utils.run_folder`), turn callbacks, and the run-level
:class:`ExperimentConfig` / :func:`run_experiment` used by ``scripts/train.py``.
"""

from sb3_foraging.population.callbacks import PopulationSamplingCallback, RolloutTimingCallback
from sb3_foraging.population.driver import TurnDriver, make_logger
from sb3_foraging.population.networks import NETWORKS, make_network, neighbours
from sb3_foraging.population.sampling import REGIMES, PartnerSampler
from sb3_foraging.population.turn_callbacks import (
    PopulationCheckpointCallback,
    PopulationEvalCallback,
    PopulationProgressBarCallback,
    TurnCallback,
)
from sb3_foraging.population.vec_env import PartnerVecEnv
from sb3_foraging.utils.run_folder import PopulationManifest

__all__ = [
    "NETWORKS",
    "REGIMES",
    "PartnerSampler",
    "PartnerVecEnv",
    "PopulationCheckpointCallback",
    "PopulationEvalCallback",
    "PopulationManifest",
    "PopulationSamplingCallback",
    "PopulationProgressBarCallback",
    "RolloutTimingCallback",
    "TurnCallback",
    "TurnDriver",
    "make_logger",
    "make_network",
    "neighbours",
]
