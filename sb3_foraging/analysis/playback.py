"""Watch a pair of agents play: the library behind ``scripts/enjoy.py``.

:func:`play` runs episodes of one pair on the evaluation initial states (episode ``k`` keyed like
the pair matrix's episode ``k``) and prints the ``ansi`` render with the tokens each seat sent
and received at every step, or collects ``rgb_array`` frames; :func:`watch_run` does it for a run
folder found rl-zoo style (``<folder>/<algo>/<env>_<exp_id>/``, ``exp_id = 0``: the latest run)
on the game and kwargs of its ``population.yml`` and a test-time condition, and writes GIF / MP4
recordings with imageio. Defaults follow rl-zoo's ``enjoy``: argmax actions, ``-n`` counted in
timesteps, ``--load-best`` / ``--load-checkpoint`` / ``--load-last-checkpoint``.
"""

from __future__ import annotations

import os
import sys
from typing import Optional, Sequence, TextIO

import numpy as np

from sb3_foraging.analysis.rollouts import start_episodes

__all__ = ["play", "watch_run"]


def play(bank, game_name: str, game_kwargs: dict, agents: Sequence[int], n_episodes: Optional[int] = 1,
         seed: int = 0, deterministic: bool = False, render: str | None = "ansi",
         out: Optional[TextIO] = None, episode_offset: int = 0,
         n_timesteps: Optional[int] = None) -> tuple[list, list]:
    """Play ``agents = (a, b)`` (a in seat A); return (summaries of finished episodes, rgb frames).

    ``n_timesteps`` (rl-zoo's ``enjoy -n``): play episodes until that many steps were played,
    the last episode cut there; otherwise ``n_episodes`` whole episodes. With ``render="ansi"``
    the board and the messages are printed to ``out`` every step; with ``"rgb_array"`` frames
    are collected instead. Episode ``k`` uses the evaluation initial state keyed
    ``episode_offset + k``.
    """
    from sb3_foraging.games import ACTION_NAMES, OUTCOMES, REF_ACTION_NAMES, make_game

    out = sys.stdout if out is None else out
    game = make_game(game_name, num_envs=1, seed=seed, **game_kwargs)
    ids = np.asarray(agents, dtype=np.int64)
    names = ("A", "B")
    summaries, frames = [], []
    steps_left = None if n_timesteps is None else int(n_timesteps)
    k = -1
    while True:
        k += 1
        if (steps_left is not None and steps_left <= 0) or (steps_left is None and k >= int(n_episodes)):
            break
        obs = start_episodes(game, seed, np.array([episode_offset + k]))
        state = bank.initial_state(2)
        starts = np.ones(2, dtype=bool)
        ret, bumps = 0.0, np.zeros(2, dtype=np.int64)
        if render == "ansi":
            of = f"/{n_episodes}" if steps_left is None else ""
            print(f"=== episode {k + 1}{of}: agent {ids[0]} (A) with agent {ids[1]} (B) ===", file=out)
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
            if steps_left is not None:
                steps_left -= 1
            if not terminated[0] and steps_left is not None and steps_left <= 0:
                if render == "ansi":
                    print(f"--> stopped at the step limit ({n_timesteps} steps) after {int(info['t'][0])} steps of "
                          "this episode\n", file=out)
                break
            if terminated[0]:
                outcome = OUTCOMES[int(info["outcome"][0])]
                summaries.append({"episode": k, "success": bool(info["success"][0]), "outcome": outcome,
                                  "length": int(info["t"][0]), "return": ret, "bumps": bumps.tolist()})
                if render == "ansi":
                    print(f"--> {outcome} after {int(info['t'][0])} steps, return {ret:.2f}, bumps {bumps.tolist()}\n",
                          file=out)
                break
    return summaries, frames


