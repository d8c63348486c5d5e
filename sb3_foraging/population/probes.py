"""Learnability probes: ONE ForagingRPPO learner against a scripted ScoreG or TemporalG partner.

Why: a population curve to 3e7 env steps costs an hour here; a probe isolates listening
(:class:`~sb3_foraging.analysis.probe_partners.LeaderPartner`) or speaking
(:class:`~sb3_foraging.analysis.probe_partners.FollowerPartner`) and answers in minutes whether
a learning change helps. :func:`run_probe` trains the learner on a
:class:`~sb3_foraging.population.vec_env.PartnerVecEnv` whose partner bank is the scripted
partner, with any ForagingRPPO hyperparameters, and writes a curve: every ``log_every`` env
steps, over the episodes finished since the last row, the training success rate, the mutual
information (bits) between the learner's first token and its score bin (10 bins of 25,
:func:`~sb3_foraging.analysis.decoding.score_bins`), the share of each first token, and the
share of the follower's "stay" class (tokens ``>= vocab / 2``) among low-score (below the score
set's median) and high-score first tokens. Those are *training* numbers: sampled tokens and
actions (with any token exploration mixed in) on training scores. Every ``eval_every`` env steps
(and at the end) :func:`evaluate_probe` also plays the learner's argmax policy on held-out test
scores, as the population's Cross-SR does (columns ``det_*``; nan between evaluations).

TemporalG probes (``temporal_leader`` / ``temporal_follower``,
:mod:`~sb3_foraging.analysis.temporal_probe_partners`) keep the columns with the learner's own
item's spawn time in place of its score: the first token is the first one *delivered* to the
partner (tokens pass only within ``comm_range``; episodes where none was are left out of the
token columns), the bins are the spawn times, and the halves split at the middle spawn time. A
learner that says "yours first" (tokens ``>= vocab / 2``) for late spawns has stay shares 0 / 1
(low / high); in ScoreG the right speaker has 1 / 0. TemporalG has no score split: the
evaluation plays the training distribution on other seeds.
"""

from __future__ import annotations

import csv
import io
import os
import time
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_foraging.analysis.decoding import score_bins
from sb3_foraging.analysis.language import mutual_information
from sb3_foraging.analysis.probe_partners import PROBES as SCOREG_PROBES
from sb3_foraging.analysis.temporal_probe_partners import TEMPORAL_PROBES
from sb3_foraging.games.scores import score_set
from sb3_foraging.population.curriculum import SCHEDULE_KEYS, parse_schedule
from sb3_foraging.population.vec_env import PartnerVecEnv
from sb3_foraging.utils.hyperparams import resolve_hyperparams
from sb3_foraging.utils.io import atomic_write_text

#: every probe name -> scripted partner class
PROBES = {**SCOREG_PROBES, **TEMPORAL_PROBES}

__all__ = ["PROBES", "probe_game", "median_score", "probe_hyperparams", "ProbeCurveCallback", "ProbeResult", "make_probe", "run_probe", "curve_columns", "evaluate_probe", "probe_env", "play_probe", "breakdown_table"]

#: the deterministic evaluation's columns (see :func:`evaluate_probe`)
EVAL_COLUMNS = ("det_sr", "det_mi_first_token_score_bin", "det_stay_share_low_score", "det_stay_share_high_score")


def curve_columns(vocab_size: int) -> list[str]:
    """Column names of a probe curve CSV."""
    return (["env_steps", "wall_s", "episodes", "sr", "mi_first_token_score_bin"]
            + [f"first_token_{k}" for k in range(vocab_size)]
            + ["stay_share_low_score", "stay_share_high_score"] + list(EVAL_COLUMNS))


def probe_game(probe: str) -> str:
    """The game a probe plays (ScoreG or TemporalG); a clear error for an unknown probe."""
    if probe not in PROBES:
        raise ValueError(f"unknown probe {probe!r}; valid probes: {sorted(PROBES)}")
    return "TemporalG" if probe in TEMPORAL_PROBES else "ScoreG"


