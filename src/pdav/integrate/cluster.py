"""Running independent tasks in-process or on a Dask cluster, through one code path.

A *task* is a picklable zero-argument callable (a ``functools.partial`` of a module-level
function), so the same object runs in this process or on a ``dask.distributed`` worker.
:func:`run_tasks` yields ``(index, result)`` as tasks finish; callers store each result as
it arrives (that is what makes sweeps resumable) and never depend on the finishing order.

Schedulers (the ``--scheduler`` option of ``pdav basin`` / ``pdav sweep``):

- ``"local"`` (the default): start a :class:`distributed.LocalCluster` for the duration of
  the run, one single-threaded worker process per core unless told otherwise;
- ``"none"``: run in this process, without Dask (the reference path in tests);
- anything else: the address of an existing scheduler (``tcp://host:8786``).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from pdav.errors import ParameterError, PdavError

__all__ = ["ClusterError", "open_client", "run_tasks"]


class ClusterError(PdavError, RuntimeError):
    """The Dask scheduler could not be reached or started."""


@contextlib.contextmanager
def open_client(
    scheduler: str | None = "local",
    *,
    n_workers: int | None = None,
    processes: bool = True,
) -> Iterator[Any]:
    """Yield a ``distributed.Client`` for ``scheduler`` (or ``None`` for ``"none"``).

    ``n_workers`` defaults to the number of CPU cores; each worker gets one thread, since
    one XLA computation already keeps a core busy; a given ``n_workers`` must be >= 1
    (checked first, whatever the scheduler).
    """
    if n_workers is not None and not (
        isinstance(n_workers, int) and not isinstance(n_workers, bool) and n_workers >= 1
    ):
        raise ParameterError("n_workers", n_workers, "must be a positive number of worker processes")
    if scheduler is None or scheduler == "none":
        yield None
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError as e:  # pragma: no cover - dask is a dependency
        raise ClusterError(
            f"dask.distributed is not installed ({e}); pip install 'dask[distributed]'"
        ) from None
    if scheduler == "local":
        workers = max(1, os.cpu_count() or 1) if n_workers is None else n_workers
        try:
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=processes,
                dashboard_address=None,
            )
        except Exception as e:
            raise ClusterError(f"could not start a local Dask cluster: {e}") from None
        try:
            with Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    try:
        client = Client(scheduler, timeout=10)
    except Exception as e:
        raise ClusterError(
            f"cannot reach the Dask scheduler at {scheduler!r}: {e}; "
            "give an address such as tcp://host:8786, 'local' or 'none'"
        ) from None
    try:
        yield client
    finally:
        client.close()


def run_tasks(
    client: Any, tasks: Iterable[Callable[[], Any]], *, threads: int = 1
) -> Iterator[tuple[int, Any]]:
    """Run zero-argument ``tasks``; yield ``(index, result)`` in the order they finish.

    With ``client = None`` the tasks run here, on ``threads`` threads (XLA releases the
    GIL while it computes, so two threads keep two cores busy); otherwise each is
    submitted to the Dask client (``pure=False``: every task is computed, none is taken
    from a cache of an earlier run).
    """
    tasks = list(tasks)
    if client is None and (threads <= 1 or len(tasks) <= 1):
        for i, task in enumerate(tasks):
            yield i, task()
        return
    if client is None:
        from concurrent.futures import ThreadPoolExecutor, as_completed

        pool = ThreadPoolExecutor(max_workers=threads)
        try:
            futs = {pool.submit(task): i for i, task in enumerate(tasks)}
            for fut in as_completed(futs):
                yield futs[fut], fut.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return
    from distributed import as_completed

    futures = [client.submit(task, pure=False) for task in tasks]
    index = {f.key: i for i, f in enumerate(futures)}
    try:
        for fut in as_completed(futures):
            yield index[fut.key], fut.result()
    finally:
        for f in futures:
            f.cancel()
