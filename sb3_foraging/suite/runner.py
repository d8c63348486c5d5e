"""One run of a setting, recorded and resumable: train to the budget, checkpoint, evaluate.

This is the one way a named setting is trained and its curve recorded; the suite runs it as one
Ray task per run (:mod:`sb3_foraging.distributed.suite_tasks`) and ``benchmarks/time_to_solve.py``
calls it in-process. It uses no Ray.

Run folder (``<out>/runs/<setting>/seed<k>/``)::

    setting.yml          the setting and seed, as run, and the hyperparameter entry it started with
                         (later legs go on with it, even after rppo.yml changed)
    status.json          running / stopped / failed / done, with pid, node, legs, error
    population/          the latest population (agent_<i>.zip + population.yml): the resume point,
                         replaced as a whole (written to population.new/, then renamed)
    curve.csv            Cross-SR / Self-SR / outcome shares every ``eval_every`` env steps per agent,
                         with the seconds spent so far in evaluation, diagnostics and checkpoints
    leg<k>/              leg k's training logs (today's run-folder layout: progress CSVs, config.yml)
    report.json, *.png   the final evaluation (analysis.report.evaluate_run) and its plots
    report_<tag>.json    each extra test-time condition
    result.json          the row of runs.csv, written last: a finished run is never redone

Nothing is lost: the population is saved every ``checkpoint_every`` env steps per agent (the curve
with it), on Ctrl-C / SIGTERM (``KeyboardInterrupt``), at the wall limit and at the end; the next
call with the same folder resumes from ``population/`` and drops curve rows newer than it.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import shutil
import socket
import time
import traceback
from typing import Any, Callable, Optional

from sb3_foraging.population.curriculum import SHARE_KNOBS
from sb3_foraging.population.turn_callbacks import EveryNSteps, PopulationEvalCallback, TurnCallback, reaches_target
from sb3_foraging.suite.code_version import load_package, source_changed
from sb3_foraging.suite.settings import RunSpec
from sb3_foraging.utils.io import atomic_write_text, atomic_write_yaml, load_yaml
from sb3_foraging.utils.signals import raise_if_stop_requested

__all__ = ["CURVE_FILE", "RESULT_FILE", "STATUS_FILE", "SOLVED_CROSS_SR", "load_result", "print_line", "read_csv",
           "read_curve", "read_status", "run_is_held", "run_lock", "run_setting", "steps_to_solve", "with_infinite_ic",
           "write_status", "RunBusyError"]

POPULATION = "population"
CURVE_FILE = "curve.csv"
STATUS_FILE = "status.json"
RESULT_FILE = "result.json"
LOCK_FILE = ".lock"
#: the Cross-SR at which a ScoreG population counts as talking (``steps_to_solve`` in the result)
SOLVED_CROSS_SR = 0.95
#: curve column -> the turn callback whose seconds (all legs so far) it records: the share of the
#: wall time that is not training
OVERHEAD_COLUMNS = {"eval_s": "PopulationEvalCallback", "diagnostics_s": "PopulationDiagnosticsCallback",
                    "checkpoint_s": "_Checkpoint"}
#: language diagnostics of the last turn before each evaluation, added to the curve's rows
#: (``share_*`` of training as ``train_share_*``, beside the evaluation's own ``share_*``)
CURVE_DIAGNOSTICS = ("mi_bin", "mi_bin_first", "mi_bin_chance", "mi_goal", "mi_goal_first", "sens_action_tv_nothing",
                     "sens_action_tv_token", "sens_message_tv_nothing", "share_success", "mi_bin_first_heard",
                     "mi_goal_first_heard")


# --------------------------------------------------------------------------- small files
def _strict(value: Any) -> Any:
    """``value`` with every inf / NaN float as None, so that the file is strict JSON (jq, JavaScript)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    return value


def _write_json(path: str, data: dict) -> None:
    """Strict JSON: a NaN reads back as missing, and an infinite IC as inf again (:func:`with_infinite_ic`)."""
    atomic_write_text(path, json.dumps(_strict(data), indent=1, default=str, allow_nan=False) + "\n")


def _read_json(path: str) -> Optional[dict]:
    try:
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def read_status(folder: str) -> Optional[dict]:
    return _read_json(os.path.join(folder, STATUS_FILE))