def first_token_stats(tokens: np.ndarray, scores: np.ndarray, success: np.ndarray, vocab_size: int,
                      median_score: float, bins: np.ndarray | None = None) -> dict:
    """SR, MI(first token; score bin) and the "stay" share (tokens ``>= vocab / 2``) per score half.

    ``bins``: the classes of ``scores`` (default ScoreG's score bins of 25); tokens ``< 0`` (none
    delivered, TemporalG) count for the SR only.
    """
    tokens, scores = np.asarray(tokens, np.int64), np.asarray(scores)
    success = np.asarray(success, dtype=bool)
    bins = score_bins(scores) if bins is None else np.asarray(bins)
    sr = float(success.mean()) if len(tokens) else float("nan")
    said = tokens >= 0
    tokens, scores, bins = tokens[said], scores[said], bins[said]
    stay, low = tokens >= vocab_size // 2, scores < median_score
    return {
        "sr": sr,
        "mi_first_token_score_bin": mutual_information(tokens, bins) if len(tokens) > 1 else float("nan"),
        "stay_share_low_score": float(stay[low].mean()) if low.any() else float("nan"),
        "stay_share_high_score": float(stay[~low].mean()) if (~low).any() else float("nan"),
    }


def _learner_scores(vec: PartnerVecEnv) -> np.ndarray:
    """The learner's score (ScoreG) or its own item's spawn time (TemporalG), per copy."""
    game = vec.game
    rows = np.arange(game.num_envs)
    values = game.spawn if vec.game_name == "TemporalG" else game.scores
    return values[rows, game.seen[rows, vec.seats]]


def _bins(vec: PartnerVecEnv, values: np.ndarray) -> np.ndarray:
    return np.asarray(values) if vec.game_name == "TemporalG" else score_bins(values)


def median_score(vec: PartnerVecEnv) -> float:
    """Where the halves of the stay shares split: the score set's median, or the middle spawn time."""
    if vec.game_name == "TemporalG":
        return (1 + int(vec.game.spawn_steps)) / 2
    return float(np.median(score_set(vec.game.score_split)))


class _FirstDelivered:
    """Per copy, the learner's first token delivered to the partner (TemporalG) or sent (ScoreG).

    Call :meth:`step` with the learner's actions right after ``vec.step``; finished copies are
    already reset then, so a token delivered only on an episode's last step is not seen.
    """

    def __init__(self, vec: PartnerVecEnv) -> None:
        self.vec = vec
        self.delivered_only = vec.game_name == "TemporalG"
        self.token = np.full(vec.num_envs, -1, dtype=np.int64)

    def step(self, actions: np.ndarray, dones: np.ndarray, fresh: np.ndarray) -> None:
        if not self.delivered_only:
            self.token[fresh] = actions[fresh, 1]
            return
        game, rows = self.vec.game, np.arange(self.vec.num_envs)
        got = game.delivered[rows, 1 - self.vec.seats] < game.vocab_size
        new = got & ~dones & (self.token < 0)
        self.token[new] = actions[new, 1]

    def restart(self, dones: np.ndarray) -> None:
        if self.delivered_only:
            self.token[dones] = -1


def probe_env(probe: str, num_envs: int, seed: int | None, **game_kwargs: Any) -> PartnerVecEnv:
    """A PartnerVecEnv of the probe's game whose every copy plays against the scripted ``probe`` partner."""
    vec = PartnerVecEnv(probe_game(probe), num_envs=int(num_envs), seed=seed, **game_kwargs)
    vec.set_bank(PROBES[probe](vocab_size=int(vec.game.vocab_size)).bind(vec))
    vec.assign_partners(np.arange(vec.num_envs), np.zeros(vec.num_envs, dtype=np.int64))
    return vec


