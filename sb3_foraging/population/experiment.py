"""One population training run as library code: what ``scripts/train.py`` does, callable.

Three stages, as rl-zoo's ``ExperimentManager`` and CleanRL's resolve-at-the-top scripts:

1. :class:`ExperimentConfig`: what was asked (``train.py`` flags map one to one), never mutated;
2. :func:`make_plan` -> :class:`ExperimentPlan`: everything resolved **once** from the config
   (hyperparameters, env kwargs with the T_max schedule, the seed and its derived streams from
   :data:`~sb3_foraging.utils.seeding.SEED_STREAMS`, the resume manifest, network, budget), every
   check done (trial games of every T_max, saved zips against the env's spaces);
3. :func:`build_driver`: the plan's objects in named steps (:func:`make_envs`, :func:`new_models`
   or :func:`resumed_models`, :func:`make_partners`, :func:`make_loggers`,
   :func:`make_callbacks`, :func:`make_manifest`), the same steps for a new and a resumed run.

:func:`run_experiment` builds, trains, saves and evaluates; an Optuna objective calls it with a
trial's hyperparameters, a budget and a turn callback that reports to the trial
(:func:`make_train_fn`); benchmarks call :func:`build_driver` directly.

Run folder layout (``log_path``, zoo style ``logs/rppo/ScoreG-v0_<n>/``)::

    agent_<i>.zip            one per agent (plain RecurrentPPO.load works)
    population.yml           manifest (N, regime, network edges, seeds, steps per agent, ...)
    config.yml               resolved hyperparameters, usable again as ``-conf`` (entry = env id)
    args.yml                 the command-line arguments (written by train.py)
    agent_<i>.monitor.csv    VecMonitor episodes (r, l, t, is_success, outcome, bumps, partner, seat; --monitor)
    agent_<i>.progress.csv   SB3 logger rows of each update
    population.progress.csv  population-level logger rows (eval/*, per-turn diag/*, curriculum/*)
    evaluations.csv          Cross-SR / Self-SR curve (with --eval-freq)
    final_evaluation.yml     the final evaluation on held-out test scores
    checkpoints/             population checkpoints (with --save-freq)
    best/                    the best population by Cross-SR so far (with --eval-freq), swapped in whole

TensorBoard (``tensorboard_log``): ``<tensorboard_log>/<run name>/agent_<i>`` and ``/population``.

Per-turn language diagnostics (``diagnostics=True``, default; :mod:`.diagnostics`) go to every
agent's logger (``diag/*`` per rollout) and to the population logger (``diag/*`` per turn). A
T_max curriculum (``max_steps_schedule``, :mod:`.curriculum`) may be given as a config field or
as the top-level YAML / ``-params`` key ``max_steps_schedule``; the run's ``max_steps`` (manifest,
evaluations) is then the schedule's final value, and ``config.yml`` keeps the schedule. A
communication-range curriculum (TemporalG) is the key ``comm_range_schedule``, alike.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import warnings
from dataclasses import dataclass, field
from typing import Any, Iterable, Optional, Sequence, Union

import numpy as np

from sb3_foraging.analysis.evaluation import evaluate_population
from sb3_foraging.envs.registration import game_name
from sb3_foraging.population.curriculum import (
    SCHEDULE_KEY,
    SCHEDULE_KEYS,
    GameCurriculumCallback,
    MaxStepsCurriculumCallback,
    parse_schedule,
)
from sb3_foraging.population.diagnostics import (
    LanguageDiagnosticsCallback,
    PopulationDiagnosticsCallback,
    format_compact,
)
from sb3_foraging.population.driver import TurnDriver, make_logger
from sb3_foraging.population.networks import NETWORKS, make_network
from sb3_foraging.population.sampling import REGIMES, PartnerSampler
from sb3_foraging.population.turn_callbacks import (
    PopulationCheckpointCallback,
    PopulationEvalCallback,
    PopulationProgressBarCallback,
    TurnCallback,
    emit,
    format_number,
)
from sb3_foraging.population.vec_env import MONITOR_KEYWORDS, PartnerVecEnv
from sb3_foraging.utils.hyperparams import (
    ALGOS,
    ResolvedHyperparams,
    changed_algo_kwargs,
    load_hyperparams_file,
    resolve_hyperparams,
    select_entry,
    shown_value,
)
from sb3_foraging.utils.io import atomic_write_yaml
from sb3_foraging.utils.machine import machine_description
from sb3_foraging.utils.run_folder import BEST_FOLDER, PopulationManifest, check_agent_zip
from sb3_foraging.utils.seeding import derived_seed, draw_seed, seed_sequence
from sb3_foraging.utils.signals import raise_if_stop_requested

__all__ = [
    "ALGOS",
    "ExperimentConfig",
    "ExperimentPlan",
    "ExperimentResult",
    "get_algo_class",
    "default_hyperparams_file",
    "load_entry",
    "make_plan",
    "make_population_env",
    "DRIVERS",
    "driver_class",
    "make_env",
    "make_envs",
    "new_model",
    "new_models",
    "resumed_model",
    "resumed_models",
    "make_partners",
    "make_agent_logger",
    "make_population_logger",
    "make_loggers",
    "make_callbacks",
    "make_manifest",
    "build_driver",
    "run_experiment",
    "final_evaluation",
    "make_train_fn",
]

#: ``rounds`` -> the driver's entry point (``module:attribute``, as gymnasium's env entry points):
#: the parallel driver lives on the floor above (it brings Ray) and is imported only when asked for,
#: so sequential training never imports Ray
DRIVERS = {
    "sequential": "sb3_foraging.population.driver:TurnDriver",
    "parallel": "sb3_foraging.distributed.rounds:ParallelRoundsDriver",
}


def driver_class(rounds: str) -> type:
    """The driver class of a ``rounds`` name (see :data:`DRIVERS`)."""
    if rounds not in DRIVERS:
        raise ValueError(f"unknown rounds={rounds!r}; valid: {list(DRIVERS)}")
    import importlib

    module, attribute = DRIVERS[rounds].split(":")
    return getattr(importlib.import_module(module), attribute)


def get_algo_class(algo: str) -> type:
    """The algorithm class of an ``--algo`` name."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algo={algo!r}; valid algos: {sorted(ALGOS)}")
    from sb3_foraging import agents

    return getattr(agents, ALGOS[algo])


