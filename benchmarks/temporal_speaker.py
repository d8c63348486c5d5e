"""What a TemporalG speaker knows, what it says, and when: decoding by window of the episode.

Why: a TemporalG population on its plateau may be silent for two different reasons. Either the
speaker has lost its item's spawn time by the time it meets its partner (a memory problem), or it
still knows it but does not say it where it can be heard (a speaking problem). This script tells
the two apart on a saved population. Per episode (the speaker in both seats, its partners
cycling over the others, argmax actions) it decodes the speaker's item's spawn time with the
suite's logistic-regression protocol from:

- its tokens over the whole episode, over the frozen steps, before the first heard one, and from
  the first heard one on (the paper's window for TemporalG, ``EpisodeLog.tokens_sent_by(...,
  window=True)``: from the first token sent within the game's ``comm_range``, the first one the
  partner receives; with range 1 the token of the move into the first adjacency. Tokens sent out
  of range never arrive); and that first heard token alone;
- its own LSTM state at the first adjacency (``memory``): what it knows then;
- the first heard token and the LSTM state at the first adjacency, also for the bit "my item
  spawned in the first half" (the best a speaker can tell from its own spawn time alone).

    python benchmarks/temporal_speaker.py logs/time_to_solve/TemporalG-v0_N3_xp_gamma1_seed0/population
    python benchmarks/temporal_speaker.py RUN [RUN ...] --episodes 3000 --speaker 0 --csv out.csv

Prints one table per run; ``--csv`` appends the rows (run, window, attribute, accuracy, chance).
"""

from __future__ import annotations

import argparse
import csv
import os
import sys

import numpy as np


def windows(log, seat: np.ndarray, freeze_steps: int) -> dict:
    """Feature matrices of the speaker in ``seat`` per window (see the module docstring)."""
    from sb3_foraging.analysis.decoding import token_features

    vocab = int(log.vocab_size)
    tokens, length = log.tokens_sent_by(seat)
    width = tokens.shape[1]
    heard, heard_length = log.tokens_sent_by(seat, window=True)
    start = length - heard_length  # talk_start (the episode's end where no token was ever in range)
    first = np.where(heard_length > 0, heard[:, 0], vocab)  # the first token the partner received
    return {
        "tokens, whole episode": token_features(tokens, vocab, lengths=length, max_len=width),
        f"tokens, frozen steps (first {freeze_steps})": token_features(
            tokens, vocab, lengths=np.minimum(length, freeze_steps), max_len=width),
        "tokens, before the first heard one": token_features(tokens, vocab, lengths=start, max_len=width),
        "tokens, from the first heard one (paper)": token_features(heard, vocab, lengths=heard_length,
                                                                   max_len=width),
        "first heard token": np.eye(vocab + 1)[first],
        "memory at the first adjacency": log.memory_of(seat, "rendezvous").astype(np.float64),
    }


def speaker_table(folder: str, episodes: int, speaker: int, seed: int, n_splits: int) -> list[dict]:
    """Decoding accuracy of the spawn time (and of "first half") per window, for one speaker."""
    from sb3_foraging.analysis import evaluation as ev
    from sb3_foraging.analysis.decoding import decode_attribute
    from sb3_foraging.analysis.report import load_population
    from sb3_foraging.analysis.rollouts import run_episodes

    manifest, _, bank = load_population(folder)
    if not str(manifest.env_id).startswith("TemporalG"):
        raise ValueError(f"{folder}: a TemporalG population is needed, got {manifest.env_id}")
    kwargs = ev.condition_kwargs("TemporalG", manifest.env_kwargs, None, None, None)
    n = int(manifest.n_agents)
    if not 0 <= speaker < n:
        raise ValueError(f"--speaker {speaker}: the population has agents 0..{n - 1}")
    others = np.array([k for k in range(n) if k != speaker] or [speaker])
    e = np.arange(episodes)
    seat = e % 2
    partner = others[(e // 2) % others.size]
    log = run_episodes(bank, "TemporalG", kwargs, np.where(seat == 0, speaker, partner),
                       np.where(seat == 0, partner, speaker), e + 10 ** 7, seed=seed,
                       record=("messages", "memory"))
    spawn = ev.item_attributes(log.semantics, seat, "TemporalG")["spawn_time"]
    freeze = int(kwargs.get("freeze_steps", 6))
    first_half = (spawn <= freeze // 2).astype(np.int64)
    n_train = int(round(0.7 * episodes))
    rows = [{"window": "episodes with a heard token", "attribute": "share",
             "accuracy": float(np.mean(log.talk_start >= 0)), "chance": float("nan")}]
    for name, x in windows(log, seat, freeze).items():
        targets = [("spawn time", spawn)]
        if name in ("first heard token", "memory at the first adjacency"):
            targets.append(("first half", first_half))
        for attr, y in targets:
            r = decode_attribute(x, y, n_train=n_train, n_test=episodes - n_train, seeds=tuple(range(n_splits)))
            rows.append({"window": name, "attribute": attr, "accuracy": r.accuracy_mean, "chance": r.chance_majority})
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", help="population folders (agent_<i>.zip + population.yml)")
    parser.add_argument("--episodes", type=int, default=3000, help="episodes (70 %% fit, 30 %% test)")
    parser.add_argument("--speaker", type=int, default=0, help="the agent whose tokens are decoded")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episodes")
    parser.add_argument("--splits", type=int, default=1, help="random train/test splits")
    parser.add_argument("--csv", default=None, help="append the rows to this CSV")
    args = parser.parse_args(argv)
    if args.episodes < 20 or args.splits < 1:
        parser.error(f"--episodes must be >= 20 and --splits >= 1, got {args.episodes} and {args.splits}")
    import torch as th

    th.set_num_threads(1)
    for folder in args.runs:
        try:
            rows = speaker_table(folder, args.episodes, args.speaker, args.seed, args.splits)
        except (ValueError, FileNotFoundError) as exc:
            print(f"temporal_speaker.py: {exc}", file=sys.stderr)
            return 2
        print(f"\n{folder} (speaker {args.speaker}, {args.episodes} episodes)")
        print(f"{'window':44s} {'attribute':11s} accuracy  chance")
        for r in rows:
            print(f"{r['window']:44s} {r['attribute']:11s} {r['accuracy']:8.3f}  {r['chance']:6.3f}")
        if args.csv:
            new = not os.path.exists(args.csv)
            with open(args.csv, "a", newline="", encoding="utf-8") as handle:
                writer = csv.DictWriter(handle, fieldnames=["run", "speaker", "window", "attribute", "accuracy",
                                                            "chance"])
                if new:
                    writer.writeheader()
                for r in rows:
                    writer.writerow({"run": folder, "speaker": args.speaker, **r})
    return 0


if __name__ == "__main__":
    sys.exit(main())
