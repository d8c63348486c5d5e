"""Evaluation report of a population run folder: ``report.json`` plus PNG plots.

Why: one call (``scripts/evaluate.py``) turns ``logs/rppo/ScoreG-v0_<n>/`` (``agent_<i>.zip`` +
``population.yml``) into everything the paper reports: the pair matrix (SR, Self-SR, Cross-SR,
IC, lengths, outcome shares, bumps), LS via reference partners, topsim / PosDis / BosDis,
decoding with chance levels, t-SNE of embedding chains, LS and SR against social distance and
the TemporalG rendezvous map. Agents load with plain ``RecurrentPPO.load``; the game and its
training kwargs come from the manifest, the test-time condition from the arguments.

Files (``<tag>`` empty for the default condition, else e.g. ``_ablation-zero_split-hard``):
``report<tag>.json`` and ``sr_matrix<tag>.png``, ``ls_matrix<tag>.png``, ``decoding<tag>.png``,
``tsne<tag>.png``, ``ls_vs_distance<tag>.png``, ``sr_vs_distance<tag>.png``,
``rendezvous<tag>.png`` (TemporalG), and ``learning_curves.png`` from the run's training CSVs
(:mod:`.curves`; the same for every condition). JSON holds plain numbers (NaN / inf written as ``null``).
"""

from __future__ import annotations

import json
import math
import os
import time
from typing import Any, NamedTuple, Optional, Sequence
from urllib.parse import quote

import numpy as np

from sb3_foraging.analysis import evaluation as ev
from sb3_foraging.analysis.progress import Phases, estimate_seconds, format_seconds
from sb3_foraging.envs.registration import game_name

__all__ = ["load_population", "check_population_fits", "evaluate_run", "summary_lines", "condition_tag",
           "check_env_kwargs", "larger_evaluation", "to_jsonable"]


