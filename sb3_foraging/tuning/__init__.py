"""Optuna hyperparameter sweeps over population training (rl-zoo conventions).

- :mod:`~sb3_foraging.tuning.space`: ``sample_rppo_params`` (search space, merges YAML kwargs);
- :mod:`~sb3_foraging.tuning.objective`: ``make_objective``, ``TrialReporter`` (pruning);
- :mod:`~sb3_foraging.tuning.study`: sampler / pruner / storage factories, ``run_study``;
- :mod:`~sb3_foraging.tuning.report`: trials CSV, best-hyperparameters YAML block, plots;
- :mod:`~sb3_foraging.tuning.cli`: ``add_optimize_args``, ``optimize_from_args``,
  ``replay_from_args`` for ``scripts/train.py``, and a bare worker entry point.

The names are imported lazily, so that importing one submodule does not import them all.
"""

from __future__ import annotations

from sb3_foraging.utils.lazy import lazy_attributes

_LAZY = {
    "DEFAULT_RPPO_SPACE": "sb3_foraging.tuning.space",
    "OBJECTIVES": "sb3_foraging.tuning.objective",
    "OptimizeResult": "sb3_foraging.tuning.cli",
    "PRUNERS": "sb3_foraging.tuning.study",
    "RppoSearchSpace": "sb3_foraging.tuning.space",
    "SAMPLERS": "sb3_foraging.tuning.study",
    "SPEAKER_SPACE": "sb3_foraging.tuning.space",
    "TrainFn": "sb3_foraging.tuning.objective",
    "TrialReporter": "sb3_foraging.tuning.objective",
    "add_optimize_args": "sb3_foraging.tuning.cli",
    "best_hyperparams_block": "sb3_foraging.tuning.report",
    "create_study": "sb3_foraging.tuning.study",
    "default_study_name": "sb3_foraging.tuning.cli",
    "evaluation_steps": "sb3_foraging.tuning.objective",
    "make_objective": "sb3_foraging.tuning.objective",
    "make_pruner": "sb3_foraging.tuning.study",
    "make_sampler": "sb3_foraging.tuning.study",
    "make_storage": "sb3_foraging.tuning.study",
    "merge_policy_kwargs": "sb3_foraging.tuning.space",
    "optimize_from_args": "sb3_foraging.tuning.cli",
    "parse_policy_kwargs": "sb3_foraging.tuning.space",
    "replay_from_args": "sb3_foraging.tuning.cli",
    "replay_trial": "sb3_foraging.tuning.report",
    "run_study": "sb3_foraging.tuning.study",
    "sample_rppo_params": "sb3_foraging.tuning.space",
    "write_report": "sb3_foraging.tuning.report",
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY)
