"""Optuna trials on a learnability probe: a sweep that fits where a population's does not.

Why: a ScoreG population sits on its Cross-SR plateau (~0.5) for ~1e7 env steps, so a pruner
watching its curve sees nothing until an hour of a core has gone into every trial. The follower
probe isolates the speaker, the plateau's slow half (a learner listening to a scripted leader
reaches 0.96 within 3e6 env steps, one speaking to a scripted follower 0.62-0.76), and its
argmax SR separates settings within 2e6 env steps of a single learner.

``make_probe_train_fn`` plugs a probe into :func:`sb3_foraging.tuning.make_objective` (the
``TrainFn`` protocol): at each of the reporter's evaluation points the learner's argmax policy
plays :func:`~sb3_foraging.population.probes.evaluate_probe` on fresh episodes of the training
scores (the held-out test scores stay for the numbers a study reports, as in a population
sweep) and the SR is reported (pruning stops the trial there). A trial's value is the mean of its reported SRs,
the area under its curve, so a setting that learns sooner scores higher than one that only
ends at the same SR. The plateau study's narrow space is
:data:`sb3_foraging.tuning.space.SPEAKER_SPACE`.
"""

from __future__ import annotations

import os
from typing import Any, Optional

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from sb3_foraging.population.probes import (PROBES, ProbeCurveCallback, evaluate_probe, make_probe, median_score,
                                            probe_hyperparams)
from sb3_foraging.population.experiment import TUNING_SCORE_SPLIT

__all__ = ["ProbeReporterCallback", "make_probe_train_fn"]


class ProbeReporterCallback(BaseCallback):
    """At each of the trial's evaluation points, play the argmax learner and report its SR."""

    def __init__(self, reporter: Any, probe: str, total_timesteps: int, eval_episodes: int, eval_seed: int,
                 env_kwargs: dict) -> None:
        super().__init__()
        self.reporter, self.probe, self.total = reporter, probe, int(total_timesteps)
        self.eval_episodes, self.eval_seed, self.env_kwargs = int(eval_episodes), int(eval_seed), env_kwargs

    def _on_step(self) -> bool:
        if self.reporter.due(self.num_timesteps, self.total):
            result = evaluate_probe(self.model, self.probe, n_episodes=self.eval_episodes, seed=self.eval_seed,
                                    score_split=TUNING_SCORE_SPLIT, env_kwargs=self.env_kwargs)
            self.reporter.report(result["det_sr"], self.num_timesteps, self.total)  # may raise TrialPruned
        return True


def make_probe_train_fn(probe: str = "follower", steps: int = 2_000_000, seed: int = 0,
                        eval_episodes: int = 2048, log_every: int = 20_480, verbose: int = 0):
    """A ``TrainFn`` that trains one learner against the scripted ``probe`` partner per trial.

    Every trial starts from the same ``seed`` (the settings differ, not the draw); with a
    ``reporter.log_dir`` the trial's probe curve is written there as ``curve.csv``.
    """
    if probe not in PROBES:
        raise ValueError(f"unknown probe {probe!r}; known: {sorted(PROBES)}")
    if int(steps) < 1:
        raise ValueError(f"steps must be >= 1, got {steps!r}")

    def train_fn(hyperparams: dict, reporter: Any) -> Optional[float]:
        model, vec, game_kwargs = make_probe(probe, probe_hyperparams(hyperparams), seed, int(steps),
                                             where=f"trial {reporter.number}")
        curve_path = os.path.join(reporter.log_dir, "curve.csv") if reporter.log_dir else None
        curve = ProbeCurveCallback(log_every, median_score(vec), csv_path=curve_path, verbose=verbose)
        report = ProbeReporterCallback(reporter, probe, int(steps), eval_episodes, seed + 10_000, game_kwargs)
        model.learn(int(steps), callback=CallbackList([curve, report]))  # learn stops past the last point
        return float(np.mean([value for _, _, value in reporter.history]))

    return train_fn