def to_jsonable(obj: Any) -> Any:
    """Plain-JSON version of nested results: NumPy -> Python, NaN/inf -> None, keys -> str."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        return value if math.isfinite(value) else None
    return obj


def condition_tag(score_split: Optional[str] = "test", ablation: Optional[str] = None,
                  partner_visible: Optional[bool] = None, env_kwargs: Optional[dict] = None,
                  deterministic: bool = True, seed: int = 0) -> str:
    """File-name suffix of a test-time condition; ``""`` for the default (test scores, as trained,
    argmax actions, evaluation seed 0).

    ``env_kwargs`` (game kwargs overridden at test time) add ``<key>-<value>`` parts, sorted by key;
    sampled actions add ``stochastic`` and another evaluation seed ``seed-<k>``, so that neither
    replaces the default report.
    """
    parts = []
    if not deterministic:
        parts.append("stochastic")
    if int(seed) != 0:
        parts.append(f"seed-{int(seed)}")
    if ablation not in (None, "none"):
        parts.append(f"ablation-{ablation}")
    if score_split not in (None, "test"):
        parts.append(f"split-{score_split}")
    if partner_visible is not None:
        parts.append(f"visible-{int(bool(partner_visible))}")
    for key, value in sorted((env_kwargs or {}).items()):
        parts.append(f"{key}-{quote(str(value), safe='.-')}")  # percent-encoded: two values, two names
    return "" if not parts else "_" + "_".join(parts)


#: game keywords ``env_kwargs`` may not override: the condition's own arguments, and the batch's
#: construction (the evaluation sets those itself)
CONDITION_ARGUMENTS = {"score_split": "score_split", "message_ablation": "ablation",
                       "partner_visible": "partner_visible"}
NOT_OVERRIDABLE = ("num_envs", "seed", "copy_offset")


def check_env_kwargs(env_kwargs: Optional[dict]) -> dict:
    """``env_kwargs`` of a test-time condition, refusing the keys that have their own argument
    (one condition, one file name) and those the evaluation sets itself."""
    env_kwargs = dict(env_kwargs or {})
    for key, argument in CONDITION_ARGUMENTS.items():
        if key in env_kwargs:
            raise ValueError(f"env_kwargs: {key}={env_kwargs[key]!r} is a condition of its own: "
                             f"pass {argument}= (--{argument.replace('_', '-')} on the command line)")
    for key in NOT_OVERRIDABLE:
        if key in env_kwargs:
            raise ValueError(f"env_kwargs: {key}={env_kwargs[key]!r} is set by the evaluation, not a game rule")
    return env_kwargs


def load_population(folder: str, device: str = "cpu"):
    """``(manifest, models, bank)`` of a run folder (``RecurrentPPO.load`` of every agent zip)."""
    from sb3_contrib import RecurrentPPO

    import sb3_foraging  # noqa: F401  (registers ids, makes the policy class importable)
    from sb3_foraging.agents import PolicyBank
    from sb3_foraging.utils.run_folder import PopulationManifest, check_agent_zip

    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise ValueError(f"folder: {folder!r} is not a directory")
    manifest = PopulationManifest.load(folder)
    models = []
    for name in manifest.agent_files:
        path = os.path.join(folder, name)
        if not os.path.isfile(path):
            raise ValueError(f"folder: {folder!r} lacks the agent file {name!r} listed in population.yml")
        models.append(RecurrentPPO.load(check_agent_zip(folder, name), device=device))
    _check_one_game(folder, manifest.agent_files, models)
    bank = PolicyBank(models, device=device, seed=manifest.seed)
    return manifest, models, bank


def _check_one_game(folder: str, names: Sequence[str], models: Sequence) -> None:
    """Every zip of a folder was built for the first one's game (a zip copied in from another run
    is named here, before a bank would compare raw spaces)."""
    from sb3_foraging.envs.compat import vocab_size_of

    first = models[0]
    for name, model in zip(names[1:], models[1:]):
        if model.observation_space == first.observation_space and model.action_space == first.action_space:
            continue
        mine = vocab_size_of(model.observation_space, model.action_space)
        theirs = vocab_size_of(first.observation_space, first.action_space)
        what = (f"vocab_size={mine}, and {names[0]} has vocab_size={theirs}" if mine != theirs
                else f"the observation {model.observation_space} / actions {model.action_space}, and {names[0]} has "
                     f"{first.observation_space} / {first.action_space}")
        raise ValueError(f"{os.path.join(folder, name)} has {what}: the agents of a population play one game "
                         "(replace that zip, or evaluate it in a folder of its own)")


def check_population_fits(models: Sequence, manifest: Any, game: str, kwargs: dict, folder: str,
                          agents: Optional[Sequence[int]] = None) -> None:
    """``ValueError`` (one line: what differs, what to pass) unless every agent (of ``agents``)
    was trained on the spaces of ``game`` built with ``kwargs``."""
    from sb3_foraging.envs.compat import space_mismatch
    from sb3_foraging.games import make_game

    probe = make_game(game, num_envs=1, seed=0, **kwargs)
    for i in (range(len(models)) if agents is None else sorted(set(int(a) for a in agents))):
        reason = space_mismatch(models[i].observation_space, models[i].action_space,
                                probe.observation_space, probe.action_space)
        if reason is not None:
            raise ValueError(f"{manifest.agent_files[i]} in {folder}: {reason}")


def evaluate_run(
    folder: str,
    n_episodes: int = 1000,
    score_split: Optional[str] = "test",
    ablation: Optional[str] = None,
    partner_visible: Optional[bool] = None,
    env_kwargs: Optional[dict] = None,
    seed: int = 0,
    plots: bool = True,
    language: bool = True,
    decoding: bool = True,
    n_train: int = 3500,
    n_test: int = 1500,
    decoding_seeds: Sequence[int] = (0, 1, 2),
    decode_agents: Optional[int] = None,
    decode_memory_at: Optional[Any] = None,
    n_jobs: int = 1,
    n_topsim: int = 1000,
    references: Optional[Sequence[int]] = None,
    tsne: bool = True,
    tsne_per_agent: int = 200,
    deterministic: bool = True,
    device: str = "cpu",
    max_batch: int = ev.DEFAULT_MAX_BATCH,
    progress: bool = True,
    output: Optional[str] = None,
    overwrite: bool = True,
) -> dict:
    """Evaluate the population in ``folder``; write the report and plots; return the report.

    :param n_episodes: episodes per ordered pair (pair matrix, LS, topsim).
    :param score_split, ablation, partner_visible: the test-time condition
        (:func:`~sb3_foraging.analysis.evaluation.condition_kwargs`).
    :param env_kwargs: game kwargs that override the run's own at test time (e.g.
        ``{"comm_range": 4}``); checked by the game, and part of the files' condition tag. The
        condition's own keys (score split, ablation, visible partner) go through their arguments.
    :param language: report LS / topsim (from the messages of the pair matrix); off, as decoding,
        for a population trained with ``talk=False`` (its constant messages would read LS 1).
    :param decoding: decoding on ``n_train + n_test`` extra episodes per speaker
        (``decoding_seeds`` random splits; t-SNE uses the same episodes); ``decode_agents``
        limits it to the first k speakers (default all, as the paper); ``n_jobs`` speakers are
        fitted in parallel. Decoding dominates the report's time (~2 min per speaker with 3
        seeds on 2 cores). ``decode_memory_at`` (a step index or ``"rendezvous"``) adds the
        source ``"memory"``: decoders on each speaker's own LSTM state at that step.
    :param output: folder for the files (default: ``folder``).
    :param overwrite: ``False``: ValueError before anything is played when the report file exists
        and holds a larger evaluation than this one would (:func:`larger_evaluation`).
    """
    t_start = time.perf_counter()
    env_kwargs = check_env_kwargs(env_kwargs)
    tag = condition_tag(score_split, ablation, partner_visible, env_kwargs, deterministic, seed)
    out_dir = os.fspath(output) if output is not None else os.fspath(folder)
    if not overwrite:
        larger = larger_evaluation(os.path.join(out_dir, f"report{tag}.json"), int(n_episodes), language, decoding)
        if larger:
            raise ValueError(f"{os.path.join(out_dir, f'report{tag}.json')!r} holds {larger}, which this evaluation "
                             f"would replace: write it elsewhere with --output DIR, or pass --overwrite")
    manifest, play = _load_under_condition(folder, device, score_split, ablation, partner_visible, env_kwargs,
                                           seed, deterministic, max_batch)
    n, game = play.n_agents, play.game
    if play.kwargs.get("talk", True) is False:  # a silent game: no messages, so no LS, topsim or decoding
        language = decoding = False
    do_decode = decoding and game in ev.ATTRIBUTES
    speakers = _speakers(decode_agents, n)
    n_speakers = n if speakers is None else speakers.size
    phases = Phases(enabled=progress)
    tsne_points = n_speakers * int(tsne_per_agent) if (do_decode and tsne and plots) else 0
    expected = estimate_seconds(n, int(n_episodes), language, do_decode, n_speakers, n_train, n_test,
                                len(decoding_seeds), n_jobs, tsne_points, plots)
    _announce(phases, expected, n, n_episodes, n_speakers if do_decode else 0, n_train + n_test, len(decoding_seeds))

    pm, timing = _pair_matrix(phases, expected, play, int(n_episodes))
    rate = n * n * int(n_episodes) / max(timing["pair_matrix_s"], 1e-9)  # refines the estimate of what follows
    report = _report_head(folder, manifest, play, pm)
    report["condition"]["env_kwargs"] = dict(env_kwargs or {})
    dist = _social_distance(report, manifest, pm)
    lang, t0 = ({} if (language or do_decode) else None), time.perf_counter()
    if language:
        lang.update(_language(report, phases, expected, pm, dist, references, n_topsim))
    if do_decode:
        lang.update(_decoding(report, phases, expected, rate, play, speakers, n_train, n_test, decoding_seeds,
                              n_jobs, tsne_per_agent, decode_memory_at))
    if lang is not None:
        timing["language_s"] = time.perf_counter() - t0
    if game == "TemporalG":
        report["rendezvous"] = _rendezvous(pm)
    if game in ("ScoreG", "ScoreRG"):
        report["score_gap"] = _score_gap(pm)

    plot_files = []
    if plots:
        t0 = time.perf_counter()
        plot_files = _plots(out_dir, tag, pm, lang if language else None, dist, report,
                            lang.get("tsne") if (lang and tsne) else None, seed, phases=phases,
                            expected=expected) + _curves(folder, out_dir)
        phases.end()
        timing["plots_s"] = time.perf_counter() - t0
    timing["total_s"] = time.perf_counter() - t_start
    return _write_report(report, plot_files, timing, os.path.join(out_dir, f"report{tag}.json"))


# ------------------------------------------------------------------ evaluate_run's steps
class _Play(NamedTuple):
    """How the report plays its episodes: the population's bank, the game under the test-time
    condition, the seed, argmax or sampled actions, the batch size."""

    bank: Any
    n_agents: int
    game: str
    kwargs: dict
    seed: int
    deterministic: bool
    max_batch: int


def _load_under_condition(folder: str, device: str, score_split: Optional[str], ablation: Optional[str],
                          partner_visible: Optional[bool], env_kwargs: Optional[dict], seed: int,
                          deterministic: bool, max_batch: int) -> tuple[Any, "_Play"]:
    """The run's manifest and how to play its agents under the test-time condition (checked to fit)."""
    manifest, models, bank = load_population(folder, device=device)
    game = game_name(manifest.env_id)
    kwargs = ev.condition_kwargs(game, {**manifest.env_kwargs, **(env_kwargs or {})}, score_split, ablation,
                                 partner_visible)
    check_population_fits(models, manifest, game, kwargs, folder)
    return manifest, _Play(bank, manifest.n_agents, game, kwargs, seed, deterministic, max_batch)


