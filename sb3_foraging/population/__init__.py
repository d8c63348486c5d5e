"""Population training: social networks, partner sampling, the partner VecEnv, the turn driver.

Public names: :func:`make_network`, :func:`neighbours`, :class:`PartnerSampler`,
:class:`PartnerVecEnv`, :class:`PopulationSamplingCallback`, :class:`TurnDriver`,
:class:`PopulationManifest` (:mod:`sb3_foraging.utils.run_folder`), turn callbacks, and the run-level
:class:`ExperimentConfig` / :func:`run_experiment` used by ``scripts/train.py``.

The names are imported lazily (as in :mod:`sb3_foraging.envs`), so that a light submodule such as
``networks`` does not bring torch and SB3 with it.
"""

from __future__ import annotations

from sb3_foraging.utils.lazy import lazy_attributes

_LAZY = {
    "NETWORKS": "sb3_foraging.population.networks",
    "PartnerSampler": "sb3_foraging.population.sampling",
    "PartnerVecEnv": "sb3_foraging.population.vec_env",
    "PopulationCheckpointCallback": "sb3_foraging.population.turn_callbacks",
    "PopulationEvalCallback": "sb3_foraging.population.turn_callbacks",
    "PopulationManifest": "sb3_foraging.utils.run_folder",
    "PopulationProgressBarCallback": "sb3_foraging.population.turn_callbacks",
    "PopulationSamplingCallback": "sb3_foraging.population.callbacks",
    "REGIMES": "sb3_foraging.population.sampling",
    "RolloutTimingCallback": "sb3_foraging.population.callbacks",
    "TurnCallback": "sb3_foraging.population.turn_callbacks",
    "TurnDriver": "sb3_foraging.population.driver",
    "make_logger": "sb3_foraging.population.driver",
    "make_network": "sb3_foraging.population.networks",
    "neighbours": "sb3_foraging.population.networks",
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY)