def write_status(folder: str, status: str, **fields: Any) -> dict:
    """Update ``status.json`` (keeps earlier fields such as ``legs``; ``why`` and ``traceback``
    say why the run last stopped or failed, so they go when it runs again)."""
    data = read_status(folder) or {}
    if status in ("running", "evaluating", "done"):
        data.pop("why", None)
        data.pop("traceback", None)
    data.update(fields, status=status, updated=time.strftime("%Y-%m-%dT%H:%M:%S"))
    _write_json(os.path.join(folder, STATUS_FILE), data)
    return data


def load_result(folder: str) -> Optional[dict]:
    """The finished run's row (``result.json``, an infinite IC as inf), or ``None`` if the run has not finished."""
    result = _read_json(os.path.join(folder, RESULT_FILE))
    return None if result is None else with_infinite_ic(result)


def trained_steps(folder: str) -> Optional[int]:
    """Env steps per agent of the run's saved population, ``None`` if none: the least of any agent,
    since a stop after one agent's turn leaves the others behind, and the run has spent its budget
    only when every agent has."""
    from sb3_foraging.utils.run_folder import PopulationManifest

    resume = _resume_point(folder)
    return None if resume is None else int(min(PopulationManifest.load(resume).steps_per_agent))


def budget_raised(spec: "RunSpec", folder: str) -> bool:
    """A finished run whose setting now asks for more env steps per agent than it trained: it goes
    on from its population (as ``-i`` does for ``train.py``) instead of counting as done."""
    steps = trained_steps(folder)
    return steps is not None and spec.setting.budget > steps


def _set_aside_result(folder: str, log: Callable[[str], None], name: str) -> None:
    """Keep the earlier result beside the run (``result_<steps>.json``) while it trains on, so that
    the run reads as unfinished until its new result is written, and nothing is lost."""
    steps = trained_steps(folder)
    kept = os.path.join(folder, f"result_{steps}.json")
    os.replace(os.path.join(folder, RESULT_FILE), kept)
    log(f"{name}: budget raised past the {steps} env steps per agent it finished with; going on "
        f"(the earlier result is kept as {os.path.basename(kept)})")


def read_csv(path: str, ints: tuple = (), texts: tuple = ()) -> list[dict]:
    """The rows of a CSV with numbers parsed: ``ints`` columns as ints, ``texts`` kept as text, the
    rest as floats where they parse; an empty cell is ``None`` (missing, never zero). An int column
    written as ``10.0`` (pandas, or an older curve) reads as 10."""
    if not os.path.isfile(path):
        return []
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    out = []
    for row in rows:
        parsed: dict[str, Any] = {}
        for key, value in row.items():
            if value == "" or value is None:
                parsed[key] = None
            elif key in texts:
                parsed[key] = value
            else:
                try:
                    parsed[key] = int(float(value)) if key in ints else float(value)
                except ValueError:
                    parsed[key] = value
        out.append(parsed)
    return out


def read_curve(path: str) -> list[dict]:
    """The rows of a curve CSV (numbers as floats; ``turn``, steps and ``max_steps`` as ints)."""
    return read_csv(path, ints=("turn", "steps_per_agent", "total_env_steps", "max_steps"), texts=("machine", "rounds"))


def _write_curve(path: str, rows: list[dict]) -> None:
    if not rows:
        return
    fields: list[str] = []
    for row in rows:
        fields.extend(k for k in row if k not in fields)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fields)
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buffer.getvalue())


def _with_diagnostics(row: dict, diagnostics: list[dict], max_steps, shares: dict) -> dict:
    """``row`` with the diagnostics of the last turn at or before it (none before the first turn)
    and the training game's T_max and mixture shares (``close_scores``, ``far_talk``) at the row."""
    last = next((d for d in reversed(diagnostics) if d["steps_per_agent"] <= row["steps_per_agent"]), {})
    extra = {(f"train_{k}" if k.startswith("share") else k): last.get(k) for k in CURVE_DIAGNOSTICS}
    return {**row, "max_steps": max_steps, **shares, **extra}


