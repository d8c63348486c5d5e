#!/usr/bin/env python
"""Watch a pair of trained agents play, rl-baselines3-zoo style.

    python scripts/enjoy.py --algo rppo --env ScoreG-v0 -f logs/ --exp-id 1 --load-best

The program is :mod:`sb3_foraging.cli.enjoy` (also installed as ``sb3f-enjoy``); see its
``--help``. This file only calls it, so that a checkout runs without installing.
"""

import sys

from sb3_foraging.cli.enjoy import build_parser, main  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
