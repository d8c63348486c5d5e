"""The paper's experiments as named settings: parse a suite YAML, select runs by group / name / seed.

A setting is named as the paper names it, ``[game]-P[n]-[network]-[regime]`` (``ScoreG-P3-FC-XP``,
``ScoreG-P15-Ring-XP+SP``), optionally with a variant suffix (``ScoreG-P3-FC-XP-InvNoCom``). The
name fixes the game, the population size, the social network and the regime; everything else
(hyperparameter and game overrides, the budget, the evaluation) comes from the YAML entry on top
of the file's ``defaults``. A *run* is one setting with one seed.

The file (``sb3_foraging/suite/paper.yml`` is the paper's)::

    defaults:  {seeds: [0, 1, 2], budget: 6.0e6, eval_every: 200000, ...}
    games:     {ScoreG: ScoreG-v0, TemporalG: TemporalG-v0}     # game -> env id / YAML entry
    settings:
      ScoreG-P3-FC-XP:
        budget: 6.0e6                                 # env steps per agent
        hyperparams: {learning_rate: 5.0e-4}          # over the hyperparams/rppo.yml entry
        env_kwargs: {own_message: true}               # game kwargs
        conditions: [{message_ablation: zero}]        # extra test-time evaluations
        paper: {source: "Table 1", ls: [0.527, 0.036], cross_sr: [0.977, 0.007]}
    groups:    {table1: [ScoreG-P2-FC-XP, ...]}
"""

from __future__ import annotations

import copy
import os
import re
from dataclasses import dataclass, field
from typing import Any, Iterable, Optional, Sequence

import yaml

from sb3_foraging.population.turn_callbacks import CONFIRM_MARGIN, check_confirm_margin
from sb3_foraging.utils.io import load_yaml

__all__ = [
    "NETWORK_NAMES",
    "REGIME_NAMES",
    "RunSpec",
    "Setting",
    "Suite",
    "default_suite_file",
    "load_suite",
    "parse_setting_name",
]

#: the paper's network names -> ``population.networks`` names
NETWORK_NAMES = {"FC": "fc", "Ring": "ring", "Clq": "clq", "WS": "ws", "LRC": "lrc"}
#: the paper's regime names -> ``population.sampling`` names
REGIME_NAMES = {"XP": "xp", "XP+SP": "xpsp"}

_NAME = re.compile(
    r"^(?P<game>[A-Za-z]+)-P(?P<n>\d+)-(?P<network>[A-Za-z]+)-(?P<regime>XP\+SP|XP)(?:-(?P<variant>[A-Za-z0-9_.]+))?$"
)

#: keys a setting (or ``defaults``) may hold
SETTING_KEYS = {
    "seeds", "budget", "eval_every", "eval_episodes", "checkpoint_every", "stop_cross_sr", "confirm_episodes",
    "confirm_margin", "hyperparams", "env_kwargs", "eval_env_kwargs", "conf_entry", "rounds", "evaluation",
    "conditions", "paper", "description",
}
#: ``evaluation`` keys: arguments of :func:`sb3_foraging.analysis.report.evaluate_run`
EVALUATION_KEYS = {"n_episodes", "language", "decoding", "n_train", "n_test", "decoding_seeds", "tsne",
                   "plots", "n_topsim", "decode_agents", "score_split"}
#: ``conditions`` entries: test-time kwargs of :func:`~sb3_foraging.analysis.report.evaluate_run`
CONDITION_KEYS = {"score_split", "message_ablation", "partner_visible"}


def parse_setting_name(name: str, games: Optional[dict] = None) -> dict:
    """``"ScoreG-P15-Ring-XP+SP"`` -> ``{game, n_agents, network, regime, variant}`` (library names)."""
    match = _NAME.match(str(name))
    if not match:
        raise ValueError(f"setting name {name!r} is not [game]-P[n]-[network]-[regime][-variant], "
                         f"e.g. ScoreG-P3-FC-XP or ScoreG-P15-Ring-XP+SP")
    game, network = match["game"], match["network"]
    if games is not None and game not in games:
        raise ValueError(f"setting {name!r}: unknown game {game!r}; games: {sorted(games)}")
    if network not in NETWORK_NAMES:
        raise ValueError(f"setting {name!r}: unknown network {network!r}; networks: {sorted(NETWORK_NAMES)}")
    n = int(match["n"])
    if n < 1 or (n < 2 and network != "FC"):
        raise ValueError(f"setting {name!r}: population size P{n} is too small for network {network}")
    return {"game": game, "n_agents": n, "network": NETWORK_NAMES[network],
            "regime": REGIME_NAMES[match["regime"]], "variant": match["variant"]}