def _speakers(decode_agents: Optional[int], n: int) -> Optional[np.ndarray]:
    """The first ``decode_agents`` speakers to decode (``None``: all)."""
    if decode_agents is None:
        return None
    if int(decode_agents) < 1:
        raise ValueError(f"decode_agents must be >= 1 or None, got {decode_agents}")
    return np.arange(min(int(decode_agents), n))


def _announce(phases: Phases, expected: dict, n: int, n_episodes: int, n_speakers: int, per_speaker: int,
              n_splits: int) -> None:
    """One line up front: what will run and about how long each phase takes."""
    phases.say(f"{n} agents, {n * n} ordered pairs x {n_episodes} episodes"
               + (f", decoding {n_speakers} speakers x {per_speaker} episodes x {n_splits} splits"
                  if n_speakers else "")
               + f": about {format_seconds(sum(expected.values()))} in all ("
               + ", ".join(f"{k} {format_seconds(v)}" for k, v in expected.items()) + ")")


def _pair_matrix(phases: Phases, expected: dict, play: "_Play", n_episodes: int) -> tuple[Any, dict]:
    """Every ordered pair on the same ``n_episodes`` episodes (messages recorded), and its time."""
    n = play.n_agents
    phases.start("pair matrix", f"({n * n * n_episodes} episodes)", expected["pair matrix"])
    pm = ev.pair_matrix(play.bank, n, play.game, play.kwargs, n_episodes=n_episodes, seed=play.seed, score_split=None,
                        deterministic=play.deterministic, record=("messages",),
                        max_batch=play.max_batch, progress=phases.bar(n * n * n_episodes, "ep"))
    return pm, {"pair_matrix_s": phases.end()}


