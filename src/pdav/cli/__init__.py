"""The ``pdav`` command line. Each command is one module; all register on one Typer app."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import warnings

import typer

from pdav._gc import fewer_collections

# command modules register themselves on import
from pdav.cli import basin as _basin  # noqa: F401
from pdav.cli import crosscheck as _crosscheck  # noqa: F401
from pdav.cli import design as _design  # noqa: F401
from pdav.cli import export as _export  # noqa: F401
from pdav.cli import frequency as _frequency  # noqa: F401
from pdav.cli import linearize as _linearize  # noqa: F401
from pdav.cli import manifold as _manifold  # noqa: F401
from pdav.cli import margins as _margins  # noqa: F401
from pdav.cli import montecarlo as _montecarlo  # noqa: F401
from pdav.cli import reproduce as _reproduce  # noqa: F401
from pdav.cli import sampling as _sampling  # noqa: F401
from pdav.cli import simulate as _simulate  # noqa: F401
from pdav.cli import sweep as _sweep  # noqa: F401
from pdav.cli._app import app
from pdav.errors import PdavError
from pdav.io.output import release_outputs, remove_staging_folders

__all__ = ["app", "main"]


#: the longest error line pdav prints (characters); longer messages are cut
MESSAGE_LIMIT = 200


def _say(kind: str | None, text: object) -> None:
    """One line on stderr: whitespace folded, cut to :data:`MESSAGE_LIMIT` characters."""
    line = f"pdav: {kind + ': ' if kind else ''}{' '.join(str(text).split())}"
    if len(line) > MESSAGE_LIMIT:
        line = line[: MESSAGE_LIMIT - 3] + "..."
    with contextlib.suppress(OSError, ValueError):
        print(line, file=sys.stderr, flush=True)


#: warnings of the running command, printed as one line each when it has succeeded (a
#: failed command prints its one error line only)
_WARNINGS: list[str] = []


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Keep a warning for the end of the command (the default shows file, line and source)."""
    text = " ".join(str(message).split())
    if text not in _WARNINGS:
        _WARNINGS.append(text)


def _quiet_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush cannot fail again."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def _run(argv: list[str] | None) -> int:
    """Run the app; return the exit code: 0, 1 (a write or system failure), 2 (bad input)."""
    from pdav.errors import OutputError
    from pdav.integrate.cluster import ClusterError

    try:
        rv = app(args=argv, standalone_mode=False, prog_name="pdav")
        # typer hands back its Exit (130 for Ctrl-C) as the return value here, as a code
        # or as the exception object
        rv = getattr(rv, "exit_code", rv)
        if isinstance(rv, int) and rv != 0:
            if rv == 130:
                _say(None, "interrupted")
            return rv
        sys.stdout.flush()
        return 0
    except typer.Exit as e:
        return e.exit_code
    except (typer.Abort, KeyboardInterrupt):
        _say(None, "interrupted")
        return 130
    except typer.TyperException as e:  # click's usage and parameter errors
        ctx = getattr(e, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        msg = e.format_message() if hasattr(e, "format_message") else str(e)
        _say("error", f"{' '.join(msg.split())}{hint}")
        return 2
    except OutputError as e:
        _quiet_stdout()
        _say("error", e)
        return 1
    except ClusterError as e:
        _say("error", e)
        return 2
    except PdavError as e:
        _say("error", e)
        return 2
    except MemoryError:
        _say("error", "out of memory: use a smaller problem (fewer points, a shorter horizon)")
        return 1
    except OSError as e:  # the system failed a read or write pdav did not foresee
        _quiet_stdout()
        where = f" ({str(e.filename)[:100]})" if getattr(e, "filename", None) else ""
        _say("error", f"{e.strerror or e}{where}")
        return 1


def _kill_workers() -> None:
    """Kill this process's worker processes (the report's studies, a local cluster's) and
    reap them, for the signal handler: alive, a worker kept writing its study's files into
    the staging folder while the handler removed it, and the folder was left behind (seen
    in the suite's SIGTERM test; the workers die with this process only after it exits)."""
    import multiprocessing

    children = multiprocessing.active_children()
    for child in children:
        with contextlib.suppress(Exception):
            child.kill()
    for child in children:
        with contextlib.suppress(Exception):
            child.join(timeout=2.0)


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the app; report errors in one line (exit 2: bad input, 1: a write
    or system failure, 130: interrupted).

    Warnings are printed, one line each, after the command succeeded; a failed command
    prints one error line only. The command runs in a worker thread while this (the
    main) thread waits: Python runs
    signal handlers in the main thread only, between bytecodes, so a main thread inside
    a long XLA call would not see Ctrl-C until the call returned. Waiting here, it sees it
    within 0.1 s (as long as the computation releases the GIL, as XLA does).
    """

    def terminate(signum, frame):
        # An exception raised here would surface inside a running Numba kernel as a
        # SystemError, so the handler cleans up and leaves at once instead.
        _kill_workers()
        remove_staging_folders()
        _say(None, "interrupted")
        os._exit(130)

    signal.signal(signal.SIGTERM, terminate)
    signal.signal(signal.SIGINT, terminate)
    if hasattr(signal, "SIGXFSZ"):  # past `ulimit -f`: an EFBIG error, not a killed process
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    shown, warnings.showwarning = warnings.showwarning, _show_warning
    _WARNINGS.clear()
    if argv is None and len(sys.argv) == 1:  # bare `pdav`: the help, not an error
        argv = ["--help"]
    result: list[int] = []

    def work() -> None:
        code = 1
        try:
            with fewer_collections():
                code = _run(argv)
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else 1
        except BaseException as e:  # a bug: one line (PDAV_DEBUG=1 shows the traceback)
            if os.environ.get("PDAV_DEBUG"):
                import traceback

                traceback.print_exc()
            _say("error", f"internal error {type(e).__name__}: {e} (please report it)")
        finally:
            release_outputs(success=code == 0)
            result.append(code)

    worker = threading.Thread(target=work, name="pdav-command", daemon=True)
    worker.start()
    try:
        while worker.is_alive():
            worker.join(0.1)
    finally:
        warnings.showwarning = shown
    code = result[0] if result else 1
    if code == 0:
        for text in _WARNINGS:
            _say("warning", text)
    _WARNINGS.clear()
    if code:
        sys.exit(code)
