"""One population training run as library code: what ``scripts/train.py`` does, callable.

``train.py`` only parses flags into an :class:`ExperimentConfig` and calls
:func:`run_experiment`; an Optuna objective (issue 5) calls the same function with a
trial's hyperparameters, a budget and a turn callback that reports to the trial
(:func:`make_train_fn`); benchmarks call :func:`build_driver` directly.

Run folder layout (``log_path``, zoo style ``logs/rppo/ScoreG-v0_<n>/``)::

    agent_<i>.zip            one per agent (plain RecurrentPPO.load works)
    population.yml           manifest (N, regime, network edges, seeds, steps per agent, ...)
    config.yml               resolved hyperparameters, usable again as ``-conf`` (entry = env id)
    args.yml                 the command-line arguments (written by train.py)
    agent_<i>.monitor.csv    VecMonitor episodes (r, l, t, is_success, outcome, bumps, partner, seat)
    agent_<i>.progress.csv   SB3 logger rows of each update
    population.progress.csv  population-level logger rows (eval/*, per-turn diag/*, curriculum/*)
    evaluations.csv          Cross-SR / Self-SR curve (with --eval-freq)
    final_evaluation.yml     the final evaluation on held-out test scores
    checkpoints/             population checkpoints (with --save-freq)

TensorBoard (``tensorboard_log``): ``<tensorboard_log>/<run name>/agent_<i>`` and ``/population``.

Per-turn language diagnostics (``diagnostics=True``, default; :mod:`.diagnostics`) go to every
agent's logger (``diag/*`` per rollout) and to the population logger (``diag/*`` per turn). A
T_max curriculum (``max_steps_schedule``, :mod:`.curriculum`) may be given as a config field or
as the top-level YAML / ``-params`` key ``max_steps_schedule``; the run's ``max_steps`` (manifest,
evaluations) is then the schedule's final value, and ``config.yml`` keeps the schedule.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from dataclasses import dataclass, field
from typing import Any, Iterable, Optional

import numpy as np

from sb3_foraging.analysis.evaluation import evaluate_population
from sb3_foraging.envs.registration import game_name
from sb3_foraging.population.curriculum import SCHEDULE_KEY, MaxStepsCurriculumCallback, parse_max_steps_schedule
from sb3_foraging.population.diagnostics import LanguageDiagnosticsCallback, PopulationDiagnosticsCallback
from sb3_foraging.population.driver import TurnDriver, make_logger
from sb3_foraging.utils.run_folder import PopulationManifest
from sb3_foraging.population.networks import NETWORKS, make_network
from sb3_foraging.population.sampling import REGIMES, PartnerSampler
from sb3_foraging.population.turn_callbacks import (
    PopulationCheckpointCallback,
    PopulationEvalCallback,
    PopulationProgressBarCallback,
    TurnCallback,
    emit,
)
from sb3_foraging.population.vec_env import MONITOR_KEYWORDS, PartnerVecEnv
from sb3_foraging.utils.hyperparams import (
    ResolvedHyperparams,
    load_hyperparams_file,
    resolve_hyperparams,
    select_entry,
)
from sb3_foraging.utils.io import atomic_write_yaml

__all__ = [
    "ALGOS",
    "ExperimentConfig",
    "ExperimentResult",
    "get_algo_class",
    "default_hyperparams_file",
    "load_entry",
    "make_population_env",
    "build_driver",
    "run_experiment",
    "make_train_fn",
]

#: ``--algo`` names; ``ppo_lstm`` is the zoo's name for RecurrentPPO.
ALGOS = {"rppo": "ForagingRPPO", "ppo_lstm": "ForagingRPPO"}


def get_algo_class(algo: str) -> type:
    """The algorithm class of an ``--algo`` name."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algo={algo!r}; valid algos: {sorted(ALGOS)}")
    from sb3_foraging import agents

    return getattr(agents, ALGOS[algo])


