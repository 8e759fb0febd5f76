"""Run the ``pdav`` command line: in this process (:func:`run_pdav`, what most tests need:
the exit code, stdout and stderr of ``pdav.cli.main``) or in a fresh interpreter, as the
console script does (:data:`PDAV`, :func:`run_pdav_process`: for what only a process shows,
such as what it imports, its signals or its environment).

In this process a command reuses what earlier tests compiled and imported; a fresh
interpreter pays 2-3 s to import JAX and load Numba's cache each time (36 calls in the
suite)."""

from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import sys
import textwrap

PDAV = [sys.executable, "-c", "from pdav.cli import main; main()"]


def run_pdav(*args: str, cwd=None, timeout: float = 300) -> subprocess.CompletedProcess:
    """``pdav ARGS`` in this process, from the folder ``cwd``: its exit code and its stdout
    and stderr as text (``timeout`` is accepted for :func:`run_pdav_process`'s callers and
    not enforced here)."""
    from pdav.cli import main

    out, err = io.StringIO(), io.StringIO()
    code = 0
    # main() installs pdav's SIGINT/SIGTERM handlers (they exit the process): put the test
    # worker's own back afterwards
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    here = os.getcwd()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            if cwd is not None:
                os.chdir(cwd)
            main(list(args))
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else 1
        finally:
            os.chdir(here)
            for s, h in saved.items():
                signal.signal(s, h)
    return subprocess.CompletedProcess(["pdav", *args], code, out.getvalue(), err.getvalue())


def run_pdav_process(*args: str, cwd=None, timeout: float = 300) -> subprocess.CompletedProcess:
    """``pdav ARGS`` in a fresh interpreter, with its stdout and stderr captured as text."""
    return subprocess.run([*PDAV, *args], capture_output=True, text=True, cwd=cwd, timeout=timeout)


def hold_claim(path) -> subprocess.Popen:
    """Another process that claims the output folder ``path`` (its lock) until killed."""
    p = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import time
            from pdav.io.output import claim_output
            claim_output({str(path)!r}); print("held", flush=True); time.sleep(60)
        """)],
        stdout=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    assert p.stdout is not None and p.stdout.readline().strip() == "held"
    return p
