"""``scripts/reproduce.py``: run the paper's experiments as one suite on Ray, then report.

    python scripts/reproduce.py --group table1 --seeds 0 1 2          # Ray on this machine
    python scripts/reproduce.py --group popsize --address auto        # join a running cluster
    python scripts/reproduce.py --only ScoreG-P3-FC-XP --budget 2e6 --dry-run
    python scripts/reproduce.py --report                              # rebuild results/paper/README.md

Each run (a setting and a seed) is one Ray task of one CPU with torch on one thread; its folder is
``<out>/runs/<setting>/seed<k>/`` (:mod:`sb3_foraging.suite.runner`). A finished run is never
redone; a stopped or failed one goes on from its last checkpoint when the same command runs again.
``<out>/runs.csv`` and ``<out>/README.md`` are rebuilt as runs finish.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from typing import Optional, Sequence

from sb3_foraging.suite.report import build_report, report_specs
from sb3_foraging.suite.runner import (CURVE_FILE, RunBusyError, budget_raised, load_result, print_line, read_curve,
                                       read_status, run_setting, trained_steps,
                                       write_status)
from sb3_foraging.suite.settings import RunSpec, Suite, load_suite
from sb3_foraging.utils.signals import install_stop_handlers, stop_exit_status

__all__ = ["build_parser", "export_pretrained", "main", "measure_rate", "plan_lines", "rates_from_runs"]


def build_parser():
    from sb3_foraging.utils.cli import ArgumentParser, int_at_least

    p = ArgumentParser(prog="reproduce.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--group", nargs="+", action="extend", default=[], metavar="GROUP",
                   help="groups of the suite file: table1, popsize, networks, temporal, implicit, ablations")
    p.add_argument("--only", nargs="+", action="extend", default=[], metavar="SETTING",
                   help="settings by name, e.g. ScoreG-P3-FC-XP; NAME:SEED[,SEED] picks that setting's seeds "
                        "(added to the --group runs, not a filter of them)")
    p.add_argument("--seeds", nargs="+", type=int_at_least(0), default=None, help="seeds (default: each setting's, 0 1 2)")
    p.add_argument("--budget", type=float, default=None, help="env steps per agent for every selected run")
    p.add_argument("--address", default=None,
                   help="Ray cluster to join ('auto', 'ray://host:port', 'host:port'); default: start Ray here")
    p.add_argument("--num-cpus", type=int_at_least(1), default=None, help="CPUs of the local Ray (default: all of them)")
    p.add_argument("--retries", type=int_at_least(0), default=1, help="reruns of a run whose worker or node died (default 1)")
    p.add_argument("--out", default=os.path.join("results", "paper"), help="output folder (default results/paper)")
    p.add_argument("--suite", default=None, help="suite YAML (default: the packaged sb3_foraging/suite/paper.yml)")
    p.add_argument("-conf", "--conf-file", default=None, help="hyperparameter YAML (default hyperparams/rppo.yml)")
    mode = p.add_mutually_exclusive_group()  # each one replaces the training; together they would be ambiguous
    mode.add_argument("--dry-run", action="store_true", help="list the runs and estimate the core-hours; write "
                      "nothing (a game with no run in --out yet is timed over one short training turn)")
    mode.add_argument("--report", action="store_true", help="rebuild runs.csv and the report only")
    mode.add_argument("--export-pretrained", nargs="?", const="pretrained", default=None, metavar="DIR",
                      help="copy the best finished seed of each selected setting to DIR/<setting>/ as policy "
                           "weights only (default DIR: pretrained); a setting already there is kept unless "
                           "--force")
    p.add_argument("--force", action="store_true",
                   help="with --export-pretrained: replace a population exported before by another seed")
    return p


def export_pretrained(specs: list[RunSpec], out: str, target: str, force: bool = False) -> tuple[list[str], bool]:
    """The best finished seed of every selected setting, weights only, to ``target/<setting>``.

    Returns the lines to print and whether every setting was exported or already there. A
    different seed already in ``target/<setting>`` is replaced only with ``force``.
    """
    from sb3_foraging.suite.pretrained import best_finished_run, export_population, exported_seed
    from sb3_foraging.suite.table import collect_rows

    by_setting: dict = {}
    for spec, row in zip(specs, collect_rows(specs, out)):
        by_setting.setdefault(spec.setting.name, []).append((spec, row))
    lines, ok = [], True
    for name, pairs in by_setting.items():
        best = best_finished_run([row for _, row in pairs])
        if best is None:
            lines.append(f"{name}: no finished run, nothing exported")
            continue
        spec = next(sp for sp, row in pairs if row is best)
        folder, there = spec.folder(out), os.path.join(target, name)
        try:
            shipped = exported_seed(there)
        except ValueError as exc:
            lines.append(f"{name}: not exported: {exc}")
            ok = False
            continue
        what = f"seed {spec.seed} (Cross-SR {float(best['cross_sr']):.3f})"
        if shipped is not None and shipped != spec.seed and not force:
            lines.append(f"{name}: not exported: {there} holds seed {shipped}; the best finished run is {what} "
                         f"(--force replaces it)")
            ok = False
            continue
        export_population(os.path.join(folder, "population"), there, report=os.path.join(folder, "report.json"))
        lines.append(f"{name}: {what} -> {there}" + (f" (replaced seed {shipped})" if shipped is not None else ""))
    return lines, ok


def measure_rate(spec: RunSpec, hyperparams_file: Optional[str] = None, seconds_floor: float = 2.0) -> float:
    """Population env steps per second of one core for ``spec``'s game and hyperparameters,
    measured now on this machine with a two-agent population (one training turn per agent)."""
    import torch

    from sb3_foraging.population.experiment import ExperimentConfig, build_driver, load_entry

    torch.set_num_threads(1)
    s = spec.setting
    entry, where = load_entry(s.env_id, hyperparams_file, s.conf_entry)
    entry.update(s.hyperparams)
    rollout = int(entry.get("n_steps", 32)) * int(entry.get("n_envs", 128))
    cfg = ExperimentConfig(env_id=s.env_id, hyperparams=entry, hyperparams_source=where, population_size=2,
                           seed=0, n_timesteps=rollout, env_kwargs=dict(s.env_kwargs), device="cpu", verbose=0,
                           final_eval=False)
    driver, _ = build_driver(cfg)
    start = time.perf_counter()
    driver.learn()
    elapsed = max(time.perf_counter() - start, 1e-9)
    steps = driver.total_steps
    driver.close()
    return steps / elapsed


def rates_from_runs(specs: Sequence[RunSpec], out: str) -> dict:
    """Env steps per second of one core by env id, from the wall time of this suite's own runs.

    Each run's curve records its population env steps and wall seconds across legs, evaluation
    and checkpoints included, under whatever else the machine ran: what a planned run will meet.
    A short measurement now (:func:`measure_rate`) sees one turn per agent, without evaluation or
    a neighbour; on a 2-core EPYC it read 4.0e3 env steps/s where the ScoreG runs beside each
    other went at 1.6e3, so it is only the fallback for a game with no run yet.
    Returns ``{env_id: (rate, n_runs)}``.
    """
    totals: dict = {}
    for spec in specs:
        curve = read_curve(os.path.join(spec.folder(out), CURVE_FILE))
        last = curve[-1] if curve else {}
        steps, wall = float(last.get("total_env_steps") or 0), float(last.get("wall_s") or 0)
        if steps > 0 and wall > 0:
            totals.setdefault(spec.setting.env_id, []).append((steps, wall))
    return {env: (sum(s for s, _ in runs) / sum(w for _, w in runs), len(runs)) for env, runs in totals.items()}


def _state(spec: RunSpec, out: str) -> tuple[str, int]:
    """(``done`` / ``partial`` / ``failed`` / ``new`` / ``stale``, env steps per agent still to train).

    ``stale``: finished below the budget asked now, without a population to go on from; it is
    left as it is (a finished run is never redone) and named, see :func:`stale_lines`."""
    folder = spec.folder(out)
    steps = trained_steps(folder)
    result = load_result(folder) or {}
    if result.get("status") == "done":
        if budget_raised(spec, folder):
            return "partial", spec.setting.budget - steps
        per_agent = (result.get("env_steps") or 0) / max(int(result.get("n_agents") or spec.setting.n_agents), 1)
        return ("stale", 0) if steps is None and per_agent < spec.setting.budget else ("done", 0)
    if steps is not None:
        status = (read_status(folder) or {}).get("status", "partial")
        return ("failed" if status == "failed" else "partial"), max(0, spec.setting.budget - steps)
    return "new", spec.setting.budget


def stale_lines(specs: list[RunSpec], out: str) -> list[str]:
    """One line per finished run whose budget was raised but that has no population to go on from."""
    return [f"note: {s.setting.name} seed {s.seed} finished below its budget of {s.setting.budget:.3g} env steps "
            f"per agent and its population is not there to go on from: it is kept as it is; move "
            f"{s.folder(out)} away to train it again" for s in specs if _state(s, out)[0] == "stale"]


def plan_lines(specs: list[RunSpec], out: str, rates: dict, sources: Optional[dict] = None) -> list[str]:
    """The dry run's listing: one line per run and the estimated core-hours.

    ``rates``: env steps/s per core by env id; ``sources``: how each rate was had, for the footer.
    """
    lines = [f"{'setting':<34} {'seed':>4} {'state':>8} {'steps/agent left':>17} {'core-h':>7}"]
    total = 0.0
    for spec in specs:
        state, left = _state(spec, out)
        rate = rates.get(spec.setting.env_id)
        hours = spec.setting.n_agents * left / rate / 3600 if rate else float("nan")
        total += hours if hours == hours else 0.0
        lines.append(f"{spec.setting.name:<34} {spec.seed:>4} {state:>8} {left:>17.3g} {hours:>7.2f}")
    sources = sources or {}
    lines.append(f"{len(specs)} runs, ~{total:.1f} core-hours of training at "
                 + ", ".join(f"{env} {rate:,.0f} env steps/s per core ({sources.get(env, 'given')})"
                             for env, rate in rates.items()))
    return lines


def _select(suite: Suite, args) -> list[RunSpec]:
    specs = suite.select(args.group, args.only, args.seeds)
    if args.budget is not None:
        if not math.isfinite(args.budget) or args.budget <= 0 or int(args.budget) != args.budget:
            raise ValueError(f"--budget {args.budget:g} must be a positive whole number of env steps per agent")
        specs = [RunSpec(dataclasses.replace(s.setting, budget=int(args.budget)), s.seed) for s in specs]
    return specs


def _rebuild_report(suite: Suite, out: str) -> Optional[str]:
    """The report as the run folders stand; a problem in it is printed, never let out: it must
    not stop the runs of this suite (a folder read while another run swaps its checkpoint in)."""
    try:
        return build_report(suite, out)
    except Exception as exc:  # noqa: BLE001 (any error of the report: the runs go on)
        print(f"note: the report was not rebuilt ({type(exc).__name__}: {exc}); run "
              "`reproduce.py --report` to rebuild it", flush=True)
        return None


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.force and not args.export_pretrained:
        parser.error("--force goes with --export-pretrained")
    try:
        suite = load_suite(args.suite)
        specs = _select(suite, args)
    except ValueError as exc:
        parser.error(str(exc))
    out = os.path.abspath(args.out)
    if args.report:
        print(f"Wrote {build_report(suite, out)}")
        return 0
    if args.export_pretrained:
        lines, ok = export_pretrained(specs, out, args.export_pretrained, force=args.force)
        print("\n".join(lines))
        return 0 if ok else 1
    if args.dry_run:
        rates, sources = {}, {}
        for env, (rate, n) in rates_from_runs(report_specs(suite, out), out).items():
            rates[env] = rate
            sources[env] = f"the wall time of {n} run(s) in {args.out}, evaluation included"
        for spec in specs:
            env = spec.setting.env_id
            if env not in rates:
                print(f"measuring {env} now, since {args.out} has no run of it: one training turn per agent on one "
                      "thread (seconds; nothing is written)", flush=True)
                rates[env] = measure_rate(spec, args.conf_file)
                sources[env] = ("measured now: one turn per agent, one thread, no evaluation; no run of "
                                "this game yet, and full runs go slower")
        print("\n".join(plan_lines(specs, out, rates, sources) + stale_lines(specs, out)))
        return 0
    todo = [spec for spec in specs if _state(spec, out)[0] not in ("done", "stale")]
    print(f"{len(specs)} runs selected, {len(specs) - len(todo)} already done, {len(todo)} to run; output {out}",
          flush=True)
    if todo:
        print("to run: " + ", ".join(f"{s.setting.name}:{s.seed}" for s in todo), flush=True)
    for line in stale_lines(specs, out):
        print(line, flush=True)
    failed = []

    def on_done(index: int, row, error) -> None:
        spec = todo[index]
        if isinstance(error, RunBusyError):  # the other process owns the folder and its status
            print(f"skipped {spec.setting.name} seed {spec.seed}: {error}", flush=True)
        elif error is not None:  # a dead worker cannot say so itself: mark its folder here
            failed.append(spec)
            write_status(spec.folder(out), "failed", error=f"{type(error).__name__}: {error}")
            print(f"FAILED {spec.setting.name} seed {spec.seed}: {type(error).__name__}: {error}", flush=True)
        else:
            print(f"{row.get('status')} {spec.setting.name} seed {spec.seed}: Cross-SR {row.get('cross_sr')}, "
                  f"Self-SR {row.get('self_sr')}, LS {row.get('ls')} on {row.get('node')}", flush=True)
        _rebuild_report(suite, out)

    from sb3_foraging.distributed.cluster import ray_session
    from sb3_foraging.distributed.suite_tasks import check_cpus, run_tasks

    calls = [((spec, spec.folder(out)), {"hyperparams_file": os.path.abspath(args.conf_file) if args.conf_file else None,
                                          "log": print_line}) for spec in todo]
    parallel = {f"{s.setting.name} seed {s.seed}": s.setting.n_agents for s in todo if s.setting.rounds == "parallel"}
    try:
        if todo:
            with ray_session(args.address, args.num_cpus) as resources:
                check_cpus(parallel, resources)
                install_stop_handlers()  # after ray.init, which installs a SIGTERM handler that aborts
                run_tasks(run_setting, calls, on_done, address=args.address, num_cpus=args.num_cpus,
                          retries=args.retries, cpus=[0.0 if s.setting.rounds == "parallel" else 1.0 for s in todo])
    except KeyboardInterrupt as exc:
        _rebuild_report(suite, out)
        print("Stopped; the runs saved their populations. Run the same command again to go on.", flush=True)
        return stop_exit_status(exc)
    except ValueError as exc:
        parser.error(str(exc))
    path = _rebuild_report(suite, out)
    print(f"Report: {path or 'not rebuilt'}" + (f"; {len(failed)} run(s) failed (see status.json in their folders)" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
