"""Evaluate a population run folder: pair matrix, language metrics, decoding, plots.

    python scripts/evaluate.py logs/rppo/ScoreG-v0_1
    python scripts/evaluate.py logs/rppo/ScoreG-v0_1 --n-episodes 1000 --score-split hard
    python scripts/evaluate.py logs/rppo/ScoreG-v0_1 --ablation zero --no-plots --no-decoding
    python scripts/evaluate.py logs/rppo/TemporalG-v0_2 --partner-visible
    python scripts/evaluate.py logs/rppo/TemporalG-v0_2 --ablation silence --no-decoding   # no token arrives
    python scripts/evaluate.py logs/rppo/TemporalG-v0_2 --env-kwargs comm_range:4 --no-decoding
    python scripts/evaluate.py logs/rppo/TemporalG-v0_2 --decode-memory rendezvous --output mem/
    python scripts/evaluate.py logs/rppo/ScoreG-v0_1/best        # the best population of the run

(``sb3f-evaluate`` and ``python -m sb3_foraging.cli.evaluate`` are the same program.) Writes
``report.json`` (``report_<condition>.json`` for a non-default condition) and PNG plots into the
run folder (layout: :mod:`sb3_foraging.analysis.report`) and prints the headline numbers. Every
ordered pair plays the same seeded initial states, both seats, to completion. It says up front
how long it expects to take and then every phase as it runs (pair matrix, language, decoding
episodes and fits, t-SNE, plots) on stderr; ``--no-progress`` silences that.
"""

from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from sb3_foraging.utils.cli import ArgumentParser, add_num_threads_arg, device_arg, print_error, set_num_threads

__all__ = ["build_parser", "main"]


def _bool(value: str) -> bool:
    if value.lower() in ("1", "true", "yes", "on"):
        return True
    if value.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected a boolean, got {value!r}")


def _memory_at(value: str):
    if value == "rendezvous":
        return value
    try:
        step = int(value)
    except ValueError:
        step = -1
    if step < 0:
        raise argparse.ArgumentTypeError(f"expected a step index >= 0 or 'rendezvous', got {value!r}")
    return step


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", help="run folder, e.g. logs/rppo/ScoreG-v0_1 (or its best/, a checkpoint)")
    parser.add_argument("--n-episodes", type=int, default=1000, help="episodes per ordered pair")
    parser.add_argument("--score-split", default="test", choices=["train", "test", "hard"],
                        help="score set (games with scores)")
    parser.add_argument("--ablation", default=None, choices=["zero", "noise", "silence"],
                        help="test-time message ablation: zero / noise replace the tokens that arrive; "
                             "silence delivers none (the arrival of a token is gone too)")
    parser.add_argument("--partner-visible", nargs="?", const=True, default=None, type=_bool,
                        help="show the partner in the observation (default: as trained)")
    parser.add_argument("--env-kwargs", nargs="+", default=None, metavar="KEY:VALUE",
                        help="override the run's game kwargs at test time, e.g. comm_range:4 "
                             "(the report files get a matching suffix)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the evaluation initial states")
    parser.add_argument("--no-plots", action="store_true", help="write report.json only")
    parser.add_argument("--no-language", action="store_true", help="skip LS / topsim")
    parser.add_argument("--no-decoding", action="store_true", help="skip decoding and t-SNE")
    parser.add_argument("--decode-episodes", type=int, nargs=2, default=(3500, 1500), metavar=("TRAIN", "TEST"),
                        help="decoding train / test episodes per speaker")
    parser.add_argument("--decode-seeds", type=int, default=3, help="random train/test splits for decoding")
    parser.add_argument("--decode-agents", type=int, default=None,
                        help="decode only the first k speakers (default: all; ~2 min per speaker)")
    parser.add_argument("--decode-memory", type=_memory_at, default=None, metavar="AT",
                        help="also decode from each speaker's own LSTM state at step AT (an index, or "
                             "'rendezvous': when the agents first stand within Chebyshev 1): what it "
                             "knows, beside what it says")
    parser.add_argument("--jobs", type=int, default=1, help="parallel decoding processes")
    parser.add_argument("--stochastic", action="store_true", help="sample actions instead of argmax")
    parser.add_argument("--device", type=device_arg, default="cpu")
    add_num_threads_arg(parser, "--threads")
    parser.add_argument("--output", default=None, help="folder for report and plots (default: the run folder)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace a report of a larger evaluation (more episodes, decoding) in the same place")
    parser.add_argument("--no-progress", action="store_true", help="no estimate, phases or bars")
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Parse the flags and evaluate; returns the exit status (2 with one error line on bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    for flag, value, least in (("--n-episodes", args.n_episodes, 1), ("--decode-seeds", args.decode_seeds, 1),
                               ("--jobs", args.jobs, 1)):
        if value < least:
            parser.error(f"{flag} must be >= {least}, got {value}")
    if min(args.decode_episodes) < 1:
        parser.error(f"--decode-episodes must be two counts >= 1, got {list(args.decode_episodes)}")
    set_num_threads(args.num_threads, parser)
    from sb3_foraging.analysis.report import evaluate_run, summary_lines
    from sb3_foraging.utils.hyperparams import parse_key_values

    try:
        report = evaluate_run(
            args.folder, n_episodes=args.n_episodes, score_split=args.score_split,
            ablation=args.ablation, partner_visible=args.partner_visible,
            env_kwargs=parse_key_values(args.env_kwargs, "--env-kwargs"), seed=args.seed,
            plots=not args.no_plots, language=not args.no_language, decoding=not args.no_decoding,
            n_train=args.decode_episodes[0], n_test=args.decode_episodes[1],
            decoding_seeds=tuple(range(args.decode_seeds)), decode_agents=args.decode_agents,
            decode_memory_at=args.decode_memory, n_jobs=args.jobs, deterministic=not args.stochastic,
            device=args.device, progress=not args.no_progress, output=args.output, overwrite=args.overwrite,
        )
    except ValueError as exc:
        return print_error(parser.prog, exc)
    except KeyboardInterrupt:  # evaluate_run writes its folder only once everything is measured
        print("evaluate: interrupted; nothing was written (a shorter evaluation: --n-episodes, "
              "--no-decoding)", file=sys.stderr, flush=True)
        return 130
    print("\n".join(summary_lines(report)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