def play_probe(model: Any, vec: PartnerVecEnv, n_episodes: int, deterministic: bool = True) -> np.ndarray:
    """``(n_episodes, 4)`` int64 rows of the learner's first token (TemporalG: first delivered, -1
    if none), its score (spawn time), success (0/1) and episode length, from ``model.predict``."""
    obs, starts, state = vec.reset(), np.ones(vec.num_envs, dtype=bool), None
    score, first = _learner_scores(vec).copy(), _FirstDelivered(vec)
    length = np.zeros(vec.num_envs, dtype=np.int64)
    # a fixed quota per copy (as SB3's evaluate_policy): stopping at the first n_episodes to finish
    # would leave out the long episodes still running at the cut, and the timeouts among them
    quota = (int(n_episodes) + np.arange(vec.num_envs)) // vec.num_envs
    counted = np.zeros(vec.num_envs, dtype=np.int64)
    episodes: list[np.ndarray] = []
    while (counted < quota).any():
        actions, state = model.predict(obs, state=state, episode_start=starts, deterministic=deterministic)
        actions = np.asarray(actions).reshape(vec.num_envs, -1)
        obs, _, dones, infos = vec.step(actions)
        first.step(actions, dones, starts)
        token = first.token
        length += 1
        if dones.any():
            done = np.flatnonzero(dones & (counted < quota))
            success = np.array([infos[b].get("success", False) for b in done], dtype=np.int64)
            episodes.append(np.stack([token[done], score[done], success, length[done]], axis=1))
            counted[done] += 1
            score[dones] = _learner_scores(vec)[dones]
            length[dones] = 0
            first.restart(dones)
        starts = np.asarray(dones, dtype=bool)
    return np.concatenate(episodes)


def breakdown_table(played: np.ndarray, vocab_size: int) -> str:
    """Markdown table per score bin (25 wide) of :func:`play_probe` rows: how often the learner
    says "stay" (tokens ``>= vocab / 2``), and its SR and episode length after each class.

    Why: it separates a wrong speaking threshold (the stay share) from failing to act on what was
    said (a low SR after "stay" for low scores, where the partner's item almost always wins).
    """
    tokens, scores, success, length = (played[:, k] for k in range(4))
    stay, bins = tokens >= vocab_size // 2, score_bins(scores)
    lines = ["| score bin | episodes | stay share | SR after stay | SR after come | length after stay / come |",
             "|---|---|---|---|---|---|"]
    mean = lambda x: "-" if len(x) == 0 else f"{x.mean():.2f}"  # noqa: E731
    for b in np.unique(bins):
        m = bins == b
        lines.append(f"| {25 * b + 1}-{25 * b + 25} | {int(m.sum())} | {stay[m].mean():.2f} | {mean(success[m & stay])} | "
                     f"{mean(success[m & ~stay])} | {mean(length[m & stay])} / {mean(length[m & ~stay])} |")
    return "\n".join(lines)


def evaluate_probe(model: Any, probe: str, n_episodes: int = 2048, seed: int = 0, score_split: str = "test",
                   deterministic: bool = True, num_envs: int = 256,
                   env_kwargs: Mapping[str, Any] | None = None, vec: PartnerVecEnv | None = None) -> dict:
    """The learner's (argmax) policy against the scripted ``probe`` partner on ``n_episodes`` episodes.

    Why: the curve's training SR samples tokens and actions, so a learner whose threshold is right
    but soft scores below what it has learnt; the population's Cross-SR is measured with argmax
    policies on held-out test scores, and this is the same measurement for one learner. Returns
    the keys of :data:`EVAL_COLUMNS` (the follower's stay shares per score half of ``score_split``).
    ``model`` needs only SB3's ``predict(obs, state, episode_start, deterministic)``; ``vec`` (a
    :func:`probe_env`) replaces the env built from ``probe``, ``num_envs``, ``seed`` and the kwargs.
    """
    if vec is None:
        split = {"score_split": score_split} if probe_game(probe) == "ScoreG" else {}
        vec = probe_env(probe, num_envs, seed, **{**dict(env_kwargs or {}), **split})
    played = play_probe(model, vec, n_episodes, deterministic)
    stats = first_token_stats(played[:, 0], played[:, 1], played[:, 2], int(vec.game.vocab_size), median_score(vec),
                              bins=_bins(vec, played[:, 1]))
    return {f"det_{k}": v for k, v in stats.items()}


