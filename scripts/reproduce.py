#!/usr/bin/env python
"""Reproduce the paper: its experiments as one suite on Ray, and a report beside its numbers.

    python scripts/reproduce.py --group table1                 # Ray on this machine, results/paper/
    python scripts/reproduce.py --group networks --address auto
    python scripts/reproduce.py --group table1 --dry-run       # the runs and the core-hours they need
    python scripts/reproduce.py --report                       # rebuild results/paper/README.md

The flags and the run itself are library code: :mod:`sb3_foraging.suite.cli`.
"""

import sys

from sb3_foraging.suite.cli import main

if __name__ == "__main__":
    sys.exit(main())
