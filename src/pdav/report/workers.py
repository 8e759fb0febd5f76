"""Run the studies of ``pdav reproduce`` in worker processes (two on two cores).

The studies are independent: each takes the scenario and a folder and returns a
:class:`~pdav.report.model.Section` (plain, picklable data). Each runs in a *spawned*
process (JAX's and Numba's thread pools do not survive ``fork``), writing into a private
folder of its own inside the stage, so that the files each study wrote are known exactly
(the cache keeps them) and two studies cannot overwrite each other's files. The largest
studies are handed out first, so the two workers finish together.

Progress is coarse-grained from the children (a study's sub-steps, at most every 0.2 s)
through one queue the parent drains. A worker dies with its parent: it takes the default
action on SIGINT and SIGTERM (the stage it writes into is discarded by the parent), and on
Linux the kernel kills it when the parent goes (``PR_SET_PDEATHSIG``), with a watchdog
thread as the fallback elsewhere.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import queue
import threading
import time
import warnings
from collections.abc import Callable
from pathlib import Path

from pdav._gc import fewer_collections
from pdav.errors import PdavError
from pdav.model.params import Scenario
from pdav.report.model import Section

__all__ = ["report_workers", "picklable", "run_in_workers", "ENV"]

#: environment variable: how many processes run the studies (1: all in this process)
ENV = "PDAV_REPORT_WORKERS"

_PROGRESS = None  # the queue to the parent, in a worker
_THROTTLE_S = 0.2


def report_workers() -> int:
    """How many worker processes ``pdav reproduce`` uses: ``PDAV_REPORT_WORKERS`` if set,
    else the CPUs this process may run on, at most 2 (the studies' sizes leave a third idle)."""
    env = os.environ.get(ENV, "").strip()
    if env:
        try:
            n = int(env)
        except ValueError:
            n = 0
        if n < 1:
            raise PdavError(
                f"{ENV}={env[:20]!r} is not a positive whole number: set it to 1 (no workers) or 2"
            )
        return n
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cpus = os.cpu_count() or 1
    return max(1, min(2, cpus))


def picklable(obj: object) -> bool:
    """Whether ``obj`` can be sent to a worker process (a module-level function or a
    :func:`functools.partial` of one; not a closure or a lambda)."""
    try:
        pickle.dumps(obj)
    except Exception:  # noqa: BLE001 - pickle raises many kinds (PicklingError, AttributeError, TypeError)
        return False
    return True


def _die_with_parent(parent: int) -> None:
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1 (linux/prctl.h)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent went before prctl took hold
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.25)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _init(progress_queue, parent: int) -> None:
    import signal

    global _PROGRESS
    _PROGRESS = progress_queue
    # the default action: a worker's files go with the parent's stage, nothing to unwind
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent)


def _work(name: str, study, sc: Scenario, folder: str) -> tuple[Section, list]:
    from pdav.report.run_study import run_study

    last = [0.0]

    def step(n: str, done: int, total: int) -> None:
        now = time.monotonic()
        if _PROGRESS is not None and (now - last[0] >= _THROTTLE_S or done >= total):
            last[0] = now
            _PROGRESS.put(("step", n, done, total))

    if _PROGRESS is not None:
        _PROGRESS.put(("begin", name))
    # a study's warnings go back with its section, to be shown as the parent shows its own
    # (after the command, one line each), not on the worker's stderr under the bar
    with warnings.catch_warnings(record=True) as caught, fewer_collections():
        sec = run_study(study, name, sc, Path(folder), step)
    return sec, [(str(w.message), w.category, w.filename, w.lineno) for w in caught]