# --------------------------------------------------------------------------- turn callbacks
class _Checkpoint(EveryNSteps):
    """Every ``freq`` steps per agent: the population to ``population/`` (as a whole), then the curve."""

    def __init__(self, freq: int, save: Callable[[], None]) -> None:
        super().__init__(freq)
        self.save = save

    def on_turn_end(self, driver) -> bool:
        if self._due(driver):
            self.save()
        return True


class _StopPoll(TurnCallback):
    """After every agent's turn: a stop requested without a signal (the suite's driver telling its
    Ray task to stop) raises here, at a safe point, and the run saves as on Ctrl-C."""

    def on_agent_end(self, driver, agent: int) -> None:
        raise_if_stop_requested()


class _WallLimit(TurnCallback):
    """Stop once the run's training time (all legs) passes ``max_wall_s``."""

    def __init__(self, max_wall_s: Optional[float]) -> None:
        self.max_wall_s = max_wall_s
        self.hit = False

    def on_turn_end(self, driver) -> bool:
        if self.max_wall_s is not None and driver.wall_time >= self.max_wall_s:
            self.hit = True
            return False
        return True


# --------------------------------------------------------------------------- the run
def _save_population(driver, folder: str) -> None:
    """Write the population to ``population.new/`` and swap it in, so that ``population/`` is
    always one complete checkpoint (a kill during the write leaves the previous one)."""
    target = os.path.join(folder, POPULATION)
    fresh, old = target + ".new", target + ".old"
    shutil.rmtree(fresh, ignore_errors=True)
    driver.save(fresh)
    shutil.rmtree(old, ignore_errors=True)
    if os.path.isdir(target):
        os.replace(target, old)
    os.replace(fresh, target)
    shutil.rmtree(old, ignore_errors=True)


def _resume_point(folder: str) -> Optional[str]:
    """``population/`` if complete, else the ``population.old/`` a kill during the swap left."""
    for name in (POPULATION, POPULATION + ".old"):
        path = os.path.join(folder, name)
        if os.path.isfile(os.path.join(path, "population.yml")):
            return path
    return None


def _saved_setting(folder: str) -> dict:
    path = os.path.join(folder, "setting.yml")
    if not os.path.isfile(path):
        return {}
    with open(path, encoding="utf-8") as handle:
        return load_yaml(handle) or {}


def _started_entry(spec: RunSpec, folder: str, hyperparams_file: Optional[str],
                   log: Callable[[str], None]) -> tuple[dict, str]:
    """The hyperparameter entry the run started with, before the setting's overrides: a later leg
    goes on with it (``setting.yml`` keeps it) even where ``rppo.yml``'s defaults have changed
    since, and says which keys did; the first leg takes the file's entry as it is now."""
    from sb3_foraging.population.experiment import load_entry

    setting = spec.setting
    current, where = load_entry(setting.env_id, hyperparams_file, setting.conf_entry)
    saved = _saved_setting(folder).get("entry")
    if saved is None:
        return current, where
    changed = sorted(k for k in set(saved) | set(current) if saved.get(k) != current.get(k))
    if changed:
        log(f"{setting.name} seed {spec.seed}: {where} has changed since this run started ("
            + ", ".join(f"{k}: {saved.get(k)!r} -> {current.get(k)!r}" for k in changed)
            + "); the run goes on with the entry it started with (setting.yml)")
    return dict(saved), f"{os.path.join(folder, 'setting.yml')} (the entry of {where} when the run started)"


def _config(spec: RunSpec, folder: str, leg: int, resume: Optional[str], per_agent: int,
            started: tuple[dict, str], device: str):
    from sb3_foraging.population.experiment import ExperimentConfig

    setting = spec.setting
    entry, where = {**started[0], **setting.hyperparams}, started[1]
    fields = dict(env_id=setting.env_id, hyperparams=entry, hyperparams_source=where,
                  population_size=setting.n_agents, regime=setting.regime, network=setting.network,
                  seed=spec.seed, n_timesteps=per_agent, env_kwargs=dict(setting.env_kwargs), device=device,
                  verbose=0, log_path=os.path.join(folder, f"leg{leg}"), final_eval=False, trained_agent=resume,
                  rounds=setting.rounds)
    return ExperimentConfig(**fields)