@dataclass(frozen=True)
class Setting:
    """One named experiment of the suite (the file's defaults already applied)."""

    name: str
    game: str
    env_id: str
    n_agents: int
    network: str
    regime: str
    variant: Optional[str]
    seeds: tuple
    budget: int  # env steps per agent
    eval_every: int
    eval_episodes: int
    checkpoint_every: int
    stop_cross_sr: Optional[float] = None
    #: episodes per ordered pair that confirm a reading at ``stop_cross_sr`` before the run stops
    #: (0: the reading alone decides; ``PopulationEvalCallback``)
    confirm_episodes: int = 1000
    #: how far under ``stop_cross_sr`` a reading is still confirmed (the curve's fixed episodes can
    #: read a population low for a whole run; ``PopulationEvalCallback``)
    confirm_margin: float = CONFIRM_MARGIN
    hyperparams: dict = field(default_factory=dict)
    env_kwargs: dict = field(default_factory=dict)
    #: game kwargs of the curve's evaluations over the training ones (e.g. another spawn rule)
    eval_env_kwargs: dict = field(default_factory=dict)
    conf_entry: Optional[str] = None
    rounds: str = "sequential"
    evaluation: dict = field(default_factory=dict)
    conditions: tuple = ()
    paper: dict = field(default_factory=dict)
    description: str = ""

    def as_dict(self) -> dict:
        """Plain data (for ``setting.yml`` in each run folder)."""
        return {k: (list(v) if isinstance(v, tuple) else copy.deepcopy(v)) for k, v in vars(self).items()}


@dataclass(frozen=True)
class RunSpec:
    """One run: a setting and a seed; its folder is ``<out>/runs/<setting>/seed<seed>``."""

    setting: Setting
    seed: int

    @property
    def key(self) -> tuple:
        return (self.setting.name, self.seed)

    def folder(self, out: str) -> str:
        return os.path.join(out, "runs", self.setting.name, f"seed{self.seed}")


@dataclass(frozen=True)
class Suite:
    """The settings and groups of a suite file."""

    path: str
    settings: dict  # name -> Setting, in file order
    groups: dict  # name -> tuple of setting names

    def select(self, groups: Sequence[str] = (), only: Sequence[str] = (),
               seeds: Optional[Sequence[int]] = None) -> list[RunSpec]:
        """The runs of the named groups and settings (all settings when neither is given), each
        with its own seeds or ``seeds``; in file order, without duplicates. An ``only`` item
        ``NAME:S[,S...]`` adds those seeds of that setting (``ScoreG-P3-FC-XP:2``); named that way
        only, the setting runs those seeds only."""
        names: list[str] = []
        own_seeds: dict[str, list[int]] = {}
        whole: set[str] = set()  # named without seeds (or by a group): all of their seeds
        for group in groups:
            if group not in self.groups:
                raise ValueError(f"unknown group {group!r}; groups: {sorted(self.groups)}")
            names.extend(self.groups[group])
            whole.update(self.groups[group])
        for item in only:
            name, colon, seed_text = item.partition(":")
            if name not in self.settings:
                raise ValueError(f"unknown setting {name!r} (not in {self.path}); settings: {sorted(self.settings)}")
            if colon:
                try:
                    own_seeds.setdefault(name, []).extend(int(s) for s in seed_text.split(","))
                except ValueError:
                    raise ValueError(f"bad seeds in {item!r}: write NAME:SEED or NAME:SEED,SEED") from None
            else:
                whole.add(name)
            names.append(name)
        if not groups and not only:
            names = list(self.settings)
            whole = set(names)
        wanted = set(names)
        runs = []
        for name, setting in self.settings.items():
            if name in wanted:
                chosen = [*((setting.seeds if seeds is None else seeds) if name in whole else ()),
                          *own_seeds.get(name, ())]
                for seed in dict.fromkeys(int(s) for s in chosen):
                    runs.append(RunSpec(setting, seed))
        return runs


def default_suite_file() -> str:
    """The paper's suite, shipped as package data."""
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper.yml")


def _check_condition_values(label: str, cond: dict) -> None:
    """A condition's values, checked when the suite loads (not at the end of a run of hours); a
    condition is an extra evaluation, so it may not be the default one (its report would replace
    the run's own ``report.json``)."""
    from sb3_foraging.analysis.evaluation import check_condition
    from sb3_foraging.analysis.report import condition_tag

    unset = sorted(key for key, value in cond.items() if value is None)
    if unset:
        raise ValueError(f"{label}: {unset[0]} is null; give a value or leave the key out")
    try:
        check_condition(cond.get("score_split", "test"), cond.get("message_ablation"), cond.get("partner_visible"))
    except ValueError as err:
        raise ValueError(f"{label}: {err}") from None
    if not condition_tag(cond.get("score_split", "test"), cond.get("message_ablation"), cond.get("partner_visible")):
        raise ValueError(f"{label}: this is the default evaluation (test scores, as trained), which every run "
                         f"has already; a condition must change something")


def _check_keys(where: str, data: dict, allowed: Iterable[str]) -> None:
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")


def _count(where: str, key: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, str):  # YAML 1.1 reads 8.0e6 (no sign in the exponent) as a string
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value < minimum or int(value) != value:
        raise ValueError(f"{where}: {key}={value!r} must be an integer >= {minimum}")
    return int(value)