def _report_head(folder: str, manifest: Any, play: "_Play", pm: Any) -> dict:
    """The run, its condition and the pair matrix: the report's first keys."""
    game, kwargs, seed, deterministic = play.game, play.kwargs, play.seed, play.deterministic
    return {
        "run": os.path.abspath(os.fspath(folder)),
        "env_id": manifest.env_id, "game": game, "n_agents": manifest.n_agents, "regime": manifest.regime,
        "network": manifest.network, "network_edges": manifest.network_edges,
        "steps_per_agent": manifest.steps_per_agent,
        "condition": {"score_split": kwargs.get("score_split"), "message_ablation": kwargs.get("message_ablation"),
                      "partner_visible": kwargs.get("partner_visible", False)},
        "game_kwargs": kwargs, "seed": seed, "deterministic": deterministic,
        "pair_matrix": pm.to_dict(),
    }


def _social_distance(report: dict, manifest: Any, pm: Any) -> np.ndarray:
    """Shortest-path distances of the social network, and SR by distance into ``report["social"]``."""
    from sb3_foraging.analysis import social

    n = manifest.n_agents
    dist = social.shortest_path_lengths(n, manifest.network_edges)
    report["social"] = {"distance": dist, "sr_by_distance": social.by_distance_stats(pm.sr, dist) if n > 1 else {}}
    return dist


