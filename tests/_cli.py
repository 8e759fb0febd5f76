"""Run the ``pdav`` command line in a fresh interpreter, as the console script does."""

from __future__ import annotations

import subprocess
import sys

PDAV = [sys.executable, "-c", "from pdav.cli import main; main()"]


def run_pdav(*args: str, cwd=None, timeout: float = 300) -> subprocess.CompletedProcess:
    """``pdav ARGS`` with its stdout and stderr captured as text."""
    return subprocess.run([*PDAV, *args], capture_output=True, text=True, cwd=cwd, timeout=timeout)
