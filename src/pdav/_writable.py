"""Whether pdav may keep files in a folder it was not told about: its caches and
matplotlib's configuration, on a machine where the home folder may be read-only or missing
(a container, the ``nobody`` user; issue 27, item 5)."""

from __future__ import annotations

import atexit
import functools
import multiprocessing
import os
import shutil
import tempfile
import warnings

__all__ = ["can_create", "matplotlib_config_dir", "notice_once"]


def can_create(path: str) -> bool:
    """Whether ``path`` is a writable folder, or could be made: its nearest existing
    ancestor is a writable folder. Nothing is created."""
    p = os.path.abspath(path)
    while not os.path.lexists(p):
        parent = os.path.dirname(p)
        if parent == p:
            return False
        p = parent
    return os.path.isdir(p) and os.access(p, os.W_OK | os.X_OK)


@functools.cache  # once per process and text
def notice_once(text: str) -> None:
    """A :class:`RuntimeWarning` with ``text``, once per process and only in the main one
    (a worker process of a local cluster would print it raw, once per worker)."""
    if multiprocessing.parent_process() is None:
        warnings.warn(text, RuntimeWarning, stacklevel=3)


def matplotlib_config_dir() -> None:
    """Where the home folder cannot hold matplotlib's configuration (a container, the
    ``nobody`` user), give it a private temporary one, removed at exit: matplotlib would make
    one itself, with a multi-line warning on every run (issue 27, item 13). Called by ``import
    pdav``: a library (python-control) may import matplotlib before pdav's plots do."""
    if os.environ.get("MPLCONFIGDIR"):
        return
    base = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    if can_create(os.path.join(base, "matplotlib")):
        return
    d = tempfile.mkdtemp(prefix="pdav-matplotlib-")
    atexit.register(shutil.rmtree, d, True)
    os.environ["MPLCONFIGDIR"] = d
