"""Where the cells run: an embedded Dask LocalCluster (worker processes of one thread each), an existing
Dask cluster (a Client or a scheduler address), or any concurrent.futures.Executor."""
from __future__ import annotations

import contextlib
import logging
import os
import sys
from concurrent.futures import Executor

from .cell import ONE_THREAD, run_cell, warm_cell


def physical_cores() -> int:
    """The machine's physical cores (psutil's count where it is installed), at least 1."""
    try:
        import psutil
        count = psutil.cpu_count(logical=False)
    except ImportError:
        count = None
    return max(1, count or os.cpu_count() or 1)


@contextlib.contextmanager
def local_cluster(workers: int | None = None, warm: dict | None = None):
    """A Dask Client on a LocalCluster of ``workers`` processes (default: the physical cores), one thread
    each, Numba/OpenMP/MKL/OpenBLAS set to one thread in the workers' environment before they start, inertia
    imported by each worker as it starts. With ``warm`` (a cell's task), every worker runs that cell for one
    frame before the client is handed out, so that loading the compiled kernels is part of the start-up. A
    worker that dies has its cell tried once more, then the cell is marked failed."""
    import dask
    from distributed import Client, LocalCluster
    saved = {k: os.environ.get(k) for k in ONE_THREAD}
    config = {"distributed.nanny.pre-spawn-environ": {**dask.config.get("distributed.nanny.pre-spawn-environ", {}),
                                                       **ONE_THREAD},
              "distributed.scheduler.allowed-failures": 1,
              # the statistical profiler samples the cell's thread for the dashboard, which is off
              "distributed.worker.profile.enabled": False}
    try:
        with dask.config.set(config):
            # no dashboard; the scheduler's other HTTP routes (health, metrics) on a free local port, as the
            # default 8787 may be another cluster's
            with LocalCluster(n_workers=workers or physical_cores(), threads_per_worker=1, processes=True,
                              dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                              env=dict(ONE_THREAD), silence_logs=logging.ERROR,
                              preload=["inertia.sweeps.cell"]) as cluster, Client(cluster) as client:
                if warm is not None:
                    warm_up(client, warm)
                yield client
    finally:
        # the nannies set the variables in this process before spawning each worker: restore them
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def warm_up(client, task: dict) -> None:
    """Run ``task`` for one frame on every worker of ``client`` (outputs discarded, failures ignored), so that
    each worker has imported the simulation and loaded the kernels the sweep's cells call. Not done for a scene
    with python forces: the user's code runs only in its cells."""
    from distributed import wait
    if task.get("allow_python"):
        return
    futures = [client.submit(warm_cell, task, workers=[address], allow_other_workers=True, pure=False,
                             key=f"inertia-warm-{task['id']}-{n}")
               for n, address in enumerate(client.scheduler_info()["workers"])]
    wait(futures)


@contextlib.contextmanager
def remote_client(address: str):
    """A Dask Client on the scheduler at ``address`` (tcp://HOST:PORT)."""
    from distributed import Client
    from ..errors import InertiaError
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:  # ValueError: an address distributed cannot parse
        raise InertiaError(f"--scheduler: cannot reach a Dask scheduler at {address}: {exc}") from None
    try:
        yield client
    finally:
        client.close()


def is_dask_client(client) -> bool:
    """Whether ``client`` is a Dask distributed Client (rather than a concurrent.futures.Executor).

    Args:
        client: The sweep's client or executor.

    Returns:
        True for a Dask Client.
    """
    return type(client).__module__.startswith("distributed") and hasattr(client, "scheduler")


def execute(client, tasks: list[dict], on_row) -> None:
    """Run every task on ``client``, calling ``on_row(row)`` as each finishes.

    A task whose worker died (twice, with Dask) gives a failed row. Ctrl-C cancels what has not finished.

    Args:
        client: A Dask Client or a concurrent.futures.Executor.
        tasks: The cells' tasks (``cell.cell_task``).
        on_row: Called with each finished cell's row (a dict).
    """
    if not tasks:
        return
    if is_dask_client(client):
        from distributed import as_completed
        futures = {client.submit(run_cell, task, key=f"inertia-cell-{task['id']}", pure=False, retries=1):
                   task for task in tasks}
        completed = as_completed(futures)
    elif isinstance(client, Executor):
        from concurrent.futures import as_completed
        futures = {client.submit(run_cell, task): task for task in tasks}
        completed = as_completed(futures)
    else:
        raise TypeError(f"client must be a dask Client or a concurrent.futures.Executor, got {type(client)}")
    try:
        for future in completed:
            task = futures[future]
            try:
                row = future.result()
            except Exception as exc:  # the worker died (KilledWorker, BrokenProcessPool) or could not run it
                row = {"cell": task["id"], **task["values"], "status": "failed",
                       "message": f"{type(exc).__name__}: {exc}"}
            on_row(row)
    except KeyboardInterrupt:
        for future in futures:
            future.cancel()
        print("inertia: interrupted; the cells that finished are kept", file=sys.stderr)
        raise