def _make_setting(name: str, entry: dict, defaults: dict, games: dict, where: str) -> Setting:
    if entry is None:
        entry = {}
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: setting {name!r} must be a mapping, got {type(entry).__name__}")
    _check_keys(f"{where}: setting {name!r}", entry, SETTING_KEYS)
    parsed = parse_setting_name(name, games)
    merged = copy.deepcopy(defaults)
    for key, value in entry.items():  # dicts merge one level deep (hyperparams, env_kwargs, evaluation)
        if isinstance(value, dict) and isinstance(merged.get(key), dict) and key != "paper":
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = copy.deepcopy(value)
    label = f"{where}: setting {name!r}"
    seeds = merged.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds or any(isinstance(s, bool) or not isinstance(s, int) for s in seeds):
        raise ValueError(f"{label}: seeds={seeds!r} must be a non-empty list of integers")
    for key in ("hyperparams", "env_kwargs", "eval_env_kwargs", "evaluation", "paper"):
        if not isinstance(merged.get(key, {}), dict):
            raise ValueError(f"{label}: {key} must be a mapping, got {merged[key]!r}")
    _check_keys(f"{label} evaluation", merged.get("evaluation", {}), EVALUATION_KEYS)
    conditions = merged.get("conditions", []) or []
    if not isinstance(conditions, list):
        raise ValueError(f"{label}: conditions must be a list of mappings, got {conditions!r}")
    for cond in conditions:
        if not isinstance(cond, dict) or not cond:
            raise ValueError(f"{label}: condition {cond!r} must be a non-empty mapping")
        _check_keys(f"{label} condition {cond}", cond, CONDITION_KEYS)
        _check_condition_values(f"{label} condition {cond}", cond)
    stop = merged.get("stop_cross_sr")
    if stop is not None and (isinstance(stop, bool) or not isinstance(stop, (int, float)) or not 0 < stop <= 1):
        raise ValueError(f"{label}: stop_cross_sr={stop!r} must be a number in (0, 1] or null")
    try:
        margin = check_confirm_margin(merged.get("confirm_margin", CONFIRM_MARGIN))
    except ValueError as exc:
        raise ValueError(f"{label}: {exc}") from None
    rounds = merged.get("rounds", "sequential")
    if rounds not in ("sequential", "parallel"):
        raise ValueError(f"{label}: rounds={rounds!r} must be 'sequential' or 'parallel'")
    return Setting(
        name=name, game=parsed["game"], env_id=games[parsed["game"]], n_agents=parsed["n_agents"],
        network=parsed["network"], regime=parsed["regime"], variant=parsed["variant"], seeds=tuple(seeds),
        budget=_count(label, "budget", merged.get("budget")),
        eval_every=_count(label, "eval_every", merged.get("eval_every", 200_000)),
        eval_episodes=_count(label, "eval_episodes", merged.get("eval_episodes", 100)),
        checkpoint_every=_count(label, "checkpoint_every", merged.get("checkpoint_every", 500_000)),
        stop_cross_sr=None if stop is None else float(stop),
        confirm_episodes=_count(label, "confirm_episodes", merged.get("confirm_episodes", 1000), minimum=0),
        confirm_margin=margin, hyperparams=dict(merged.get("hyperparams", {})), env_kwargs=dict(merged.get("env_kwargs", {})),
        eval_env_kwargs=dict(merged.get("eval_env_kwargs", {})),
        conf_entry=merged.get("conf_entry"), rounds=rounds, evaluation=dict(merged.get("evaluation", {})),
        conditions=tuple(dict(c) for c in conditions), paper=dict(merged.get("paper", {})),
        description=str(merged.get("description", "")),
    )


def load_suite(path: Optional[str] = None) -> Suite:
    """Read and check a suite file (default: the paper's); errors name the file, setting and key."""
    path = os.fspath(path or default_suite_file())
    if not os.path.isfile(path):
        raise ValueError(f"suite file {path!r} does not exist")
    try:
        with open(path, encoding="utf-8") as handle:
            data = load_yaml(handle)
    except yaml.YAMLError as exc:
        raise ValueError(f"suite file {path!r} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"suite file {path!r} must be a mapping with 'settings' and 'groups'")
    _check_keys(f"suite file {path!r}", data, {"defaults", "games", "settings", "groups"})
    defaults = data.get("defaults") or {}
    if not isinstance(defaults, dict):
        raise ValueError(f"{path}: defaults must be a mapping")
    _check_keys(f"{path}: defaults", defaults, SETTING_KEYS - {"paper", "description"})
    games = data.get("games") or {"ScoreG": "ScoreG-v0", "TemporalG": "TemporalG-v0"}
    settings_data = data.get("settings")
    if not isinstance(settings_data, dict) or not settings_data:
        raise ValueError(f"{path}: 'settings' must map setting names to entries")
    settings = {name: _make_setting(str(name), entry, defaults, games, path) for name, entry in settings_data.items()}
    groups: dict = {}
    for group, names in (data.get("groups") or {}).items():
        if not isinstance(names, list):
            raise ValueError(f"{path}: group {group!r} must be a list of setting names")
        missing = [n for n in names if n not in settings]
        if missing:
            raise ValueError(f"{path}: group {group!r} names unknown setting(s) {missing}")
        groups[str(group)] = tuple(names)
    return Suite(path=path, settings=settings, groups=groups)
