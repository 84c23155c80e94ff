"""Where many independent jobs run: on this machine's processes (the default) or on a Ray
cluster (``ray`` from the package registry, an optional extra: ``pip install -e ".[ray]"``).

``ray_session(address, cpus)`` connects to the cluster at ``address`` (or ``RAY_ADDRESS``),
else starts a Ray instance on this machine with ``cpus`` CPUs, and shuts down what it
started. A job's result must not depend on where it ran: collections and sweeps give the
same data hashes and summaries on either (tested).
"""

from __future__ import annotations

import os
from contextlib import contextmanager

EXECUTORS = ("local", "ray")


def _ray():
    try:
        import ray
    except ImportError:
        raise ValueError('--executor ray needs Ray: pip install -e ".[ray]"') from None
    return ray


@contextmanager
def ray_session(address: str | None = None, cpus: int | None = None):
    ray = _ray()
    address = address or os.environ.get("RAY_ADDRESS")
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def ray_map_actors(actor_cls, init_args: tuple, method: str, jobs: list, n: int, address: str | None = None):
    """``getattr(actor, method)(job)`` for every job, in order, on ``n`` actors of
    ``actor_cls(*init_args)`` (one CPU each) spread over the cluster; yields the results."""
    with ray_session(address, n) as ray:
        from ray.util import ActorPool

        remote = ray.remote(num_cpus=1)(actor_cls)
        pool = ActorPool([remote.remote(*init_args) for _ in range(max(1, min(n, len(jobs))))])
        yield from pool.map(lambda actor, job: getattr(actor, method).remote(job), jobs)
