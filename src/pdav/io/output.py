"""Writing results without half files: claimed output folders, staging, atomic writes.

The promises (docs/reliability.md lists them with their tests):

- an ``--out`` folder is *claimed* before any work (:func:`claim_output`): it must not be
  a symbolic link, nor the current folder or one above it; an existing non-empty folder
  that pdav did not write (no :data:`MARKER` file in it) is refused unless the run is
  forced (:func:`overwrite_allowed`); the place the staging folder will go must be
  writable and hold the estimated output; a lock (``flock`` on the folder) keeps a second
  run on the same folder out, with one line;
- results go to a private staging folder first; on success a folder pdav wrote before is
  replaced by it (one ``renameat2(RENAME_EXCHANGE)`` where Linux has it, else two
  renames), so pdav's files there are never a mix of two runs. The folder's
  :data:`MARKER` lists what pdav wrote (the manifest); every other entry is the user's and
  is carried over to the new folder as it is, and a run that would write one of those names
  is refused with one line before anything changes (issue 25). A forced run into a user's
  folder moves its files in one by one and leaves the user's other files alone;
- every file is written to a temporary name and renamed; a write that fails (disk full,
  ``ulimit -f``) raises :class:`pdav.errors.OutputError` (one line, exit code 1) and leaves
  nothing behind; the signal handler removes open staging folders and temporary files.
"""

from __future__ import annotations

import contextlib
import contextvars
import ctypes
import ctypes.util
import errno
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pdav.errors import OutputError, PdavError

__all__ = [
    "display_path",
    "MARKER",
    "MARKER_HEADER",
    "read_manifest",
    "read_owner",
    "writing_command",
    "claim_output",
    "release_outputs",
    "overwrite_allowed",
    "staged_output",
    "check_output_folder",
    "check_plain_name",
    "remove_staging_folders",
    "atomic_write_text",
    "atomic_write_bytes",
    "write_netcdf",
    "to_jsonable",
    "dumps_json",
]

#: The file that marks a folder as pdav's own and lists what pdav wrote there (its manifest).
MARKER = ".pdav-output"
#: the first line of :data:`MARKER`; the lines after it name the entries pdav wrote there
#: (the manifest). A marker of an older pdav (any other first line) lists nothing: every
#: entry of its folder counts as pdav's, as those versions replaced the folder whole.
MARKER_HEADER = "written by pdav: a rerun replaces the entries listed below and keeps every other"


#: the marker's line naming the command whose results the folder holds
OWNER_PREFIX = "# command: "


def _marker_text(entries: Sequence[str], command: str | None = None) -> str:
    owner = [f"{OWNER_PREFIX}{command}"] if command else []
    return "\n".join([MARKER_HEADER, *owner, *sorted(entries)]) + "\n"


def _marker_lines(out: str | Path) -> list[str] | None:
    """The lines of ``out``'s marker after its header, or ``None`` where there is no marker of
    this version (none at all, or an older pdav's)."""
    try:
        lines = (Path(out) / MARKER).read_text().splitlines()
    except (OSError, UnicodeDecodeError):
        return None
    return lines[1:] if lines and lines[0] == MARKER_HEADER else None


def read_owner(out: str | Path) -> str | None:
    """The command whose results the pdav folder ``out`` holds (its marker's
    :data:`OWNER_PREFIX` line), or ``None`` (an older pdav's folder, or an API run's)."""
    lines = _marker_lines(out) or []
    return next((line[len(OWNER_PREFIX) :] for line in lines if line.startswith(OWNER_PREFIX)), None)


def read_manifest(out: str | Path) -> set[str] | None:
    """The entries of ``out`` that pdav wrote (its :data:`MARKER`'s manifest), or ``None``
    for a folder an older pdav wrote (whose marker lists nothing: all of it is pdav's)."""
    lines = _marker_lines(out)
    return None if lines is None else {line for line in lines if line and not line.startswith("# ")}