class ProbeCurveCallback(BaseCallback):
    """Per-episode first token, score and success of the learner seat; one curve row per ``log_every`` steps."""

    def __init__(self, log_every: int, median_score: float, csv_path: str | None = None, verbose: int = 0,
                 probe: str | None = None, eval_every: int = 0, eval_episodes: int = 2048, eval_seed: int = 0,
                 env_kwargs: Mapping[str, Any] | None = None) -> None:
        super().__init__(verbose)
        if eval_every and probe is None:
            raise ValueError(f"eval_every={eval_every!r} > 0 needs the probe's name (probe=...) to build the "
                             "evaluation partner")
        self.csv_path = csv_path
        self.log_every = int(log_every)
        self.probe, self.eval_every, self.eval_episodes = probe, int(eval_every), int(eval_episodes)
        self.eval_seed, self.env_kwargs = int(eval_seed), dict(env_kwargs or {})
        self._last_eval = 0
        self.median_score = float(median_score)
        self.rows: list[dict] = []
        self._episodes: list[np.ndarray] = []  # per step: (done envs, 3) rows of token, score, success
        self._last_log = 0
        self._start = time.perf_counter()

    def _learner_scores(self) -> np.ndarray:
        return _learner_scores(self.training_env)

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        self._fresh = np.ones(n, dtype=bool)
        self._first = _FirstDelivered(self.training_env)
        self._score = self._learner_scores().copy()
        self._start = time.perf_counter()
        self._last_log = self._last_eval = self.num_timesteps

    def _on_step(self) -> bool:
        actions = np.asarray(self.locals["actions"]).reshape(self.training_env.num_envs, -1)
        dones = np.asarray(self.locals["dones"], dtype=bool)
        infos = self.locals["infos"]
        self._first.step(actions, dones, self._fresh)
        self._fresh[:] = False
        if dones.any():
            done = np.flatnonzero(dones)
            success = np.array([infos[b].get("success", False) for b in done], dtype=np.int64)
            self._episodes.append(np.stack([self._first.token[done], self._score[done], success], axis=1))
            self._score[dones] = self._learner_scores()[dones]
            self._fresh[dones] = True
            self._first.restart(dones)
        if self.num_timesteps - self._last_log >= self.log_every:
            self._log_row()
        return True

    def _on_training_end(self) -> None:
        if self._episodes:
            self._log_row(final=True)
        elif self.eval_every and self.rows and np.isnan(self.rows[-1]["det_sr"]):
            self.rows[-1].update(self._evaluate())
            if self.csv_path:
                write_curve(self.csv_path, self.rows, int(self.training_env.game.vocab_size))

    def _evaluate(self) -> dict:
        self._last_eval = self.num_timesteps
        return evaluate_probe(self.model, self.probe, n_episodes=self.eval_episodes, seed=self.eval_seed,
                              env_kwargs=self.env_kwargs)

    def _log_row(self, final: bool = False) -> None:
        vocab = int(self.training_env.game.vocab_size)
        episodes = np.concatenate(self._episodes).astype(np.int64) if self._episodes else np.zeros((0, 3), np.int64)
        self._episodes, self._last_log = [], self.num_timesteps
        tokens, scores, success = episodes[:, 0], episodes[:, 1], episodes[:, 2]
        stats = first_token_stats(tokens, scores, success, vocab, self.median_score,
                                  bins=_bins(self.training_env, scores))
        tokens = tokens[tokens >= 0]
        row = {
            "env_steps": int(self.num_timesteps),
            "wall_s": round(time.perf_counter() - self._start, 2),
            "episodes": int(len(episodes)),
            "sr": stats["sr"], "mi_first_token_score_bin": stats["mi_first_token_score_bin"],
            **{f"first_token_{k}": float(np.mean(tokens == k)) if len(tokens) else float("nan") for k in range(vocab)},
            "stay_share_low_score": stats["stay_share_low_score"],
            "stay_share_high_score": stats["stay_share_high_score"],
            **{k: float("nan") for k in EVAL_COLUMNS},
        }
        if self.eval_every and (final or self.num_timesteps - self._last_eval >= self.eval_every):
            row.update(self._evaluate())
        self.rows.append(row)
        if self.csv_path:  # the curve so far, so an interrupted probe keeps what it measured
            write_curve(self.csv_path, self.rows, vocab)
        if self.verbose:
            det = "" if np.isnan(row["det_sr"]) else f"  argmax test SR {row['det_sr']:.3f}"
            print(f"{row['env_steps']:>9d} steps  SR {row['sr']:.3f}  MI {row['mi_first_token_score_bin']:.3f} bits  "
                  f"stay low/high {row['stay_share_low_score']:.2f}/{row['stay_share_high_score']:.2f}{det}", flush=True)