def _language(report: dict, phases: Phases, expected: dict, pm: Any, dist: np.ndarray,
              references: Optional[Sequence[int]], n_topsim: int) -> dict:
    """LS (via reference partners) and topsim / PosDis / BosDis from the pair matrix's messages."""
    from sb3_foraging.analysis import social

    phases.start("language (LS, topsim)", "", expected.get("language (LS, topsim)"))
    ls = ev.ls_report(pm, references=references)
    topsim = ev.topsim_report(pm, n_topsim=n_topsim, references=references)
    phases.end()
    report["language"] = {"ls_matrix": ls["ls"], "population_ls": ls["population_ls"],
                          "ls_silent_share": ls["silent_share"], "references": ls["references"],
                          "reference_rule": "mean over references r not in {i, j} (all r when N < 3)",
                          "topsim": topsim}
    if pm.n_agents > 1:
        report["social"]["ls_by_distance"] = social.by_distance_stats(ls["ls"], dist)
    return {"ls": ls, "topsim": topsim}


def _decoding(report: dict, phases: Phases, expected: dict, rate: float, play: "_Play", speakers: Optional[np.ndarray],
              n_train: int, n_test: int, decoding_seeds: Sequence[int], n_jobs: int, tsne_per_agent: int,
              memory_at: Optional[Any] = None) -> dict:
    """Each speaker's extra episodes (``rate``: pair-matrix episodes per second, for the estimate),
    the decoders fitted on them, and the t-SNE inputs."""
    n_speakers = play.n_agents if speakers is None else speakers.size
    n_decode = n_speakers * (n_train + n_test)
    phases.start("decoding episodes", f"({n_speakers} speakers x {n_train + n_test})", n_decode / rate)
    datasets = ev.decoding_datasets(play.bank, play.n_agents, play.game, play.kwargs, n_episodes=n_train + n_test,
                                    seed=play.seed, speakers=speakers, deterministic=play.deterministic,
                                    episode_offset=10 ** 7, max_batch=play.max_batch,
                                    progress=phases.bar(n_decode, "ep"), memory_at=memory_at)
    phases.start("decoding fits", f"({n_speakers} speakers x {len(decoding_seeds)} splits, "
                 f"{max(1, min(int(n_jobs), n_speakers))} at a time)", expected["decoding fits"])
    decoded = ev.decoding_report(datasets, n_train=n_train, n_test=n_test, seeds=decoding_seeds,
                                 n_jobs=n_jobs, progress=phases.bar(n_speakers, "speaker"))
    phases.end()
    if memory_at is not None:
        decoded["memory_at"] = memory_at  # where the "memory" source's LSTM states were read
    report["decoding"] = decoded
    return {"decoding": decoded, "tsne": ev.tsne_inputs(datasets, per_agent=tsne_per_agent, seed=play.seed)}


def _rendezvous(pm: Any) -> dict:
    """TemporalG: where and when the agents first stand within Chebyshev 1 (cross-play pairs when N > 1),
    and the outcomes by the gap between the two spawn steps (``by_spawn_gap``)."""
    from sb3_foraging.analysis.metrics import outcomes_by_group
    from sb3_foraging.analysis.plots import rendezvous_counts

    cross = np.flatnonzero(pm.agent_i != pm.agent_j) if pm.n_agents > 1 else None
    cells = ev.rendezvous_cells(pm.log, cross)
    steps = pm.log.rendezvous_step if cross is None else pm.log.rendezvous_step[cross]
    gap = np.abs(np.diff(pm.log.semantics["spawn_times"], axis=1)).reshape(-1)
    by_gap = outcomes_by_group(gap if cross is None else gap[cross],
                               pm.log.outcome if cross is None else pm.log.outcome[cross])
    return {"counts": rendezvous_counts(cells, pm.log.grid_size),
            "by_spawn_gap": by_gap,
            "met_share": float(np.mean(steps >= 0)),
            "mean_step": float(np.mean(steps[steps >= 0])) if (steps >= 0).any() else float("nan"),
            "episodes": "cross-play pairs" if cross is not None else "self-play",
            "cells": "both agents' cells at the first step within Chebyshev 1"}