def _not_pdavs(out: Path) -> list[str]:
    """The entries of the pdav folder ``out`` that pdav did not write (a user's notes)."""
    manifest = read_manifest(out)
    if manifest is None:
        return []
    with os.scandir(out) as it:
        return sorted(e.name for e in it if e.name != MARKER and e.name not in manifest)


def _refuse_clash(out: Path, user: Sequence[str], stage: Path) -> None:
    clash = [name for name in user if (stage / name).exists() or (stage / name).is_symlink()]
    if clash:
        raise PdavError(
            f"--out {_p(out)}: {clash[0][:60]!r} there is not pdav's (not in its {MARKER}) and this run "
            "writes that name; move it away or give another folder"
        )


#: Free space kept beyond the estimate of a run's output (bytes).
_SPARE_BYTES = 16 * 2**20

#: set by ``--force``: an existing non-empty folder pdav did not write may be written into
_FORCE: contextvars.ContextVar[bool] = contextvars.ContextVar("pdav_force", default=False)
#: the command line's running command (``pdav simulate``), recorded in the folders it claims
_COMMAND: contextvars.ContextVar[str | None] = contextvars.ContextVar("pdav_command", default=None)


@contextlib.contextmanager
def writing_command(name: str) -> Iterator[None]:
    """Within the block, output folders are claimed for the command ``name``: a folder that
    holds another command's results is refused (:func:`claim_output`)."""
    token = _COMMAND.set(name)
    try:
        yield
    finally:
        _COMMAND.reset(token)


#: staging folders and temporary files of this process still open, and output folders it
#: created; the command line's signal handler removes them before it exits (a handler
#: cannot raise into a running Numba or XLA kernel, so it cannot rely on ``finally``
#: blocks). Process state by nature, hence module level.
_ACTIVE_STAGES: set[Path] = set()
_ACTIVE_TEMPS: set[Path] = set()


@dataclass
class _Claim:
    fd: int  # the open folder holding the flock
    created: bool  # this process made the folder (removed again if the run fails)
    parents: tuple[Path, ...]  # missing parents this process made, deepest first
    owned: bool  # pdav's folder (marker present or created now): replaced whole
    stage_in_parent: bool  # the parent is writable, same file system: stage beside, swap whole
    command: str | None = None  # the command writing it (recorded in the marker)
    was_empty: bool = False  # an empty folder the user gave: its marker goes again on failure
    ancestors: tuple[int, ...] = ()  # shared locks on the pdav folders above it (item 7)


_CLAIMS: dict[Path, _Claim] = {}


def display_path(path: object) -> str:
    """``path`` as one line of text: a newline or other control character in a name (legal
    on POSIX) is shown escaped, so a message stays one line (issue 27, item 13)."""
    text = str(path)
    return text if text.isprintable() else text.encode("unicode_escape").decode("ascii")


def _p(path: object) -> str:
    """A path for a message: one line, at most 80 characters."""
    text = display_path(path)
    return text if len(text) <= 80 else text[:77] + "..."


def _key(out: Path) -> Path:
    return Path(os.path.abspath(out))


@contextlib.contextmanager
def overwrite_allowed(force: bool = True) -> Iterator[None]:
    """Within the block, a non-empty folder pdav did not write may be written into."""
    token = _FORCE.set(force)
    try:
        yield
    finally:
        _FORCE.reset(token)


def check_plain_name(name: object, where: str) -> str:
    """``name`` if it is a plain file name (no folder part, no ``..``); else PdavError.

    Every name pdav reads from a file it did not just write (a cache entry's list of
    files, a manifest) passes here before it is joined to a folder.
    """
    if not isinstance(name, str) or not (
        name not in ("", ".", "..")
        and "/" not in name
        and "\\" not in name
        and "\0" not in name
        and name == os.path.basename(name)
    ):
        raise PdavError(f"{where}: {_p(name)[:40]!r} is not a plain file name")
    return name