class _CurveRecorder(TurnCallback):
    """The curve's new rows, each with the training T_max and the diagnostics of its time; the
    rows are written with the population, so the curve never runs ahead of the checkpoint."""

    def __init__(self, curve: PopulationEvalCallback, diagnostics, earlier: list[dict], path: str,
                 log: Callable[[str], None], label: str, rounds: str) -> None:
        from sb3_foraging.utils.machine import machine_description

        self.curve, self.diagnostics, self.earlier, self.path = curve, diagnostics, earlier, path
        self.log, self.label = log, label
        #: what the wall times ran on and how (sequential turns or parallel rounds), on every row
        self.machine, self.rounds = machine_description(), rounds
        self.rows: list[dict] = []
        last = earlier[-1] if earlier else {}
        #: seconds spent in these callbacks by the earlier legs (the curve's columns go on from them)
        self.cost_before = {column: float(last.get(column) or 0.0) for column in OVERHEAD_COLUMNS}

    def _costs(self, driver) -> dict:
        """Seconds so far (all legs) in evaluation, diagnostics and checkpoints: the overhead the
        wall time includes beside training."""
        times = getattr(driver, "callback_time", {})
        return {column: round(self.cost_before[column] + times.get(name, 0.0), 3)
                for column, name in OVERHEAD_COLUMNS.items()}

    def on_turn_end(self, driver) -> bool:
        envs = getattr(driver, "vec_envs", None)
        game = envs[0].game if envs else None
        max_steps = getattr(game, "max_steps", None)
        shares = {knob: getattr(game, knob) for knob in SHARE_KNOBS if hasattr(game, knob)}
        history = self.diagnostics.history if self.diagnostics is not None else []
        for row in self.curve.history[len(self.rows):]:
            self.rows.append({**_with_diagnostics(row, history, max_steps, shares), **self._costs(driver),
                              "machine": self.machine, "rounds": self.rounds})
            confirm = row.get("confirm_cross_sr")
            moved = [f"{k} {v:g}" for k, v in shares.items() if len(self.rows) > 1 and self.rows[-2].get(k) != v]
            self.log(f"{self.label}: {row['total_env_steps']} env steps, {row['wall_s']:.0f} s, "
                     f"Cross-SR {row['cross_sr']:.3f}, Self-SR {row['self_sr']:.3f}"
                     + ("" if confirm is None else self._confirmation(row))
                     + "".join(f"; training {m}" for m in moved))
        return True

    def _confirmation(self, row: dict) -> str:
        """The log's words for a row's confirmation: four digits and the stop rule's verdict
        (:func:`reaches_target`), since 0.9498 shown as 0.950 reads as reached."""
        target = self.curve.stop_cross_sr
        verdict = "confirmed" if reaches_target(row, target) else f"below {target:g}: going on"
        return (f", confirmation {row['confirm_cross_sr']:.4f} on {self.curve.confirm_episodes} "
                f"more episodes per pair ({verdict})")

    def write(self) -> list[dict]:
        _write_curve(self.path, self.earlier + self.rows)
        return self.earlier + self.rows


def _where_it_stands(spec: RunSpec, folder: str, curve_path: str, max_wall_s: Optional[float]) -> dict:
    """The resume point, steps done, the curve kept, and why nothing is left to train (if so)."""
    from sb3_foraging.utils.run_folder import PopulationManifest

    setting = spec.setting
    state = {"resume": _resume_point(folder), "done_steps": 0, "lead_steps": 0, "earlier": [], "why_not": None}
    if state["resume"] is not None:
        saved = PopulationManifest.load(state["resume"])
        state["done_steps"] = int(min(saved.steps_per_agent))  # the budget is spent when every agent has spent it
        state["lead_steps"] = int(max(saved.steps_per_agent))
        total = sum(saved.steps_per_agent)
        state["earlier"] = [r for r in read_curve(curve_path) if int(r["total_env_steps"]) <= total]
        _write_curve(curve_path, state["earlier"])  # rows past the checkpoint were written by a leg that was killed
        if max_wall_s is not None and saved.wall_time_s >= max_wall_s:
            state["why_not"] = "past the wall limit"
    if state["why_not"] is None and setting.budget - state["done_steps"] <= 0:
        state["why_not"] = "budget spent"
    if state["why_not"] is None and setting.stop_cross_sr is not None and any(
            reaches_target(r, setting.stop_cross_sr) for r in state["earlier"]):
        state["why_not"] = "target reached"
    return state