def default_hyperparams_file(algo: str = "rppo") -> str:
    """The packaged ``sb3_foraging/hyperparams/<algo>.yml`` (``ppo_lstm`` uses ``rppo.yml``).

    The package's ``hyperparams/`` folder is the one place the defaults are edited, shipped as
    package data, so an installed (non-editable) package finds them; the repository's top-level
    ``hyperparams`` (where rl-zoo users look) is a link to it. The repository folder next to the
    package is the fallback of an unusual layout.
    """
    import sb3_foraging

    name = "rppo" if algo in ALGOS else algo
    package = os.path.dirname(os.path.abspath(sb3_foraging.__file__))
    packaged = os.path.join(package, "hyperparams", f"{name}.yml")
    if os.path.isfile(packaged):
        return packaged
    repository = os.path.join(os.path.dirname(package), "hyperparams", f"{name}.yml")
    return repository if os.path.isfile(repository) else packaged


def load_entry(env_id: str, conf_file: Optional[str] = None, entry: Optional[str] = None,
               algo: str = "rppo") -> tuple[dict, str]:
    """The YAML entry (unresolved) for ``env_id`` and a description of where it came from."""
    path = conf_file or default_hyperparams_file(algo)
    name = entry or env_id
    data = load_hyperparams_file(path)
    return select_entry(data, name, where=path), f"{path} [{name}]"


@dataclass
class ExperimentConfig:
    """Everything a population run needs (``train.py`` flags map one to one); the plan never changes it.

    ``hyperparams`` is a YAML-level entry (``lin_`` strings, ``policy_kwargs`` string allowed),
    already merged with ``--hyperparams`` overrides. ``n_timesteps`` is per agent; ``None`` takes
    the entry's ``n_timesteps`` (or, when resuming, the saved budget); the plan rounds it up to
    whole rollouts (``n_steps * n_envs``), the steps ``learn`` actually runs. When resuming
    (``trained_agent``) an explicit ``n_timesteps`` means *additional* steps per agent, as in the zoo,
    counted from the most-trained agent (0: the others catch up with it).
    ``seed=None``: a resumed run keeps its seed, a new one draws one (:attr:`ExperimentPlan.seed`).
    """

    env_id: str = "ScoreG-v0"
    algo: str = "rppo"
    hyperparams: dict = field(default_factory=dict)
    hyperparams_source: str = "hyperparameters"
    population_size: int = 3
    regime: str = "xp"
    network: str = "fc"
    network_seed: Optional[int] = None
    seed: Optional[int] = None
    n_timesteps: Optional[int] = None
    env_kwargs: dict = field(default_factory=dict)
    turn_timesteps: Optional[int] = None
    device: str = "auto"
    verbose: int = 1
    log_path: Optional[str] = None
    tensorboard_log: Optional[str] = None
    eval_freq: int = -1
    eval_episodes: int = 100
    eval_seed: Optional[int] = None
    save_freq: int = -1
    #: a tqdm bar over the population's env steps (train.py: on when stdout is a terminal, or -P)
    progress: bool = False
    final_eval: bool = True
    trained_agent: Optional[str] = None
    #: T_max curriculum (see :mod:`.curriculum`); ``None``: the hyperparameters' key, if any
    max_steps_schedule: Any = None
    #: per-turn language diagnostics (:mod:`.diagnostics`) and the rollout steps they re-evaluate
    diagnostics: bool = True
    diagnostics_samples: int = 256
    #: per-episode monitor CSVs (``agent_<i>.monitor.csv``, ~100 MB per agent in a full run); off by
    #: default: the per-rollout progress CSVs hold what the curves and reports need
    monitor: bool = False
    #: ``"sequential"``: agents take turns in one process (:class:`TurnDriver`); ``"parallel"``: synchronous
    #: rounds, one Ray actor per agent (:mod:`sb3_foraging.distributed.rounds`, needs ``ray``)
    rounds: str = "sequential"


