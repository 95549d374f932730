"""The Dask cluster of a batch: a local one of pinned single-thread workers, or a running one to connect to.

``dask.distributed`` is imported only here and only when a cluster is
needed: ``import affmotion.batch`` and ``affmotion --help`` work without it.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from typing import Any

from ..errors import InputError

__all__ = ["INSTALL_HINT", "WORKER_ENVIRONMENT", "client_for", "connect", "distributed_module", "local_client"]

INSTALL_HINT = "pip install 'affmotion[batch]'"
# Environment of local worker processes, set before they start (Dask's distributed.nanny.pre-spawn-environ):
# one BLAS / OpenMP / numba thread each (a worker is one core), and glibc's heap trimmed only above 32 MiB.
# Dask's own 64 KiB trim threshold returns memory to the system after every task, and a task thread (not the
# main thread: its own malloc arena) then faults its pages in again: measured 290 page faults and +10 % time
# per paper-size file.
WORKER_ENVIRONMENT = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
    "MALLOC_TRIM_THRESHOLD_": str(32 << 20),
}


def distributed_module() -> Any:
    """``dask.distributed``, imported now.

    Raises
    ------
    ImportError
        Without it, naming the ``pip install`` to run.
    """
    try:
        import distributed
    except ImportError:
        raise ImportError(f"affmotion batch needs dask.distributed: {INSTALL_HINT}") from None
    return distributed


@contextlib.contextmanager
def local_client(workers: int | None = None, *, retries: int = 2) -> Iterator[Any]:
    """A ``distributed.Client`` of a new :class:`distributed.LocalCluster`, closed on exit.

    ``workers`` processes (default: the number of cores) with one thread each,
    BLAS, OpenMP and numba held to one thread (``WORKER_ENVIRONMENT``); a task
    whose worker dies is rerun elsewhere, ``retries`` times at most (Dask's
    ``distributed.scheduler.allowed-failures``). Every task goes to a worker's
    queue at once (``worker-saturation: inf``: no round trip to the scheduler
    between short tasks; idle workers steal queued ones). The dashboard, if
    bokeh is installed, is on a free port. On Linux, with at least as many
    cores as workers, worker k runs on the k-th core this process may use
    (``os.sched_setaffinity``): the same file then costs a worker about the
    CPU time it costs a plain loop (1.03–1.06 of it, against 1.10–1.21
    unpinned, benchmarks/bench_batch.py). ``AFFMOTION_BATCH_PIN=0`` turns that
    off (for two batches at once on one machine, whose workers would share
    the first cores).

    Raises
    ------
    ImportError
        Without dask.distributed, naming the ``pip install`` to run.
    """
    distributed = distributed_module()
    import dask

    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise InputError(f"batch: expected at least 1 worker, got {n}")
    environ = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **WORKER_ENVIRONMENT}
    settings = {
        "distributed.scheduler.allowed-failures": retries,
        "distributed.scheduler.worker-saturation": float("inf"),
        "distributed.nanny.pre-spawn-environ": environ,
    }
    # Dask's nanny puts the workers' environment (and PYTHONHASHSEED, its parent's pid) into this process's
    # os.environ before it spawns one (at start and after a worker died); the caller gets its own back at the end.
    saved = dict(os.environ)
    try:
        with dask.config.set(settings):
            cluster = distributed.LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # a free port (no warning when 8787 is taken); no dashboard without bokeh
                silence_logs=logging.ERROR,
                env=dict(WORKER_ENVIRONMENT),  # over the caller's own values too (pre-spawn-environ yields to them)
            )
            try:
                client = distributed.Client(cluster)
                try:
                    if _pin_workers(n):
                        client.register_plugin(_pin_to_core_plugin(distributed), name="affmotion-pin-to-core")
                    yield client
                finally:
                    client.close()
            finally:
                cluster.close()
    finally:
        for name in set(os.environ) - set(saved):
            del os.environ[name]
        os.environ.update(saved)


def _pin_workers(workers: int) -> bool:
    """Whether local workers get a core each: Linux, enough cores, and not ``AFFMOTION_BATCH_PIN=0``."""
    if os.environ.get("AFFMOTION_BATCH_PIN", "1") == "0" or not hasattr(os, "sched_setaffinity"):
        return False
    return workers <= len(os.sched_getaffinity(0))


def _pin_to_core_plugin(distributed: Any) -> Any:
    """A worker plugin: local worker ``name`` k runs on the k-th core this process may use (one core each)."""

    class PinToCore(distributed.WorkerPlugin):
        def setup(self, worker: Any) -> None:
            cores = sorted(os.sched_getaffinity(0))
            if isinstance(worker.name, int):
                os.sched_setaffinity(0, {cores[worker.name % len(cores)]})

    return PinToCore()


def connect(address: str, timeout: float = 10.0) -> Any:
    """A ``distributed.Client`` of the running scheduler at ``address`` (``tcp://host:8786``)."""
    distributed = distributed_module()
    try:
        return distributed.Client(address, timeout=timeout)
    except (OSError, TimeoutError) as error:
        raise OSError(f"batch: cannot reach the Dask scheduler at {address}: {error}") from None


@contextlib.contextmanager
def client_for(client: Any, workers: int | None, retries: int) -> Iterator[Any]:
    """``client`` itself when given (the caller closes it), else a :func:`local_client` for the run."""
    if client is not None:
        yield client
        return
    with local_client(workers, retries=retries) as made:
        yield made
