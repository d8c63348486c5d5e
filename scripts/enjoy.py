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
"""

from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

import numpy as np


def play(bank, game_name: str, game_kwargs: dict, agents: Sequence[int], n_episodes: int = 1,
         seed: int = 0, deterministic: bool = False, render: str | None = "ansi",
         out=sys.stdout, episode_offset: int = 0) -> tuple[list, list]:
    """Play ``n_episodes`` of ``agents = (a, b)`` (a in seat A); return (summaries, rgb frames).

    With ``render="ansi"`` the board and the messages are printed to ``out`` every step; with
    ``"rgb_array"`` frames are collected instead. Episode ``k`` uses the evaluation initial
    state keyed ``episode_offset + k``.
    """
    from sb3_foraging.analysis.rollouts import start_episodes
    from sb3_foraging.games import ACTION_NAMES, OUTCOMES, REF_ACTION_NAMES, make_game

    game = make_game(game_name, num_envs=1, seed=seed, **game_kwargs)
    ids = np.asarray(agents, dtype=np.int64)
    names = ("A", "B")
    summaries, frames = [], []
    for k in range(int(n_episodes)):
        obs = start_episodes(game, seed, np.array([episode_offset + k]))
        state = bank.initial_state(2)
        starts = np.ones(2, dtype=bool)
        ret, bumps = 0.0, np.zeros(2, dtype=np.int64)
        if render == "ansi":
            print(f"=== episode {k + 1}/{n_episodes}: agent {ids[0]} (A) with agent {ids[1]} (B) ===", file=out)
            print(game.render("ansi", 0), file=out)
        elif render == "rgb_array":
            frames.append(game.render("rgb_array", 0))
        while True:
            rows = {key: value.reshape((2,) + value.shape[2:]) for key, value in obs.items()}
            actions, state = bank.act(rows, ids, state, starts, deterministic=deterministic)[:2]
            starts[:] = False
            received = rows["message"].reshape(-1)
            obs, rewards, terminated, info = game.step(np.asarray(actions, dtype=np.int64).reshape(1, 2, 2))
            ret += float(rewards[0, 0])
            bumps += np.asarray(info["bumps"][0], dtype=np.int64)
            if render == "ansi":
                act_names = REF_ACTION_NAMES if game_name == "ScoreRG" else ACTION_NAMES
                parts = []
                for s in range(2):
                    heard = "-" if received[s] >= game.vocab_size else str(int(received[s]))
                    parts.append(f"{names[s]}: {act_names[int(actions[s, 0])]:<8} sent {int(actions[s, 1])}  "
                                 f"received {heard}")
                print(f"step {int(info['t'][0])}: " + " | ".join(parts), file=out)
                print(game.render("ansi", 0), file=out)
            elif render == "rgb_array":
                frames.append(game.render("rgb_array", 0))
            if terminated[0]:
                outcome = OUTCOMES[int(info["outcome"][0])]
                summaries.append({"episode": k, "success": bool(info["success"][0]), "outcome": outcome,
                                  "length": int(info["t"][0]), "return": ret, "bumps": bumps.tolist()})
                if render == "ansi":
                    print(f"--> {outcome} after {int(info['t'][0])} steps, return {ret:.2f}, bumps {bumps.tolist()}\n",
                          file=out)
                break
    return summaries, frames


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
    from sb3_foraging.analysis.evaluation import condition_kwargs
    from sb3_foraging.analysis.report import load_population
    from sb3_foraging.envs.registration import game_name
    from sb3_foraging.utils.hyperparams import parse_key_values
    from sb3_foraging.utils.run_folder import find_run_folder

    try:
        game = game_name(args.env)
        folder = find_run_folder(args.folder, args.algo, args.env, args.exp_id)
        manifest, _, bank = load_population(folder, device=args.device)
        if manifest.env_id != args.env:
            raise ValueError(f"{folder} holds {manifest.env_id}, not {args.env}")
        for a in args.agents:
            if not 0 <= a < manifest.n_agents:
                raise ValueError(f"--agents: {a} is not an agent of this population (N={manifest.n_agents})")
        kwargs = dict(manifest.env_kwargs)
        kwargs.update(parse_key_values(args.env_kwargs, "--env-kwargs"))
        kwargs = condition_kwargs(game, kwargs, args.score_split, args.ablation, args.partner_visible)
        if args.n_episodes < 1:
            raise ValueError(f"-n must be >= 1, got {args.n_episodes}")
        record = args.gif or args.mp4
        if args.mp4:
            try:
                import imageio_ffmpeg  # noqa: F401
            except ImportError:
                raise ValueError("--mp4 needs the imageio-ffmpeg plugin (pip install imageio-ffmpeg); "
                                 "use --gif") from None
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{folder}: agents {args.agents[0]} (A) and {args.agents[1]} (B), {game} {kwargs}")
    summaries, frames = play(bank, game, kwargs, args.agents, args.n_episodes, args.seed, args.deterministic,
                             render="rgb_array" if record else "ansi")
    if record:
        import imageio.v2 as imageio

        if args.gif:
            imageio.mimsave(args.gif, frames, duration=1000.0 / args.fps, loop=0)
            print(f"wrote {args.gif} ({len(frames)} frames)")
        if args.mp4:
            imageio.mimsave(args.mp4, frames, fps=args.fps)
            print(f"wrote {args.mp4} ({len(frames)} frames)")
    wins = sum(s["success"] for s in summaries)
    print(f"success {wins}/{len(summaries)}; outcomes: {[s['outcome'] for s in summaries]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