@dataclass(frozen=True)
class ExperimentPlan:
    """Everything resolved once from an :class:`ExperimentConfig` (see :func:`make_plan`)."""

    config: ExperimentConfig
    algo_class: type
    #: the resolved hyperparameters; ``saved`` (``config.yml``) keeps the curricula's schedules
    hyperparams: ResolvedHyperparams
    #: game keyword (``max_steps``, ``comm_range``) -> its curriculum schedule
    schedules: dict
    #: the game kwargs of training and evaluation (a scheduled keyword: its schedule's final value)
    env_kwargs: dict
    #: the run's seed: given, the resumed run's, or drawn
    seed: int
    eval_seed: int
    #: the manifest of the population resumed from (``None``: a new population)
    resume: Optional[PopulationManifest]
    n_agents: int
    regime: str
    network: str
    edges: frozenset
    total_timesteps_per_agent: int
    turn_timesteps: Optional[int]

    @property
    def env_id(self) -> str:
        return self.config.env_id

    @property
    def log_path(self) -> Optional[str]:
        return self.config.log_path

    @property
    def turns_done(self) -> int:
        """Turns the resumed population had trained (0 for a new one): keys the per-turn streams."""
        return self.resume.turns if self.resume is not None else 0

    @property
    def tensorboard_root(self) -> Optional[str]:
        """``<tensorboard_log>/<run folder name>`` (or ``<env id>_<seed>`` without a log path)."""
        cfg = self.config
        if not cfg.tensorboard_log:
            return None
        run_name = os.path.basename(os.path.normpath(cfg.log_path)) if cfg.log_path else f"{cfg.env_id}_{self.seed}"
        return os.path.join(cfg.tensorboard_log, run_name)


@dataclass
class ExperimentResult:
    """What :func:`run_experiment` returns."""

    driver: TurnDriver
    log_path: Optional[str]
    final_evaluation: Optional[dict]
    interrupted: bool
    hyperparams: ResolvedHyperparams
    plan: Optional[ExperimentPlan] = None


def make_population_env(
    env_id: str,
    n_envs: int,
    seed: Optional[int],
    env_kwargs: Optional[dict] = None,
    monitor_file: Optional[str] = None,
    learner_id: Optional[int] = None,
):
    """``VecMonitor(PartnerVecEnv(...))`` for one agent (monitor CSV when ``monitor_file``)."""
    from stable_baselines3.common.vec_env import VecMonitor

    vec = PartnerVecEnv(env_id, num_envs=n_envs, seed=seed, learner_id=learner_id, **(env_kwargs or {}))
    return VecMonitor(vec, filename=monitor_file, info_keywords=MONITOR_KEYWORDS)


def _game_defaults(env_id: str) -> dict:
    from sb3_foraging.games import GAMES

    return dict(getattr(GAMES[game_name(env_id)], "DEFAULTS", {}))


def _with_schedules(env_kwargs: dict, schedules: dict) -> dict:
    """``env_kwargs`` with every scheduled keyword at its schedule's final value (what evaluations use)."""
    out = dict(env_kwargs)
    keys = {knob: key for key, knob in SCHEDULE_KEYS.items()}
    for knob, schedule in schedules.items():
        given = env_kwargs.get(knob)
        if given is not None and given != schedule.final:
            raise ValueError(
                f"{knob}={given!r} conflicts with {keys[knob]}={str(schedule)!r}: evaluations use the "
                f"schedule's final value ({schedule.final}); drop {knob} or end the schedule at {given}"
            )
        out[knob] = schedule.final
    return out


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _is_count(value: Any, minimum: int) -> bool:
    return not isinstance(value, bool) and int(value) == value and value >= minimum


# --------------------------------------------------------------------------- the plan
def _check_fields(cfg: ExperimentConfig) -> None:
    game_name(cfg.env_id)
    get_algo_class(cfg.algo)
    if not _is_count(cfg.population_size, 2):
        raise ValueError(f"population_size={cfg.population_size!r} must be an integer >= 2")
    if cfg.regime not in REGIMES:
        raise ValueError(f"unknown regime={cfg.regime!r}; valid regimes: {list(REGIMES)}")
    if cfg.network not in NETWORKS:
        raise ValueError(f"unknown network={cfg.network!r}; valid networks: {list(NETWORKS)}")
    least = 0 if cfg.trained_agent else 1  # resuming, 0 more steps: the others catch up with the most-trained agent
    if cfg.n_timesteps is not None and int(cfg.n_timesteps) < least:
        raise ValueError(f"n_timesteps={cfg.n_timesteps!r} must be >= {least} (steps per agent)")
    if cfg.turn_timesteps is not None and int(cfg.turn_timesteps) < 1:
        raise ValueError(f"turn_timesteps={cfg.turn_timesteps!r} must be >= 1")
    if int(cfg.eval_episodes) < 1:
        raise ValueError(f"eval_episodes={cfg.eval_episodes!r} must be >= 1")
    if cfg.trained_agent is not None and not os.path.isdir(cfg.trained_agent):
        raise ValueError(f"trained_agent={cfg.trained_agent!r} is not a folder")
    if (cfg.trained_agent is not None and cfg.log_path and os.path.isdir(cfg.log_path)
            and os.path.samefile(cfg.trained_agent, cfg.log_path)):
        # the new run's loggers would start its progress and monitor CSVs afresh over the saved run's
        raise ValueError(f"log_path={cfg.log_path!r} is the trained_agent folder; continue into a new folder "
                         "(the saved run's progress and monitor logs would be overwritten)")
    if not _is_count(cfg.diagnostics_samples, 0):
        raise ValueError(f"diagnostics_samples={cfg.diagnostics_samples!r} must be an integer >= 0")
    if cfg.save_freq and cfg.save_freq > 0 and not cfg.log_path:
        raise ValueError("save_freq needs a log_path to write checkpoints under")
    if cfg.rounds not in DRIVERS:
        raise ValueError(f"unknown rounds={cfg.rounds!r}; valid: {list(DRIVERS)}")


