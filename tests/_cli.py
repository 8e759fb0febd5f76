"""Run the ``pdav`` command line in a fresh interpreter, as the console script does."""

from __future__ import annotations

import subprocess
import sys
import textwrap

PDAV = [sys.executable, "-c", "from pdav.cli import main; main()"]


def run_pdav(*args: str, cwd=None, timeout: float = 300) -> subprocess.CompletedProcess:
    """``pdav ARGS`` with its stdout and stderr captured as text."""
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
