"""Optuna hyperparameter sweeps over population training (rl-zoo conventions).

- :mod:`~sb3_foraging.tuning.space`: ``sample_rppo_params`` (search space, merges YAML kwargs);
- :mod:`~sb3_foraging.tuning.objective`: ``make_objective``, ``TrialReporter`` (pruning);
- :mod:`~sb3_foraging.tuning.study`: sampler / pruner / storage factories, ``run_study``;
- :mod:`~sb3_foraging.tuning.report`: trials CSV, best-hyperparameters YAML block, plots;
- :mod:`~sb3_foraging.tuning.cli`: ``add_optimize_args``, ``optimize_from_args``,
  ``replay_from_args`` for ``scripts/train.py``, and a bare worker entry point.
"""

from sb3_foraging.tuning.cli import (
    OptimizeResult,
    add_optimize_args,
    default_study_name,
    optimize_from_args,
    replay_from_args,
)
from sb3_foraging.tuning.objective import (
    OBJECTIVES,
    TrainFn,
    TrialReporter,
    evaluation_steps,
    make_objective,
)
from sb3_foraging.tuning.report import best_hyperparams_block, replay_trial, write_report
from sb3_foraging.tuning.space import (
    DEFAULT_RPPO_SPACE,
    SPEAKER_SPACE,
    RppoSearchSpace,
    merge_policy_kwargs,
    parse_policy_kwargs,
    sample_rppo_params,
)
from sb3_foraging.tuning.study import (
    PRUNERS,
    SAMPLERS,
    create_study,
    make_pruner,
    make_sampler,
    make_storage,
    run_study,
)

__all__ = [
    "DEFAULT_RPPO_SPACE", "OBJECTIVES", "OptimizeResult", "PRUNERS", "RppoSearchSpace", "SPEAKER_SPACE",
    "SAMPLERS", "TrainFn", "TrialReporter", "add_optimize_args", "best_hyperparams_block",
    "create_study", "default_study_name", "evaluation_steps", "make_objective", "make_pruner",
    "make_sampler", "make_storage", "merge_policy_kwargs", "optimize_from_args",
    "parse_policy_kwargs", "replay_from_args", "replay_trial", "run_study", "sample_rppo_params",
    "write_report",
]