def _split_schedules(cfg: ExperimentConfig) -> tuple[dict, dict]:
    """(hyperparameters without the schedule keys, {game keyword: schedule}); the config field
    ``max_steps_schedule`` wins over the key."""
    hyper = dict(cfg.hyperparams)
    schedules = {}
    for key, knob in SCHEDULE_KEYS.items():
        spec = hyper.pop(key, None)
        if key == SCHEDULE_KEY and cfg.max_steps_schedule is not None:
            spec = cfg.max_steps_schedule
        schedule = parse_schedule(spec, key)
        if schedule is not None:
            schedules[knob] = schedule
    return hyper, schedules


def _check_games(cfg: ExperimentConfig, env_kwargs: dict, schedules: dict,
                 resume: Optional[PopulationManifest], algo_class: type, resolved: ResolvedHyperparams) -> None:
    """Build a game for every scheduled value the run will use (a keyword the game lacks fails
    here); check the resumed zips (or, for a new population, the policy) against its spaces."""
    from sb3_foraging.games import make_game

    variants = [dict(env_kwargs)] + [{**env_kwargs, knob: value} for knob, schedule in schedules.items()
                                     for value in schedule.values]
    for kwargs in variants:
        game = make_game(game_name(cfg.env_id), num_envs=1, seed=0, **kwargs)
    if resume is not None:  # a zip from another vocabulary (or other spaces) fails here, clearly
        from sb3_foraging.agents.algorithm import check_agent_spaces

        for name in resume.agent_files:
            path = os.path.join(cfg.trained_agent, name)
            if not os.path.isfile(path):
                raise ValueError(f"trained_agent={cfg.trained_agent!r} lacks {name}")
            check_agent_spaces(check_agent_zip(cfg.trained_agent, name), game.observation_space, game.action_space)
    else:
        _check_policy(algo_class, resolved, game)


def _check_policy(algo_class: type, resolved: ResolvedHyperparams, game: Any) -> None:
    """Build the policy once on the game's spaces, so that bad ``policy_kwargs`` (an unknown
    keyword, a wrong value) are a ``ValueError`` before a run folder or an env exists."""
    policy = resolved.policy
    policy_class = algo_class.policy_aliases.get(policy, policy) if isinstance(policy, str) else policy
    if isinstance(policy_class, str):
        raise ValueError(f"unknown policy={policy!r}; valid policies: {sorted(algo_class.policy_aliases)}")
    kwargs = dict(resolved.algo_kwargs.get("policy_kwargs") or {})
    try:
        policy_class(game.observation_space, game.action_space, lambda _: 1e-3, **kwargs)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"policy_kwargs={kwargs!r} do not build a {policy_class.__name__}: {exc}") from None


def _rollout_size(algo_class: type, resolved: ResolvedHyperparams) -> int:
    """Env steps of one rollout of one agent (``n_steps * n_envs``): what ``learn`` collects at once."""
    import inspect

    n_steps = resolved.algo_kwargs.get("n_steps")
    if n_steps is None:  # the algorithm's default, from the first class in the MRO that names it
        for klass in algo_class.__mro__:
            parameter = inspect.signature(klass.__init__).parameters.get("n_steps")
            if parameter is not None and parameter.default is not inspect.Parameter.empty:
                n_steps = parameter.default
                break
        else:
            raise ValueError(f"{algo_class.__name__} has no default n_steps: set n_steps in the hyperparameters")
    return int(n_steps) * int(resolved.n_envs)


def _parallel_rounds_config(cfg: ExperimentConfig, turn_timesteps: Optional[int], rollout: int) -> ExperimentConfig:
    """``cfg`` as parallel rounds run it. A round is one rollout per agent (another turn length is
    refused before any actor starts), and the Ray actors ask for CPUs only (Ray hides the GPUs
    from them), so the whole run, the driver's evaluation included, is on the CPU. Its folders are
    made absolute: the actors read and write them from their own processes (on a cluster, every
    node must see them: a shared file system)."""
    if turn_timesteps is not None and int(turn_timesteps) != rollout:
        raise ValueError(f"turn_timesteps={turn_timesteps!r}: a parallel round is one rollout per agent "
                         f"(n_steps * n_envs = {rollout}); leave turn_timesteps unset with rounds='parallel'")
    if str(cfg.device) not in ("auto", "cpu"):
        warnings.warn(f"device={cfg.device!r}: parallel rounds train on CPU actors, so the run uses the CPU "
                      "(rounds='sequential' trains on a GPU)", stacklevel=3)
    absolute = {name: os.path.abspath(getattr(cfg, name)) for name in ("log_path", "trained_agent", "tensorboard_log")
                if getattr(cfg, name)}  # the actors' working folder is not the driver's (on a cluster: another node)
    return dataclasses.replace(cfg, device="cpu", **absolute)


