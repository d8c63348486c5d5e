"""Learnability probes: one ForagingRPPO learner against a scripted ScoreG or TemporalG partner.

    python benchmarks/probes.py --probe leader|follower [--seed 0] [--steps 3e6]
        [--conf-entry ScoreG-v0-paper] [-params key:value ...] [--env-kwargs key:value ...]
        [--tag NAME] [--threads 1] [--out benchmarks/results/probes] [--save learner.zip]
    python benchmarks/probes.py --probe temporal_leader|temporal_follower [--env TemporalG-v0]
        [--conf-entry TemporalG-v0] [-params ...] [--env-kwargs own_message:True] [--steps 5e5]
    python benchmarks/probes.py --breakdown learner.zip [--conf-entry ScoreG-v0] [--env-kwargs own_message:True]
    python benchmarks/probes.py --probe follower -optimize --conf-entry ScoreG-v0 --steps 2e6 --n-trials 16
        [--n-evaluations 4] [--n-startup-trials 5] [--storage study.log] [--study-name NAME]

``leader``: the partner knows both scores and says who should come (the learner must listen;
ceiling ~1.0). ``follower``: the partner obeys the learner's first token (the learner must speak
from its own score; ceiling ~0.75, a constant speaker 0.5). See
``sb3_foraging/analysis/probe_partners.py``. ``temporal_leader``: the partner knows the spawn
order, meets the learner near the centre, says which item is first and where its own is, and
collects them in order (ceiling ~0.94 with a hand-written listener); ``temporal_follower``: the
partner goes first to the item the learner's first delivered token names (ceiling ~0.77 from the
learner's own spawn time, a constant speaker ~0.48); see
``sb3_foraging/analysis/temporal_probe_partners.py``. ``--env`` defaults to the probe's game and
``--conf-entry`` to ``<env>-paper``. Hyperparameters: the YAML entry (default the
paper's values) with ``-params`` overrides, as in ``scripts/train.py``; schedules (``lin_``)
run over the probe's ``--steps``. Writes ``<out>/<probe>_<tag>_seed<seed>.csv`` and prints a
one-line summary (training SR at 1e6 / 3e6 env steps, final MI and stay shares, the argmax SR
on held-out test scores every ``--eval-every`` env steps, wall time).

``-optimize`` runs an Optuna sweep whose trials are probes (the zoo's flags, as in
``scripts/train.py``): the space is ``sb3_foraging.tuning.space.SPEAKER_SPACE`` over the YAML
entry, ``-params`` keys it samples held at their values; each trial reports its argmax SR on fresh
training-score episodes at ``--n-evaluations`` points (pruned there by the median rule) and scores
the mean of them; the report (trials CSV, best-hyperparameters block,
plots) goes to ``<out>/optuna_<probe>_<study name>/``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--probe", choices=["leader", "follower", "temporal_leader", "temporal_follower"])
    parser.add_argument("--env", default=None, help="ScoreG-v0 or TemporalG-v0 (default: the probe's game)")
    parser.add_argument("--summary", action="store_true", help="print the table of all curves in --out and exit")
    parser.add_argument("--breakdown", default=None, metavar="ZIP",
                        help="print the per-score-bin table of a saved learner (argmax, test scores) and exit")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=float, default=3e6)
    parser.add_argument("--conf-entry", default=None, help="YAML entry (default <env>-paper)")
    parser.add_argument("-conf", "--conf-file", default=None, help="hyperparameter YAML (default hyperparams/rppo.yml)")
    parser.add_argument("-params", "--hyperparams", nargs="+", default=None, metavar="KEY:VALUE")
    parser.add_argument("--env-kwargs", nargs="+", default=None, metavar="KEY:VALUE")
    parser.add_argument("--tag", default=None, help="name of the setting in the file name (default: from -params)")
    parser.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (default 1)")
    parser.add_argument("--log-every", type=int, default=20_480)
    parser.add_argument("--eval-every", type=int, default=204_800,
                        help="env steps between argmax evaluations on held-out test scores (0: never)")
    parser.add_argument("--eval-episodes", type=int, default=2048)
    parser.add_argument("--save", default=None, help="also save the trained learner as an SB3 zip here")
    parser.add_argument("--out", default=os.path.join(HERE, "results", "probes"))
    parser.add_argument("--verbose", type=int, default=1)
    from sb3_foraging.tuning.cli import add_optimize_args

    add_optimize_args(parser)
    parser.add_argument("--enqueue-yaml", action="store_true",
                        help="with -optimize: trial 0 trains the YAML entry's own values (the baseline)")
    args = parser.parse_args(argv)
    game = "TemporalG" if (args.probe or "").startswith("temporal_") else "ScoreG"
    if args.env is None:
        args.env = f"{game}-v0"
    elif args.probe and not args.env.startswith(game + "-"):
        parser.error(f"--probe {args.probe} plays {game}, got --env {args.env}")
    if args.conf_entry is None:
        args.conf_entry = f"{args.env}-paper"
    if args.steps < 1:
        parser.error(f"--steps must be >= 1 env step, got {args.steps:g}")
    if args.summary:
        from sb3_foraging.population.probes import summary_table

        if not os.path.isdir(args.out):
            parser.error(f"--out {args.out!r}: no such folder of probe curves")

        print(summary_table(args.out))
        return {"summary": True}
    if args.breakdown:
        if game == "TemporalG" or not args.env.startswith("ScoreG-"):
            parser.error("--breakdown tables ScoreG score bins; it has no TemporalG form")
        from sb3_foraging.agents import ForagingRPPO
        from sb3_foraging.population.experiment import load_entry
        from sb3_foraging.population.probes import breakdown_table, play_probe, probe_env
        from sb3_foraging.utils.hyperparams import parse_key_values, resolve_hyperparams

        # the game the learner trained on: the entry's env_kwargs, then --env-kwargs (test scores unless given)
        entry, where = load_entry("ScoreG-v0", conf_file=args.conf_file, entry=args.conf_entry)
        game = {**resolve_hyperparams(entry, ForagingRPPO, where=where).env_kwargs, "score_split": "test",
                **parse_key_values(args.env_kwargs, "--env-kwargs")}
        from sb3_foraging.envs.compat import space_mismatch

        if not os.path.isfile(args.breakdown):
            parser.error(f"--breakdown {args.breakdown!r}: no such agent zip")
        vec = probe_env(args.probe or "follower", 256, args.seed + 10_000, **game)
        try:
            learner = ForagingRPPO.load(args.breakdown, device="cpu")
        except Exception as exc:  # noqa: BLE001 (any unreadable zip: one line, not SB3's traceback)
            parser.error(f"--breakdown {args.breakdown!r} is not a readable SB3 zip ({type(exc).__name__}: {exc})")
        why = space_mismatch(learner.observation_space, learner.action_space, vec.observation_space,
                             vec.action_space)
        if why:
            parser.error(f"--breakdown {args.breakdown!r}: {why}")
        played = play_probe(learner, vec, args.eval_episodes)
        print(f"argmax SR {played[:, 2].mean():.3f} over {len(played)} test episodes")
        print(breakdown_table(played, int(vec.game.vocab_size)))
        return {"breakdown": True}
    if args.probe is None:
        parser.error("--probe leader|follower|temporal_leader|temporal_follower is required (or --summary / --breakdown)")

    import torch

    torch.set_num_threads(args.threads)
    from sb3_foraging.population.experiment import load_entry
    from sb3_foraging.population.probes import probe_hyperparams, run_probe
    from sb3_foraging.utils.hyperparams import parse_key_values

    entry, where = load_entry(args.env, conf_file=args.conf_file, entry=args.conf_entry)
    overrides = parse_key_values(args.hyperparams, "--hyperparams")
    entry.update(overrides)
    if args.optimize_hyperparameters:  # the entry as the YAML has it, so the best block pastes back
        return _optimize(args, entry, overrides, parser)
    entry = probe_hyperparams(entry)
    tag = args.tag or ("_".join(f"{k}-{v}" for k, v in overrides.items()) or "defaults").replace("/", "-")
    csv_path = os.path.join(args.out, f"{args.probe}_{tag}_seed{args.seed}.csv")
    start = time.perf_counter()
    result = run_probe(args.probe, entry, seed=args.seed, steps=int(args.steps), log_every=args.log_every,
                       csv_path=csv_path, env_kwargs=parse_key_values(args.env_kwargs, "--env-kwargs"),
                       where=where, verbose=args.verbose - 1, eval_every=args.eval_every,
                       eval_episodes=args.eval_episodes)
    if args.save:
        result.model.save(args.save)
    summary = {"probe": args.probe, "tag": tag, "seed": args.seed, **result.summary,
               "wall_s": round(time.perf_counter() - start, 1), "csv": os.path.relpath(csv_path)}
    print(json.dumps(summary), flush=True)
    return summary


def _baseline(entry: dict) -> dict:
    """The YAML entry's values of what ``SPEAKER_SPACE`` sweeps (trial 0 of ``--enqueue-yaml``; the
    space's one-choice values are its own). A ``lin_`` rate enters as its start, an anneal the
    space does not offer as the space's longest."""
    from sb3_foraging.tuning.space import SPEAKER_SPACE, parse_policy_kwargs

    explore = int(entry.get("message_explore_steps") or 0) if entry.get("message_explore") else 0
    offered = SPEAKER_SPACE.message_explore_steps
    baseline = {"learning_rate": float(str(entry["learning_rate"]).removeprefix("lin_")),
                "n_minibatches": int(entry["n_envs"]) * int(entry["n_steps"]) // int(entry["batch_size"]),
                "n_epochs": int(entry["n_epochs"]), "clip_range": float(entry["clip_range"]),
                "message_explore_steps": explore if explore in offered else max(offered)}
    message_ent = parse_policy_kwargs(entry.get("policy_kwargs") or "dict()").get("message_ent_coef")
    if message_ent is not None:  # else the trial samples it
        baseline["message_ent_coef"] = float(message_ent)
    return baseline


def _optimize(args, entry: dict, overrides: dict, parser) -> dict:
    """The probe sweep: one learner per trial, pruned on its argmax SR; ``-params`` keys that
    ``SPEAKER_SPACE`` samples are held at their values, as in a population sweep."""
    from sb3_foraging.population.probe_tuning import make_probe_train_fn
    from sb3_foraging.tuning.cli import optimize_from_args
    from sb3_foraging.tuning.space import SPEAKER_SPACE, space_holding

    try:
        space = space_holding(SPEAKER_SPACE, overrides, entry.get("n_envs", 1))
    except ValueError as exc:
        parser.error(str(exc))
    name = args.study_name or time.strftime("%Y%m%d-%H%M%S")
    log_dir = os.path.join(args.out, f"optuna_{args.probe}_{name}")
    train_fn = make_probe_train_fn(args.probe, steps=int(args.steps), seed=args.seed,
                                   eval_episodes=args.eval_episodes, log_every=args.log_every)
    result = optimize_from_args(args, train_fn, base_hyperparams=entry, log_dir=log_dir, space=space,
                                enqueue=[_baseline(entry)] if args.enqueue_yaml else [])
    return {"optimize": True, "log_dir": result.log_dir, "exit_status": result.exit_status}


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