def _umask_mode(bits: int = 0o666) -> int:
    """The mode a plain ``open()`` (``mkdir`` for 0o777) would give (mkstemp makes private)."""
    mask = os.umask(0)
    os.umask(mask)
    return bits & ~mask


def _free_bytes(p: Path) -> int:
    try:
        return shutil.disk_usage(p).free
    except OSError:  # pragma: no cover - statvfs refused: do not block the run on it
        return 2**62


def check_output_folder(out: str | Path, *, estimate_bytes: int = 0) -> Path:
    """Raise :class:`PdavError` unless ``out`` can be claimed (see :func:`claim_output`).

    Checks without side effects: not empty, not the current folder or above it, not a
    symbolic link, a folder or creatable as one, a writable place for the staging folder,
    free space for ``estimate_bytes`` (plus a margin), and not a non-empty folder of the
    user's unless forced.
    """
    if str(out) == "":
        raise PdavError("--out is empty: give a folder path (it is created if missing)")
    out = Path(out)
    here = Path.cwd().resolve()
    full = _key(out)
    _check_name_lengths(full)  # before any lstat, which would fail with ENAMETOOLONG
    if full == here or full in here.parents or full == Path(full.anchor):
        raise PdavError(f"--out {_p(out)} is the current folder or one above it: give a folder of its own")
    if out.is_symlink():
        raise PdavError(f"--out {_p(out)} is a symbolic link: give the real folder's path")
    existing = None
    for p in (out, *out.parents):
        if p.exists() or p.is_symlink():
            existing = p
            break
    existing = existing if existing is not None else Path(".")
    if not existing.is_dir():
        what = "--out" if existing == out else f"--out's parent {existing}"
        raise PdavError(f"{what} {_p(out)} is not a folder: give a folder path (it is created if missing)")
    if existing == out:
        parent = full.parent
        if not os.access(parent, os.W_OK | os.X_OK) and not os.access(out, os.W_OK | os.X_OK):
            raise PdavError(f"--out {_p(out)}: neither it nor its parent is writable")
        marker = out / MARKER
        if marker.is_symlink() or (marker.exists() and not marker.is_file()):
            raise PdavError(f"--out {_p(out)}: {MARKER} is not a plain file; remove it")
        with os.scandir(out) as it:
            others = sorted(e.name for e in it if e.name != MARKER)
        if others and not marker.is_file() and not _FORCE.get():
            raise PdavError(
                f"--out {_p(out)} holds files pdav did not write (e.g. {others[0][:40]!r}): "
                "give a new or empty folder, or add --force to write into it"
            )
    elif not os.access(existing, os.W_OK | os.X_OK):
        raise PdavError(f"--out {_p(out)}: {str(existing)[:80]} is not writable")
    need = int(estimate_bytes) + _SPARE_BYTES
    free = _free_bytes(existing)
    if free < need:
        raise PdavError(
            f"--out {_p(out)}: {free / 2**20:.0f} MiB free, the run needs about {need / 2**20:.0f} MiB"
        )
    return out


def _check_name_lengths(full: Path) -> None:
    """Refuse a path the file system cannot hold before any work: a name over ``NAME_MAX``
    (255 bytes) or a path over ``PATH_MAX`` (4096) had failed as an OSError, exit 1."""
    anchor = Path(full.anchor)
    for p in full.parents:  # the deepest existing folder above it, by names that fit
        if all(len(os.fsencode(x)) <= 255 for x in p.parts) and os.path.isdir(p):
            anchor = p
            break
    try:
        name_max, path_max = os.pathconf(anchor, "PC_NAME_MAX"), os.pathconf(anchor, "PC_PATH_MAX")
    except (OSError, ValueError):  # pragma: no cover - not POSIX
        name_max, path_max = 255, 4096
    if len(os.fsencode(full)) >= path_max:
        raise PdavError(f"--out {_p(full)}: the path is longer than {path_max} bytes; give a shorter one")
    for part in full.parts:
        if len(os.fsencode(part)) > name_max:
            raise PdavError(
                f"--out {_p(full)}: a name in it is longer than {name_max} bytes; give a shorter one"
            )


