#!/usr/bin/env python
"""Plot the learning curves of one run, or overlay several (legend: the run folder names).

    python scripts/plot.py logs/rppo/ScoreG-v0_1
    python scripts/plot.py logs/rppo/ScoreG-v0_1 logs/rppo/ScoreG-v0_2 --out seeds.png --x total
    python scripts/plot.py benchmarks/results/time_to_solve_ScoreG-v0_N3_xp_defaults_lr5e-4_seed0.csv
    python scripts/plot.py RUN [RUN ...] --crossings 0.55 0.8 0.95   # also print when each run first got there

A RUN is a run folder (evaluations.csv, population.progress.csv, agent_<i>.progress.csv) or a
curve CSV (time-to-solve and plateau curves in benchmarks/results/, a run's curve.csv). Panels:
Cross-SR / Self-SR and outcome shares of the evaluations, outcome shares in training, speaker
MI and listener sensitivity, each drawn where a run recorded it. Default output: the run
folder's learning_curves.png for one run folder, else learning_curves.png here. This file only
parses flags; the curves are :mod:`sb3_foraging.analysis.curves`.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Optional, Sequence


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not the usage block
        self.exit(2, f"{self.prog}: error: {message} (--help for the options)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="plot.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", metavar="RUN", help="run folder or curve CSV")
    parser.add_argument("--out", "-o", default=None, help="PNG to write")
    parser.add_argument("--x", choices=["agent", "total"], default="agent",
                        help="x axis: env steps per agent (default) or the population's env steps")
    parser.add_argument("--per-agent", dest="per_agent", action="store_true", default=None,
                        help="draw each agent's curves (default: for a single run)")
    parser.add_argument("--no-per-agent", dest="per_agent", action="store_false", help="population curves only")
    parser.add_argument("--labels", nargs="+", default=None, help="legend names, one per RUN")
    parser.add_argument("--title", default=None, help="figure title")
    parser.add_argument("--dpi", type=int, default=100)
    parser.add_argument("--crossings", nargs="+", type=float, default=None, metavar="SR",
                        help="also print a table: env steps per agent (and of the population) at which each "
                             "run's Cross-SR first reached each value")
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.labels is not None and len(args.labels) != len(args.runs):
        parser.error(f"--labels: {len(args.labels)} names for {len(args.runs)} runs")
    if args.dpi < 10:
        parser.error(f"--dpi must be >= 10, got {args.dpi}")
    from sb3_foraging.analysis.curves import CURVES_PNG, crossings_table, load_curves, plot_curves

    out = args.out
    if out is None:
        single = len(args.runs) == 1 and os.path.isdir(args.runs[0])
        out = os.path.join(args.runs[0], CURVES_PNG) if single else CURVES_PNG
    try:
        runs = [load_curves(run, name=None if args.labels is None else args.labels[k])
                for k, run in enumerate(args.runs)]
        path = plot_curves(runs, out, x=args.x, per_agent=args.per_agent, title=args.title, dpi=args.dpi)
    except (ValueError, OSError) as exc:
        print(f"plot.py: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({', '.join(r.name for r in runs)})")
    if args.crossings:
        print(crossings_table(runs, args.crossings))
    return 0


if __name__ == "__main__":
    sys.exit(main())
