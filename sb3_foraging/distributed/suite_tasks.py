"""Many independent runs as Ray tasks: one CPU each, torch pinned to one thread.

:func:`run_tasks` is what the suite schedules its populations with; Ray does the scheduling
(no process pool of our own). With ``address=None`` Ray starts on this machine (``ray.init()``);
``"auto"`` or ``"ray://host:port"`` joins a running cluster. Each call of ``fn`` runs in a Ray
worker with the keyword ``node`` set to where it landed (``host:node-id``); results come back in
the order they finish, through ``on_done(index, result, error)``, so a failed task is reported
with its error and the others go on.

Ctrl-C / SIGTERM in the driver stops the tasks through a small actor, :class:`_Stops`: each task
watches it from a thread and, when a stop is asked, records it
(:func:`~sb3_foraging.utils.signals.request_stop`); the run raises it at its next turn boundary,
saves as on Ctrl-C, and reports its end to the actor. The driver waits for those reports, cancels
the tasks still queued, and propagates. (``ray.cancel`` of a running task did not reach the
training runs: their ``KeyboardInterrupt`` never came, and Ray's shutdown then killed them
mid-rollout.)

A run in parallel rounds trains on its own Ray actors, one CPU each (``distributed.rounds``): its
task asks for no CPU of its own (it mostly waits on its actors), so ``cpus`` gives 0 for it;
:func:`check_cpus` says before anything starts when a run needs more CPUs than the cluster has.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Any, Callable, Optional, Sequence

from sb3_foraging.distributed.cluster import init_ray, node_label

__all__ = ["check_cpus", "init_ray", "node_label", "run_tasks"]


class _Stops:
    """Between the driver and its tasks: whether a stop is asked (and which signal), which tasks
    have started, and which have ended (returned, failed or stopped and saved)."""

    def __init__(self) -> None:
        self.signum: Optional[int] = None
        self.started: set[int] = set()
        self.ended: set[int] = set()

    def ask(self, signum: int) -> None:
        self.signum = int(signum)

    def asked(self) -> Optional[int]:
        return self.signum

    def start(self, index: int) -> None:
        self.started.add(int(index))

    def end(self, index: int) -> None:
        self.ended.add(int(index))

    def not_started(self, indices: Sequence[int]) -> list[int]:
        return [i for i in indices if i not in self.started]

    def running(self, indices: Sequence[int]) -> list[int]:
        return [i for i in indices if i in self.started and i not in self.ended]


def _watch(stops: Any, done: threading.Event, every_s: float = 1.0) -> None:
    """In a task's side thread: turn the driver's stop into this process's stop request."""
    import ray

    from sb3_foraging.utils.signals import request_stop

    while not done.wait(every_s):
        try:
            signum = ray.get(stops.asked.remote())
        except Exception:  # the driver (and its actor) are gone: nothing to hear any more
            return
        if signum is not None:
            request_stop(signum)
            return


def _call(fn: Callable, args: tuple, kwargs: dict, threads: int, index: int = 0, stops: Any = None) -> Any:
    """The body of every task: one torch thread, the node recorded, a watch on the driver's stop,
    then ``fn``; the task's start and end (whatever the outcome) are reported to ``stops``."""
    import ray

    from sb3_foraging.utils.signals import deferred_stop, request_stop

    request_stop(None)  # a reused worker: no stop left over from its last task
    done = threading.Event()
    if stops is not None:
        # not waited for: a task blocked in ray.get lends its CPU to the next queued task
        stops.start.remote(index)
        threading.Thread(target=_watch, args=(stops, done), daemon=True, name="stop-watch").start()
    try:
        os.environ.setdefault("OMP_NUM_THREADS", str(threads))
        import torch

        torch.set_num_threads(threads)
        return fn(*args, node=node_label(), **kwargs)
    finally:
        done.set()
        if stops is not None:
            with deferred_stop():  # a second interrupt must not lose the report
                ray.get(stops.end.remote(index))


def _stop_all(stops: Any, pending: dict, signum: int, timeout_s: float) -> list[int]:
    """Ask every task to stop, cancel the ones still queued, and wait until the started ones
    have ended (or ``timeout_s``); returns those still running. A second Ctrl-C stops the wait."""
    import ray

    indices = list(pending.values())
    ray.get(stops.ask.remote(signum))
    queued = set(ray.get(stops.not_started.remote(indices)))
    for ref, index in pending.items():
        if index in queued:
            ray.cancel(ref)
    deadline = time.monotonic() + timeout_s
    running = indices
    try:
        while running and time.monotonic() < deadline:
            running = ray.get(stops.running.remote(running))
            if running:
                time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    return running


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
              threads: int = 1, stop_wait_s: float = 300.0, cpus: Optional[Sequence[float]] = None) -> None:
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
    stops = ray.remote(num_cpus=0)(_Stops).remote()
    task = ray.remote(max_retries=retries, retry_exceptions=False)(_call)
    pending = {task.options(num_cpus=c).remote(fn, tuple(args), dict(kwargs), threads, i, stops): i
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
    except KeyboardInterrupt as exc:
        from sb3_foraging.utils.signals import stop_exit_status

        still = _stop_all(stops, pending, stop_exit_status(exc) - 128, stop_wait_s)
        if still:
            print(f"{len(still)} task(s) did not end within {stop_wait_s:.0f} s of the stop; they go on from "
                  f"their last checkpoint", flush=True)
        raise