#: upper edges of the score-gap groups of :func:`_score_gap` (scores lie in 2..250)
SCORE_GAP_EDGES = (10, 20, 40, 80, 250)


def _score_gap(pm: Any) -> dict:
    """ScoreG: the outcomes by the gap between the two items' scores, in the groups
    :data:`SCORE_GAP_EDGES` (key: a group's upper edge; cross-play pairs when N > 1).

    Why: a population near its ceiling fails where the two scores are close, if its messages
    name the score coarsely; the share of wrong items by gap shows how fine they are."""
    from sb3_foraging.analysis.metrics import outcomes_by_group

    cross = np.flatnonzero(pm.agent_i != pm.agent_j) if pm.n_agents > 1 else slice(None)
    scores = np.asarray(pm.log.semantics["scores"], dtype=np.float64)[cross]
    gap = np.abs(scores[:, 0] - scores[:, 1])
    edges = np.asarray(SCORE_GAP_EDGES)
    group = edges[np.minimum(np.searchsorted(edges, gap, side="left"), edges.size - 1)]
    return {"by_score_gap": outcomes_by_group(group, np.asarray(pm.log.outcome)[cross]),
            "edges": list(SCORE_GAP_EDGES),
            "groups": "gap <= key, above the next lower key",
            "episodes": "cross-play pairs" if pm.n_agents > 1 else "self-play"}


def _curves(folder: str, out_dir: str) -> list:
    """``learning_curves.png`` of the run's training CSVs (none without them)."""
    from sb3_foraging.analysis.curves import write_run_curves

    curves_png = write_run_curves(folder, out_dir)
    return [curves_png] if curves_png else []


def larger_evaluation(path: str, n_episodes: int, language: bool, decoding: bool) -> str:
    """What the report at ``path`` has that an evaluation of ``n_episodes`` per pair (with or
    without language and decoding) would lose, in words; ``""`` when nothing (or no report)."""
    try:
        with open(path, encoding="utf-8") as handle:
            old = json.load(handle)
    except (OSError, ValueError):
        return ""
    kept = int((old.get("pair_matrix") or {}).get("n_episodes_per_pair") or 0)
    lost = []
    if kept > n_episodes:
        lost.append(f"{kept} episodes per pair (this one: {n_episodes})")
    if old.get("language") and not language:
        lost.append("the language metrics")
    if old.get("decoding") and not decoding:
        lost.append("decoding")
    return ", ".join(lost)


def _write_report(report: dict, plot_files: list, timing: dict, path: str) -> dict:
    """``report<tag>.json`` (plain JSON, atomically); the report returned carries its path."""
    from sb3_foraging.utils.io import atomic_write_text

    report["plots"] = [os.path.basename(p) for p in plot_files]
    report["timing"] = timing
    report = to_jsonable(report)
    atomic_write_text(path, json.dumps(report, indent=1) + "\n")
    report["report_path"] = path
    return report


