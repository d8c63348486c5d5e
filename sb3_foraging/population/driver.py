"""``TurnDriver``: trains a population of RecurrentPPO agents in turns against frozen partners.

A *turn* (``driver.turn`` counts rounds over all agents): each agent in order gets fresh
snapshots — the :class:`PolicyBank` copies every agent's current weights, so its partners (and
its XP+SP self-snapshot) are as of the start of its turn, including what the agents before it
learned this round — then calls ``model.learn(turn_timesteps, reset_num_timesteps=False)`` on
its **own** env. Because SB3 keeps
``_last_obs``, ``_last_episode_starts`` and ``_last_lstm_states`` across ``learn`` calls with
``reset_num_timesteps=False``, and the env keeps its copies, seats, partners and partner LSTM
states, every agent's episodes simply continue where its previous turn stopped: no rollout is
cut or corrupted by the turn structure. ``learn`` collects whole rollouts, so a turn is rounded up
to whole rollouts (default: one rollout, ``n_steps * n_envs``).

Each agent learns on its seat's transitions (the env returns only the learner seat) and, when its
model has ``partner_experience=True``, also on the complete episodes its frozen snapshots played
in the other agents' envs since its last update (recorded by the envs, popped at its ``train()``:
the same weights, so on-policy; :mod:`sb3_foraging.population.experience`). Each agent has
its own logger set once (``set_logger``) so that ``learn`` does not rebuild writers every turn.
The learning-rate / clip schedules follow the agent's whole budget through
``ForagingRPPO.progress_total_timesteps``.

Ctrl-C (``KeyboardInterrupt``) saves the population to ``save_path`` before re-raising;
:meth:`save` writes ``agent_<i>.zip`` + ``population.yml`` atomically, with step counts intact
(:func:`sb3_foraging.population.experiment.build_driver` resumes such a folder).
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any, Iterable, Optional, Sequence

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import CSVOutputFormat, HumanOutputFormat, Logger, TensorBoardOutputFormat

from sb3_foraging.population.callbacks import PopulationSamplingCallback, RolloutTimingCallback
from sb3_foraging.population.experience import PartnerExperienceCallback, discard_partner_experience
from sb3_foraging.population.sampling import PartnerSampler
from sb3_foraging.population.turn_callbacks import TurnCallback, emit
from sb3_foraging.utils.io import atomic_save_model
from sb3_foraging.utils.run_folder import PopulationManifest, agent_filename

__all__ = ["PopulationCounters", "TurnDriver", "make_logger"]


def make_logger(
    csv_path: Optional[str] = None,
    tensorboard_dir: Optional[str] = None,
    stdout: bool = False,
) -> Logger:
    """An SB3 ``Logger`` writing a CSV file, a TensorBoard folder and/or stdout."""
    outputs = []
    folder = None
    if csv_path:
        os.makedirs(os.path.dirname(os.path.abspath(csv_path)), exist_ok=True)
        outputs.append(CSVOutputFormat(csv_path))
        folder = os.path.dirname(os.path.abspath(csv_path))
    if tensorboard_dir:
        os.makedirs(tensorboard_dir, exist_ok=True)
        outputs.append(TensorBoardOutputFormat(tensorboard_dir))
        folder = folder or tensorboard_dir
    if stdout:
        outputs.append(HumanOutputFormat(sys.stdout))
    return Logger(folder=folder, output_formats=outputs)


class PopulationCounters:
    """What every driver derives from its ``models`` and clock: step counters, the manifest written on save."""

    models: list

    @property
    def n_agents(self) -> int:
        return len(self.models)

    @property
    def steps_per_agent(self) -> list[int]:
        return [int(m.num_timesteps) for m in self.models]

    @property
    def min_steps(self) -> int:
        return min(self.steps_per_agent)

    @property
    def total_steps(self) -> int:
        """Learner env steps summed over the population."""
        return int(sum(self.steps_per_agent))

    def _run_turn_hooks(self, hook: str, *args) -> bool:
        """Call ``hook`` (``on_turn_end`` / ``on_agent_end``) of every turn callback, adding each
        call's seconds to ``callback_time[class name]`` (what evaluation, diagnostics and
        checkpoints cost beside training); False if any callback asks to stop."""
        times = self.callback_time
        keep_going = True
        for cb in self.turn_callbacks:
            fn = getattr(cb, hook, None)
            if fn is None:
                continue
            start = time.perf_counter()
            keep_going = (fn(self, *args) is not False) and keep_going
            name = type(cb).__name__
            times[name] = times.get(name, 0.0) + time.perf_counter() - start
        return keep_going

    def _init_clock(self, manifest: Any) -> None:
        """The wall clock starts from the seconds a resumed manifest had already spent."""
        self._wall_time_before = float(manifest.wall_time_s) if manifest is not None else 0.0
        self._wall_start: Optional[float] = None
        self._wall_accum = 0.0

    def _start_clock(self) -> None:
        self._wall_start = time.perf_counter()

    def _stop_clock(self) -> None:
        if self._wall_start is not None:
            self._wall_accum += time.perf_counter() - self._wall_start
            self._wall_start = None

    @property
    def wall_time(self) -> float:
        """Seconds spent in ``learn`` over this population's life (resumes included)."""
        running = time.perf_counter() - self._wall_start if self._wall_start is not None else 0.0
        return self._wall_time_before + self._wall_accum + running

    def _write_manifest(self, folder: str) -> None:
        """``population.yml`` with the counters as they stand (after the agents' zips)."""
        if self.manifest is not None:
            m = self.manifest
            m.steps_per_agent = self.steps_per_agent
            m.turns = self.turn
            m.total_timesteps_per_agent = self.total_timesteps_per_agent
            m.turn_timesteps = self.turn_timesteps
            m.wall_time_s = round(self.wall_time, 3)
            m.save(folder)