def _say_if_schedules_move(spec: RunSpec, entry: dict, budgets: list, log: Callable[[str], None]) -> None:
    """A leg whose budget differs from the last leg's: the ``lin_`` rates and game schedules of
    the entry run over the whole budget, so they now follow the new one (a range curriculum's
    switch can come again); said, since the run then matches no run of one budget."""
    from sb3_foraging.population.curriculum import SCHEDULE_KEYS

    merged = {**entry, **spec.setting.hyperparams}
    relative = sorted(k for k, v in merged.items()
                      if k in SCHEDULE_KEYS or (isinstance(v, str) and v.startswith("lin_")))
    if budgets and budgets[-1] != spec.setting.budget and relative:
        log(f"{spec.setting.name} seed {spec.seed}: the budget changed from {budgets[-1]:.3g} to "
            f"{spec.setting.budget:.3g} env steps per agent, and {', '.join(relative)} run over the whole "
            f"budget: from this leg on they follow the new one (status.json keeps each leg's budget)")


def _run_callbacks(driver, spec: RunSpec, recorder: _CurveRecorder, save: Callable[[], None],
                   wall: _WallLimit) -> list:
    """The driver's turn callbacks with the curve's evaluation, recorder, checkpoint and wall limit
    after the diagnostics and before a game curriculum (which sets the next turn's T_max or range)."""
    from sb3_foraging.population.curriculum import GameCurriculumCallback

    callbacks = list(driver.turn_callbacks)
    at = next((i for i, cb in enumerate(callbacks) if isinstance(cb, GameCurriculumCallback)), len(callbacks))
    ours = [recorder.curve, recorder, _Checkpoint(spec.setting.checkpoint_every, save), wall]
    return [_StopPoll(), *callbacks[:at], *ours, *callbacks[at:]]


def _train(spec: RunSpec, folder: str, curve_path: str, started: tuple[dict, str], device: str,
           max_wall_s: Optional[float], log: Callable[[str], None]) -> dict:
    """Train (or go on training) the run's population; returns what happened."""
    from sb3_foraging.population.diagnostics import PopulationDiagnosticsCallback
    from sb3_foraging.population.experiment import build_driver

    setting, label = spec.setting, f"{spec.setting.name} seed {spec.seed}"
    state = _where_it_stands(spec, folder, curve_path, max_wall_s)
    if state["why_not"] is not None:
        return {"trained": False, "why": state["why_not"], "population": state["resume"], "curve": state["earlier"]}
    # more steps for the most-trained agent (0: only the others catch up with it); the driver
    # trains every agent to the same total
    per_agent = max(0, setting.budget - state["lead_steps"])
    status = read_status(folder) or {}
    leg, budgets = int(status.get("legs", 0)) + 1, list(status.get("budgets") or [])
    _say_if_schedules_move(spec, started[0], budgets, log)
    write_status(folder, "running", legs=leg, resumed_from_steps_per_agent=state["lead_steps"],
                 budgets=budgets + [setting.budget])
    driver, _ = build_driver(_config(spec, folder, leg, state["resume"], per_agent, started, device))
    curve = PopulationEvalCallback(setting.eval_every, setting.env_id,
                                   {**driver.manifest.env_kwargs, **setting.eval_env_kwargs}, setting.eval_episodes,
                                   seed=10_000 + spec.seed, stop_cross_sr=setting.stop_cross_sr, verbose=0,
                                   eval_at_start=not state["earlier"], confirm_episodes=setting.confirm_episodes,
                                   confirm_margin=setting.confirm_margin)
    diagnostics = next((cb for cb in driver.turn_callbacks if isinstance(cb, PopulationDiagnosticsCallback)), None)
    recorder = _CurveRecorder(curve, diagnostics, state["earlier"], curve_path, log, label, setting.rounds)

    def save() -> None:
        # the curve first: a kill between the two leaves rows past the checkpoint, which the
        # resume drops, where the other order would leave a gap in the curve for good
        recorder.on_turn_end(driver)
        recorder.write()
        _save_population(driver, folder)

    wall = _WallLimit(max_wall_s)
    driver.turn_callbacks = _run_callbacks(driver, spec, recorder, save, wall)
    log(f"{label}: leg {leg}, {per_agent} env steps per agent to go"
        + (f" (resumed at {state['lead_steps']})" if state["resume"] else ""))
    try:
        driver.learn()
        save()
    except KeyboardInterrupt:
        if not getattr(driver, "actors_lost", False):  # parallel rounds whose actors died: the last checkpoint stays
            save()  # Ctrl-C, SIGTERM or the suite's stop: keep what was trained
        raise
    finally:
        driver.close()
    return {"trained": True, "why": "wall limit" if wall.hit else "done",
            "population": os.path.join(folder, POPULATION), "curve": recorder.earlier + recorder.rows}


