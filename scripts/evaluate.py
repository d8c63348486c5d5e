#!/usr/bin/env python
"""Evaluate a population run folder: pair matrix, language metrics, decoding, plots.

    python scripts/evaluate.py logs/rppo/ScoreG-v0_1

The program is :mod:`sb3_foraging.cli.evaluate` (also installed as ``sb3f-evaluate``); see its
``--help``. This file only calls it, so that a checkout runs without installing.
"""

import sys

from sb3_foraging.cli.evaluate import build_parser, main  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