def _lock(fd: int, out: Path) -> None:
    import fcntl

    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise PdavError(
            f"--out {_p(out)} is in use by another pdav run; wait for it or give another folder"
        ) from None


def claim_output(out: str | Path, *, estimate_bytes: int = 0, command: str | None = None) -> Path:
    """Check ``out`` (:func:`check_output_folder`), create it if missing and lock it.

    The claim lasts until :func:`release_outputs` (the command line calls it at exit) or
    the end of the :func:`staged_output` block that made it. A folder created here holds
    only :data:`MARKER` and is removed again if the run fails. Claiming a folder this
    process holds already returns at once.
    """
    out = Path(out)
    key = _key(out)
    if key in _CLAIMS:
        return out
    check_output_folder(out, estimate_bytes=estimate_bytes)
    ancestors = _lock_pdav_ancestors(key)  # before anything is made (issue 27, item 7)
    try:
        created = False
        parents = tuple(p for p in _key(out).parents if not p.exists())  # deepest first
        try:
            out.mkdir(parents=True)
            created = True
        except FileExistsError:
            pass
        except OSError as e:
            raise PdavError(f"--out {_p(out)}: cannot create it ({e.strerror})") from None
        for _ in range(5):  # the folder can be swapped by the run holding it: lock what is there
            try:
                fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
            except OSError as e:
                raise PdavError(f"--out {_p(out)}: cannot open it ({e.strerror})") from None
            _lock(fd, out)
            if os.fstat(fd).st_ino == os.stat(out, follow_symlinks=False).st_ino:
                break
            os.close(fd)
        else:  # pragma: no cover - five swaps in a row
            raise PdavError(f"--out {_p(out)} keeps changing; is another run writing it?")
        owner = read_owner(out)
        command = command if command is not None else _COMMAND.get()
        if command is not None and owner is not None and owner != command and read_manifest(out):
            os.close(fd)  # nothing changed: refused before any work
            raise PdavError(
                f"--out {_p(out)} holds the results of `{owner}`; `{command}` does not replace another "
                "command's: give another folder, or remove that one first"
            )
        _remove_stale_stages(out)
        with os.scandir(out) as it:  # an empty folder has nothing to lose: replaced whole too
            empty = not any(True for _ in it)
        owned = created or empty or (out / MARKER).is_file()
        if created or empty:
            # marked at once: a run that fails after writing into it (a Monte Carlo's chunks)
            # leaves a folder the next run recognizes as pdav's and resumes
            with contextlib.suppress(OSError):
                (out / MARKER).write_text(_marker_text([]))
    except BaseException:
        for f in ancestors:
            os.close(f)
        raise
    _CLAIMS[key] = _Claim(
        fd=fd,
        created=created,
        parents=parents if created else (),
        owned=owned,
        stage_in_parent=_can_swap(key),
        command=command,  # None (an API run): the marker then names no command
        was_empty=empty and not created,
        ancestors=ancestors,
    )
    return out


def _can_swap(key: Path) -> bool:
    """Whether the folder ``key`` can be replaced whole by a stage beside it: the parent is
    writable and on the same file system, and ``key`` is not a mount point (issue 27, item 6:
    a rename there fails with "Device or resource busy", and one across file systems with
    "Invalid cross-device link", after all the work). Otherwise the stage goes inside the
    folder and its files are moved in one by one."""
    try:
        same_device = os.stat(key).st_dev == os.stat(key.parent).st_dev
    except OSError:
        return False
    return same_device and not os.path.ismount(key) and os.access(key.parent, os.W_OK | os.X_OK)


