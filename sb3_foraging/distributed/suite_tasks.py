"""Many independent runs as Ray tasks: one CPU each, torch pinned to one thread.

:func:`run_tasks` is what the suite schedules its populations with; Ray does the scheduling
(no process pool of our own). With ``address=None`` Ray starts on this machine (``ray.init()``);
``"auto"`` or ``"ray://host:port"`` joins a running cluster. Each call of ``fn`` runs in a Ray
worker with the keyword ``node`` set to where it landed (``host:node-id``); results come back in
the order they finish, through ``on_done(index, result, error)``, so a failed task is reported
with its error and the others go on. Ctrl-C / SIGTERM in the driver cancels the tasks (a
``KeyboardInterrupt`` inside each, so they save), waits for them a little, and propagates.

A run in parallel rounds trains on its own Ray actors, one CPU each (``distributed.rounds``): its
task asks for no CPU of its own (it mostly waits on its actors), so ``cpus`` gives 0 for it;
:func:`check_cpus` says before anything starts when a run needs more CPUs than the cluster has.
"""

from __future__ import annotations

import os
from typing import Any, Callable, Optional, Sequence

from sb3_foraging.distributed.cluster import init_ray, node_label

__all__ = ["check_cpus", "init_ray", "node_label", "run_tasks"]


def _call(fn: Callable, args: tuple, kwargs: dict, threads: int) -> Any:
    """The body of every task: one torch thread, the node recorded, then ``fn``."""
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    import torch

    torch.set_num_threads(threads)
    return fn(*args, node=node_label(), **kwargs)


def check_cpus(needs: dict[str, int], resources: dict) -> None:
    """Raise ``ValueError`` naming every run (label -> CPUs it needs at once) that the cluster
    (``ray.cluster_resources()``) cannot hold: its actors would wait forever."""
    have = int(resources.get("CPU", 0))
    short = {label: n for label, n in needs.items() if n > have}
    if short:
        named = ", ".join(f"{label} needs {n}" for label, n in short.items())
        raise ValueError(f"parallel rounds run one actor of one CPU per agent: {named} CPUs at once, and Ray has "
                         f"{have}; give a local Ray more (logical) CPUs with --num-cpus, or train those settings "
                         f"in sequential rounds")


def run_tasks(fn: Callable, calls: Sequence[tuple[tuple, dict]],
              on_done: Callable[[int, Any, Optional[BaseException]], None],
              address: Optional[str] = None, num_cpus: Optional[int] = None, retries: int = 1,
              threads: int = 1, stop_wait_s: float = 60.0, cpus: Optional[Sequence[float]] = None) -> None:
    """Run ``fn(*args, node=..., **kwargs)`` for every ``(args, kwargs)`` of ``calls`` as a Ray task.

    ``retries``: how often Ray reruns a task whose worker or node died (the run then resumes from
    its checkpoint); an exception raised by ``fn`` is not retried. ``fn`` must be importable by
    the workers (a module-level function of an installed package). ``cpus``: the CPUs each
    call's task asks for (default 1 each).
    """
    import ray

    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ValueError(f"retries={retries!r} must be an integer >= 0")
    cpus = [1.0] * len(calls) if cpus is None else list(cpus)
    if len(cpus) != len(calls):
        raise ValueError(f"cpus has {len(cpus)} entries for {len(calls)} calls")
    init_ray(address, num_cpus)
    task = ray.remote(max_retries=retries, retry_exceptions=False)(_call)
    pending = {task.options(num_cpus=c).remote(fn, tuple(args), dict(kwargs), threads): i
               for i, ((args, kwargs), c) in enumerate(zip(calls, cpus))}
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                index = pending.pop(ref)
                try:
                    result, error = ray.get(ref), None
                except ray.exceptions.RayTaskError as exc:  # fn raised: hand over its own exception
                    result, error = None, exc.as_instanceof_cause() if hasattr(exc, "as_instanceof_cause") else exc
                except ray.exceptions.RayError as exc:  # the worker or node died
                    result, error = None, exc
                on_done(index, result, error)
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref)  # a KeyboardInterrupt inside the task: it saves its population
        if pending:
            ray.wait(list(pending), num_returns=len(pending), timeout=stop_wait_s)
        raise