#: what makes two runs the same run (the budget, evaluation and checkpoint cadence may change)
SAME_RUN_KEYS = ("name", "seed", "env_id", "n_agents", "network", "regime", "hyperparams", "env_kwargs",
                 "eval_env_kwargs", "conf_entry", "rounds")


def _check_same_run(spec: RunSpec, folder: str) -> None:
    """A folder holds one run: going on with other settings is an error naming both values."""
    saved = _saved_setting(folder)
    asked = {"seed": spec.seed, **spec.setting.as_dict()}
    for key in SAME_RUN_KEYS:
        if key in saved and saved[key] != asked[key]:
            raise ValueError(f"{folder} holds a run with {key}={saved[key]!r}, not {key}={asked[key]!r}: "
                             f"use another folder, or the same {key} to go on with it")


def _condition_args(condition: dict) -> dict:
    return {"score_split": condition.get("score_split", "test"), "ablation": condition.get("message_ablation"),
            "partner_visible": condition.get("partner_visible")}


def _evaluate(spec: RunSpec, folder: str, population: str, quick: Optional[dict]) -> dict:
    """The final report and every extra condition's; returns their paths by condition tag."""
    from sb3_foraging.analysis.report import condition_tag, evaluate_run

    evaluation = dict(spec.setting.evaluation)
    if quick:
        evaluation.update(quick)
    score_split = evaluation.pop("score_split", "test")
    reports = {"": evaluate_run(population, score_split=score_split, output=folder, progress=False, **evaluation)}
    for condition in spec.setting.conditions:
        args = _condition_args(condition)
        tag = condition_tag(**args)
        reports[tag] = evaluate_run(population, **args, output=folder, progress=False, plots=False,
                                    decoding=False, n_episodes=evaluation.get("n_episodes", 1000))
    return reports


def with_infinite_ic(row: dict) -> dict:
    """``row`` with an IC of inf where it reads null next to Cross-SR 0 and Self-SR > 0 (also for
    each ``ic@<tag>``). IC = Self-SR / Cross-SR is infinite when every cross pair fails while a
    self pair succeeds; report.json and result.json write that as null (strict JSON), which would
    read like a seed that never finished. runs.csv holds ``inf``."""
    for key in [k for k in row if k == "ic" or k.startswith("ic@")]:
        tag = key[2:]
        cross, self_ = row.get("cross_sr" + tag), row.get("self_sr" + tag)
        if row[key] is None and cross == 0 and (self_ or 0) > 0:
            row[key] = float("inf")
    return row


def _metrics(report: dict, suffix: str = "") -> dict:
    """The runs.csv numbers of one report (``suffix`` ``@<tag>`` for an extra condition)."""
    pm = report.get("pair_matrix", {})
    out = with_infinite_ic({"cross_sr": pm.get("cross_sr"), "self_sr": pm.get("self_sr"), "ic": pm.get("ic")})
    episodes = pm.get("episodes", {})
    group = episodes.get("cross") or episodes.get("all") or {}
    out["mean_length_success"] = group.get("mean_length_success")
    lang = report.get("language")
    if lang:
        out["ls"] = lang.get("population_ls")
        topsim = lang.get("topsim") or {}
        out["topsim"] = (topsim.get("mean") or {}).get("topsim")
    for attr, by_source in ((report.get("decoding") or {}).get("mean") or {}).items():
        integer = by_source.get("integer") or {}
        out[f"decode_{attr}"] = integer.get("accuracy_mean")
        out[f"decode_{attr}_chance"] = integer.get("chance_majority")
    if suffix:
        return {f"{k}@{suffix}": v for k, v in out.items() if k in ("cross_sr", "self_sr", "ic", "mean_length_success")}
    return out