@dataclass
class ProbeResult:
    """What a probe run gives back: the curve rows, the trained model, and where the CSV is."""

    rows: list[dict]
    model: Any
    csv_path: str | None = None
    summary: dict = field(default_factory=dict)


def probe_hyperparams(entry: Mapping[str, Any]) -> dict:
    """A ``hyperparams/rppo.yml`` entry as a probe trains it: one learner for the probe's own
    ``steps`` (no ``n_timesteps`` or turns) and no partner experience (its partner is scripted)."""
    kept = {k: v for k, v in dict(entry).items() if k not in ("n_timesteps", "turn_timesteps")}
    return {**kept, "partner_experience": False}


def make_probe(probe: str, hyperparams: Mapping[str, Any], seed: int, steps: int,
               env_kwargs: Mapping[str, Any] | None = None, where: str = "probe hyperparameters",
               verbose: int = 0) -> tuple[Any, PartnerVecEnv, dict]:
    """A ForagingRPPO learner on a PartnerVecEnv whose partner is the scripted ``probe`` partner,
    and the game kwargs it trains on (the entry's ``env_kwargs`` updated by ``env_kwargs``).

    A game curriculum of the entry (``max_steps_schedule``, ``comm_range_schedule``) is the
    population's, applied at its turn boundaries: the probe plays the schedule's final value,
    the game the population is evaluated on."""
    from sb3_foraging.agents import ForagingRPPO

    probe_game(probe)
    if int(steps) < 1:
        raise ValueError(f"steps must be >= 1, got {steps!r}")
    hyper = dict(hyperparams)
    finals = {knob: parse_schedule(hyper.pop(key), key).final for key, knob in SCHEDULE_KEYS.items()
              if hyper.get(key) is not None}
    resolved = resolve_hyperparams(hyper, ForagingRPPO, where=where)
    kwargs = dict(resolved.algo_kwargs)
    if kwargs.pop("partner_experience", False):
        raise ValueError("partner_experience needs a population; a probe's partner is scripted (set it False)")
    game_kwargs = {**resolved.env_kwargs, **finals, **dict(env_kwargs or {})}
    vec = probe_env(probe, resolved.n_envs, seed, **game_kwargs)
    model = ForagingRPPO(resolved.policy, vec, seed=seed, progress_total_timesteps=int(steps), verbose=verbose,
                         **kwargs)
    return model, vec, game_kwargs


def run_probe(probe: str, hyperparams: Mapping[str, Any], seed: int = 0, steps: int = 3_000_000,
              log_every: int = 20_480, csv_path: str | None = None, env_kwargs: Mapping[str, Any] | None = None,
              where: str = "probe hyperparameters", verbose: int = 0, eval_every: int = 204_800,
              eval_episodes: int = 2048) -> ProbeResult:
    """Train one learner against the scripted ``probe`` partner for ``steps`` env steps; write the curve.

    ``hyperparams`` is a ``hyperparams/rppo.yml``-style entry (``n_envs``, ``policy_kwargs``,
    ``lin_`` schedules over the probe's ``steps``). ``eval_every`` (0: never) and
    ``eval_episodes`` set the argmax evaluation on held-out scores (:func:`evaluate_probe`,
    seeded from ``seed``).
    """
    model, vec, game_kwargs = make_probe(probe, hyperparams, seed, steps, env_kwargs, where)
    median = median_score(vec)
    callback = ProbeCurveCallback(log_every, median, csv_path=csv_path, verbose=verbose, probe=probe,
                                  eval_every=eval_every, eval_episodes=eval_episodes, eval_seed=seed + 10_000,
                                  env_kwargs=game_kwargs)
    model.learn(int(steps), callback=callback)
    rows = callback.rows
    return ProbeResult(rows=rows, model=model, csv_path=csv_path, summary=summarise(rows))