def watch_run(
    log_folder: str = "logs",
    algo: str = "rppo",
    env_id: str = "ScoreG-v0",
    exp_id: int = 0,
    agents: Sequence[int] = (0, 1),
    n_episodes: Optional[int] = None,
    seed: int = 0,
    deterministic: bool = True,
    score_split: Optional[str] = "test",
    ablation: Optional[str] = None,
    partner_visible: Optional[bool] = None,
    env_kwargs: Optional[dict] = None,
    gif: Optional[str] = None,
    mp4: Optional[str] = None,
    fps: float = 2.0,
    device: str = "cpu",
    out: Optional[TextIO] = None,
    n_timesteps: Optional[int] = None,
    load_best: bool = False,
    load_checkpoint: Optional[int] = None,
    load_last_checkpoint: bool = False,
) -> list:
    """Play the pair ``agents`` (agent ``agents[0]`` in seat A) of a run; return the summaries.

    As rl-zoo's ``enjoy``: deterministic (argmax) actions unless ``deterministic=False``,
    ``n_timesteps`` steps (the last episode cut there; or ``n_episodes`` whole episodes; one
    episode when neither is given), the run's final population, its ``best/`` one
    (``load_best``) or a checkpoint (``load_checkpoint`` steps per agent, ``load_last_checkpoint``).
    The episodes print to ``out`` (default stdout), or with ``gif`` / ``mp4`` are recorded there
    (MP4 needs the ``imageio-ffmpeg`` plugin). ``env_kwargs`` overrides the run's game kwargs;
    ``score_split``, ``ablation`` and ``partner_visible`` set the test-time condition. Raises
    ``ValueError`` on a bad run, pair, option or agents that do not fit the game, before
    anything is played.
    """
    out = sys.stdout if out is None else out
    n_episodes = _episodes_to_play(n_timesteps, n_episodes)
    if (gif or mp4) and not fps > 0:
        raise ValueError(f"--fps must be > 0, got {fps}")
    if mp4:
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ValueError("--mp4 needs the imageio-ffmpeg plugin (pip install imageio-ffmpeg); use --gif") from None
    folder, manifest, bank, game, kwargs = _load_pair(
        log_folder, algo, env_id, exp_id, agents, device, env_kwargs, (score_split, ablation, partner_visible),
        (load_best, load_checkpoint, load_last_checkpoint))
    record = bool(gif or mp4)
    steps = f"{manifest.steps_per_agent} steps per agent"
    print(f"{folder} ({steps}): agents {agents[0]} (A) and {agents[1]} (B), "
          f"{'deterministic' if deterministic else 'stochastic'} actions, {game} {kwargs}", file=out)
    summaries, frames = play(bank, game, kwargs, agents, n_episodes, seed, deterministic,
                             render="rgb_array" if record else "ansi", out=out, n_timesteps=n_timesteps)
    if record:
        _write_recording(frames, gif, mp4, fps, out)
    wins = sum(s["success"] for s in summaries)
    print(f"success {wins}/{len(summaries)}; outcomes: {[s['outcome'] for s in summaries]}", file=out)
    return summaries


def _episodes_to_play(n_timesteps: Optional[int], n_episodes: Optional[int]) -> Optional[int]:
    """``n_episodes`` checked against ``n_timesteps`` (one of them; one episode when neither)."""
    for name, value in (("-n", n_timesteps), ("--n-episodes", n_episodes)):
        if value is not None and int(value) < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
    if n_timesteps is not None and n_episodes is not None:
        raise ValueError("give -n (timesteps) or --n-episodes, not both")
    return 1 if n_timesteps is None and n_episodes is None else n_episodes


def _load_pair(log_folder: str, algo: str, env_id: str, exp_id: int, agents: Sequence[int], device: str,
               env_kwargs: Optional[dict], condition: tuple, which: tuple):
    """The population to play (``which``: best / checkpoint / last checkpoint) with its game and
    the kwargs of the test-time ``condition`` (score split, ablation, partner visible), checked to
    fit the pair ``agents`` before anything is played."""
    from sb3_foraging.analysis.evaluation import condition_kwargs
    from sb3_foraging.analysis.report import check_population_fits, load_population
    from sb3_foraging.envs.registration import game_name
    from sb3_foraging.utils.run_folder import find_run_folder, population_folder

    game = game_name(env_id)
    run = find_run_folder(log_folder, algo, env_id, exp_id)
    best, checkpoint, last_checkpoint = which
    folder = population_folder(run, best=best, checkpoint=checkpoint, last_checkpoint=last_checkpoint)
    manifest, models, bank = load_population(folder, device=device)
    if manifest.env_id != env_id:
        raise ValueError(f"{folder} holds {manifest.env_id}, not {env_id}: pass --env {manifest.env_id}")
    for a in agents:
        if not 0 <= a < manifest.n_agents:
            raise ValueError(f"--agents: {a} is not an agent of this population (N={manifest.n_agents})")
    kwargs = condition_kwargs(game, {**manifest.env_kwargs, **(env_kwargs or {})}, *condition)
    check_population_fits(models, manifest, game, kwargs, folder, agents=agents)
    return folder, manifest, bank, game, kwargs


def _write_recording(frames: list, gif: Optional[str], mp4: Optional[str], fps: float, out: TextIO) -> None:
    import imageio.v2 as imageio

    for path in (gif, mp4):
        if path and os.path.dirname(path):
            os.makedirs(os.path.dirname(path), exist_ok=True)
    if gif:
        imageio.mimsave(gif, frames, duration=1000.0 / fps, loop=0)
        print(f"wrote {gif} ({len(frames)} frames)", file=out)
    if mp4:
        imageio.mimsave(mp4, frames, fps=fps)
        print(f"wrote {mp4} ({len(frames)} frames)", file=out)