def _lock_pdav_ancestors(key: Path) -> tuple[int, ...]:
    """Shared locks on every pdav output folder above ``key`` (issue 27, item 7). A run that
    writes one of them holds it exclusively and replaces it whole when it ends, which would
    take a folder inside it away from a run still writing there; with these held, neither
    run can start while the other runs. Folders this process claimed itself are skipped."""
    import fcntl

    fds: list[int] = []
    for p in key.parents:
        if p in _CLAIMS or not (p / MARKER).is_file():
            continue
        try:
            fd = os.open(p, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            for f in (fd, *fds):
                os.close(f)
            raise PdavError(
                f"--out {_p(key)} is inside {_p(p)}, which another pdav run is writing; wait for it "
                "or give a folder outside it"
            ) from None
        fds.append(fd)
    return tuple(fds)


def _remove_stale_stages(out: Path) -> None:
    """Remove the staging folders an earlier run on ``out`` left behind (killed with -9 before
    its cleanup): with ``out`` locked by this run no other run can own one. Only folders of
    :func:`staged_output`'s exact name pattern, beside ``out`` or inside it, never a link."""
    import re

    pattern = re.compile(rf"^\.{re.escape(out.name)}\.tmp-[a-z0-9_]{{8}}$")
    for where in (out.parent, out):
        try:
            entries = list(os.scandir(where))
        except OSError:
            continue
        for e in entries:
            path = Path(e.path)
            if pattern.match(e.name) and e.is_dir(follow_symlinks=False) and path not in _ACTIVE_STAGES:
                shutil.rmtree(path, ignore_errors=True)


def _release(key: Path, success: bool) -> None:
    claim = _CLAIMS.pop(key, None)
    if claim is None:
        return
    if claim.created and not success:  # the folder this run made holds nothing of use
        with contextlib.suppress(OSError):
            files = [f for _, _, fs in os.walk(key) for f in fs]
            if set(files) <= {MARKER}:  # no results (a sweep's finished chunks stay)
                shutil.rmtree(key, ignore_errors=True)
                for parent in claim.parents:  # and the parents it made, if still empty
                    os.rmdir(parent)
    if claim.was_empty and not success:  # the user's empty folder is left empty again
        with contextlib.suppress(OSError):
            if os.listdir(key) == [MARKER]:
                os.unlink(key / MARKER)
    for fd in (claim.fd, *claim.ancestors):
        with contextlib.suppress(OSError):
            os.close(fd)


def release_outputs(success: bool) -> None:
    """Unlock every folder this process claimed; after a failure, remove those it created
    and left empty (for the command line's exit and signal paths)."""
    for key in list(_CLAIMS):
        _release(key, success)


def remove_staging_folders(passes: int = 3, pause_s: float = 0.05) -> None:
    """Delete every staging folder and temporary file this process has open, and the
    output folders it created and left empty (for signal handlers).

    The handler runs in the main thread while the command's thread goes on between its
    bytecodes: a write of that thread could come after a folder was removed and make it
    again (``mkdir(parents=True)``), and a cold suite run once left a staging folder so.
    The removal is therefore repeated ``passes`` times, ``pause_s`` apart, before the
    folders are released: a write that lands in between is removed by the next pass."""
    import time

    stages = list(_ACTIVE_STAGES)
    _ACTIVE_STAGES.clear()
    for k in range(passes):
        for stage in stages:
            shutil.rmtree(stage, ignore_errors=True)
        # a stage made in the instant before the signal, not yet registered: this process
        # holds each claimed folder's lock, so a staging folder of its pattern there is its own
        for key in list(_CLAIMS):
            _remove_stale_stages(key)
        for tmp in list(_ACTIVE_TEMPS):
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if k + 1 < passes:
            time.sleep(pause_s)
    release_outputs(success=False)


def _renameat2_exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False if unsupported.

    By hand through ctypes because the standard library has no binding for it.
    """
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError, TypeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    rc = fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _swap_in(stage: Path, out: Path) -> None:
    """Make ``stage`` the folder ``out``; the old ``out`` ends at ``stage``'s path."""
    if _renameat2_exchange(stage, out):
        return
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
    os.replace(out, old / "x")
    try:
        os.replace(stage, out)
    except BaseException:
        os.replace(old / "x", out)
        raise
    os.replace(old / "x", stage)
    os.rmdir(old)


def _remove_entry(p: Path) -> None:
    """Remove a file or a folder of pdav's (a link itself, never what it points to)."""
    if p.is_symlink() or p.is_file():
        p.unlink(missing_ok=True)
    elif p.is_dir():
        shutil.rmtree(p)


def _merge_in(stage: Path, out: Path) -> None:
    """Move ``stage``'s files into ``out`` one by one (a forced run into a user's folder)."""
    files = [p for p in sorted(stage.rglob("*")) if p.is_file() and not p.is_symlink()]
    for src in files:
        dst = out / src.relative_to(stage)
        for p in (dst, *dst.parents):
            if p == out:
                break
            if p.is_symlink():
                raise PdavError(f"cannot write {dst}: {p} is a symbolic link")
        if dst.is_dir():
            raise PdavError(f"cannot write {dst}: a folder of that name is in the way")
    for src in files:
        dst = out / src.relative_to(stage)
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, dst)