def print_line(line: str) -> None:
    """A run's log line on stdout: the ``log`` a Ray task is handed by reference (Ray's log
    monitor may swap ``builtins.print`` in the driver at any time, and a swapped builtin does not
    pickle)."""
    print(line, flush=True)


class RunBusyError(RuntimeError):
    """Another process trains this run now (it holds the run folder's lock)."""


@contextlib.contextmanager
def run_lock(folder: str):
    """Hold ``<folder>/.lock`` (``flock``, released by the OS when the process ends, so a killed
    run leaves no stale lock) while a run trains or evaluates; raises :class:`RunBusyError` when
    another process holds it (after three tries a tenth of a second apart: a report's
    :func:`run_is_held` holds it for a moment). On a cluster the lock is only as good as the
    shared file system's ``flock``."""
    import fcntl

    path = os.path.join(folder, LOCK_FILE)
    handle = open(path, "a+", encoding="utf-8")
    try:
        for attempt in range(3):  # a report's :func:`run_is_held` holds it for a moment
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if attempt < 2:
                    time.sleep(0.1)
        else:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise RunBusyError(f"{folder} is being trained by {holder}; it is left to that process") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {socket.gethostname()}")
        handle.flush()
        yield
    finally:
        handle.close()


def run_is_held(folder: str) -> bool:
    """Whether a process holds the run's lock now, so that a ``running`` status is true; a run
    whose process was killed (``kill -9``, a lost node) still reads ``running`` in its
    ``status.json``, and nobody holds its lock."""
    import fcntl

    path = os.path.join(folder, LOCK_FILE)
    if not os.path.isfile(path):
        return False
    with open(path, encoding="utf-8") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(handle, fcntl.LOCK_UN)
        return False


def run_setting(spec: RunSpec, folder: str, *, hyperparams_file: Optional[str] = None, device: str = "cpu",
                threads: int = 1, node: Optional[str] = None, max_wall_s: Optional[float] = None,
                evaluate: bool = True, quick_evaluation: Optional[dict] = None,
                curve_path: Optional[str] = None, log: Optional[Callable[[str], None]] = None) -> dict:
    """Train, checkpoint, resume and evaluate one run in ``folder``; returns its runs.csv row.

    A finished run (``result.json``) is returned as it is. ``KeyboardInterrupt`` (Ctrl-C, SIGTERM
    through :func:`~sb3_foraging.utils.signals.install_stop_handlers`, or a stop its Ray task was
    told of, raised after the next agent's turn by :func:`~sb3_foraging.utils.signals.request_stop`) saves
    the population, marks the run ``stopped`` and propagates; any other error marks it ``failed``
    with the error and propagates; a run that another process holds raises :class:`RunBusyError`
    and nothing is written. ``quick_evaluation`` overrides the setting's evaluation keys
    (tests, smoke runs); ``evaluate=False`` stops after training (``status`` ``trained``).
    """
    import torch

    if threads and threads > 0:
        torch.set_num_threads(int(threads))
    log = log or (lambda line: None)
    os.makedirs(folder, exist_ok=True)
    finished = load_result(folder)
    if finished is not None and finished.get("status") == "done" and not budget_raised(spec, folder):
        return finished
    with run_lock(folder):  # one process trains a run: a second is refused before it writes anything
        return _go_on(spec, folder, hyperparams_file, device, node, max_wall_s, evaluate,
                      quick_evaluation, curve_path, log)


