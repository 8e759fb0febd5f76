"""Running independent tasks in-process or on a Dask cluster, through one code path.

A *task* is a picklable zero-argument callable (a ``functools.partial`` of a module-level
function), so the same object runs in this process or on a ``dask.distributed`` worker.
:func:`run_tasks` yields ``(index, result)`` as tasks finish; callers store each result as
it arrives (that is what makes sweeps resumable) and never depend on the finishing order.

Schedulers (the ``--scheduler`` option of ``pdav basin`` / ``pdav sweep``):

- ``"local"`` (the default): start a :class:`distributed.LocalCluster` for the duration of
  the run, one single-threaded worker process per core unless told otherwise. It is
  private: scheduler and workers listen on 127.0.0.1 only, speak TLS with credentials
  made for this run (``distributed.security.Security.temporary()``: a fresh CA and
  certificate in memory, required of every peer), so another process of any user cannot
  connect and run code; no dashboard is served and the HTTP servers distributed starts
  anyway have no routes and listen on a random port (not 8787);
- ``"none"``: run in this process, without Dask (the reference path in tests);
- anything else: the address of an existing scheduler (``tcp://host:8786``); the user's
  own security settings (dask config ``distributed.comm.tls.*``) apply to it.
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Callable, Generator, Iterable, Iterator
from typing import Any

from pdav.errors import ParameterError, PdavError

__all__ = ["ClusterError", "open_client", "run_tasks", "check_scheduler_address", "CONNECT_TIMEOUT"]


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
        from distributed import Client
    except ImportError as e:  # pragma: no cover - dask is a dependency
        raise ClusterError(
            f"dask.distributed is not installed ({e}); pip install 'dask[distributed]'"
        ) from None
    if scheduler == "local":
        workers = max(1, os.cpu_count() or 1) if n_workers is None else n_workers
        with _private_cluster(workers, processes) as (cluster, security):
            with Client(cluster, security=security) as client:
                yield client
        return
    addr = check_scheduler_address(scheduler)
    try:
        client = Client(addr, timeout=CONNECT_TIMEOUT)
    except Exception as e:  # its text can be anything (one said "Unable to allocate 3 EiB")
        raise ClusterError(
            f"cannot reach the Dask scheduler at {addr[:80]!r} within {CONNECT_TIMEOUT:g} s "
            f"({type(e).__name__}): check the address and that `dask scheduler` runs there, "
            "or use --scheduler local or none"
        ) from None
    try:
        yield client
    finally:
        client.close()


#: seconds to wait for a user-given scheduler
CONNECT_TIMEOUT = 10.0
_ADDRESS = re.compile(r"^(tcp|tls|ucx|ws|wss)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):([0-9]{1,5})$")


def check_scheduler_address(scheduler: str) -> str:
    """``scheduler`` if it reads as ``protocol://host:port``; else a one-line ClusterError."""
    m = _ADDRESS.match(scheduler.strip())
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise ClusterError(
            f"--scheduler {scheduler[:60]!r} is not 'local', 'none' or an address such as "
            "tcp://host:8786 (protocol tcp, tls, ucx, ws or wss; a port 1-65535)"
        )
    return scheduler.strip()


def _quiet_resource_tracker() -> None:
    """Start multiprocessing's resource tracker with its stderr on /dev/null.

    When Ctrl-C ends pdav from its signal handler (an immediate exit: see pdav.cli.main),
    the tracker still removes the worker processes' semaphores, but it also prints a
    multi-line "leaked semaphore objects" warning after pdav's one line; started here
    (once, before the cluster's processes), it does the cleaning without the noise.
    """
    from multiprocessing import resource_tracker

    try:
        saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    except OSError:  # pragma: no cover - no stderr to protect
        return
    try:
        os.dup2(devnull, 2)
        resource_tracker.ensure_running()
    except Exception:  # pragma: no cover - the tracker then starts as usual later
        pass
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


@contextlib.contextmanager
def _private_cluster(workers: int, processes: bool) -> Iterator[tuple[Any, Any]]:
    """A LocalCluster only this process can use (see the module docstring)."""
    import dask
    from distributed import LocalCluster

    security = None
    if processes:
        _quiet_resource_tracker()
    if processes:  # worker processes talk over sockets: TLS with this run's credentials
        try:
            from distributed.security import Security

            security = Security.temporary()
        except ImportError as e:
            raise ClusterError(
                f"the private local cluster needs the cryptography package ({e}): "
                "pip install cryptography, or use --scheduler none"
            ) from None
    secure = {"host": "127.0.0.1", "protocol": "tls", "security": security} if processes else {}
    no_http: dict[str, list[str]] = {
        "distributed.scheduler.http.routes": [],
        "distributed.worker.http.routes": [],
    }
    try:
        with dask.config.set(no_http):
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=processes,
                dashboard_address=None,
                # the scheduler's HTTP server starts even without a dashboard: no routes,
                # a random port on loopback
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                **secure,
            )
    except Exception as e:
        raise ClusterError(f"could not start a local Dask cluster: {str(e)[:120]}") from None
    try:
        yield cluster, security
    finally:
        cluster.close()


def run_tasks(
    client: Any, tasks: Iterable[Callable[[], Any]], *, threads: int = 1, stop: Any = None
) -> Generator[tuple[int, Any], None, None]:
    """Run zero-argument ``tasks``; yield ``(index, result)`` in the order they finish.

    With ``client = None`` the tasks run here, on ``threads`` threads (XLA and the Numba
    kernels release the GIL while they compute, so two threads keep two cores busy), and
    ``stop`` (a :class:`threading.Event`, if given) is set when the iteration ends, by an
    exception or by closing it, for tasks that poll it; the tasks not started are
    cancelled. Otherwise each is submitted to the Dask client (``pure=False``: every task is
    computed, none is taken from a cache of an earlier run) and cancelled the same way.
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
            if stop is not None:
                stop.set()
            pool.shutdown(wait=True, cancel_futures=True)
        return
    from distributed import as_completed as dask_as_completed

    futures = [client.submit(task, pure=False) for task in tasks]
    index = {f.key: i for i, f in enumerate(futures)}
    try:
        for fut in dask_as_completed(futures):
            yield index[fut.key], fut.result()
    finally:
        for f in futures:
            f.cancel()