def default_hyperparams_file(algo: str = "rppo") -> str:
    """The packaged ``sb3_foraging/hyperparams/<algo>.yml`` (``ppo_lstm`` uses ``rppo.yml``).

    The repository's ``hyperparams/`` folder is the one place the defaults are edited; the
    package's ``hyperparams`` is a symlink to it, which setuptools materialises as package data
    in wheels and sdists, so an installed (non-editable) package finds its defaults too. A
    checkout whose symlink did not survive (e.g. ``core.symlinks=false``) falls back to the
    repository folder next to the package.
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
    """Everything a population run needs (``train.py`` flags map one to one).

    ``hyperparams`` is a YAML-level entry (``lin_`` strings, ``policy_kwargs`` string allowed),
    already merged with ``--hyperparams`` overrides. ``n_timesteps`` is per agent; ``None`` takes
    the entry's ``n_timesteps`` (or, when resuming, the saved budget). When resuming
    (``trained_agent``) an explicit ``n_timesteps`` means *additional* steps per agent, as in the zoo.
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

    def split_hyperparams(self) -> tuple[dict, Any]:
        """(hyperparameters without ``max_steps_schedule``, the parsed schedule or ``None``).

        The config field wins over the hyperparameters' key.
        """
        hyper = dict(self.hyperparams)
        in_entry = hyper.pop(SCHEDULE_KEY, None)
        spec = self.max_steps_schedule if self.max_steps_schedule is not None else in_entry
        return hyper, parse_max_steps_schedule(spec)

    def validate(self) -> "ExperimentConfig":
        game_name(self.env_id)
        get_algo_class(self.algo)
        if isinstance(self.population_size, bool) or int(self.population_size) != self.population_size \
                or self.population_size < 2:
            raise ValueError(f"population_size={self.population_size!r} must be an integer >= 2")
        if self.regime not in REGIMES:
            raise ValueError(f"unknown regime={self.regime!r}; valid regimes: {list(REGIMES)}")
        if self.network not in NETWORKS:
            raise ValueError(f"unknown network={self.network!r}; valid networks: {list(NETWORKS)}")
        if self.n_timesteps is not None and int(self.n_timesteps) < 1:
            raise ValueError(f"n_timesteps={self.n_timesteps!r} must be >= 1 (steps per agent)")
        if self.turn_timesteps is not None and int(self.turn_timesteps) < 1:
            raise ValueError(f"turn_timesteps={self.turn_timesteps!r} must be >= 1")
        if int(self.eval_episodes) < 1:
            raise ValueError(f"eval_episodes={self.eval_episodes!r} must be >= 1")
        if self.trained_agent is not None and not os.path.isdir(self.trained_agent):
            raise ValueError(f"trained_agent={self.trained_agent!r} is not a folder")
        if isinstance(self.diagnostics_samples, bool) or int(self.diagnostics_samples) != self.diagnostics_samples \
                or self.diagnostics_samples < 0:
            raise ValueError(f"diagnostics_samples={self.diagnostics_samples!r} must be an integer >= 0")
        hyper, schedule = self.split_hyperparams()
        resolved = resolve_hyperparams(hyper, get_algo_class(self.algo), where=self.hyperparams_source)
        from sb3_foraging.games import make_game

        manifest = PopulationManifest.load(self.trained_agent) if self.trained_agent is not None else None
        base_kwargs = manifest.env_kwargs if manifest is not None else resolved.env_kwargs
        env_kwargs = _with_schedule({**base_kwargs, **self.env_kwargs}, schedule)
        for value in (schedule.values if schedule is not None else (None,)):
            kwargs = env_kwargs if value is None else {**env_kwargs, "max_steps": value}
            game = make_game(game_name(self.env_id), num_envs=1, seed=0, **kwargs)
        if manifest is not None:  # a zip from another vocabulary (or other spaces) fails here, clearly
            from sb3_foraging.agents.algorithm import check_agent_spaces

            for name in manifest.agent_files:
                path = os.path.join(self.trained_agent, name)
                if not os.path.isfile(path):
                    raise ValueError(f"trained_agent={self.trained_agent!r} lacks {name}")
                check_agent_spaces(path, game.observation_space, game.action_space)
        return self


@dataclass
class ExperimentResult:
    """What :func:`run_experiment` returns."""

    driver: TurnDriver
    log_path: Optional[str]
    final_evaluation: Optional[dict]
    interrupted: bool
    hyperparams: ResolvedHyperparams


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