def write_curve(path: str, rows: list[dict], vocab_size: int) -> None:
    """The curve as CSV, written atomically."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=curve_columns(vocab_size))
    writer.writeheader()
    writer.writerows(rows)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    atomic_write_text(path, buffer.getvalue())


def sr_at(rows: list[dict], steps: float) -> float:
    """Training SR of the last curve row at or before ``steps`` env steps (nan if none)."""
    before = [r for r in rows if r["env_steps"] <= steps]
    if not before or rows[-1]["env_steps"] < 0.99 * steps:  # the run stopped short of ``steps``
        return float("nan")
    return float(before[-1]["sr"])


def summarise(rows: list[dict]) -> dict:
    """SR at 1e6 / 3e6 env steps, the final row's SR, MI and stay shares."""
    if not rows:
        return {}
    last = rows[-1]
    evaluated = [r for r in rows if not np.isnan(r.get("det_sr", float("nan")))]
    det_3e6 = [r for r in evaluated if r["env_steps"] <= 3e6 * 1.01]
    return {
        "env_steps": last["env_steps"], "wall_s": last["wall_s"],
        "sr_1e6": sr_at(rows, 1e6), "sr_3e6": sr_at(rows, 3e6), "sr_final": last["sr"],
        "best_sr": max((r["sr"] for r in rows if not np.isnan(r["sr"])), default=float("nan")),
        "mi_final": last["mi_first_token_score_bin"],
        "stay_low": last["stay_share_low_score"], "stay_high": last["stay_share_high_score"],
        "det_sr_3e6": det_3e6[-1]["det_sr"] if det_3e6 and last["env_steps"] >= 0.99 * 3e6 else float("nan"),
        "det_sr_final": evaluated[-1]["det_sr"] if evaluated else float("nan"),
        "det_stay_low": evaluated[-1]["det_stay_share_low_score"] if evaluated else float("nan"),
        "det_stay_high": evaluated[-1]["det_stay_share_high_score"] if evaluated else float("nan"),
    }


def _cell(value: float, fmt: str) -> str:
    return "-" if np.isnan(value) else format(value, fmt)


def read_curve(path: str) -> list[dict]:
    """A probe curve CSV back as rows of numbers."""
    with open(path, newline="") as f:
        return [{k: (int(v) if k in ("env_steps", "episodes") else float(v) if v != "" else float("nan"))
                 for k, v in row.items()} for row in csv.DictReader(f)]


def summary_table(folder: str) -> str:
    """Markdown table of every ``<probe>_<tag>_seed<k>.csv`` in ``folder``: one row per curve."""
    import re

    lines = ["| probe | setting | seed | SR at 1e6 | SR at 3e6 | best SR | last MI (bits) | stay share low / high score "
             "| argmax test SR at 3e6 / last | argmax stay low / high | steps | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    pattern = re.compile(r"^(?P<probe>temporal_leader|temporal_follower|leader|follower)_(?P<tag>.+)_seed(?P<seed>\d+)\.csv$")
    found = []
    for name in sorted(os.listdir(folder)):
        match = pattern.match(name)
        if match:
            found.append((match["probe"], match["tag"], int(match["seed"]), os.path.join(folder, name)))
    for probe, tag, seed, path in sorted(found):
        s = summarise(read_curve(path))
        if not s:
            continue
        lines.append(f"| {probe} | `{tag}` | {seed} | {s['sr_1e6']:.3f} | {s['sr_3e6']:.3f} | {s['best_sr']:.3f} | "
                     f"{s['mi_final']:.3f} | {s['stay_low']:.2f} / {s['stay_high']:.2f} | "
                     f"{_cell(s['det_sr_3e6'], '.3f')} / {_cell(s['det_sr_final'], '.3f')} | "
                     f"{_cell(s['det_stay_low'], '.2f')} / {_cell(s['det_stay_high'], '.2f')} | "
                     f"{s['env_steps']:.2g} | {s['wall_s']:.0f} |")
    return "\n".join(lines)
