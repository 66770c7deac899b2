"""Dask clients for the workbench: a local cluster by default, or an existing scheduler."""

import logging
import os

__all__ = ["dask_client", "close_client", "warm_up", "warm_up_worker"]

#: BLAS and OpenMP pinned to one thread in every local worker: the workers are the
#: parallelism, and a shared machine's cores are not oversubscribed.
_PINNED = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def dask_client(scheduler=None, workers=None):
    """(client, cluster): connected to ``scheduler``, else on a new LocalCluster of ``workers``
    process workers (one thread each, BLAS pinned); cluster is None for a given scheduler."""
    import dask
    from dask.distributed import Client, LocalCluster
    if scheduler:
        return Client(scheduler, timeout="20s"), None
    env = {k: "1" for k in _PINNED}
    env["MPLBACKEND"] = "Agg"
    # Dask starts its workers with MALLOC_TRIM_THRESHOLD_=65536 (to return memory to the
    # system); an explicit threshold also switches off glibc's adaptive mmap threshold, so
    # every temporary array above 128 kB is mapped and unmapped again, and the workbench's
    # numerical loops, which allocate such temporaries at every step, page-fault at every
    # step: about twice their time in a process without it. Unset, glibc's defaults apply.
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR, env=env)
    return Client(cluster), cluster


def close_client(client, cluster):
    """Close what :func:`dask_client` opened (a given scheduler is left running)."""
    client.close()
    if cluster is not None:
        cluster.close()


def warm_up_worker():
    """Import the workbench and run one small scenario's core section on this process: the
    one-time costs (imports, BLAS and plugin start-up, first-call caches) that would otherwise
    land in the first task's seconds. Returns its seconds."""
    import time
    t0 = time.perf_counter()
    from threadpoolctl import threadpool_limits

    from .loader import load_scenario
    from .runner import run_scenario
    with threadpool_limits(limits=1):
        run_scenario(load_scenario("path_5"), sections=("core",))
    return time.perf_counter() - t0


def warm_up(client):
    """Run :func:`warm_up_worker` once on every worker of ``client``; returns {worker address:
    seconds}, reported once by the caller so that a task's seconds are its compute alone."""
    return client.run(warm_up_worker)
