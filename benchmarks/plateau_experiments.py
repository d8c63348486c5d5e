"""Controlled experiments on the ScoreG communication plateau.

Each *setting* changes one thing against the ``baseline`` (the paper's PPO values, the
``ScoreG-v0-paper`` entry of ``hyperparams/rppo.yml``, N=3, XP, fully connected) and trains a population
through the suite's recorded run (:func:`sb3_foraging.suite.runner.run_setting`, checkpointed and
resumable, as ``time_to_solve.py`` and ``reproduce.py`` train theirs), evaluating
Cross-SR on held-out test scores every ``--eval-every`` steps per agent. The curve (env steps
summed over the population, wall seconds, Cross-SR / Self-SR, outcome shares, and the language
diagnostics of the last turn: speaker MI with the score bin and the goal bit, listener
sensitivity) goes to ``benchmarks/results/<setting>_seed<k>.csv``, rewritten after every
evaluation, so a run stopped early keeps its curve. Runs are sequential (one at a time: the
machine has 2 cores) and stop at ``--stop-at`` Cross-SR or at the budget.

    python benchmarks/plateau_experiments.py --list
    python benchmarks/plateau_experiments.py --settings baseline lr_1e-3 --seeds 0 1 --budget 3e7
    python benchmarks/plateau_experiments.py --summarise          # -> docs/plateau.md

``--summarise`` reads every ``<setting>_seed<k>.csv`` of a known setting and writes a markdown
table: env steps to Cross-SR 0.5 / 0.8 / 0.95 per setting, the median over seeds (a seed that did
not get there counts as infinitely slow; "not reached" when the median did not), with the best
Cross-SR and the last speaker MI.

The ``pos_signalling`` / ``pos_listening`` settings add the Eccles et al. (2019) biases: they are
departures from reward-only learning and are reported as such.
"""

from __future__ import annotations

import argparse
import copy
import csv
import glob
import math
import os
import re
import statistics
import sys
import time
from typing import Any, Optional

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULTS = os.path.join(HERE, "results")
DOC = os.path.join(ROOT, "docs", "plateau.md")
THRESHOLDS = (0.5, 0.8, 0.95)