class TurnDriver(PopulationCounters):
    """Turn-based training of ``models`` (see module docstring).

    :param models: N ``ForagingRPPO`` (or any ``RecurrentPPO``) models, each built on its own
        ``PartnerVecEnv`` (possibly under ``VecMonitor``); agent ``i`` is population id ``i``.
    :param envs: the models' envs (default: ``model.get_env()``); a given env not yet attached is
        set with ``model.set_env``.
    :param bank: the :class:`PolicyBank` the envs' partners act through (attached to every env).
    :param samplers: one :class:`PartnerSampler` per agent, or one shared by all.
    :param turn_timesteps: env steps per agent per turn (default ``n_steps * n_envs``: one rollout).
    :param total_timesteps_per_agent: planned budget per agent (schedules anneal over it).
    :param callbacks: extra SB3 callbacks for every agent's ``learn`` (a list, or one list per agent).
    :param turn_callbacks: :class:`TurnCallback` objects called after every turn.
    :param save_path: folder the population is saved to on Ctrl-C (and by :meth:`save` without
        argument).
    :param manifest: the :class:`PopulationManifest` to write on save (step counts are filled in).
    :param loggers: one SB3 ``Logger`` per agent (default: a silent logger each, set once).
    :param logger: population-level logger (evaluation results), optional.
    """

    def __init__(
        self,
        models: Sequence[Any],
        envs: Optional[Sequence[Any]] = None,
        bank: Any = None,
        samplers: Any = None,
        turn_timesteps: Optional[int] = None,
        total_timesteps_per_agent: Optional[int] = None,
        callbacks: Any = None,
        turn_callbacks: Iterable[TurnCallback] = (),
        save_path: Optional[str] = None,
        manifest: Optional[PopulationManifest] = None,
        loggers: Optional[Sequence[Logger]] = None,
        logger: Optional[Logger] = None,
        verbose: int = 0,
    ) -> None:
        self.models = list(models)
        if not self.models:
            raise ValueError("models must hold at least one model")
        self.envs = self._attach_envs(envs)
        self.vec_envs = [env.unwrapped for env in self.envs]
        self.bank = self._attach_bank(bank)
        self.samplers = self._per_agent_samplers(samplers)
        self.turn_timesteps = self._turn_size(turn_timesteps)
        self.total_timesteps_per_agent = total_timesteps_per_agent
        self.sampling_callbacks = [PopulationSamplingCallback(s, i) for i, s in enumerate(self.samplers)]
        self.timing_callbacks = [RolloutTimingCallback() for _ in self.models]
        self._agent_callbacks = [
            CallbackList([sampling, timing, *extra])
            for sampling, timing, extra in zip(self.sampling_callbacks, self.timing_callbacks,
                                               self._per_agent_callbacks(callbacks), strict=True)
        ]
        self.turn_callbacks = list(turn_callbacks)
        self.save_path = save_path
        self.manifest = manifest
        self.verbose = verbose
        self.logger = logger
        self._set_loggers(loggers)
        #: partner-seat recorders (one per env) when any model trains on partner experience
        self.partner_recorders: list[Any] = self._record_partner_experience()
        self.turn = int(manifest.turns) if manifest is not None else 0
        self.learn_time = np.zeros(self.n_agents)
        self._init_clock(manifest)
        self.callback_time: dict[str, float] = {}  # seconds per turn-callback class, this process

    # ------------------------------------------------------------------ construction steps
    def _attach_envs(self, envs: Optional[Sequence[Any]]) -> list[Any]:
        """Each model's own env (default ``model.get_env()``; a given one is set with ``set_env``)."""
        if envs is None:
            envs = [m.get_env() for m in self.models]
        if len(envs) != self.n_agents:
            raise ValueError(f"got {len(envs)} envs for {self.n_agents} models")
        for model, env in zip(self.models, envs):
            if model.get_env() is not env:
                model.set_env(env)
        return list(envs)

    def _attach_bank(self, bank: Any) -> Any:
        """The one :class:`PolicyBank` every env's partners act through."""
        if bank is None:
            raise ValueError("bank is required: the PolicyBank the partners act through")
        for vec in self.vec_envs:
            if getattr(vec, "bank", None) is not bank:
                vec.set_bank(bank)
        return bank

    def _per_agent_samplers(self, samplers: Any) -> list[PartnerSampler]:
        """One :class:`PartnerSampler` per agent (one given is shared by all), each for N agents."""
        n = self.n_agents
        if samplers is None:
            raise ValueError("samplers is required: one PartnerSampler per agent or one shared")
        if isinstance(samplers, PartnerSampler) or not isinstance(samplers, (list, tuple)):
            samplers = [samplers] * n
        if len(samplers) != n:
            raise ValueError(f"got {len(samplers)} samplers for {n} models")
        for sampler in samplers:
            if sampler.n_agents != n:
                raise ValueError(f"sampler {sampler!r} is for {sampler.n_agents} agents, the population has {n}")
        return list(samplers)

    def _turn_size(self, turn_timesteps: Optional[int]) -> int:
        """Env steps per agent per turn (default: the longest rollout, ``n_steps * n_envs``)."""
        if turn_timesteps is None:
            turn_timesteps = max(m.n_steps * m.n_envs for m in self.models)
        if isinstance(turn_timesteps, bool) or int(turn_timesteps) != turn_timesteps or turn_timesteps < 1:
            raise ValueError(f"turn_timesteps={turn_timesteps!r} must be an integer >= 1")
        return int(turn_timesteps)

    def _per_agent_callbacks(self, callbacks: Any) -> list[list[BaseCallback]]:
        """The extra SB3 callbacks of each agent: none, one callback or one list for all, or one list each."""
        n = self.n_agents
        if callbacks is None:
            return [[] for _ in range(n)]
        if isinstance(callbacks, BaseCallback):
            return [[callbacks]] * n
        if callbacks and all(isinstance(c, (list, tuple)) for c in callbacks):
            if len(callbacks) != n:
                raise ValueError(f"got {len(callbacks)} callback lists for {n} models")
            return [list(c) for c in callbacks]
        return [list(callbacks)] * n

    def _set_loggers(self, loggers: Optional[Sequence[Logger]]) -> None:
        """One SB3 logger per agent, set once (default: a silent one, or the model's own custom logger)."""
        if loggers is None:
            loggers = [make_logger() if not getattr(m, "_custom_logger", False) else m.logger for m in self.models]
        if len(loggers) != self.n_agents:
            raise ValueError(f"got {len(loggers)} loggers for {self.n_agents} models")
        for model, agent_logger in zip(self.models, loggers):
            model.set_logger(agent_logger)

    def _record_partner_experience(self) -> list[Any]:
        """When any model trains on partner experience: every env records its partner seats, and
        each such model gets its rows handed down before each update."""
        if not any(getattr(m, "partner_experience", False) for m in self.models):
            return []
        recorders = [vec.record_partner_experience() for vec in self.vec_envs]
        for i, model in enumerate(self.models):
            if getattr(model, "partner_experience", False):
                self._agent_callbacks[i].callbacks.append(PartnerExperienceCallback(recorders, i))
        return recorders

    # ------------------------------------------------------------------ counters (PopulationCounters)

    @property
    def bank_device(self) -> Any:
        return getattr(self.bank, "device", "cpu")

    @property
    def rollout_time(self) -> np.ndarray:
        """Seconds per agent spent collecting rollouts (partner inference included)."""
        return np.array([c.rollout_time for c in self.timing_callbacks])

    @property
    def partner_time(self) -> np.ndarray:
        """Seconds per agent's env spent in partner inference."""
        return np.array([getattr(v, "partner_time", 0.0) for v in self.vec_envs])

    def timing(self) -> dict[str, float]:
        """Wall seconds summed over agents: ``learn``, ``rollout``, ``train``, ``partner``, ``game``."""
        learn, rollout = float(self.learn_time.sum()), float(self.rollout_time.sum())
        return {
            "learn": learn,
            "rollout": rollout,
            "train": learn - rollout,
            "partner": float(self.partner_time.sum()),
            "game": float(sum(getattr(v, "game_time", 0.0) for v in self.vec_envs)),
        }

    # ------------------------------------------------------------------ training
    def _set_progress_budget(self, total: int) -> None:
        for model in self.models:
            if hasattr(model, "progress_total_timesteps"):
                model.progress_total_timesteps = int(total)

    def learn(self, total_timesteps_per_agent: Optional[int] = None, max_turns: Optional[int] = None) -> "TurnDriver":
        """Train in turns until every agent has ``total_timesteps_per_agent`` steps.

        :param total_timesteps_per_agent: the budget (default: the constructor's).
        :param max_turns: stop after this many turns of this call (tests, benchmarks).
        """
        total = total_timesteps_per_agent or self.total_timesteps_per_agent
        if total is None or int(total) < 1:
            raise ValueError(f"total_timesteps_per_agent={total!r} must be an integer >= 1")
        self.total_timesteps_per_agent = int(total)
        self._set_progress_budget(self.total_timesteps_per_agent)
        for cb in self.turn_callbacks:
            cb.init_callback(self)
        self._start_clock()
        turns_here = 0
        try:
            while any(m.num_timesteps < self.total_timesteps_per_agent for m in self.models):
                if max_turns is not None and turns_here >= max_turns:
                    break
                for i, model in enumerate(self.models):
                    remaining = self.total_timesteps_per_agent - model.num_timesteps
                    if remaining <= 0:
                        continue
                    # each agent's turn starts from snapshots of everyone as they are now
                    # (including the agents that learned earlier in this round, and itself for SP)
                    self.bank.refresh(self.models)
                    start = time.perf_counter()
                    model.learn(
                        min(self.turn_timesteps, remaining),
                        callback=self._agent_callbacks[i],
                        reset_num_timesteps=False,
                        log_interval=1,
                    )
                    self.learn_time[i] += time.perf_counter() - start
                    if self.partner_recorders and not getattr(model, "partner_experience", False):
                        discard_partner_experience(self.partner_recorders, i)
                    self._run_turn_hooks("on_agent_end", i)
                self.turn += 1
                turns_here += 1
                if self.verbose >= 2:
                    emit(f"turn {self.turn}: steps per agent {self.steps_per_agent}")
                if not self._run_turn_hooks("on_turn_end"):
                    break
        except KeyboardInterrupt:
            self._stop_clock()
            if self.save_path:
                if self.verbose:
                    emit(f"Interrupted: saving the population to {self.save_path}")
                self.save(self.save_path)
            raise
        finally:
            self._stop_clock()
            for cb in self.turn_callbacks:
                cb.on_training_end(self)
        return self

    # ------------------------------------------------------------------ persistence
    def save(self, folder: Optional[str] = None) -> str:
        """Write ``agent_<i>.zip`` for every agent, then ``population.yml`` (all atomically)."""
        folder = folder or self.save_path
        if not folder:
            raise ValueError("save() needs a folder (none given and no save_path)")
        os.makedirs(folder, exist_ok=True)
        for i, model in enumerate(self.models):
            atomic_save_model(model, os.path.join(folder, agent_filename(i)))
        self._write_manifest(folder)
        return folder

    def close(self) -> None:
        """Close the agents' loggers and envs."""
        for model in self.models:
            try:
                model.logger.close()
            except Exception:  # pragma: no cover - best effort
                pass
        for env in self.envs:
            env.close()
        if self.logger is not None:
            self.logger.close()