def _with_schedule(env_kwargs: dict, schedule: Any) -> dict:
    """``env_kwargs`` with ``max_steps`` = the schedule's final value (the evaluation T_max)."""
    if schedule is None:
        return dict(env_kwargs)
    given = env_kwargs.get("max_steps")
    if given is not None and given != schedule.final:
        raise ValueError(
            f"max_steps={given!r} conflicts with max_steps_schedule={str(schedule)!r}: evaluations use the "
            f"schedule's final T_max ({schedule.final}); drop max_steps or end the schedule at {given}"
        )
    return {**env_kwargs, "max_steps": schedule.final}


def _derived_seed(seed: int, *tags: int) -> int:
    return int(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, *tags]).generate_state(1)[0])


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


def build_driver(cfg: ExperimentConfig, extra_turn_callbacks: Iterable[TurnCallback] = ()) -> tuple[TurnDriver, ResolvedHyperparams]:
    """Build (or resume) the population, its envs, bank, samplers, loggers and turn callbacks."""
    from sb3_foraging.agents import PolicyBank

    cfg.validate()
    algo_class = get_algo_class(cfg.algo)
    hyper, schedule = cfg.split_hyperparams()
    resolved = resolve_hyperparams(hyper, algo_class, where=cfg.hyperparams_source)
    if schedule is not None:
        resolved.saved[SCHEDULE_KEY] = str(schedule)  # config.yml keeps it (a resume reads it back)
    env_kwargs = _with_schedule({**resolved.env_kwargs, **cfg.env_kwargs}, schedule)
    resume = PopulationManifest.load(cfg.trained_agent) if cfg.trained_agent else None
    if cfg.seed is None:  # a resumed run keeps its seed; a new one draws and records one
        cfg.seed = resume.seed if resume is not None and resume.seed is not None else int(np.random.randint(2**31 - 1))
    seed = int(cfg.seed)
    log_path = cfg.log_path
    if log_path:
        os.makedirs(log_path, exist_ok=True)

    if resume is not None:
        if resume.env_id != cfg.env_id:
            raise ValueError(f"trained population {cfg.trained_agent!r} was trained on {resume.env_id}, not {cfg.env_id}")
        n_agents, regime, network = resume.n_agents, resume.regime, resume.network
        edges = resume.edges
        env_kwargs = _with_schedule({**resume.env_kwargs, **cfg.env_kwargs}, schedule)
        done = max(resume.steps_per_agent)
        if cfg.n_timesteps is not None:
            total = done + int(cfg.n_timesteps)
        else:
            total = resume.total_timesteps_per_agent or resolved.n_timesteps
    else:
        n_agents, regime, network = int(cfg.population_size), cfg.regime, cfg.network
        network_seed = seed if cfg.network_seed is None else int(cfg.network_seed)
        edges = make_network(network, n_agents, seed=network_seed)
        total = cfg.n_timesteps if cfg.n_timesteps is not None else resolved.n_timesteps
    if total is None:
        raise ValueError(f"no training budget: pass n_timesteps or set n_timesteps in {cfg.hyperparams_source}")
    total = int(total)

    tb_root = None
    if cfg.tensorboard_log:
        run_name = os.path.basename(os.path.normpath(log_path)) if log_path else f"{cfg.env_id}_{seed}"
        tb_root = os.path.join(cfg.tensorboard_log, run_name)

    envs = []
    for i in range(n_agents):
        monitor = os.path.join(log_path, f"agent_{i}") if log_path else None
        envs.append(make_population_env(cfg.env_id, resolved.n_envs, _derived_seed(seed, 1, i), env_kwargs,
                                        monitor_file=monitor, learner_id=i))
    model_verbose = max(0, int(cfg.verbose) - 1)
    if resume is not None:
        models = TurnDriver.load_models(cfg.trained_agent, envs, algo_class=algo_class, device=cfg.device)
        for i, model in enumerate(models):
            model.verbose = model_verbose
            # SB3's load re-seeds torch and the env with the run's original seed, which would replay
            # the random streams of the run's start: re-key them from (seed, agent, turns) instead
            model.set_random_seed(_derived_seed(seed, 5, i, resume.turns))
    else:
        models = []
        for i in range(n_agents):
            models.append(algo_class(
                resolved.policy, envs[i], seed=seed + i, device=cfg.device, verbose=model_verbose,
                **copy.deepcopy(resolved.algo_kwargs),
            ))
    turn_seed = resume.turns if resume is not None else 0
    bank = PolicyBank(models, device=models[0].device, seed=_derived_seed(seed, 3, turn_seed))
    samplers = [PartnerSampler(n_agents, edges, regime, seed=np.random.SeedSequence([seed & 0xFFFFFFFF, 2, i, turn_seed]))
                for i in range(n_agents)]
    loggers = [
        make_logger(
            csv_path=os.path.join(log_path, f"agent_{i}.progress.csv") if log_path else None,
            tensorboard_dir=os.path.join(tb_root, f"agent_{i}") if tb_root else None,
            stdout=cfg.verbose >= 2,
        )
        for i in range(n_agents)
    ]
    population_logger = None  # population-level rows (evaluations, per-turn diagnostics of later callbacks)
    if log_path or tb_root:
        population_logger = make_logger(
            csv_path=os.path.join(log_path, "population.progress.csv") if log_path else None,
            tensorboard_dir=os.path.join(tb_root, "population") if tb_root else None,
        )

    turn_callbacks: list[TurnCallback] = []
    eval_seed = _derived_seed(seed, 4) if cfg.eval_seed is None else int(cfg.eval_seed)
    cfg.eval_seed = eval_seed
    if cfg.eval_freq and cfg.eval_freq > 0:
        turn_callbacks.append(PopulationEvalCallback(
            cfg.eval_freq, cfg.env_id, env_kwargs, cfg.eval_episodes, eval_seed, log_path=log_path,
            verbose=cfg.verbose,
        ))
    if cfg.save_freq and cfg.save_freq > 0:
        if not log_path:
            raise ValueError("save_freq needs a log_path to write checkpoints under")
        turn_callbacks.append(PopulationCheckpointCallback(cfg.save_freq, os.path.join(log_path, "checkpoints"),
                                                           verbose=cfg.verbose))
    agent_callbacks = None
    if cfg.diagnostics:
        diag = [LanguageDiagnosticsCallback(n_samples=cfg.diagnostics_samples, seed=_derived_seed(seed, 6, i))
                for i in range(n_agents)]
        agent_callbacks = [[cb] for cb in diag]
        print_freq = cfg.eval_freq if cfg.eval_freq and cfg.eval_freq > 0 and cfg.verbose else None
        turn_callbacks.append(PopulationDiagnosticsCallback(diag, print_freq=print_freq, verbose=cfg.verbose))
    if schedule is not None:  # after the diagnostics: its record is the T_max of the next turn's row
        turn_callbacks.append(MaxStepsCurriculumCallback(schedule, verbose=cfg.verbose))
    turn_callbacks.extend(extra_turn_callbacks)
    if cfg.progress:
        turn_callbacks.append(PopulationProgressBarCallback())

    manifest = PopulationManifest(
        n_agents=n_agents,
        regime=regime,
        network=network,
        network_edges=sorted(edges),
        env_id=cfg.env_id,
        seed=seed if resume is None else resume.seed,
        network_seed=(seed if cfg.network_seed is None else cfg.network_seed) if resume is None else resume.network_seed,
        env_kwargs=_json_safe(env_kwargs),
        algo=cfg.algo,
        n_envs=resolved.n_envs,
        n_steps=int(models[0].n_steps),
        steps_per_agent=[int(m.num_timesteps) for m in models],
        turns=resume.turns if resume is not None else 0,
        wall_time_s=resume.wall_time_s if resume is not None else 0.0,
    )
    turn = cfg.turn_timesteps or resolved.turn_timesteps
    driver = TurnDriver(
        models, envs, bank, samplers,
        turn_timesteps=turn,
        total_timesteps_per_agent=total,
        callbacks=agent_callbacks,
        turn_callbacks=turn_callbacks,
        save_path=log_path,
        manifest=manifest,
        loggers=loggers,
        logger=population_logger,
        verbose=cfg.verbose,
    )
    return driver, resolved