def _go_on(spec: RunSpec, folder: str, hyperparams_file: Optional[str], device: str,
           node: Optional[str], max_wall_s: Optional[float], evaluate: bool, quick_evaluation: Optional[dict],
           curve_path: Optional[str], log: Callable[[str], None]) -> dict:
    """:func:`run_setting` past its finished-run check, under the run's lock."""
    finished = load_result(folder)  # again, under the lock: a process that held it may have just finished the run
    if finished is not None and finished.get("status") == "done" and not budget_raised(spec, folder):
        return finished
    # every check before anything is moved: a refused run leaves its folder (and result) as it was
    _check_same_run(spec, folder)
    started = _started_entry(spec, folder, hyperparams_file, log)
    if finished is not None and finished.get("status") == "done":
        _set_aside_result(folder, log, f"{spec.setting.name} seed {spec.seed}")
    code = load_package()  # the whole run, its final evaluation included, uses the source as it is now
    curve_path = curve_path or os.path.join(folder, CURVE_FILE)
    setting = spec.setting
    node = node or socket.gethostname()
    atomic_write_yaml(os.path.join(folder, "setting.yml"), {"seed": spec.seed, **setting.as_dict(), "entry": started[0]})
    write_status(folder, "running", pid=os.getpid(), node=node, host=socket.gethostname(), error=None, code=code)
    try:
        trained = _train(spec, folder, curve_path, started, device, max_wall_s, log)
        population = trained["population"]
        if population is None:
            raise RuntimeError("nothing to evaluate: no population was saved")
        row = {**_row(spec, folder, population, trained["curve"], node), "code": code["source"], "git": code["git"]}
        if trained["why"] == "wall limit" or (trained["why"] == "past the wall limit"):
            write_status(folder, "stopped", error=None, why="wall limit")
            return {**row, "status": "stopped"}
        if not evaluate:
            write_status(folder, "trained", error=None)
            return {**row, "status": "trained"}
        write_status(folder, "evaluating")
        log(f"{setting.name} seed {spec.seed}: evaluating")
        if source_changed():
            log(f"{setting.name} seed {spec.seed}: the package's source changed during the run; it evaluates "
                f"with the code it loaded at its start (source {code['source']}, git {code['git']})")
        reports = _evaluate(spec, folder, population, quick_evaluation)
        row.update(_metrics(reports[""]))
        for tag, report in reports.items():
            if tag:
                row.update(_metrics(report, tag.lstrip("_")))
        row["status"] = "done"
        row["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S")
        _write_json(os.path.join(folder, RESULT_FILE), row)
        write_status(folder, "done", error=None)
        log(f"{setting.name} seed {spec.seed}: done, Cross-SR {row.get('cross_sr')}")
        return row
    except KeyboardInterrupt:
        write_status(folder, "stopped", error=None, why="interrupted")
        raise
    except BaseException as exc:
        write_status(folder, "failed", error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())
        raise


def steps_to_solve(curve: list) -> Optional[int]:
    """Env steps of the first curve row at ``SOLVED_CROSS_SR`` by the stop rule's measure
    (:func:`reaches_target`: its confirmation where it has one), ``None`` if no row is."""
    solved = [r for r in curve if reaches_target(r, SOLVED_CROSS_SR)]
    return int(solved[0]["total_env_steps"]) if solved else None


def _row(spec: RunSpec, folder: str, population: str, curve: list, node: str) -> dict:
    from sb3_foraging.utils.machine import machine_description
    from sb3_foraging.utils.run_folder import PopulationManifest

    setting = spec.setting
    manifest = PopulationManifest.load(population)
    status = read_status(folder) or {}
    return {
        "setting": setting.name, "seed": spec.seed, "status": "trained",
        "env_steps": int(sum(manifest.steps_per_agent)), "wall_s": round(float(manifest.wall_time_s), 1),
        "game": setting.game, "n_agents": setting.n_agents, "network": setting.network, "regime": setting.regime,
        "variant": setting.variant or "", "budget_per_agent": setting.budget,
        "steps_to_solve": steps_to_solve(curve),
        "best_curve_cross_sr": max((float(r["cross_sr"]) for r in curve), default=None),
        "overhead_share": _overhead_share(curve),
        "legs": int(status.get("legs", 0)), "node": node, "machine": machine_description(),
    }


def _overhead_share(curve: list) -> Optional[float]:
    """The share of the training wall time spent in evaluation and diagnostics, from the curve's
    last row (None for a curve recorded before these columns existed)."""
    last = curve[-1] if curve else {}
    if last.get("eval_s") in (None, "") or not last.get("wall_s"):
        return None
    spent = float(last["eval_s"]) + float(last.get("diagnostics_s") or 0.0)
    return round(spent / float(last["wall_s"]), 4)