def run_in_workers(
    jobs: list[tuple[str, object, Path]],
    sc: Scenario,
    workers: int,
    on_step: Callable[[str, int, int], None] | None,
    on_result: Callable[[str, Section], None],
    *,
    on_begin: Callable[[str], None] | None = None,
    meanwhile: Callable[[], None] | None = None,
) -> None:
    """Run each ``(name, study, folder)`` of ``jobs`` (in this order: largest first) in one
    of ``workers`` spawned processes; ``on_result(name, section)`` is called in this thread
    as each finishes, ``on_begin(name)`` (from another thread) when one begins, and
    ``meanwhile()`` here once all are handed out. The first study that raises stops the
    others (its error is raised here); so does an interrupt. When this raises, every worker
    has exited; when it returns, every study is done and the workers are exiting."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("spawn")
    with _worker_environment():  # the queue's lock starts multiprocessing's resource tracker
        progress_queue = ctx.Queue()
    stop = threading.Event()

    def drain() -> None:
        while not stop.is_set():
            try:
                msg = progress_queue.get(timeout=0.1)
            except queue.Empty:
                continue
            except (EOFError, OSError, ValueError):  # the queue was closed
                return
            if msg[0] == "begin":
                if on_begin is not None:
                    on_begin(msg[1])
            elif on_step is not None:
                on_step(*msg[1:])

    drainer = threading.Thread(target=drain, daemon=True)
    # a crashed worker (killed for memory, say) raises BrokenProcessPool here, not a hang
    pool = ProcessPoolExecutor(
        min(workers, len(jobs)), mp_context=ctx, initializer=_init, initargs=(progress_queue, os.getpid())
    )
    ok = False
    try:
        drainer.start()
        with _worker_environment():  # the workers start at the first submits
            pending = {pool.submit(_work, name, study, sc, str(folder)): name for name, study, folder in jobs}
        if meanwhile is not None:
            meanwhile()
        while pending:
            finished, _ = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for fut in finished:
                name = pending.pop(fut)
                try:
                    sec, caught = fut.result()  # raises the study's error
                except BrokenProcessPool:
                    raise ChildProcessError(
                        f"the worker process running study {name} died (killed for memory?); "
                        f"run again with {ENV}=1 to run the studies in one process"
                    ) from None
                for message, category, filename, lineno in caught:
                    warnings.warn_explicit(message, category, filename, lineno)
                on_result(name, sec)
        ok = True
    finally:
        if not ok:
            _terminate(pool)
        # on success every study is done: the workers' exit (about 1 s of interpreter
        # teardown) overlaps with the page being written
        pool.shutdown(wait=not ok, cancel_futures=True)
        stop.set()
        drainer.join()
        progress_queue.close()


#: set in the workers' environment unless the user set them: one BLAS thread per worker.
#: OpenBLAS's threads wait for work spinning, so two workers' pools of two threads each on
#: two cores took more CPU time (one pair of `pdav reproduce --no-cache` runs: 40 s against
#: 32 s); the numbers are the same (summary.json, the NetCDF data and every PNG compared equal).
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


#: a warning filter (``PYTHONWARNINGS`` syntax) for the resource tracker's shutdown warning
QUIET_TRACKER = "ignore::UserWarning:multiprocessing.resource_tracker"


@contextlib.contextmanager
def _worker_environment():
    """:data:`WORKER_ENV` in ``os.environ`` while the workers are spawned (they inherit it).

    Also :data:`QUIET_TRACKER` among the warning filters: multiprocessing's resource tracker
    (a process started with the first queue) warns of "leaked semaphores" when an interrupt
    ends this process at once (the CLI's handler does), which is expected there and would be
    a second line after "pdav: interrupted".
    """
    old = {k: os.environ.get(k) for k in (*WORKER_ENV, "PYTHONWARNINGS")}
    os.environ.update({k: v for k, v in WORKER_ENV.items() if old[k] is None})
    os.environ["PYTHONWARNINGS"] = ",".join(w for w in (old["PYTHONWARNINGS"], QUIET_TRACKER) if w)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _terminate(pool) -> None:
    """Stop every worker of ``pool`` now (Python 3.14 has ``terminate_workers``)."""
    kill = getattr(pool, "terminate_workers", None)
    if kill is not None:
        kill()
        return
    procs = list(getattr(pool, "_processes", {}).values())
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)
