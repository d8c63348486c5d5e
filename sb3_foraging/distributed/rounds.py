"""Parallel rounds: the agents of one population collect and update at once, one Ray actor each.

The paper updates both agents of a pair at the same time. A **round** here does that for the
whole population:

1. every agent's weights at the round start are its **snapshot**; each actor loads all N
   snapshots into its own :class:`~sb3_foraging.agents.PolicyBank` (its partners, and itself
   for XP+SP);
2. every actor collects one rollout on its own :class:`~sb3_foraging.population.vec_env.PartnerVecEnv`
   against those frozen snapshots (``model.learn`` of one rollout with its ``train()`` held
   back, so SB3's own loop, callbacks and logging run unchanged);
3. every actor pops, per partner id, the partner-seat rows its env recorded
   (:func:`~sb3_foraging.population.experience.gather_partner_experience`); Ray hands each
   owner the rows of every env, in agent order;
4. every actor updates at once on its own rollout and its partner-seat rows. Both are on-policy:
   every snapshot equals its owner's weights until this update;
5. the driver loads the new weights into its own copies of the models (so evaluation, turn
   callbacks and ``driver.models`` see current weights) and they are the next round's snapshots.

One actor per agent asks Ray for one CPU and runs torch on one thread, so N=3 uses both cores of
a two-core machine and N=15 spreads over 15 CPUs of a cluster (whose nodes share the run folder:
the actors write their agents' logs there and read a continued population's zips from it). Each actor builds its agent with
the same steps as a one-process run (:func:`~sb3_foraging.population.experiment.make_env`,
:func:`~sb3_foraging.population.experiment.new_model`, ...), from the plan's seeds; every actor
has its own process and so its own torch / NumPy generators, and the rows are merged in a fixed
order, so a seeded run gives the same zips every time (not the zips of sequential turns: the
order of updates differs).

:class:`ParallelRoundsDriver` has the interface of
:class:`~sb3_foraging.population.driver.TurnDriver` (``learn``, ``save``, ``close``, the
counters, ``models``, ``manifest``, ``logger``, ``turn_callbacks``): a round is a turn for every
turn callback. The zips are written by the actors (``save`` asks them for the bytes: their
optimizer and step counters are the real ones); the per-agent CSVs (monitor, progress) are
written by the actors too. A round is exactly one rollout per agent.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import time
from collections import deque
from typing import Any, Iterable, Optional, Sequence

import numpy as np
import ray
from stable_baselines3.common.callbacks import CallbackList

from ray.util.placement_group import placement_group, remove_placement_group
from ray.util.scheduling_strategies import PlacementGroupSchedulingStrategy

from sb3_foraging.distributed.cluster import init_ray
from sb3_foraging.population.callbacks import PopulationSamplingCallback, RolloutTimingCallback
from sb3_foraging.population.curriculum import SCHEDULE_KEYS
from sb3_foraging.population.driver import PopulationCounters
from sb3_foraging.population.experience import discard_partner_experience, gather_partner_experience
from sb3_foraging.population.experiment import (
    ExperimentPlan,
    make_agent_logger,
    make_callbacks,
    make_env,
    make_manifest,
    make_partners,
    make_population_logger,
    new_model,
    resumed_model,
)
from sb3_foraging.population.turn_callbacks import TurnCallback, emit
from sb3_foraging.utils.io import atomic_write_bytes
from sb3_foraging.utils.run_folder import PopulationManifest, agent_filename
from sb3_foraging.utils.signals import deferred_stop
from sb3_foraging.utils.seeding import derived_seed

__all__ = ["ActorsLostError", "AgentWorker", "ParallelRoundsDriver", "merge_partner_rows", "start_ray"]

#: attributes of an agent's SB3 callbacks that turn callbacks read (the language diagnostics:
#: ``PopulationDiagnosticsCallback`` averages ``last_turn``); copied back to the driver's copies
MIRRORED_CALLBACK_FIELDS = ("last_rollout", "last_turn", "time_s", "turn_time_s", "attribute_name", "game_name")
#: game settings a curriculum changes and the curves record, readable on ``driver.vec_envs[i].game``
GAME_SETTINGS = tuple(SCHEDULE_KEYS.values())


def start_ray(n_agents: int, cpus_per_agent: float = 1.0) -> bool:
    """Start Ray unless it runs (or join the cluster ``RAY_ADDRESS`` names); True when started here.

    A local Ray gets at least one logical CPU per agent: with more agents than cores the actors
    share the cores (every actor does its part of each round, so none waits unscheduled).
    """
    if ray.is_initialized():
        return False
    address = os.environ.get("RAY_ADDRESS") or None
    init_ray(address, None if address else max(os.cpu_count() or 1, math.ceil(n_agents * cpus_per_agent)))
    return True


#: seconds between the notes of :func:`reserve_cpus` while it waits for CPUs that other work holds
RESERVE_NOTE_S = 600.0


def reserve_cpus(n_agents: int, cpus_per_agent: float = 1.0, note_every_s: float = RESERVE_NOTE_S):
    """A placement group of one bundle per agent, waited for until Ray holds all of them at once:
    two populations started together never each hold part of what both need (their actors
    would wait on each other forever). PACK keeps a population on one node where it fits.

    More CPUs than the cluster has are a ``RuntimeError`` naming both counts at once; CPUs that
    other runs hold are waited for (a queued suite run starts when one ends), with a note every
    ``note_every_s``. A stop while waiting gives the request back."""
    needed, total = n_agents * cpus_per_agent, ray.cluster_resources().get("CPU", 0.0)
    if needed > total:
        raise RuntimeError(f"{n_agents} agents need {n_agents} x {cpus_per_agent:g} CPUs at once; the Ray "
                           f"cluster has {total:g} (add nodes, or use rounds='sequential')")
    group = placement_group([{"CPU": cpus_per_agent}] * n_agents, strategy="PACK")
    try:
        while True:
            try:
                ray.get(group.ready(), timeout=note_every_s)
                return group
            except ray.exceptions.GetTimeoutError:
                emit(f"waiting for {needed:g} CPUs at once (cluster: {total:g}, free now: "
                     f"{ray.available_resources().get('CPU', 0):g})")
    except BaseException:
        remove_placement_group(group)
        raise


def _concat(values: list) -> Any:
    first = values[0]
    if isinstance(first, dict):
        keys = list(first) + [k for v in values[1:] for k in v if k not in first]
        return {k: _concat([v[k] for v in values if k in v]) for k in keys}
    return np.concatenate(values)


def merge_partner_rows(parts: Sequence[Optional[dict]]) -> Optional[dict]:
    """One owner's partner rows from several envs (``parts[i]``: agent ``i``'s env, or ``None``).

    Concatenated in env order as :func:`gather_partner_experience` concatenates recorders; an
    entry only some parts hold (the cut fragments' bootstrap state) is concatenated over those
    parts, in the same order, so it stays aligned with the per-fragment flags. ``origin[:, 0]``
    names the env (agent) the rows came from.
    """
    present = [part for part in parts if part is not None]
    if not present:
        return None
    merged = _concat(present)  # new, writable arrays (what Ray hands over is read-only)
    if "origin" in merged:
        merged["origin"][:, 0] = np.repeat([i for i, p in enumerate(parts) if p is not None],
                                           [len(p["origin"]) for p in present])
    return merged


def _hold_update() -> None:
    """Stands in for ``train()`` while a round collects (the update runs after the exchange)."""


@contextlib.contextmanager
def _update_held_back(model: Any):
    """``model.learn`` of one rollout returns before its ``train()``: SB3's loop calls
    ``self.train()``, which the instance attribute shadows for the duration."""
    model.train = _hold_update
    try:
        yield model
    finally:
        del model.train


class AgentWorker:
    """One agent, its env and the round's snapshots of everyone, in a process of its own (a Ray actor).

    :param plan: the run's plan (the actor builds agent ``agent_id`` from it as a one-process run does).
    :param agent_id: the agent.
    :param callbacks: the agent's extra SB3 callbacks (the language diagnostics), as built by
        :func:`~sb3_foraging.population.experiment.make_callbacks` (pickled: fresh copies here).
    :param threads: torch threads (one per actor: the actor holds one CPU).
    """

    def __init__(self, plan: ExperimentPlan, agent_id: int, callbacks: Sequence[Any] = (), threads: int = 1) -> None:
        import torch as th

        th.set_num_threads(int(threads))
        i, n = int(agent_id), plan.n_agents
        self.agent_id, self.n_agents = i, n
        env = make_env(plan, i)
        self.model = resumed_model(plan, env, i) if plan.resume is not None else new_model(plan, env, i)
        self.model.set_logger(make_agent_logger(plan, i))
        # a bank of N copies of this architecture; every round loads the N snapshots into it
        self.bank, samplers = make_partners(plan, [self.model] * n)
        self.bank.seed(derived_seed(plan.seed, "bank", plan.turns_done, i))  # not the stream of the other actors
        self.vec_env = env.unwrapped
        self.vec_env.set_bank(self.bank)
        self.timing = RolloutTimingCallback()
        self.callbacks = list(callbacks)
        self.callback = CallbackList([PopulationSamplingCallback(samplers[i], i), self.timing, *self.callbacks])
        self.recorder = None
        self.owners = [False] * n
        self.learn_time = 0.0

    # ------------------------------------------------------------------ the round
    def begin(self, total_timesteps_per_agent: int, owners: Sequence[bool]) -> None:
        """Before a ``learn``: the budget the schedules follow, and which agents train on partner rows."""
        if hasattr(self.model, "progress_total_timesteps"):
            self.model.progress_total_timesteps = int(total_timesteps_per_agent)
        self.owners = [bool(o) for o in owners]
        if any(self.owners) and self.recorder is None:
            self.recorder = self.vec_env.record_partner_experience()

    def collect(self, snapshots: Sequence[tuple[dict, int]]) -> tuple:
        """Load the round's snapshots, collect one rollout against them; return each owner's partner rows.

        :param snapshots: per agent ``(policy state_dict, update counter)`` at the round start.
        :return: N entries, entry ``j`` the rows agent ``j``'s snapshot played here (or ``None``).
        """
        start = time.perf_counter()
        for slot, (state, version) in enumerate(snapshots):
            self.bank.policies[slot].load_state_dict(state)  # what PolicyBank.refresh does, from the wire
            self.bank.versions[slot] = int(version)
        rollout = int(self.model.n_steps * self.model.n_envs)
        with _update_held_back(self.model):
            self.model.learn(rollout, callback=self.callback, reset_num_timesteps=False, log_interval=1)
        parts = tuple(self._partner_rows(j) for j in range(self.n_agents))
        self.learn_time += time.perf_counter() - start
        return parts

    def _partner_rows(self, owner: int) -> Optional[dict]:
        if self.recorder is None:
            return None
        if not self.owners[owner]:
            discard_partner_experience([self.recorder], owner)
            return None
        return gather_partner_experience([self.recorder], owner, int(self.bank.versions[owner]))

    def update(self, *parts: Optional[dict]) -> dict:
        """The update on the own rollout and the partner rows of every env (``parts`` in agent order)."""
        start = time.perf_counter()
        if getattr(self.model, "partner_experience", False):
            self.model.set_partner_experience(merge_partner_rows(list(parts)))
        self.model.train()
        self.learn_time += time.perf_counter() - start
        return self.report()

    # ------------------------------------------------------------------ what the driver reads
    def report(self) -> dict:
        """Weights, counters, timers and the mirrored callback fields, for the driver's copy."""
        model = self.model
        return {
            "policy": model.policy.state_dict(),
            "num_timesteps": int(model.num_timesteps),
            "n_updates": int(model._n_updates),
            "partner_experience": bool(getattr(model, "partner_experience", False)),
            "partner_experience_rows": int(getattr(model, "partner_experience_rows", 0)),
            "ep_success": list(model.ep_success_buffer or ()),  # the success trigger of a schedule
            "callbacks": [{k: getattr(cb, k) for k in MIRRORED_CALLBACK_FIELDS if k in vars(cb)} for cb in self.callbacks],
            "learn_time": self.learn_time,
            "rollout_time": self.timing.rollout_time,
            "partner_time": float(getattr(self.vec_env, "partner_time", 0.0)),
            "game_time": float(getattr(self.vec_env, "game_time", 0.0)),
        }

    def save_bytes(self) -> bytes:
        """The agent's zip, in memory (the driver writes it where it saves the population); a stop
        arriving meanwhile waits for the zip (``torch.save`` would turn it into a RuntimeError)."""
        with deferred_stop():
            buffer = io.BytesIO()
            self.model.save(buffer)
            return buffer.getvalue()

    def snapshots(self) -> tuple[list, list]:
        """``(versions, state_dicts)`` the bank holds now: the last round's snapshots (tests)."""
        return self.bank.versions.tolist(), [p.state_dict() for p in self.bank.policies]

    def configure_game(self, **kwargs: Any) -> None:
        """``game.configure`` of this agent's env (the T_max curriculum)."""
        self.vec_env.game.configure(**kwargs)

    def game_settings(self) -> dict:
        """The game's configurable settings now (:data:`GAME_SETTINGS` that it has)."""
        game = self.vec_env.game
        return {name: getattr(game, name) for name in GAME_SETTINGS if hasattr(game, name)}

    def close(self) -> None:
        """Flush and close the agent's logger and env."""
        self.model.logger.close()
        self.model.get_env().close()


class _RemoteGame:
    """``vec_env.game`` as turn callbacks use it: ``configure`` runs in the actor, and the
    configurable settings (:data:`GAME_SETTINGS`) read as they were last set there."""

    def __init__(self, actor: Any, settings: Optional[dict] = None) -> None:
        self._actor = actor
        self._settings = dict(settings or {})

    def configure(self, **kwargs: Any) -> None:
        ray.get(self._actor.configure_game.remote(**kwargs))
        self._settings.update(kwargs)

    def __getattr__(self, name: str) -> Any:
        settings = self.__dict__.get("_settings", {})
        if name in settings:
            return settings[name]
        raise AttributeError(f"the remote game has no setting {name!r} here (known: {sorted(settings)})")


class _RemoteVecEnv:
    """What a :class:`~sb3_foraging.population.curriculum.GameCurriculumCallback` touches of
    ``driver.vec_envs[i]``: ``game.configure`` (and the curve's reading of ``game.max_steps``)."""

    def __init__(self, actor: Any, settings: Optional[dict] = None) -> None:
        self.game = _RemoteGame(actor, settings)


class ActorsLostError(RuntimeError):
    """The actors stopped (with a stop signal, or a killed worker): nothing consistent to save."""


class ParallelRoundsDriver(PopulationCounters):
    """Synchronous rounds on Ray actors with the :class:`TurnDriver` interface (see module docstring).

    Build it with :meth:`from_plan` (``build_driver`` does for ``rounds="parallel"``).

    :param actors: one :class:`AgentWorker` actor per agent.
    :param models: the driver's copies of the agents (loaded from the actors' zips); their weights
        and counters follow the actors after every round.
    :param agent_callbacks: per agent, the driver's copies of its SB3 callbacks (the fields in
        :data:`MIRRORED_CALLBACK_FIELDS` follow the actors' after every round).
    :param owns_ray: shut Ray down on :meth:`close` (it was started for this driver).
    """

    def __init__(
        self,
        actors: Sequence[Any],
        models: Sequence[Any],
        agent_callbacks: Optional[Sequence[Sequence[Any]]] = None,
        turn_callbacks: Iterable[TurnCallback] = (),
        total_timesteps_per_agent: Optional[int] = None,
        save_path: Optional[str] = None,
        manifest: Optional[PopulationManifest] = None,
        logger: Any = None,
        verbose: int = 0,
        owns_ray: bool = False,
        placement_group: Any = None,
    ) -> None:
        self.actors = list(actors)
        self.placement_group = placement_group
        self.models = list(models)
        n = len(self.models)
        if len(self.actors) != n or n < 2:
            raise ValueError(f"got {len(self.actors)} actors for {n} models (a population has at least 2)")
        self.agent_callbacks = [list(c) for c in agent_callbacks] if agent_callbacks else [[] for _ in range(n)]
        self.turn_callbacks = list(turn_callbacks)
        self.total_timesteps_per_agent = total_timesteps_per_agent
        self.save_path = save_path
        self.manifest = manifest
        self.logger = logger
        self.verbose = verbose
        self.owns_ray = owns_ray
        self.vec_envs = [_RemoteVecEnv(a, s) for a, s in zip(self.actors, ray.get([a.game_settings.remote()
                                                                                    for a in self.actors]))]
        self.turn = int(manifest.turns) if manifest is not None else 0
        self._reports: list[dict] = ray.get([a.report.remote() for a in self.actors])
        self.owners = [r["partner_experience"] for r in self._reports]
        self._init_clock(manifest)
        self.callback_time: dict[str, float] = {}  # seconds per turn-callback class, this process
        self._pending: Optional[list] = None
        self._closed = False
        #: the actors stopped under a round (a stop signal reached them, or a worker died)
        self.actors_lost = False

    @classmethod
    def from_plan(cls, plan: ExperimentPlan, extra_turn_callbacks: Iterable[TurnCallback] = (),
                  cpus_per_agent: float = 1.0) -> "ParallelRoundsDriver":
        """Start one actor per agent (each builds its agent from the plan) and the driver's copies."""
        if plan.config.rounds != "parallel":
            raise ValueError(f"the plan has rounds={plan.config.rounds!r}; make it with rounds='parallel' "
                             "(make_plan checks what parallel rounds need)")
        owns_ray = start_ray(plan.n_agents, cpus_per_agent)
        group, actors = None, []
        try:
            agent_callbacks, turn_callbacks = make_callbacks(plan, extra_turn_callbacks)
            agent_callbacks = agent_callbacks or [[] for _ in range(plan.n_agents)]
            group = reserve_cpus(plan.n_agents, cpus_per_agent)
            worker = ray.remote(AgentWorker)
            actors = [worker.options(num_cpus=cpus_per_agent, scheduling_strategy=PlacementGroupSchedulingStrategy(
                group, placement_group_bundle_index=i)).remote(plan, i, agent_callbacks[i]) for i in range(plan.n_agents)]
            zips = ray.get([a.save_bytes.remote() for a in actors])
            models = [plan.algo_class.load(io.BytesIO(z), device=plan.config.device) for z in zips]
            return cls(actors, models, agent_callbacks, turn_callbacks,
                       total_timesteps_per_agent=plan.total_timesteps_per_agent, save_path=plan.log_path,
                       manifest=make_manifest(plan, models), logger=make_population_logger(plan),
                       verbose=plan.config.verbose, owns_ray=owns_ray, placement_group=group)
        except BaseException:  # nothing of a half-built driver is left running (actors, CPUs, Ray)
            _best_effort(*(lambda a=a: ray.kill(a) for a in actors))
            if group is not None:
                _best_effort(lambda: remove_placement_group(group))
            if owns_ray:
                ray.shutdown()
            raise

    # ------------------------------------------------------------------ counters (PopulationCounters)

    @property
    def turn_timesteps(self) -> int:
        """Env steps per agent per round: one rollout."""
        return int(self.models[0].n_steps * self.models[0].n_envs)

    @property
    def bank_device(self) -> Any:
        return self.models[0].device

    def _per_agent(self, key: str) -> np.ndarray:
        return np.array([r[key] for r in self._reports], dtype=np.float64)

    @property
    def learn_time(self) -> np.ndarray:
        return self._per_agent("learn_time")

    @property
    def rollout_time(self) -> np.ndarray:
        return self._per_agent("rollout_time")

    @property
    def partner_time(self) -> np.ndarray:
        return self._per_agent("partner_time")

    def timing(self) -> dict[str, float]:
        """Actor seconds summed over agents (as :meth:`TurnDriver.timing`; in parallel they exceed the wall time)."""
        learn, rollout = float(self.learn_time.sum()), float(self.rollout_time.sum())
        return {"learn": learn, "rollout": rollout, "train": learn - rollout,
                "partner": float(self.partner_time.sum()), "game": float(self._per_agent("game_time").sum())}

    # ------------------------------------------------------------------ training
    def learn(self, total_timesteps_per_agent: Optional[int] = None,
              max_turns: Optional[int] = None) -> "ParallelRoundsDriver":
        """Train in rounds until every agent has ``total_timesteps_per_agent`` steps.

        :param max_turns: stop after this many rounds of this call (tests, benchmarks).
        """
        total = total_timesteps_per_agent or self.total_timesteps_per_agent
        if total is None or int(total) < 1:
            raise ValueError(f"total_timesteps_per_agent={total!r} must be an integer >= 1")
        self.total_timesteps_per_agent = int(total)
        ray.get([a.begin.remote(self.total_timesteps_per_agent, self.owners) for a in self.actors])
        for cb in self.turn_callbacks:
            cb.init_callback(self)
        self._start_clock()
        rounds_here = 0
        try:
            while any(s < self.total_timesteps_per_agent for s in self.steps_per_agent):
                if max_turns is not None and rounds_here >= max_turns:
                    break
                self._start_round()
                self._finish_round()
                rounds_here += 1
                if self.verbose >= 2:
                    emit(f"round {self.turn}: steps per agent {self.steps_per_agent}")
                for i in range(self.n_agents):
                    self._run_turn_hooks("on_agent_end", i)
                if not self._run_turn_hooks("on_turn_end"):
                    break
        except KeyboardInterrupt:
            self._stop_clock()
            self._save_on_interrupt()
            raise
        finally:
            self._stop_clock()
            for cb in self.turn_callbacks:
                cb.on_training_end(self)
        return self

    def _start_round(self) -> None:
        """Submit the round: every active agent collects, then updates on the rows of every env.

        Nothing passes through the driver but references: Ray hands actor ``j`` entry ``j`` of
        every collector's result as soon as all have collected.
        """
        n, total = self.n_agents, self.total_timesteps_per_agent
        active = [i for i, steps in enumerate(self.steps_per_agent) if steps < total]
        with deferred_stop():  # submitted whole and recorded as pending, or not at all
            snapshots = ray.put([(r["policy"], r["n_updates"]) for r in self._reports])  # the round start
            collected = {i: self.actors[i].collect.options(num_returns=n).remote(snapshots) for i in active}
            self._pending = [(j, self.actors[j].update.remote(*[collected[i][j] for i in active])) for j in active]

    def _finish_round(self) -> None:
        """Wait for the round's updates; the driver's models take the new weights and counters."""
        pending = self._pending
        if not pending:
            return
        reports = ray.get([ref for _, ref in pending])  # an interrupt here leaves the round pending
        with deferred_stop():  # every copy and the round counter move together
            for (j, _), report in zip(pending, reports):
                model = self.models[j]
                model.policy.load_state_dict(report["policy"])
                model.num_timesteps = report["num_timesteps"]
                model._n_updates = report["n_updates"]
                if hasattr(model, "partner_experience_rows"):
                    model.partner_experience_rows = report["partner_experience_rows"]
                model.ep_success_buffer = deque(report["ep_success"], maxlen=model._stats_window_size)
                for cb, fields in zip(self.agent_callbacks[j], report["callbacks"]):
                    cb.__dict__.update(fields)
                self._reports[j] = report
            self.turn += 1
            self._pending = None

    def _save_on_interrupt(self) -> None:
        """Ctrl-C / SIGTERM: let the round in flight finish (the actors hold it), then save."""
        try:
            self._finish_round()
            if self.save_path:
                if self.verbose:
                    emit(f"Interrupted: saving the population to {self.save_path}")
                self.save(self.save_path)
        except ray.exceptions.RayError as error:  # the actors died with the signal: nothing consistent to save
            self.actors_lost = True
            emit(f"Interrupted: the actors stopped ({type(error).__name__}); the population is not saved "
                 "(the last checkpoint stays)")

    # ------------------------------------------------------------------ persistence
    def save(self, folder: Optional[str] = None) -> str:
        """Write the actors' ``agent_<i>.zip`` and then ``population.yml`` (all atomically)."""
        folder = folder or self.save_path
        if not folder:
            raise ValueError("save() needs a folder (none given and no save_path)")
        if self.actors_lost:
            raise ActorsLostError("the actors stopped under a round: the population cannot be saved "
                                  "(the last checkpoint stays)")
        os.makedirs(folder, exist_ok=True)
        for i, data in enumerate(ray.get([a.save_bytes.remote() for a in self.actors])):
            atomic_write_bytes(os.path.join(folder, agent_filename(i)), data)
        self._write_manifest(folder)
        return folder

    def close(self) -> None:
        """Close the actors' loggers and envs, stop the actors (and Ray, when started here)."""
        if self._closed:
            return
        self._closed = True
        group, logger = self.placement_group, self.logger
        _best_effort(lambda: ray.get([a.close.remote() for a in self.actors]),
                     *(lambda a=a: ray.kill(a) for a in self.actors),
                     (lambda: remove_placement_group(group)) if group is not None else None,
                     logger.close if logger is not None else None)
        if self.owns_ray:
            ray.shutdown()


def _best_effort(*steps: Optional[Any]) -> None:
    """Run every cleanup step, each whatever the others raised (Ray may already be gone)."""
    for step in steps:
        if step is None:
            continue
        try:
            step()
        except Exception:  # noqa: BLE001 - cleanup goes on; the run's own error is the one to see
            pass
