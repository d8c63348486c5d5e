"""Deterministic stand-in for a population training run (a ``TrainFn``), for the tuning tests.

The objective is a known function of the hyperparameters: best at learning rate 1e-3, worse
the further (in decades) it is; intermediate values ramp linearly to the final value, so a
worse trial is worse at every evaluation (what the median pruner needs to act on).

Environment knobs (used by the multi-process tests): ``SB3F_FAKE_SLEEP`` seconds per evaluation;
``SB3F_FAKE_BARRIER=folder:N`` makes each worker's first trial wait until N workers are in.
"""

import json
import math
import os
import time

TOTAL_TIMESTEPS = 1000


def learning_rate_value(hyperparams):
    lr = hyperparams["learning_rate"]
    return float(lr[4:]) if isinstance(lr, str) and lr.startswith("lin_") else float(lr)


def final_value(hyperparams):
    """1.0 at lr = 1e-3, minus 1/3 per decade away (floored at 0)."""
    return max(0.0, 1.0 - abs(math.log10(learning_rate_value(hyperparams)) + 3.0) / 3.0)


_PASSED_BARRIER = []


def _barrier():
    spec = os.environ.get("SB3F_FAKE_BARRIER")
    if not spec or _PASSED_BARRIER:
        return
    _PASSED_BARRIER.append(True)
    folder, n = spec.rsplit(":", 1)
    open(os.path.join(folder, f"ready_{os.getpid()}"), "w").close()
    deadline = time.time() + 30
    while time.time() < deadline:
        if sum(name.startswith("ready_") for name in os.listdir(folder)) >= int(n):
            return
        time.sleep(0.02)


def train(hyperparams, reporter):
    reporter.trial.set_user_attr("pid", os.getpid())
    reporter.trial.set_user_attr("hyperparams_json", json.dumps(hyperparams, sort_keys=True))
    _barrier()
    sleep = float(os.environ.get("SB3F_FAKE_SLEEP", "0"))
    final = final_value(hyperparams)
    points = reporter.evaluation_steps(TOTAL_TIMESTEPS)
    for k, step in enumerate(points):
        if sleep:
            time.sleep(sleep)
        reporter.report(final * (k + 1) / len(points), step, TOTAL_TIMESTEPS)
    return final
