"""Watch a pair of trained agents play, rl-baselines3-zoo style.

    python scripts/enjoy.py --algo rppo --env ScoreG-v0 -f logs/ --exp-id 1
    python scripts/enjoy.py --algo rppo --env ScoreG-v0 -f logs/ --exp-id 0 --agents 0 2 -n 50 --stochastic
    python scripts/enjoy.py --algo rppo --env ScoreG-v0 -f logs/ --load-best
    python scripts/enjoy.py --algo rppo --env TemporalG-v0 -f logs/ --exp-id 2 --gif out.gif

(``sb3f-enjoy`` and ``python -m sb3_foraging.cli.enjoy`` are the same program.) Loads
``<folder>/<algo>/<env>_<exp-id>/`` (``--exp-id 0``: the latest run) with plain
``RecurrentPPO.load``: its final population, ``--load-best`` (``best/``, the best Cross-SR of the
run's evaluations), ``--load-checkpoint K`` (``checkpoints/population_K_steps/``) or
``--load-last-checkpoint``. Plays the pair ``--agents i j`` (agent ``i`` in seat A) for ``-n``
timesteps (episodes restart, the last one is cut there; ``--n-episodes`` counts whole episodes
instead) with argmax actions (``--stochastic`` samples), on the game and kwargs of
``population.yml`` (held-out test scores by default), and prints the ``ansi`` render with the
tokens each seat sent and received at every step. ``--gif`` / ``--mp4`` record the
``rgb_array`` frames with imageio instead (MP4 needs the ``imageio-ffmpeg`` plugin).

As the zoo: deterministic by default and ``-n`` in timesteps; the default ``-n`` is 100, not the
zoo's 1000, because every step prints a board here (the zoo renders into a window).
"""

from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from sb3_foraging.utils.cli import ArgumentParser, device_arg, positive_float, print_error

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    from sb3_foraging.envs.registration import ENV_IDS

    p = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", default="rppo", choices=["rppo", "ppo_lstm"])
    p.add_argument("--env", default="ScoreG-v0", help=f"environment id, one of {sorted(ENV_IDS)}")
    p.add_argument("-f", "--folder", default="logs",
                   help="log folder, or a population folder itself (pretrained/ScoreG-P3-FC-XP)")
    p.add_argument("--exp-id", type=int, default=0, help="run id (0: latest)")
    p.add_argument("--agents", type=int, nargs=2, default=(0, 1), metavar=("I", "J"),
                   help="agent ids in seat A and seat B")
    p.add_argument("-n", "--n-timesteps", type=int, default=None,
                   help="timesteps to play (default 100; the zoo counts -n in timesteps too)")
    p.add_argument("--n-episodes", type=int, default=None, help="play this many whole episodes instead of -n")
    p.add_argument("--stochastic", action="store_true", help="sample actions (default: argmax, as the zoo)")
    p.add_argument("--deterministic", action="store_true", help="argmax actions (the default; kept for the zoo's flag)")
    p.add_argument("--load-best", action="store_true", help="load the run's best population (best/)")
    p.add_argument("--load-checkpoint", type=int, default=None, metavar="K",
                   help="load the checkpoint at K steps per agent (checkpoints/population_K_steps/)")
    p.add_argument("--load-last-checkpoint", action="store_true", help="load the run's last checkpoint")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--score-split", default="test", choices=["train", "test", "hard"])
    p.add_argument("--ablation", default=None, choices=["zero", "noise", "silence"])
    p.add_argument("--partner-visible", action="store_true", default=None)
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KEY:VALUE",
                   help="override game kwargs, e.g. max_steps:20")
    p.add_argument("--gif", default=None, help="write an animated GIF here instead of printing")
    p.add_argument("--mp4", default=None, help="write an MP4 here (needs imageio-ffmpeg)")
    p.add_argument("--fps", type=positive_float, default=2.0, help="frames per second of a recording")
    p.add_argument("--device", type=device_arg, default="cpu")
    return p


DEFAULT_TIMESTEPS = 100


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Parse the flags and play; returns the exit status (2 with one error line on bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.stochastic and args.deterministic:
        parser.error("--stochastic and --deterministic exclude each other")
    from sb3_foraging.analysis.playback import watch_run
    from sb3_foraging.utils.cli import set_num_threads
    from sb3_foraging.utils.hyperparams import parse_key_values

    set_num_threads(None)
    n_timesteps = args.n_timesteps
    if n_timesteps is None and args.n_episodes is None:
        n_timesteps = DEFAULT_TIMESTEPS
    try:
        watch_run(args.folder, args.algo, args.env, args.exp_id, agents=args.agents, n_episodes=args.n_episodes,
                  n_timesteps=n_timesteps, seed=args.seed, deterministic=not args.stochastic,
                  score_split=args.score_split, ablation=args.ablation, partner_visible=args.partner_visible,
                  env_kwargs=parse_key_values(args.env_kwargs, "--env-kwargs"), gif=args.gif, mp4=args.mp4,
                  fps=args.fps, device=args.device, load_best=args.load_best, load_checkpoint=args.load_checkpoint,
                  load_last_checkpoint=args.load_last_checkpoint)
    except ValueError as exc:
        return print_error(parser.prog, exc)
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
