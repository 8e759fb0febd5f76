"""Hardening, third pass (issue 27), items 5 and 13: no writable home (a container, the
``nobody`` user on a read-only install). Every Numba command had failed with "cannot cache
function ... no locator available", JAX warned at every cache read, and matplotlib printed
two long lines on every run. Now pdav compiles without a disk cache and says so once.

The machine's user may be root, whom no permission bit stops; a home that is a regular file
is unwritable to everyone, so the tests use that."""

from __future__ import annotations

import os
import subprocess
import warnings

import pytest
from _cli import PDAV

from pdav import _writable
from pdav.model import backends


def test_can_create_walks_up_to_the_nearest_existing_folder(tmp_path):
    assert _writable.can_create(str(tmp_path / "a" / "b" / "c"))
    f = tmp_path / "home"
    f.write_text("a file, not a folder")
    assert not _writable.can_create(str(f / ".cache" / "pdav"))
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        assert not _writable.can_create(str(ro / "x"))


def test_numba_without_a_cache_location_compiles_in_memory(monkeypatch):
    import numba

    def refuse(**opts):
        def deco(f):
            raise RuntimeError(f"cannot cache function {f.__name__!r}: no locator available")

        return deco

    monkeypatch.setattr(numba, "njit", refuse)
    _writable.notice_once.cache_clear()
    with pytest.warns(RuntimeWarning, match="Numba cannot write its disk cache.*NUMBA_CACHE_DIR"):
        assert backends.numba_can_cache.__wrapped__() is False


def test_the_jax_cache_is_off_where_it_cannot_be_written(monkeypatch, tmp_path):
    import pdav._jax as pj

    home = tmp_path / "home"
    home.write_text("")
    monkeypatch.delenv("PDAV_JAX_CACHE", raising=False)
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(home / ".cache"))
    _writable.notice_once.cache_clear()
    with pytest.warns(RuntimeWarning, match="no writable cache folder"):
        assert pj.cache_dir() is None
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert pj.cache_dir() == str(tmp_path / "cache" / "pdav" / "jax")


def test_matplotlib_gets_a_private_config_folder(monkeypatch, tmp_path):
    home = tmp_path / "home"
    home.write_text("")
    monkeypatch.delenv("MPLCONFIGDIR", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(home / ".config"))
    _writable.matplotlib_config_dir()
    d = os.environ["MPLCONFIGDIR"]
    assert os.path.isdir(d) and os.path.basename(d).startswith("pdav-matplotlib-")
    os.rmdir(d)


def test_a_command_without_a_writable_home_runs_and_prints_only_pdavs_lines(tmp_path):
    home = tmp_path / "home"
    home.write_text("")  # a file: nothing can be made under it, not even by root
    env = {
        k: v for k, v in os.environ.items() if k not in ("XDG_CACHE_HOME", "XDG_CONFIG_HOME", "MPLCONFIGDIR")
    }
    env["HOME"] = str(home)
    # JAX's compiled programs from the usual cache (its absence is tested above): the run
    # then takes seconds, not the 20 s of compiling every Jacobian again
    import pdav._jax as pj

    env["PDAV_JAX_CACHE"] = pj.cache_dir() or ""
    r = subprocess.run(
        [*PDAV, "sampling", "--json"],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert all(x.startswith("pdav: warning:") for x in lines), lines  # no matplotlib lines