def run_experiment(
    cfg: ExperimentConfig,
    extra_turn_callbacks: Iterable[TurnCallback] = (),
    catch_interrupt: bool = True,
) -> ExperimentResult:
    """Build, train, save and evaluate a population (see module docstring).

    Ctrl-C saves the population (``interrupted=True`` in the result) when ``catch_interrupt``;
    otherwise the ``KeyboardInterrupt`` propagates after the save. Other exceptions (e.g.
    ``optuna.TrialPruned`` raised by a turn callback) propagate without a final evaluation.
    """
    driver, resolved = build_driver(cfg, extra_turn_callbacks)
    log_path = cfg.log_path
    if log_path:
        saved = dict(resolved.saved)
        saved["n_timesteps"] = driver.total_timesteps_per_agent  # the budget actually used (per agent)
        atomic_write_yaml(os.path.join(log_path, "config.yml"), {cfg.env_id: _json_safe(saved)})
    if cfg.verbose:
        emit(
            f"Training a population of {driver.n_agents} {cfg.algo} agents on {cfg.env_id} "
            f"({driver.manifest.regime}, {driver.manifest.network}, seed {cfg.seed}): "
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
        if cfg.verbose:
            emit("Training interrupted" + (f"; population saved to {log_path}" if log_path else ""))
    except BaseException:
        driver.close()
        raise
    if log_path and not interrupted:
        driver.save(log_path)
    final = None
    if cfg.final_eval and not interrupted:
        final = evaluate_population(driver.models, cfg.env_id, driver.manifest.env_kwargs, cfg.eval_episodes,
                                  cfg.eval_seed, device=str(driver.bank_device))
        if log_path:
            atomic_write_yaml(os.path.join(log_path, "final_evaluation.yml"), _json_safe({
                "steps_per_agent": driver.steps_per_agent, "score_split": "test", **final,
            }))
        if cfg.verbose:
            emit(
                f"Final evaluation ({cfg.eval_episodes} episodes per ordered pair"
                f"{', test scores' if 'score_split' in _game_defaults(cfg.env_id) else ''}): "
                f"Cross-SR {final['cross_sr']:.3f}, Self-SR {final['self_sr']:.3f}, IC {final['ic']:.3f}"
            )
    driver.close()
    return ExperimentResult(driver, log_path, final, interrupted, resolved)


# --------------------------------------------------------------------------- Optuna (issue 5)
class _ReporterCallback(TurnCallback):
    """Evaluates at the trial's evaluation points and reports to its ``TrialReporter``."""

    def __init__(self, reporter: Any, env_id: str, n_episodes: int, seed: int) -> None:
        self.reporter, self.env_id = reporter, env_id
        self.n_episodes, self.seed = n_episodes, seed

    def on_turn_end(self, driver: TurnDriver) -> bool:
        step, total = driver.min_steps, driver.total_timesteps_per_agent
        if self.reporter.due(step, total):
            result = evaluate_population(driver.models, self.env_id, driver.manifest.env_kwargs, self.n_episodes, self.seed,
                                       device=str(driver.bank_device))
            key = "cross_sr" if getattr(self.reporter, "objective", "cross_sr") == "cross_sr" else "mean_return"
            self.reporter.report(result[key], step, total)  # may raise optuna.TrialPruned
        return True


def make_train_fn(base: ExperimentConfig):
    """A ``TrainFn`` for :mod:`sb3_foraging.tuning`: one trial = one population run of ``base``.

    ``train_fn(hyperparams, reporter)`` trains with the trial's YAML-level hyperparameters (into
    ``reporter.log_dir`` when set), evaluates at ``reporter``'s evaluation points and returns the
    last reported value.
    """

    def train_fn(hyperparams: dict, reporter: Any) -> Optional[float]:
        cfg = dataclasses.replace(base, hyperparams=copy.deepcopy(dict(hyperparams)), log_path=reporter.log_dir,
                                  eval_freq=-1, save_freq=-1, progress=False, final_eval=False,
                                  env_kwargs=dict(base.env_kwargs))
        cfg.validate()
        eval_seed = base.eval_seed if base.eval_seed is not None else 0
        callback = _ReporterCallback(reporter, cfg.env_id, cfg.eval_episodes, eval_seed)
        run_experiment(cfg, extra_turn_callbacks=[callback], catch_interrupt=False)
        return reporter.last_value

    return train_fn
