#!/usr/bin/env python
"""Train a population of RecurrentPPO agents on a Foraging Game, rl-baselines3-zoo style.

    python scripts/train.py --algo rppo --env ScoreG-v0 -n 200000

The program is :mod:`sb3_foraging.cli.train` (also installed as ``sb3f-train``); see its
``--help``. This file only calls it, so that a checkout runs without installing.
"""

import sys

from sb3_foraging.cli.train import build_parser, config_from_args, main, show_progress  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
