"""The ``pdav`` command line. Each command is one module; all register on one Typer app."""

from __future__ import annotations

import os
import signal
import sys

import typer

from ..errors import PdavError
from ..io import remove_staging_folders

# command modules register themselves on import
from . import basin as _basin  # noqa: F401
from . import frequency as _frequency  # noqa: F401
from . import linearize as _linearize  # noqa: F401
from . import manifold as _manifold  # noqa: F401
from . import reproduce as _reproduce  # noqa: F401
from . import simulate as _simulate  # noqa: F401
from . import sweep as _sweep  # noqa: F401
from ._app import app

__all__ = ["app", "main"]


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the app; report user errors in one line with exit code 2."""

    def terminate(signum, frame):
        # An exception raised here would surface inside a running Numba kernel as a
        # SystemError, so the handler cleans up and leaves at once instead.
        remove_staging_folders()
        print("pdav: interrupted", file=sys.stderr, flush=True)
        os._exit(130)

    signal.signal(signal.SIGTERM, terminate)
    signal.signal(signal.SIGINT, terminate)
    if argv is None and len(sys.argv) == 1:  # bare `pdav`: the help, not an error
        argv = ["--help"]
    try:
        rv = app(args=argv, standalone_mode=False, prog_name="pdav")
        # typer hands back its Exit (130 for Ctrl-C) as the return value here, as a code
        # or as the exception object
        rv = getattr(rv, "exit_code", rv)
        if isinstance(rv, int) and rv != 0:
            if rv == 130:
                print("pdav: interrupted", file=sys.stderr)
            sys.exit(rv)
    except typer.Exit as e:
        sys.exit(e.exit_code)
    except (typer.Abort, KeyboardInterrupt):
        print("pdav: interrupted", file=sys.stderr)
        sys.exit(130)
    except typer.TyperException as e:  # click's usage and parameter errors
        ctx = getattr(e, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        msg = e.format_message() if hasattr(e, "format_message") else str(e)
        print(f"pdav: error: {' '.join(msg.split())}{hint}", file=sys.stderr)
        sys.exit(2)
    except PdavError as e:
        print(f"pdav: error: {' '.join(str(e).split())}", file=sys.stderr)
        sys.exit(2)