def _write_error(path: Path, e: OSError) -> OutputError:
    return OutputError(f"cannot write {str(path)[:120]}: {e.strerror or e}")


@contextlib.contextmanager
def staged_output(out: str | Path, *, keep: Sequence[str] = (), estimate_bytes: int = 0) -> Iterator[Path]:
    """Yield a private staging folder; on success it becomes ``out``.

    Nothing reaches ``out`` until the whole block has succeeded; an error or an interrupt
    leaves ``out`` as it was. ``out`` is claimed first (:func:`claim_output`) unless this
    process holds it already. A folder of pdav's is replaced by the stage (with the entries
    named in ``keep``, such as a sweep's ``chunks``, and every entry its manifest does not
    list, the user's, moved over first); a user's folder written with ``--force`` gets the
    stage's files and keeps its own.
    """
    out = Path(out)
    key = _key(out)
    mine = key not in _CLAIMS
    claim_output(out, estimate_bytes=estimate_bytes)
    claim = _CLAIMS[key]
    success = False
    try:
        where = key.parent if claim.stage_in_parent else key
        try:
            stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=where))
        except OSError as e:
            raise _write_error(where, e) from None
        _ACTIVE_STAGES.add(stage)
        try:
            yield stage
            try:
                _commit(stage, out, key, claim, keep)
            except OSError as e:
                raise _write_error(out, e) from None
        finally:
            _ACTIVE_STAGES.discard(stage)
            shutil.rmtree(stage, ignore_errors=True)
        success = True
    finally:
        if mine:
            _release(key, success)