#: name -> what changes against the baseline. Keys: ``description``; ``conf_entry`` (YAML entry,
#: default ``<env>-paper``; ``None``: the plain ``<env>`` entry, i.e. the current defaults);
#: ``hyperparams`` (top-level entry keys); ``policy_kwargs`` (merged into the entry's, nested
#: dicts merged too); ``env_kwargs``; ``population_size``; ``regime``; ``turn_rollouts`` (turn
#: length in rollouts); ``max_steps_schedule``; ``message_ent_lin`` (linear message-entropy
#: schedule from this value to 0 over the budget).
SETTINGS: dict[str, dict[str, Any]] = {
    "baseline": {"description": "the paper's PPO values (rppo.yml ScoreG-v0-paper), N=3 XP"},
    "defaults": {"description": "rppo.yml ScoreG-v0 (the tuned defaults), N=3 XP", "conf_entry": None},
    "lr_1e-3": {"description": "learning rate lin_1e-3", "hyperparams": {"learning_rate": "lin_1e-3"}},
    "lr_5e-4": {"description": "learning rate lin_5e-4", "hyperparams": {"learning_rate": "lin_5e-4"}},
    "lr_2.5e-4_const": {"description": "constant learning rate 2.5e-4", "hyperparams": {"learning_rate": 2.5e-4}},
    "msg_ent_0": {"description": "message entropy 0", "policy_kwargs": {"message_ent_coef": 0.0}},
    "msg_ent_0.001": {"description": "message entropy 0.001 (authors' later code)",
                      "policy_kwargs": {"message_ent_coef": 0.001}},
    "msg_ent_0.01": {"description": "message entropy 0.01", "policy_kwargs": {"message_ent_coef": 0.01}},
    "msg_ent_lin_0.01": {"description": "message entropy 0.01 linearly to 0", "message_ent_lin": 0.01},
    "envs64x32": {"description": "64 envs x 32 steps", "hyperparams": {"n_envs": 64, "n_steps": 32, "batch_size": 512}},
    "envs256x32": {"description": "256 envs x 32 steps",
                   "hyperparams": {"n_envs": 256, "n_steps": 32, "batch_size": 2048}},
    "envs512x30": {"description": "512 envs x 30 steps (authors' later code)",
                   "hyperparams": {"n_envs": 512, "n_steps": 30, "batch_size": 3840}},
    "vf_detached": {"description": "value loss not back-propagated into the LSTM",
                    "policy_kwargs": {"value_grad_to_lstm": False}},
    "encoder_none": {"description": "no encoder: LSTM on flat grid, position, one-hot message",
                     "policy_kwargs": {"features_extractor_kwargs": {"encoder": "none"}}},
    "tmax_30to10": {"description": "T_max curriculum 30 -> 10 at half the budget (evaluated at 10)",
                    "max_steps_schedule": "30->10@0.5"},
    "tmax_30to10_ramp": {"description": "T_max 30, linearly to 10 between 20% and 60% of the budget",
                         "max_steps_schedule": "30->10@0.2:0.6"},
    "n2": {"description": "N=2 XP", "population_size": 2},
    "xpsp": {"description": "N=3 XP+SP", "regime": "xpsp"},
    "n2_xpsp": {"description": "N=2 XP+SP", "population_size": 2, "regime": "xpsp"},
    "turn_x4": {"description": "turns of 4 rollouts per agent", "turn_rollouts": 4},
    "turn_x16": {"description": "turns of 16 rollouts per agent", "turn_rollouts": 16},
    "partner_exp": {"description": "owners also train on their snapshots' partner-seat episodes (every env step "
                                   "trains two agents, as in the paper's pair updates)",
                    "hyperparams": {"partner_experience": True}},
    "partner_exp_lr_1e-3": {"description": "partner_exp + learning rate lin_1e-3",
                            "hyperparams": {"partner_experience": True, "learning_rate": "lin_1e-3"}},
    "partner_exp_msg_ent_0": {"description": "partner_exp + message entropy 0",
                              "hyperparams": {"partner_experience": True}, "policy_kwargs": {"message_ent_coef": 0.0}},
    "partner_exp_epochs2": {"description": "partner_exp with 2 epochs (about the baseline's compute per env step)",
                            "hyperparams": {"partner_experience": True, "n_epochs": 2}},
    "pos_signalling": {"description": "positive-signalling bias 0.01 (not reward-only)",
                       "policy_kwargs": {"positive_signalling_coef": 0.01}},
    "pos_listening": {"description": "positive-listening bias 0.01 (not reward-only)",
                      "policy_kwargs": {"positive_listening_coef": 0.01}},
    "both_biases": {"description": "both biases 0.01 (not reward-only)",
                    "policy_kwargs": {"positive_signalling_coef": 0.01, "positive_listening_coef": 0.01}},
    "authors_like": {"description": "512x30, message entropy 0.001, lr lin_2.5e-4, T_max 30 -> 10 at 75%",
                     "hyperparams": {"n_envs": 512, "n_steps": 30, "batch_size": 3840, "learning_rate": "lin_2.5e-4"},
                     "policy_kwargs": {"message_ent_coef": 0.001, "value_grad_to_lstm": True},
                     "max_steps_schedule": "30->10@0.75"},
    "authors_spawn": {"description": "authors_like + agents spawn on random cells (evaluated on the spec's "
                                     "near spawn at T_max 10)",
                      "hyperparams": {"n_envs": 512, "n_steps": 30, "batch_size": 3840, "learning_rate": "lin_2.5e-4"},
                      "policy_kwargs": {"message_ent_coef": 0.001, "value_grad_to_lstm": True},
                      "max_steps_schedule": "30->10@0.75",
                      "env_kwargs": {"agent_spawn": "random"}, "eval_env_kwargs": {"agent_spawn": "near"}},
}