def _plots(out_dir, tag, pm, lang, dist, report, tsne_data, seed, phases=None, expected=None) -> list:
    from sb3_foraging.analysis import plots

    phases = phases if phases is not None else Phases(enabled=False)
    expected = expected or {}
    phases.start("plots", "", expected.get("plots"))

    def name(base):
        return os.path.join(out_dir, f"{base}{tag}.png")

    files = [plots.plot_sr_matrix(pm.sr, name("sr_matrix"))]
    n = pm.n_agents
    ls = lang["ls"] if lang else None
    if ls is not None:
        files.append(plots.plot_ls_matrix(ls["ls"], name("ls_matrix")))
    if n > 1 and (dist > 0).any():
        files.append(plots.plot_vs_distance(pm.sr, dist, name("sr_vs_distance"), ylabel="SR"))
        if ls is not None:
            files.append(plots.plot_vs_distance(ls["ls"], dist, name("ls_vs_distance"), ylabel="LS"))
    if "decoding" in report and report["decoding"]["mean"]:
        mean = report["decoding"]["mean"]
        grouped = {attr: {"Integer Msg": mean[attr]["integer"], "Embedding": mean[attr]["embedding"]}
                   for attr in mean}
        n_spk = len(report["decoding"].get("speakers", [])) or n
        files.append(plots.plot_decoding(grouped, name("decoding"),
                                         title=f"Decoding accuracy (mean over {n_spk} speakers)"))
    if tsne_data is not None:
        from sb3_foraging.analysis.embedding import tsne_embed

        chains, lengths, ids = tsne_data
        if chains.shape[0] >= 2:
            phases.start("t-SNE", f"({chains.shape[0]} message chains)", expected.get("t-SNE"))
            points = tsne_embed(chains, seed=seed, lengths=lengths)
            files.append(plots.plot_tsne(points, ids, name("tsne")))
            phases.start("plots", "(the rest)")
    if "rendezvous" in report:
        files.append(plots.plot_rendezvous(np.asarray(report["rendezvous"]["counts"]), name("rendezvous")))
    return files

def summary_lines(report: dict) -> list[str]:
    """The headline numbers of a report (:func:`evaluate_run`) as printable lines."""
    out: list[str] = []
    pm = report["pair_matrix"]
    out.append(f"{report['env_id']}  N={report['n_agents']}  regime={report['regime']}  network={report['network']}  "
               f"condition={report['condition']}")
    out.append(f"Self-SR {_fmt(pm.get('self_sr'))}  Cross-SR {_fmt(pm.get('cross_sr'))}  IC {_fmt(pm.get('ic'))}  "
               f"mean length (success) {_fmt(pm['episodes']['all'].get('mean_length_success'))}")
    episodes = pm["episodes"]["all"]
    outcomes = episodes["outcomes"]
    # the words of the training lines (success/wrong/timeout); report.json keeps the paper's keys
    out.append(f"outcomes: success {_fmt(outcomes['correct'])}  wrong {_fmt(outcomes['wrong'])}  "
               f"timeout (no pick-up) {_fmt(outcomes['no_pickup'])};  bumps/episode success "
               f"{_fmt(episodes.get('bumps_success'))} failure {_fmt(episodes.get('bumps_failure'))}")
    if "language" in report:
        lang = report["language"]
        line = f"population LS {_fmt(lang['population_ls'])}"
        if lang.get("topsim"):
            m = lang["topsim"]["mean"]
            line += f"  topsim {_fmt(m['topsim'])}  PosDis {_fmt(m['posdis'])}  BosDis {_fmt(m['bosdis'])}"
        out.append(line)
    if "decoding" in report:
        for attr, by_src in report["decoding"]["mean"].items():
            out.append(f"decode {attr}: " + "  ".join(
                f"{src} {_fmt(r['accuracy_mean'])} (chance {_fmt(r['chance_majority'])})" for src, r in by_src.items()))
    by_gap = (report.get("rendezvous") or {}).get("by_spawn_gap")
    if by_gap:
        out.append("SR by spawn gap: " + "  ".join(f"{gap}: {_fmt(row['correct'])} ({row['episodes']})"
                                                  for gap, row in by_gap.items()))
    by_score = (report.get("score_gap") or {}).get("by_score_gap")
    if by_score:
        out.append("SR (wrong item) by score gap up to: " + "  ".join(
            f"{gap}: {_fmt(row['correct'])} ({_fmt(row['wrong'])}, {row['episodes']})" for gap, row in by_score.items()))
    out.append(f"wrote {report['report_path']}" + (f" and {len(report['plots'])} plots" if report["plots"] else ""))
    return out


def _fmt(x: Any) -> str:
    return "n/a" if x is None else f"{x:.3f}"