def _commit(stage: Path, out: Path, key: Path, claim: _Claim, keep: Sequence[str]) -> None:
    """Make ``stage`` the result in ``out``. In a folder pdav wrote, the entries its manifest
    does not list are the user's: they are kept (moved over to the stage before the swap),
    and a run that would write one of their names is refused, before anything changes."""
    # the entries named in keep are pdav's whatever the manifest says: a run writes them
    # into out as it goes (a sweep's chunks), before any manifest could list them
    user = [n for n in _not_pdavs(out) if n not in keep] if claim.owned else []
    _refuse_clash(out, user, stage)
    if not (claim.owned and claim.stage_in_parent):
        before = read_manifest(out) or set()
        written = {p.name for p in stage.iterdir() if p.name != MARKER}
        _merge_in(stage, out)
        if claim.owned:
            # pdav's folder that cannot be swapped (a mount point): what the last run wrote
            # and this one did not goes, as the swap would have dropped it
            kept = {n for n in keep if (out / n).exists() or (out / n).is_symlink()}
            for name in sorted(before - written - kept):
                _remove_entry(out / name)
            atomic_write_text(out / MARKER, _marker_text(sorted(written | kept), claim.command))
        return
    moved = []
    for name in keep:
        check_plain_name(name, "staged_output keep")
        src = out / name
        if (src.exists() or src.is_symlink()) and not (stage / name).exists():
            os.replace(src, stage / name)
            moved.append(name)
    (stage / MARKER).write_text(
        _marker_text([p.name for p in stage.iterdir() if p.name != MARKER], claim.command)
    )
    for name in user:  # the user's entries go over as they are (a link stays a link)
        os.replace(out / name, stage / name)
        moved.append(name)
    try:
        mode = os.stat(out).st_mode & 0o7777
    except OSError:
        mode = _umask_mode(0o777)
    os.chmod(stage, mode)
    # the stage becomes the folder: lock it before the swap, so no second run slips in
    fd = os.open(stage, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    _lock(fd, out)
    try:
        _swap_in(stage, out)
    except BaseException:
        os.close(fd)
        for name in moved:  # give the kept entries back
            with contextlib.suppress(OSError):
                os.replace(stage / name, out / name)
        raise
    os.close(claim.fd)
    claim.fd, claim.created = fd, False


def _tmp_beside(path: Path, suffix: str = "") -> tuple[int, Path]:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix + ".tmp", dir=path.parent)
    _ACTIVE_TEMPS.add(Path(tmp))
    return fd, Path(tmp)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, flush it, rename it into place.

    A failed write (disk full, file size limit) removes the temporary file and raises
    :class:`OutputError`.
    """
    path = Path(path)
    if path.is_symlink():
        raise PdavError(f"cannot write {str(path)[:120]}: it is a symbolic link")
    try:
        fd, tmp = _tmp_beside(path)
    except OSError as e:
        raise _write_error(path, e) from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
    except OSError as e:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise _write_error(path, e) from None
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    finally:
        _ACTIVE_TEMPS.discard(tmp)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to a temporary file beside ``path`` and rename it into place."""
    atomic_write_bytes(path, text.encode("utf-8"))


def to_jsonable(x: Any) -> Any:
    """Convert NumPy/JAX scalars and arrays (and complex numbers as [re, im]) for JSON.

    Non-finite floats become ``None`` (JSON has no NaN).
    """
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if hasattr(x, "__array__") and not isinstance(x, (str, bytes)):
        arr = np.asarray(x)
        if arr.ndim == 0:
            return to_jsonable(arr.item())
        return [to_jsonable(v) for v in arr.tolist()]
    if isinstance(x, complex):
        return [to_jsonable(x.real), to_jsonable(x.imag)]
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return to_jsonable(float(x))
    return x


def dumps_json(obj: Any) -> str:
    return json.dumps(to_jsonable(obj), indent=2)


def netcdf_bytes(ds) -> bytes:
    """An xarray Dataset as NetCDF-4 bytes (h5netcdf engine), built in memory.

    Building in memory keeps HDF5 away from the file system: a full disk then fails one
    plain ``write`` (one clean error) instead of failing inside the HDF5 library. Dask's
    synchronous scheduler: with a ``distributed.Client`` open, xarray would otherwise take
    a cluster-wide lock named after the in-memory buffer, which the scheduler rejects.
    """
    import dask

    with dask.config.set(scheduler="synchronous"):
        return bytes(ds.to_netcdf(engine="h5netcdf"))


def write_netcdf(ds, path: str | Path) -> None:
    """Write an xarray Dataset to NetCDF-4 (h5netcdf): built in memory, checked by reading
    it back, then written to a temporary file and renamed into place."""
    import io

    import dask
    import xarray as xr

    data = netcdf_bytes(ds)
    with (
        dask.config.set(scheduler="synchronous"),
        xr.open_dataset(io.BytesIO(data), engine="h5netcdf") as back,  # the check
    ):
        if set(back.variables) != set(ds.variables):
            raise OutputError(f"cannot write {str(path)[:120]}: NetCDF round trip lost variables")
    atomic_write_bytes(path, data)