def _merge(base: dict, extra: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def build_spec(name: str, seed: int, budget: int, eval_every: int, eval_episodes: int, stop_at: Optional[float],
               env_id: str = "ScoreG-v0"):
    """The suite :class:`~sb3_foraging.suite.settings.RunSpec` of setting ``name`` (``budget``: env
    steps over the population): its changes as overrides of the YAML entry it starts from."""
    from sb3_foraging.population.experiment import load_entry
    from sb3_foraging.suite.settings import RunSpec, Setting
    from sb3_foraging.utils.hyperparams import safe_eval

    if name not in SETTINGS:
        raise ValueError(f"unknown setting {name!r}; settings: {sorted(SETTINGS)}")
    setting = SETTINGS[name]
    conf_entry = setting.get("conf_entry", f"{env_id}-paper")
    # these curves were measured with SB3's joint ratio clip, before ForagingRPPO.train had per-head clipping
    overrides: dict[str, Any] = {"clip_per_head": False, **copy.deepcopy(setting.get("hyperparams", {}))}
    if "policy_kwargs" in setting:
        entry, _ = load_entry(env_id, None, conf_entry)
        pk = overrides.get("policy_kwargs", entry.get("policy_kwargs")) or {}
        pk = safe_eval(pk) if isinstance(pk, str) else dict(pk)
        overrides["policy_kwargs"] = _merge(pk, setting["policy_kwargs"])
    if "message_ent_lin" in setting:  # linear from this value to 0 over the budget
        overrides["message_ent_coef"] = f"lin_{float(setting['message_ent_lin'])}"
    if "turn_rollouts" in setting:
        entry, _ = load_entry(env_id, None, conf_entry)
        merged = {**entry, **overrides}
        overrides["turn_timesteps"] = int(setting["turn_rollouts"]) * int(merged["n_envs"]) * int(merged["n_steps"])
    if "max_steps_schedule" in setting:
        overrides["max_steps_schedule"] = setting["max_steps_schedule"]
    n_agents = int(setting.get("population_size", 3))
    regime = setting.get("regime", "xp")
    run = Setting(name=name, game="ScoreG", env_id=env_id, n_agents=n_agents, network="fc", regime=regime,
                  variant=None, seeds=(seed,), budget=max(1, int(budget) // n_agents), eval_every=eval_every,
                  eval_episodes=eval_episodes, checkpoint_every=eval_every, stop_cross_sr=stop_at,
                  hyperparams=overrides, env_kwargs=dict(setting.get("env_kwargs", {})),
                  eval_env_kwargs=dict(setting.get("eval_env_kwargs", {})), conf_entry=conf_entry,
                  description=setting["description"])
    return RunSpec(run, seed)


def curve_path(out_dir: str, name: str, seed: int) -> str:
    return os.path.join(out_dir, f"{name}_seed{seed}.csv")


def run_setting(name: str, seed: int, budget: int, eval_every: int, eval_episodes: int, stop_at: Optional[float],
                out_dir: str = RESULTS, device: str = "cpu", log_folder: str = os.path.join("logs", "plateau"),
                threads: int = 1) -> list[dict]:
    """Train one setting / seed through the suite's recorded run (checkpointed in
    ``<log_folder>/<name>_seed<k>``: the same call goes on from there), its curve in ``out_dir``."""
    from sb3_foraging.suite.runner import read_curve
    from sb3_foraging.suite.runner import run_setting as run_recorded

    spec = build_spec(name, seed, budget, eval_every, eval_episodes, stop_at)
    path = curve_path(out_dir, name, seed)
    os.makedirs(out_dir, exist_ok=True)
    run_recorded(spec, os.path.join(log_folder, f"{name}_seed{seed}"), device=device, threads=threads,
                 evaluate=False, curve_path=path, log=print)
    return read_curve(path)


# --------------------------------------------------------------------------- summary
_NAME = re.compile(r"^(?P<setting>.+)_seed(?P<seed>\d+)\.csv$")


def load_curves(out_dir: str = RESULTS) -> dict[str, dict[int, list[dict]]]:
    """``{setting: {seed: rows}}`` of the known settings' curve files in ``out_dir``."""
    curves: dict[str, dict[int, list[dict]]] = {}
    for path in sorted(glob.glob(os.path.join(out_dir, "*_seed*.csv"))):
        match = _NAME.match(os.path.basename(path))
        if match is None or match.group("setting") not in SETTINGS:
            continue
        with open(path, newline="", encoding="utf-8") as handle:
            rows = [{k: _num(v) for k, v in row.items()} for row in csv.DictReader(handle)]
        if rows:
            curves.setdefault(match.group("setting"), {})[int(match.group("seed"))] = rows
    return curves


def _num(value: str) -> Any:
    try:
        return float(value)
    except (TypeError, ValueError):
        return value


def _env_steps(row: dict) -> float:
    """Population env steps of a curve row (``env_steps`` in the older curves, else ``total_env_steps``)."""
    return row["env_steps"] if "env_steps" in row else row["total_env_steps"]


def steps_to(rows: list[dict], threshold: float) -> float:
    """Env steps of the first evaluation with Cross-SR >= threshold (inf if none)."""
    for row in rows:
        if row["cross_sr"] >= threshold:
            return float(_env_steps(row))
    return math.inf


def _fmt_steps(value: float) -> str:
    return "not reached" if math.isinf(value) else f"{value:.3g}"


#: everything from this line on in the summary doc is kept when the table is regenerated
NOTES_MARKER = "<!-- notes: kept by --summarise -->"


def summarise(out_dir: str = RESULTS, doc: str = DOC) -> str:
    """Write the markdown summary table of all curves to ``doc``; return its text."""
    curves = load_curves(out_dir)
    lines = [
        "# Breaking the ScoreG communication plateau: controlled experiments",
        "",
        "Generated by `python benchmarks/plateau_experiments.py --summarise` from the curves in",
        "`benchmarks/results/<setting>_seed<k>.csv`. Each setting changes one thing against",
        "`baseline` (the paper's PPO values, the `ScoreG-v0-paper` entry of `hyperparams/rppo.yml`, N=3 XP, fully "
        "connected; `defaults` is the plain `ScoreG-v0` entry). Env steps are",
        "summed over the population; Cross-SR is measured on held-out test scores (deterministic policies,",
        "every ordered pair on the same seeded episodes). Each cell is the median over seeds of the env steps",
        "of the first evaluation at or above the threshold; a seed that never got there counts as infinitely",
        "slow, so \"not reached\" means at least half of the seeds did not. MI is the plug-in mutual information",
        "(bits) between a speaker's tokens and its score bin over the last turn before the final evaluation",
        "(chance level in brackets: the same estimate with shuffled bins). Settings marked *not reward-only*",
        "add the Eccles et al. (2019) biases.",
        "",
        "| setting | seeds | budget | to SR 0.5 | to SR 0.8 | to SR 0.95 | best Cross-SR | last MI(bin) | description |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in SETTINGS:
        if name not in curves:
            continue
        seeds = curves[name]
        cells = []
        for threshold in THRESHOLDS:
            cells.append(_fmt_steps(statistics.median(steps_to(rows, threshold) for rows in seeds.values())))
        budget = max(_env_steps(rows[-1]) for rows in seeds.values())
        best = statistics.median(max(r["cross_sr"] for r in rows) for rows in seeds.values())
        mi = [rows[-1].get("mi_bin") for rows in seeds.values()]
        mi = [m for m in mi if isinstance(m, float) and math.isfinite(m)]
        chance = [rows[-1].get("mi_bin_chance") for rows in seeds.values()]
        chance = [c for c in chance if isinstance(c, float) and math.isfinite(c)]
        mi_text = f"{statistics.median(mi):.3f}" if mi else "n/a"
        if chance:
            mi_text += f" ({statistics.median(chance):.3f})"
        lines.append(f"| `{name}` | {len(seeds)} | {budget:.3g} | {' | '.join(cells)} | {best:.3f} | {mi_text} | "
                     f"{SETTINGS[name]['description']} |")
    if not curves:
        lines.append("| (no curves yet) | | | | | | | | |")
    text = "\n".join(lines) + "\n"
    if os.path.isfile(doc):  # hand-written findings below the marker survive a re-summary
        with open(doc, encoding="utf-8") as handle:
            previous = handle.read()
        if NOTES_MARKER in previous:
            text += "\n" + previous[previous.index(NOTES_MARKER):]
    os.makedirs(os.path.dirname(os.path.abspath(doc)), exist_ok=True)
    with open(doc, "w", encoding="utf-8") as handle:
        handle.write(text)
    return text


# --------------------------------------------------------------------------- CLI
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--settings", nargs="+", default=["baseline"], help="setting names (see --list), or 'all'")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    parser.add_argument("--budget", type=float, default=3e7, help="env steps over the whole population, per run")
    parser.add_argument("--eval-every", type=int, default=100_000, help="steps per agent between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=200, help="episodes per ordered pair")
    parser.add_argument("--stop-at", type=float, default=0.95, help="stop a run at this Cross-SR (<= 0: never)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--log-folder", default=os.path.join("logs", "plateau"),
                        help="run folders <log-folder>/<setting>_seed<k> (checkpoints: the same command goes on)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out-dir", default=RESULTS, help="folder of the curve CSVs")
    parser.add_argument("--doc", default=DOC, help="markdown file --summarise writes")
    parser.add_argument("--summarise", "--summarize", action="store_true", help="only write the summary table")
    parser.add_argument("--list", action="store_true", help="list the settings and exit")
    args = parser.parse_args(argv)

    if args.list:
        for name, setting in SETTINGS.items():
            print(f"{name:>18}  {setting['description']}")
        return 0
    if args.summarise:
        print(summarise(args.out_dir, args.doc))
        return 0
    names = list(SETTINGS) if args.settings == ["all"] else args.settings
    unknown = [n for n in names if n not in SETTINGS]
    if unknown:
        parser.error(f"unknown settings {unknown}; see --list")
    from sb3_foraging.utils.signals import install_stop_handlers, stop_exit_status

    install_stop_handlers()
    for name in names:
        for seed in args.seeds:
            start = time.perf_counter()
            try:
                rows = run_setting(name, seed, int(args.budget), args.eval_every, args.eval_episodes,
                                   args.stop_at if args.stop_at > 0 else None, args.out_dir, args.device,
                                   args.log_folder, args.threads)
            except KeyboardInterrupt as exc:
                print(f"stopped during {name} seed {seed}; saved: the same command goes on, and its curve so far "
                      f"is in {curve_path(args.out_dir, name, seed)}")
                return stop_exit_status(exc)
            best = max((r["cross_sr"] for r in rows), default=float("nan"))
            print(f"{name} seed {seed}: {_env_steps(rows[-1]) if rows else 0} env steps, best Cross-SR {best:.3f}, "
                  f"{time.perf_counter() - start:.0f} s -> {curve_path(args.out_dir, name, seed)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