def _whole_rollouts(total: int, steps: Sequence[int], rollout: int) -> int:
    """``total`` rounded up so that every agent's ``total - steps`` is whole rollouts: the budget
    that will run (``learn`` always finishes the rollout it started), so that what is recorded is
    what ran. A population stopped inside a rollout can hold agents whose steps differ by less than
    a rollout; then no budget is whole for all, and ``total`` stays as asked (each agent ends within
    one rollout past it), since rounding to the agent ahead would take the others a rollout over."""
    behind = [int(s) for s in steps if int(s) < total]
    if not behind or len({s % rollout for s in behind}) > 1:
        return int(total)
    return int(behind[0] + -(-(int(total) - behind[0]) // rollout) * rollout)


def make_plan(cfg: ExperimentConfig) -> ExperimentPlan:
    """Resolve and check everything of ``cfg`` once (``cfg`` is not changed); raises ``ValueError``."""
    _check_fields(cfg)
    algo_class = get_algo_class(cfg.algo)
    hyper, schedules = _split_schedules(cfg)
    resolved = resolve_hyperparams(hyper, algo_class, where=cfg.hyperparams_source)
    for key, knob in SCHEDULE_KEYS.items():
        if knob in schedules:
            resolved.saved[key] = str(schedules[knob])  # config.yml keeps it (a resume reads it back)
    resume = PopulationManifest.load(cfg.trained_agent) if cfg.trained_agent is not None else None
    if resume is not None and resume.env_id != cfg.env_id:
        raise ValueError(f"trained population {cfg.trained_agent!r} was trained on {resume.env_id}, not {cfg.env_id}")
    base_kwargs = resume.env_kwargs if resume is not None else resolved.env_kwargs
    env_kwargs = _with_schedules({**base_kwargs, **cfg.env_kwargs}, schedules)
    _check_games(cfg, env_kwargs, schedules, resume, algo_class, resolved)

    if cfg.seed is not None:
        seed = int(cfg.seed)
    elif resume is not None and resume.seed is not None:
        seed = int(resume.seed)
    else:
        seed = draw_seed()
    if resume is not None:
        n_agents, regime, network, edges = resume.n_agents, resume.regime, resume.network, resume.edges
        done = max(resume.steps_per_agent)
        total = done + int(cfg.n_timesteps) if cfg.n_timesteps is not None else (
            resume.total_timesteps_per_agent or resolved.n_timesteps)
    else:
        n_agents, regime, network = int(cfg.population_size), cfg.regime, cfg.network
        edges = make_network(network, n_agents, seed=seed if cfg.network_seed is None else int(cfg.network_seed))
        total = cfg.n_timesteps if cfg.n_timesteps is not None else resolved.n_timesteps
    if total is None:
        raise ValueError(f"no training budget: pass n_timesteps or set n_timesteps in {cfg.hyperparams_source}")
    rollout = _rollout_size(algo_class, resolved)
    total = _whole_rollouts(int(total), resume.steps_per_agent if resume is not None else [0], rollout)
    turn_timesteps = cfg.turn_timesteps or resolved.turn_timesteps
    if cfg.rounds == "parallel":
        cfg = _parallel_rounds_config(cfg, turn_timesteps, rollout)
    return ExperimentPlan(
        config=cfg, algo_class=algo_class, hyperparams=resolved, schedules=schedules, env_kwargs=env_kwargs,
        seed=seed, eval_seed=derived_seed(seed, "eval") if cfg.eval_seed is None else int(cfg.eval_seed),
        resume=resume, n_agents=n_agents, regime=regime, network=network, edges=frozenset(edges),
        total_timesteps_per_agent=int(total), turn_timesteps=turn_timesteps,
    )


def _as_plan(run: Union[ExperimentConfig, ExperimentPlan]) -> ExperimentPlan:
    return run if isinstance(run, ExperimentPlan) else make_plan(run)


# --------------------------------------------------------------------------- the build steps
def make_env(plan: ExperimentPlan, i: int):
    """Agent ``i``'s monitored :class:`PartnerVecEnv`, seeded from the ``env`` stream."""
    monitor = os.path.join(plan.log_path, f"agent_{i}") if plan.log_path and plan.config.monitor else None
    return make_population_env(plan.env_id, plan.hyperparams.n_envs, derived_seed(plan.seed, "env", i),
                               plan.env_kwargs, monitor_file=monitor, learner_id=i)


def make_envs(plan: ExperimentPlan) -> list:
    """One monitored :class:`PartnerVecEnv` per agent (:func:`make_env`)."""
    return [make_env(plan, i) for i in range(plan.n_agents)]


def _model_verbose(plan: ExperimentPlan) -> int:
    return max(0, int(plan.config.verbose) - 1)


def new_model(plan: ExperimentPlan, env: Any, i: int) -> Any:
    """Fresh agent ``i`` with the plan's hyperparameters, seeded ``seed + i``."""
    return plan.algo_class(plan.hyperparams.policy, env, seed=plan.seed + i, device=plan.config.device,
                           verbose=_model_verbose(plan), **copy.deepcopy(plan.hyperparams.algo_kwargs))


def new_models(plan: ExperimentPlan, envs: list) -> list:
    """Fresh agents (:func:`new_model`), agent ``i`` on ``envs[i]``."""
    return [new_model(plan, env, i) for i, env in enumerate(envs)]


def resumed_model(plan: ExperimentPlan, env: Any, i: int) -> Any:
    """The resumed population's agent ``i`` on ``env``, its random streams re-keyed from ``resume``.

    SB3's ``load`` re-seeds torch and the env with the run's original seed, which would replay
    the random streams of the run's start; they are re-keyed from (seed, agent, turns) instead.
    """
    path = os.path.join(plan.config.trained_agent, plan.resume.agent_files[i])
    model = plan.algo_class.load(path, env=env, device=plan.config.device)
    algo_kwargs = plan.hyperparams.algo_kwargs
    changed = changed_algo_kwargs(model, algo_kwargs)
    if changed:  # the hyperparameters asked for now win over the saved ones, as in rl-zoo
        warnings.warn("a continued agent takes the hyperparameters asked for now: " + ", ".join(
            f"{key}={shown_value(value)} (saved: {shown_value(getattr(model, key))})" for key, value in sorted(changed.items())),
            stacklevel=2)
        model = plan.algo_class.load(path, env=env, device=plan.config.device, **copy.deepcopy(changed))
    saved_policy_kwargs = getattr(model, "policy_kwargs", None)
    if "policy_kwargs" in algo_kwargs and saved_policy_kwargs is not None and algo_kwargs["policy_kwargs"] != saved_policy_kwargs:
        warnings.warn(f"policy_kwargs={algo_kwargs['policy_kwargs']!r} differ from the saved "
                      f"{saved_policy_kwargs!r}: a continued agent keeps the policy it was built with", stacklevel=2)
    model.verbose = _model_verbose(plan)
    model.set_random_seed(derived_seed(plan.seed, "resume", i, plan.turns_done))
    if hasattr(model, "_set_message_mix"):  # set_parameters restored the saved mixture; the snapshot
        model._set_message_mix()  # the partners play before the first update must hold the one it trains with
    return model


def resumed_models(plan: ExperimentPlan, envs: list) -> list:
    """The resumed population's agents (:func:`resumed_model`), agent ``i`` on ``envs[i]``."""
    return [resumed_model(plan, env, i) for i, env in enumerate(envs)]


def make_partners(plan: ExperimentPlan, models: list) -> tuple[Any, list]:
    """The :class:`PolicyBank` the partners act through and one :class:`PartnerSampler` per agent."""
    from sb3_foraging.agents import PolicyBank

    bank = PolicyBank(models, device=models[0].device, seed=derived_seed(plan.seed, "bank", plan.turns_done))
    samplers = [PartnerSampler(plan.n_agents, plan.edges, plan.regime,
                               seed=seed_sequence(plan.seed, "sampler", i, plan.turns_done))
                for i in range(plan.n_agents)]
    return bank, samplers


def make_agent_logger(plan: ExperimentPlan, i: int) -> Any:
    """Agent ``i``'s SB3 logger (``agent_<i>.progress.csv``, TensorBoard ``agent_<i>``)."""
    log_path, tb_root = plan.log_path, plan.tensorboard_root
    return make_logger(
        csv_path=os.path.join(log_path, f"agent_{i}.progress.csv") if log_path else None,
        tensorboard_dir=os.path.join(tb_root, f"agent_{i}") if tb_root else None,
        stdout=plan.config.verbose >= 2,
    )


def make_population_logger(plan: ExperimentPlan) -> Any:
    """The population's logger (``population.progress.csv``, TensorBoard ``population``), or ``None``."""
    log_path, tb_root = plan.log_path, plan.tensorboard_root
    if not (log_path or tb_root):
        return None
    return make_logger(
        csv_path=os.path.join(log_path, "population.progress.csv") if log_path else None,
        tensorboard_dir=os.path.join(tb_root, "population") if tb_root else None,
    )


def make_loggers(plan: ExperimentPlan) -> tuple[list, Any]:
    """One SB3 logger per agent (:func:`make_agent_logger`) and the population's (or ``None``)."""
    return [make_agent_logger(plan, i) for i in range(plan.n_agents)], make_population_logger(plan)


def make_callbacks(plan: ExperimentPlan, extra_turn_callbacks: Iterable[TurnCallback] = ()) -> tuple[Optional[list], list]:
    """(per-agent SB3 callback lists or ``None``, turn callbacks), in the order they run."""
    cfg = plan.config
    turn_callbacks: list[TurnCallback] = []
    agent_callbacks, population_diag = None, None
    if cfg.diagnostics:  # before the evaluation: its line carries the turn's language summary
        diag = [LanguageDiagnosticsCallback(n_samples=cfg.diagnostics_samples,
                                            seed=derived_seed(plan.seed, "diagnostics", i))
                for i in range(plan.n_agents)]
        agent_callbacks = [[cb] for cb in diag]
        population_diag = PopulationDiagnosticsCallback(diag, print_freq=None, verbose=cfg.verbose)
        turn_callbacks.append(population_diag)
    if cfg.eval_freq and cfg.eval_freq > 0:
        summary = None
        if population_diag is not None:
            def summary(d=population_diag):
                return format_compact(d.last, d.attribute_name) if d.last else None
        turn_callbacks.append(PopulationEvalCallback(
            cfg.eval_freq, cfg.env_id, plan.env_kwargs, cfg.eval_episodes, plan.eval_seed, log_path=cfg.log_path,
            verbose=cfg.verbose, summary=summary,
            best_model_save_path=os.path.join(cfg.log_path, BEST_FOLDER) if cfg.log_path else None,
        ))
    if cfg.save_freq and cfg.save_freq > 0:
        turn_callbacks.append(PopulationCheckpointCallback(cfg.save_freq, os.path.join(cfg.log_path, "checkpoints"),
                                                           verbose=cfg.verbose))
    for knob, schedule in plan.schedules.items():  # after the diagnostics: each records the next turn's value
        turn_callbacks.append(MaxStepsCurriculumCallback(schedule, verbose=cfg.verbose) if knob == "max_steps"
                              else GameCurriculumCallback(schedule, knob, verbose=cfg.verbose))
    turn_callbacks.extend(extra_turn_callbacks)
    if cfg.progress:
        turn_callbacks.append(PopulationProgressBarCallback())
    return agent_callbacks, turn_callbacks


def make_manifest(plan: ExperimentPlan, models: list) -> PopulationManifest:
    """The ``population.yml`` of the run (a resumed run keeps its recorded seeds, turns and wall time)."""
    cfg, resume = plan.config, plan.resume
    if resume is None:
        seed, network_seed, wall_time = plan.seed, plan.seed if cfg.network_seed is None else cfg.network_seed, 0.0
    else:
        seed, network_seed, wall_time = resume.seed, resume.network_seed, resume.wall_time_s
    return PopulationManifest(
        n_agents=plan.n_agents, regime=plan.regime, network=plan.network, network_edges=sorted(plan.edges),
        env_id=cfg.env_id, seed=seed, network_seed=network_seed, env_kwargs=_json_safe(plan.env_kwargs),
        algo=cfg.algo, n_envs=plan.hyperparams.n_envs, n_steps=int(models[0].n_steps),
        steps_per_agent=[int(m.num_timesteps) for m in models], turns=plan.turns_done, wall_time_s=wall_time,
        triggers=dict(resume.triggers) if resume is not None else {},
    )


def build_driver(run: Union[ExperimentConfig, ExperimentPlan],
                 extra_turn_callbacks: Iterable[TurnCallback] = ()) -> tuple[TurnDriver, ExperimentPlan]:
    """Build (or resume) the population of a plan (a config is planned first): ``(driver, plan)``.

    ``rounds="parallel"`` hands the plan to the parallel driver, whose actors run these same
    steps for their own agent (:meth:`~sb3_foraging.distributed.rounds.ParallelRoundsDriver.from_plan`).
    """
    plan = _as_plan(run)
    if plan.log_path:
        os.makedirs(plan.log_path, exist_ok=True)
    if plan.config.rounds != "sequential":
        return driver_class(plan.config.rounds).from_plan(plan, extra_turn_callbacks), plan
    envs = make_envs(plan)
    models = resumed_models(plan, envs) if plan.resume is not None else new_models(plan, envs)
    bank, samplers = make_partners(plan, models)
    loggers, population_logger = make_loggers(plan)
    agent_callbacks, turn_callbacks = make_callbacks(plan, extra_turn_callbacks)
    driver = TurnDriver(
        models, envs, bank, samplers,
        turn_timesteps=plan.turn_timesteps,
        total_timesteps_per_agent=plan.total_timesteps_per_agent,
        callbacks=agent_callbacks,
        turn_callbacks=turn_callbacks,
        save_path=plan.log_path,
        manifest=make_manifest(plan, models),
        loggers=loggers,
        logger=population_logger,
        verbose=plan.config.verbose,
    )
    return driver, plan


def run_experiment(
    run: Union[ExperimentConfig, ExperimentPlan],
    extra_turn_callbacks: Iterable[TurnCallback] = (),
    catch_interrupt: bool = True,
    record_args: Optional[dict] = None,
) -> ExperimentResult:
    """Build, train, save and evaluate a population (see module docstring).

    ``record_args`` (the command line's arguments) is written to ``<log_path>/args.yml`` with the
    plan's seed, as rl-zoo records its runs. Ctrl-C saves the population (``interrupted=True`` in the result) when ``catch_interrupt``;
    otherwise the ``KeyboardInterrupt`` propagates after the save. Other exceptions (e.g.
    ``optuna.TrialPruned`` raised by a turn callback) propagate without a final evaluation.
    """
    driver, plan = build_driver(run, extra_turn_callbacks)
    cfg, log_path = plan.config, plan.log_path
    if log_path and record_args is not None:
        atomic_write_yaml(os.path.join(log_path, "args.yml"), {**record_args, "seed": plan.seed})
    if log_path:
        saved = dict(plan.hyperparams.saved)
        saved["n_timesteps"] = driver.total_timesteps_per_agent  # the budget actually used (per agent)
        atomic_write_yaml(os.path.join(log_path, "config.yml"), {cfg.env_id: _json_safe(saved)})
    if cfg.verbose:
        emit(
            f"Training a population of {driver.n_agents} {cfg.algo} agents on {cfg.env_id} "
            f"({driver.manifest.regime}, {driver.manifest.network}, seed {plan.seed}): "
            f"{driver.total_timesteps_per_agent} steps per agent, turns of {driver.turn_timesteps} steps"
            + (f"; logs in {log_path}" if log_path else "")
        )
    interrupted = False
    try:
        driver.learn()
    except KeyboardInterrupt:
        interrupted = True
        if not catch_interrupt:
            driver.close()
            raise
        if cfg.verbose and getattr(driver, "actors_lost", False):
            emit("Training interrupted; the actors stopped under a round, so the population was not saved")
        elif cfg.verbose:
            emit("Training interrupted" + (f"; population saved to {log_path}" if log_path else ""))
    except BaseException:
        driver.close()
        raise
    if log_path and not interrupted:
        driver.save(log_path)
    final = final_evaluation(plan, driver) if cfg.final_eval and not interrupted else None
    driver.close()
    return ExperimentResult(driver, log_path, final, interrupted, plan.hyperparams, plan)


def final_evaluation(plan: ExperimentPlan, driver: TurnDriver) -> dict:
    """:func:`evaluate_population` of the trained population, written to ``final_evaluation.yml``."""
    cfg, log_path = plan.config, plan.log_path
    final = _periodic_result_now(plan, driver)
    if final is None:
        final = evaluate_population(driver.models, cfg.env_id, driver.manifest.env_kwargs, cfg.eval_episodes,
                                    plan.eval_seed, device=str(driver.bank_device))
    if log_path:
        atomic_write_yaml(os.path.join(log_path, "final_evaluation.yml"), _json_safe({
            "steps_per_agent": driver.steps_per_agent, "score_split": "test", **final,
        }))
    if cfg.verbose:
        emit(
            f"Final evaluation ({cfg.eval_episodes} episodes per ordered pair"
            f"{', test scores' if 'score_split' in _game_defaults(cfg.env_id) else ''}): "
            f"Cross-SR {final['cross_sr']:.3f}, Self-SR {final['self_sr']:.3f}, IC {format_number(final['ic'])}"
        )
    return final


def _periodic_result_now(plan: ExperimentPlan, driver: TurnDriver) -> Optional[dict]:
    """The periodic evaluation's result when it ran at the last step on the final evaluation's
    episodes (same game, episodes and seed; argmax actions): the same evaluation, not run twice."""
    for cb in getattr(driver, "turn_callbacks", ()):
        if (isinstance(cb, PopulationEvalCallback) and cb.last_result is not None and cb.history
                and cb.history[-1]["steps_per_agent"] == driver.min_steps and cb.deterministic
                and cb.env_id == plan.config.env_id and _json_safe(cb.env_kwargs) == _json_safe(driver.manifest.env_kwargs)
                and cb.n_episodes == plan.config.eval_episodes and cb.seed == plan.eval_seed):
            return dict(cb.last_result)
    return None


# --------------------------------------------------------------------------- Optuna
#: the scores a sweep's trials are evaluated on: choosing hyperparameters on the held-out test scores
#: that the final evaluations report would make those reports optimistic
TUNING_SCORE_SPLIT = "train"

class _ReporterCallback(TurnCallback):
    """Evaluates at the trial's evaluation points and reports to its ``TrialReporter``."""

    def __init__(self, reporter: Any, env_id: str, n_episodes: int, seed: int) -> None:
        self.reporter, self.env_id = reporter, env_id
        self.n_episodes, self.seed = n_episodes, seed

    def on_turn_end(self, driver: TurnDriver) -> bool:
        # a trial in another thread (--n-jobs > 1) stops here on Ctrl-C / SIGTERM, saving like the main one
        raise_if_stop_requested()
        step, total = driver.min_steps, driver.total_timesteps_per_agent
        if self.reporter.due(step, total):
            # the training scores (fresh episodes): the held-out test scores stay for the final evaluation
            result = evaluate_population(driver.models, self.env_id, driver.manifest.env_kwargs, self.n_episodes,
                                         self.seed, device=str(driver.bank_device), score_split=TUNING_SCORE_SPLIT)
            key = "cross_sr" if getattr(self.reporter, "objective", "cross_sr") == "cross_sr" else "mean_return"
            self.reporter.report(result[key], step, total)  # may raise optuna.TrialPruned
        return True


def make_train_fn(base: ExperimentConfig):
    """A ``TrainFn`` for :mod:`sb3_foraging.tuning`: one trial = one population run of ``base``.

    ``train_fn(hyperparams, reporter)`` trains with the trial's YAML-level hyperparameters (into
    ``reporter.log_dir`` when set), evaluates at ``reporter``'s evaluation points (on the
    evaluation episodes of ``base.eval_seed``, 0 when unset, the same for every trial) and
    returns the last reported value. A trial that goes on from a stopped one
    (``reporter.resume_from``) trains on from that folder's saved population to its budget.
    """

    def train_fn(hyperparams: dict, reporter: Any) -> Optional[float]:
        cfg = dataclasses.replace(base, hyperparams=copy.deepcopy(dict(hyperparams)), log_path=reporter.log_dir,
                                  eval_freq=-1, save_freq=-1, progress=False, final_eval=False,
                                  env_kwargs=dict(base.env_kwargs))
        if getattr(reporter, "resume_from", None):  # the saved budget, not n_timesteps more
            cfg = dataclasses.replace(cfg, trained_agent=reporter.resume_from, n_timesteps=None)
        plan = make_plan(cfg)
        if getattr(reporter, "trial", None) is not None:  # wall times and bf16 compare only on one kind of CPU
            reporter.trial.set_user_attr("machine", machine_description())
        eval_seed = base.eval_seed if base.eval_seed is not None else 0
        callback = _ReporterCallback(reporter, cfg.env_id, cfg.eval_episodes, eval_seed)
        run_experiment(plan, extra_turn_callbacks=[callback], catch_interrupt=False)
        return reporter.last_value

    train_fn.resumable = True  # the sweep queues a stopped trial to go on (tuning.objective)
    return train_fn
