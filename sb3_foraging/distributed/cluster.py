"""Starting or joining Ray, once for every use of it in the package (the suite's tasks and the
parallel rounds), and where a process runs."""

from __future__ import annotations

import contextlib
import os
from typing import Any, Iterator, Optional

__all__ = ["init_ray", "node_label", "ray_session"]


#: Ray's environment flag for the niceness its workers add to the driver's (Ray's default: 15)
WORKER_NICENESS = "RAY_worker_niceness"


def init_ray(address: Optional[str] = None, num_cpus: Optional[int] = None) -> dict:
    """Start Ray here (``address=None``) or join a cluster; returns the cluster's resources.

    A Ray started here runs its workers at the driver's own priority (``RAY_worker_niceness=0``
    unless the environment sets it): they do the training, and at Ray's default niceness of 15
    any other process on the machine would take their CPU, so a run's wall time would depend on
    its neighbours. A cluster keeps the setting its ``ray start`` was given.
    """
    import ray

    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True,
                                  "ignore_reinit_error": True}
        if address is None:
            os.environ.setdefault(WORKER_NICENESS, "0")
            kwargs["num_cpus"] = num_cpus
        else:
            if num_cpus is not None:
                raise ValueError(f"num_cpus={num_cpus} applies only to a local Ray (no --address); "
                                 f"a cluster's CPUs are set by its `ray start --num-cpus`")
            kwargs["address"] = address
        ray.init(**kwargs)
    return dict(ray.cluster_resources())


@contextlib.contextmanager
def ray_session(address: Optional[str] = None, num_cpus: Optional[int] = None) -> Iterator[dict]:
    """:func:`init_ray` for a block; Ray is shut down at its end if the block started it (a
    process that calls the suite twice, such as a test, then gets a fresh Ray each time)."""
    import ray

    started = not ray.is_initialized()
    resources = init_ray(address, num_cpus)
    try:
        yield resources
    finally:
        if started:
            ray.shutdown()


def node_label() -> str:
    """``host:node-id`` (first 8 hex digits) of the Ray node this process runs on."""
    import socket

    import ray

    return f"{socket.gethostname()}:{ray.get_runtime_context().get_node_id()[:8]}"
