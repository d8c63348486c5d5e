#!/usr/bin/env python
"""Watch a pair of trained agents play, rl-baselines3-zoo style.

    python scripts/enjoy.py --algo rppo --env ScoreG-v0 -f logs/ --exp-id 1
    python scripts/enjoy.py --algo rppo --env ScoreG-v0 -f logs/ --exp-id 0 --agents 0 2 -n 3 --deterministic
    python scripts/enjoy.py --algo rppo --env TemporalG-v0 -f logs/ --exp-id 2 --gif out.gif

Loads ``<folder>/<algo>/<env>_<exp-id>/`` (``--exp-id 0``: the latest run) with plain
``RecurrentPPO.load``, plays ``-n`` episodes of the pair ``--agents i j`` (agent ``i`` in seat A)
on the game and kwargs of ``population.yml`` (held-out test scores by default), and prints the
``ansi`` render with the tokens each seat sent and received at every step. ``--gif`` / ``--mp4``
record the ``rgb_array`` frames with imageio instead (MP4 needs the ``imageio-ffmpeg`` plugin).
This file only parses flags; the playing is :func:`sb3_foraging.analysis.playback.watch_run`.
"""

from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence


def build_parser() -> argparse.ArgumentParser:
    from sb3_foraging.envs.registration import ENV_IDS

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", default="rppo", choices=["rppo", "ppo_lstm"])
    p.add_argument("--env", default="ScoreG-v0", help=f"environment id, one of {sorted(ENV_IDS)}")
    p.add_argument("-f", "--folder", default="logs", help="log folder")
    p.add_argument("--exp-id", type=int, default=0, help="run id (0: latest)")
    p.add_argument("--agents", type=int, nargs=2, default=(0, 1), metavar=("I", "J"),
                   help="agent ids in seat A and seat B")
    p.add_argument("-n", "--n-episodes", type=int, default=1)
    p.add_argument("--deterministic", action="store_true", help="argmax actions")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--score-split", default="test", choices=["train", "test", "hard"])
    p.add_argument("--ablation", default=None, choices=["zero", "noise"])
    p.add_argument("--partner-visible", action="store_true", default=None)
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KEY:VALUE",
                   help="override game kwargs, e.g. max_steps:20")
    p.add_argument("--gif", default=None, help="write an animated GIF here instead of printing")
    p.add_argument("--mp4", default=None, help="write an MP4 here (needs imageio-ffmpeg)")
    p.add_argument("--fps", type=float, default=2.0)
    p.add_argument("--device", default="cpu")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    from sb3_foraging.analysis.playback import watch_run
    from sb3_foraging.utils.hyperparams import parse_key_values

    try:
        watch_run(args.folder, args.algo, args.env, args.exp_id, agents=args.agents, n_episodes=args.n_episodes,
                  seed=args.seed, deterministic=args.deterministic, score_split=args.score_split,
                  ablation=args.ablation, partner_visible=args.partner_visible,
                  env_kwargs=parse_key_values(args.env_kwargs, "--env-kwargs"), gif=args.gif, mp4=args.mp4,
                  fps=args.fps, device=args.device)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
