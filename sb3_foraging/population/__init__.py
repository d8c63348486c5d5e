"""Population training: social networks, partner sampling, the partner VecEnv, the turn driver.

Public names: :func:`make_network`, :func:`neighbours`, :class:`PartnerSampler`,
:class:`PartnerVecEnv`, :class:`PopulationSamplingCallback`, :class:`TurnDriver`,
:class:`PopulationManifest`, :func:`evaluate_cross_sr`, turn callbacks, and the run-level
:class:`ExperimentConfig` / :func:`run_experiment` used by ``scripts/train.py``.
"""

from sb3_foraging.population.callbacks import (
    PopulationCheckpointCallback,
    PopulationEvalCallback,
    PopulationSamplingCallback,
    PopulationProgressBarCallback,
    RolloutTimingCallback,
    TurnCallback,
    evaluate_cross_sr,
)
from sb3_foraging.population.driver import TurnDriver, make_logger
from sb3_foraging.utils.run_folder import PopulationManifest
from sb3_foraging.population.networks import NETWORKS, make_network, neighbours
from sb3_foraging.population.sampling import REGIMES, PartnerSampler
from sb3_foraging.population.vec_env import PartnerVecEnv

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
    "evaluate_cross_sr",
    "make_logger",
    "make_network",
    "neighbours",
]
